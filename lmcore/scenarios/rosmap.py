"""ROS ``map_server`` maps: a YAML file next to a PGM or PNG image (method.md section 1).

ROS maps are read by the rules of ROS 2's ``nav2_map_server`` (its ``map_io``, 2025 on). Where
ROS 1's ``map_server`` differs, this module follows nav2: colour is ImageMagick's luma, not the
channel mean; a pixel with alpha below 255 is unknown (ROS 1 averaged alpha into the grey
value in trinary mode); the thresholds compare with ``>=`` / ``<=`` in float32 (ROS 1: ``>`` /
``<``); ``mode`` ignores case and may be ``raw``; 16-bit grey images are read; a non-zero
origin yaw rotates the map into the world frame. The grid here is axis-aligned, so a rotated
map is resampled onto the world-aligned grid that holds it (:func:`rotate_into_world`), the
uncovered corners unknown. Unknown cells are kept in :attr:`OccupancyGrid.unknown`; the
simulator drives them as free unless the scenario's ``map.unknown`` is ``"occupied"``.

:func:`load_ros_map` reads a map into an :class:`~lmcore.method.world.OccupancyGrid` (its
``unknown`` mask set); :func:`save_ros_map` writes one. Every problem with a map file is a
:class:`MapError` whose message names the file and the key.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path
import warnings

import numpy as np
from PIL import Image, UnidentifiedImageError
import yaml

from lmcore.method.world import EDGE_TOL, OccupancyGrid
from lmcore.scenarios.files import read_regular_bytes, shown_name, write_atomically
from lmcore.scenarios.limits import MAX_MAP_CELLS, MAX_MAP_YAML_BYTES

__all__ = [
    "MapError",
    "MapWarning",
    "RosMapMeta",
    "read_map_yaml",
    "grey_and_alpha",
    "occupancy_values",
    "rotate_into_world",
    "grid_from_values",
    "load_ros_map",
    "save_ros_map",
]

# Grey values written by save_ros_map: the ones ROS map_saver writes for occupied / free.
PGM_OCCUPIED = 0
PGM_FREE = 254
PGM_UNKNOWN = 205

class MapError(ValueError):
    """A ROS map file is missing or malformed; the message names the file and the key,
    e.g. ``"office.yaml: resolution: must be > 0 (got 0)"``."""


class MapWarning(UserWarning):
    """Something about a map the user should know but that does not stop the run (an image
    found beside the YAML instead of where it says, a start in unknown space). The command
    line prints each as one line on stderr."""


_MAX_YAML_VALUES = 10_000
_MAX_YAML_DEPTH = 50
_REQUIRED_MAP_KEYS = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh")
_MAP_MODES = ("trinary", "scale", "raw")

# nav2's OccupancyGrid values (nav2_util/occ_grid_values.hpp) and the lethal threshold of its
# costmap static layer (lethal_cost_threshold, default 100): a cell is occupied from 100 up.
ROS_FREE = 0
ROS_OCCUPIED = 100
ROS_UNKNOWN = -1

# ImageMagick's Rec. 709 luma weights: nav2 converts colour images with Magick::GrayscaleType.
_LUMA = (0.212656, 0.715158, 0.072186)

# A rotated map's bounding box may exceed a whole number of cells by this fraction of a cell
# (floating point, or a yaw of 1e-9) without gaining a row or column.
_ROTATION_TOL = 1e-3


@dataclass(frozen=True)
class RosMapMeta:
    """The YAML half of a ROS map, read by nav2's rules (:func:`read_map_yaml`).

    Attributes
    ----------
    image_path : pathlib.Path
        The image file: ``image`` relative to the YAML's folder, or absolute as written
        (or the file of that name beside the YAML when the absolute path does not exist).
    resolution : float
        Metres per cell, ``> 0``.
    origin : tuple of float
        ``(x, y, yaw)``: world position in metres of the lower-left corner of the image's
        bottom-left pixel, and the map's rotation in radians (counter-clockwise).
    negate : bool
        White is occupied when true.
    occupied_thresh, free_thresh : float
        Thresholds on the occupancy probability, in [0, 1].
    mode : str
        ``"trinary"``, ``"scale"`` or ``"raw"`` (lowercased, as nav2 reads it).
    """

    image_path: Path
    resolution: float
    origin: tuple[float, float, float]
    negate: bool
    occupied_thresh: float
    free_thresh: float
    mode: str = "trinary"


def _yaml_problem(exc: Exception) -> str:
    """One line for a YAML error: its position and problem, never a snippet of the file
    (``ros_map`` may point at any file; the message must not reveal its content)."""
    mark = getattr(exc, "problem_mark", None)
    at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
    problem = getattr(exc, "problem", None) or type(exc).__name__
    return f"invalid YAML{at}: {problem}".replace("\n", " ")


def _expanded_size(value, where: str, depth: int = 0, sizes: dict | None = None) -> int:
    """How many values ``value`` holds once YAML aliases are expanded (a 600-byte alias bomb
    holds billions: its repr in a message would take gigabytes and a minute).

    Each shared node is counted once per use but visited once (memoised by identity).
    """
    sizes = {} if sizes is None else sizes
    if id(value) in sizes:
        return sizes[id(value)]
    if depth > _MAX_YAML_DEPTH:
        raise MapError(f"{where}: nested more than {_MAX_YAML_DEPTH} levels deep")
    size = 1
    if isinstance(value, dict):
        children = [*value.keys(), *value.values()]
    elif isinstance(value, list):
        children = value
    else:
        children = ()
    sizes[id(value)] = _MAX_YAML_VALUES + 1  # a node inside itself (&a [*a]) is too large
    for child in children:
        size += _expanded_size(child, where, depth + 1, sizes)
        if size > _MAX_YAML_VALUES:
            break
    sizes[id(value)] = size
    return size


def _map_number(value, key: str, where: str) -> float:
    """``value`` of ``key`` in the map YAML as a float; booleans are not numbers here."""
    try:
        number = None if isinstance(value, bool) else float(value)
    except (TypeError, ValueError, OverflowError):  # an integer above 1e308 overflows
        number = None
    if not isinstance(value, (int, float)) or number is None or not math.isfinite(number):
        raise MapError(f"{where}: {key}: must be a finite number (got {_shown_value(value)})")
    return number


def _shown_value(value) -> str:
    """``repr(value)`` for a message, shortened (an integer of 400 digits is not quoted whole)."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > 1e308:
        return "an integer beyond 1e308" if value > 0 else "an integer below -1e308"
    try:
        text = repr(value)
    except ValueError:  # a list holding an integer of more than 4300 digits
        return "a value too long to show"
    return text if len(text) <= 60 else text[:57] + "..."


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _read_map_text(path: Path, where: str) -> str:
    """The YAML file's text, or a one-line MapError saying why it cannot be read."""
    if path.is_dir():
        raise MapError(f"{where}: is a folder, not a map YAML file")
    try:
        raw = read_regular_bytes(path, MAX_MAP_YAML_BYTES)
    except OSError as exc:
        raise MapError(f"{where}: cannot read map file: {exc.strerror or exc}") from None
    if raw[:8] == b"\x89PNG\r\n\x1a\n" or raw[:2] in (b"P2", b"P5") or raw[:2] == b"BM":
        raise MapError(f"{where}: this is the map's image; give its YAML file instead "
                       "(try the .yaml beside it)")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise MapError(f"{where}: not a UTF-8 text file (bad byte at offset {exc.start}): a ROS "
                       "map is given by its YAML text file, the one naming the image") from None


def _image_path(image_name: str, yaml_path: Path, where: str) -> Path:
    """Where the image is: relative names against the YAML's folder (nav2's rule); an absolute
    path that does not exist (ROS 1's map_saver writes them) is looked for beside the YAML."""
    written = Path(image_name)
    candidate = written if written.is_absolute() else yaml_path.parent / written
    if candidate.is_file():
        return candidate
    if candidate.is_dir():
        raise MapError(f"{where}: image: {shown_name(candidate)} is a folder, not an image file")
    if written.is_absolute():
        beside = yaml_path.parent / written.name
        if beside.is_file():
            warnings.warn(f"{where}: image: {shown_name(written)} does not exist; using {shown_name(beside)}, the file "
                          "of that name beside the YAML", MapWarning, stacklevel=3)
            return beside
        raise MapError(f"{where}: image: file not found: {shown_name(written)} (also looked beside the "
                       f"YAML for {shown_name(beside)}); fix the image: line of the YAML")
    raise MapError(f"{where}: image: file not found: {shown_name(candidate)}")


def read_map_yaml(yaml_path) -> RosMapMeta:
    """Read and check a ROS map's YAML file by nav2_map_server's rules (``loadMapYaml``).

    Parameters
    ----------
    yaml_path : str or Path

    Returns
    -------
    RosMapMeta

    Raises
    ------
    MapError
        One line naming the file and the key: a missing or unreadable file, an image passed
        instead of the YAML, text that is not UTF-8, a YAML syntax error (with its line and
        column), a missing key, a bad value, an image that does not exist or is a folder.

    Notes
    -----
    As nav2: ``mode`` is optional (default ``trinary``) and matched ignoring case
    (``Trinary`` is trinary); ``negate`` is an integer or a boolean, any non-zero integer
    meaning true; ``origin`` has three numbers and any yaw. Stricter than nav2, which
    accepts them silently: the thresholds must lie in [0, 1] with
    ``free_thresh <= occupied_thresh``.
    """
    path = Path(yaml_path)
    where = shown_name(yaml_path)
    text = _read_map_text(path, where)
    try:
        meta = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise MapError(f"{where}: {_yaml_problem(exc)}") from None
    except ValueError as exc:  # an integer of more than 4300 digits (int_max_str_digits)
        raise MapError(f"{where}: invalid YAML: {_one_line(exc)}") from None
    except RecursionError:  # [[[[... 50,000 deep: the parser recurses per level
        raise MapError(f"{where}: invalid YAML: nested too deeply (a map YAML holds a dozen "
                       "plain values)") from None
    if _expanded_size(meta, where) > _MAX_YAML_VALUES:
        raise MapError(f"{where}: more than {_MAX_YAML_VALUES:,} values once its aliases are "
                       "expanded (a map YAML holds a dozen)")
    if not isinstance(meta, dict):
        raise MapError(f"{where}: expected a YAML mapping with keys {', '.join(_REQUIRED_MAP_KEYS)}")
    for key in _REQUIRED_MAP_KEYS:
        if key not in meta:
            raise MapError(f"{where}: {key}: missing required key")

    resolution = _map_number(meta["resolution"], "resolution", where)
    if resolution <= 0:
        raise MapError(f"{where}: resolution: must be > 0 (got {_shown_value(meta['resolution'])})")

    origin = meta["origin"]
    if not isinstance(origin, list) or len(origin) != 3:
        raise MapError(f"{where}: origin: expected [x, y, yaw] (got {_shown_value(origin)})")
    ox, oy, yaw = (_map_number(v, "origin", where) for v in origin)

    negate = meta["negate"]
    if not isinstance(negate, (bool, int)):  # nav2 reads an int, else a bool
        raise MapError(f"{where}: negate: must be an integer or true/false (got {_shown_value(negate)})")
    occupied_thresh = _map_number(meta["occupied_thresh"], "occupied_thresh", where)
    free_thresh = _map_number(meta["free_thresh"], "free_thresh", where)
    for key, value in (("occupied_thresh", occupied_thresh), ("free_thresh", free_thresh)):
        if not 0.0 <= value <= 1.0:
            raise MapError(f"{where}: {key}: must be in [0, 1] (got {_shown_value(meta[key])})")
    if free_thresh > occupied_thresh:
        raise MapError(
            f"{where}: free_thresh: must be <= occupied_thresh ({free_thresh} > {occupied_thresh})"
        )
    mode = meta.get("mode", "trinary")
    if not isinstance(mode, str) or mode.lower() not in _MAP_MODES:
        raise MapError(f"{where}: mode: must be one of {', '.join(_MAP_MODES)}, in any case "
                       f"(got {_shown_value(mode)})")

    image_name = meta["image"]
    if not isinstance(image_name, str) or not image_name:
        raise MapError(f"{where}: image: expected a file name (got {_shown_value(image_name)})")
    return RosMapMeta(
        image_path=_image_path(image_name, path, where),
        resolution=resolution,
        origin=(ox, oy, yaw),
        negate=bool(negate),
        occupied_thresh=occupied_thresh,
        free_thresh=free_thresh,
        mode=mode.lower(),
    )


def grey_and_alpha(image: Image.Image, where: str = "image") -> tuple[np.ndarray, np.ndarray | None]:
    """The 8-bit grey value and alpha of each pixel, as nav2 reads them through ImageMagick.

    Parameters
    ----------
    image : PIL.Image.Image
        A decoded image: bilevel, 8-bit grey, 16-bit grey, palette, RGB, with or without
        alpha.
    where : str
        Name for error messages.

    Returns
    -------
    grey : ndarray of uint8, shape (height, width)
        First row at the top. Colour pixels take ImageMagick's Rec. 709 luma
        ``y = 0.212656 R + 0.715158 G + 0.072186 B``, as 8 bits
        ``floor(round(257 y) / 257)`` (ImageMagick 6.9 Q16 computes it on 16-bit values;
        this formula matched ``convert -type Grayscale`` on 20,000 random colours);
        16-bit grey ``v`` becomes ``floor(v / 257)`` the same way.
    alpha : ndarray of uint8, shape (height, width), or None
        The alpha channel (a palette's transparency included); None for an opaque mode.

    Raises
    ------
    MapError
        An image mode nav2 could not read as a map (CMYK, floating point, ...).
    """
    if image.mode == "1":
        image = image.convert("L")
    elif image.mode == "P":
        image = image.convert("RGBA" if "transparency" in image.info else "RGB")
    elif image.mode == "PA":
        image = image.convert("RGBA")
    if image.mode in ("I;16", "I;16B", "I;16L", "I"):
        v = np.asarray(image).astype(np.int64)
        grey = (np.clip(v, 0, 65535) // 257).astype(np.uint8)
        return grey, None
    if image.mode == "L":
        return np.asarray(image, dtype=np.uint8), None
    if image.mode == "LA":
        pixels = np.asarray(image, dtype=np.uint8)
        return np.ascontiguousarray(pixels[..., 0]), np.ascontiguousarray(pixels[..., 1])
    if image.mode in ("RGB", "RGBA"):
        pixels = np.asarray(image)
        grey = np.empty(pixels.shape[:2], dtype=np.uint8)
        for r0 in range(0, pixels.shape[0], 512):  # in bands: float64 for 512 rows at a time
            band = pixels[r0:r0 + 512, :, :3].astype(np.float64)
            y = band[..., 0] * _LUMA[0] + band[..., 1] * _LUMA[1] + band[..., 2] * _LUMA[2]
            grey[r0:r0 + 512] = np.floor(np.rint(257.0 * y) / 257.0).astype(np.uint8)
        alpha = np.ascontiguousarray(pixels[..., 3]) if image.mode == "RGBA" else None
        return grey, alpha
    raise MapError(f"{where}: image: unsupported image mode {image.mode!r} "
                   "(need grey, 16-bit grey, palette or RGB, with or without alpha)")


def occupancy_values(grey: np.ndarray, alpha: np.ndarray | None, meta: RosMapMeta) -> np.ndarray:
    """nav2's OccupancyGrid values of an image (``loadMapFromFile``), first row at the top.

    Parameters
    ----------
    grey : ndarray of uint8, shape (h, w)
        Grey values 0..255 (:func:`grey_and_alpha`).
    alpha : ndarray of uint8, shape (h, w), or None
        Alpha 0..255, or None for an opaque image.
    meta : RosMapMeta
        ``mode``, ``negate`` and the thresholds are read.

    Returns
    -------
    ndarray of int8, shape (h, w)
        100 occupied, 0 free, -1 unknown, and in scale mode 1..99 in between.

    Notes
    -----
    trinary and scale, in float32 as nav2 computes them: ``p = v / 255`` and, unless
    ``negate``, ``p = 1 - p`` (black is occupied). ``p >= occupied_thresh`` is occupied (100);
    ``p <= free_thresh`` is free (0), and wins when both hold; anything else is unknown
    (-1), or in scale mode ``round(100 (p - free_thresh) / (occupied_thresh - free_thresh))``.
    Then every pixel with alpha below 255 is unknown. raw: the grey value itself, ``v`` in
    0..100 kept, anything else unknown; ``negate``, the thresholds and alpha play no part.
    """
    grey = np.asarray(grey, dtype=np.uint8)
    if meta.mode == "raw":
        return np.where(grey <= ROS_OCCUPIED, grey, ROS_UNKNOWN).astype(np.int8)
    occ_t, free_t = np.float32(meta.occupied_thresh), np.float32(meta.free_thresh)
    # 256 possible grey values: compute the value of each once, then look the pixels up.
    p = np.arange(256, dtype=np.float32) / np.float32(255.0)
    if not meta.negate:
        p = np.float32(1.0) - p
    table = np.full(256, ROS_UNKNOWN, dtype=np.int8)
    if meta.mode == "scale":
        between = (p > free_t) & (p < occ_t)
        scaled = (p - free_t) / (occ_t - free_t) * np.float32(100.0)
        # Eigen's round() is std::round, half away from zero (NumPy's rounds half to even);
        # scaled is positive here, and the fraction test is exact in float32.
        whole = np.floor(scaled)
        scaled = np.where(scaled - whole >= np.float32(0.5), whole + 1, whole)
        table[between] = scaled[between].astype(np.int8)
    table[p >= occ_t] = ROS_OCCUPIED
    table[p <= free_t] = ROS_FREE
    values = table[grey]
    if alpha is not None:
        values[np.asarray(alpha) < 255] = ROS_UNKNOWN
    return values


def _check_map_size(width: int, height: int, where: str, what: str) -> None:
    cells = width * height
    if cells > MAX_MAP_CELLS:
        raise MapError(f"{where}: {what} is {width} x {height} = {cells:,} "
                       f"cells, more than the {MAX_MAP_CELLS:,} lmcore loads (crop it or use a "
                       "coarser map)")


def _read_image(image_path: Path, where: str) -> tuple[np.ndarray, np.ndarray | None]:
    """Grey and alpha of the image, its size checked against MAX_MAP_CELLS before decoding."""
    try:
        with warnings.catch_warnings():
            # Pillow warns above 89 M pixels at open; the cap below is lower and has its own line.
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(image_path) as image:  # reads the header only
                _check_map_size(image.width, image.height, where, f"image: {shown_name(image_path.name)}")
                image.load()
                return grey_and_alpha(image, where)
    except Image.DecompressionBombError:
        raise MapError(f"{where}: image: {shown_name(image_path.name)} has more than "
                       f"{2 * Image.MAX_IMAGE_PIXELS:,} pixels, more than the "
                       f"{MAX_MAP_CELLS:,} cells lmcore loads (crop it or use a coarser map)") from None
    except (OSError, UnidentifiedImageError, ValueError) as exc:
        if isinstance(exc, MapError):
            raise
        raise MapError(f"{where}: image: cannot read {shown_name(image_path)}: {_one_line(exc)}") from None


def rotate_into_world(values: np.ndarray, resolution: float, origin) -> tuple[np.ndarray, tuple[float, float]]:
    """Resample a rotated map onto the world-aligned grid that holds it.

    Parameters
    ----------
    values : ndarray of int8, shape (rows, cols)
        nav2 values with row 0 at the **bottom** (the map's own frame).
    resolution : float
        Metres per cell, of the map and of the result.
    origin : tuple of float
        ``(x, y, yaw)``: the world position of the map's lower-left corner and its rotation
        in radians, counter-clockwise (nav2's ``origin``: the map frame is the world frame
        rotated by ``yaw`` about that corner).

    Returns
    -------
    values : ndarray of int8, shape (rows', cols')
        The world-aligned grid covering the rotated map's bounding box, at the same
        resolution, row 0 at the bottom. Each cell takes the value of the map cell under its
        centre (nearest neighbour); cells whose centre falls outside the rotated map are
        unknown (-1).
    origin : tuple of float
        World ``(x, y)`` of the result's lower-left corner (the bounding box's).

    Notes
    -----
    A world point ``w`` lies in map cell ``floor(R(-yaw) (w - o) / res)``. A yaw that is a
    multiple of 90 deg gives the map turned cell for cell; any other yaw loses detail finer
    than a cell along the rotated edges.
    """
    ox, oy, yaw = (float(v) for v in origin)
    rows, cols = values.shape
    c, s = math.cos(yaw), math.sin(yaw)
    w, h = cols * resolution, rows * resolution
    corners_x = [ox, ox + c * w, ox - s * h, ox + c * w - s * h]
    corners_y = [oy, oy + s * w, oy + c * h, oy + s * w + c * h]
    x0, y0 = min(corners_x), min(corners_y)
    new_cols = max(1, math.ceil((max(corners_x) - x0) / resolution - _ROTATION_TOL))
    new_rows = max(1, math.ceil((max(corners_y) - y0) / resolution - _ROTATION_TOL))
    _check_map_size(new_cols, new_rows, "origin", "the world-aligned grid holding the rotated map")
    out = np.empty((new_rows, new_cols), dtype=np.int8)
    dx = x0 - ox + (np.arange(new_cols) + 0.5) * resolution
    band = max(1, 2_000_000 // new_cols)  # rows per band: a few float64 arrays of ~16 MB
    for r0 in range(0, new_rows, band):
        dy = y0 - oy + (np.arange(r0, min(new_rows, r0 + band)) + 0.5) * resolution
        # R(-yaw) (w - o): the map frame's coordinates, then the cell by flooring.
        col = np.floor((c * dx[np.newaxis, :] + s * dy[:, np.newaxis]) / resolution + EDGE_TOL)
        row = np.floor((-s * dx[np.newaxis, :] + c * dy[:, np.newaxis]) / resolution + EDGE_TOL)
        inside = (col >= 0) & (col < cols) & (row >= 0) & (row < rows)
        chunk = np.full(col.shape, ROS_UNKNOWN, dtype=np.int8)
        chunk[inside] = values[row[inside].astype(np.intp), col[inside].astype(np.intp)]
        out[r0:r0 + len(dy)] = chunk
    return out, (x0, y0)


def grid_from_values(values: np.ndarray, resolution: float, origin) -> OccupancyGrid:
    """The occupancy grid of nav2 values whose row 0 is the bottom of the map.

    Parameters
    ----------
    values : ndarray of int8, shape (rows, cols)
        100 occupied, 0 free, -1 unknown, 1..99 costs (scale and raw modes).
    resolution : float
        Metres per cell.
    origin : tuple of float
        ``(x, y, yaw)``; a non-zero yaw is resampled by :func:`rotate_into_world`.

    Returns
    -------
    OccupancyGrid
        ``occupied`` where the value is 100 or more and ``unknown`` where it is -1, as nav2's
        costmap static layer reads a map with its defaults (``lethal_cost_threshold`` 100,
        unknown tracked); costs 1..99 are free.
    """
    ox, oy, yaw = (float(v) for v in origin)
    if yaw != 0.0:
        values, (ox, oy) = rotate_into_world(values, resolution, (ox, oy, yaw))
    return OccupancyGrid(values >= ROS_OCCUPIED, resolution, (ox, oy), values == ROS_UNKNOWN)


def load_ros_map(yaml_path) -> OccupancyGrid:
    """Load a ROS map (a YAML file and the image it names) as nav2_map_server does.

    Parameters
    ----------
    yaml_path : str or Path
        The map's YAML file (keys ``image``, ``resolution``, ``origin`` ``[x, y, yaw]``,
        ``negate``, ``occupied_thresh``, ``free_thresh`` and optionally ``mode``; see
        :func:`read_map_yaml`).

    Returns
    -------
    OccupancyGrid
        One cell per pixel, the image flipped so that its bottom row is grid row 0, the
        origin the world position of the bottom-left pixel's lower-left corner, and the
        ``unknown`` mask set. A map with a yaw is resampled onto the world-aligned grid
        holding it (:func:`rotate_into_world`).

    Raises
    ------
    MapError
        One line naming the file: see :func:`read_map_yaml`; an unreadable image; an image
        of more than ``lmcore.scenarios.limits.MAX_MAP_CELLS`` pixels (read from its header, before
        decoding).

    Notes
    -----
    The rules of nav2_map_server's ``map_io`` (ROS 2, 2025 on), where ROS 1's map_server
    and older nav2 differ:

    - colour is ImageMagick's luma, not the mean of the channels (:func:`grey_and_alpha`);
    - every pixel with alpha below 255 is unknown, in trinary and scale modes alike (ROS 1
      averages alpha into the grey value in trinary mode);
    - thresholds compare with ``>=`` and ``<=`` (ROS 1: ``>`` and ``<``), in float32, so
      ``occupied_thresh: 1.0`` still makes black occupied;
    - ``mode`` ignores case and ``raw`` exists; 16-bit grey images are read
      (:func:`occupancy_values`).
    """
    meta = read_map_yaml(yaml_path)
    grey, alpha = _read_image(meta.image_path, shown_name(yaml_path))
    values = occupancy_values(grey, alpha, meta)
    # Image row 0 is the top of the map; grid row 0 is the bottom.
    return grid_from_values(np.flipud(values), meta.resolution, meta.origin)


def save_ros_map(grid: OccupancyGrid, yaml_path, image: str | None = None) -> Path:
    """Write ``grid`` as a ROS ``map_server`` map: a binary (P5) PGM and its YAML file.

    Parameters
    ----------
    grid : OccupancyGrid
    yaml_path : str or Path
        Where to write the YAML; parent directories are created.
    image : str, optional
        Image file name relative to the YAML file, ending in ``.pgm``; default: the YAML
        file's name with ``.pgm`` instead of its suffix.

    Returns
    -------
    Path
        ``yaml_path``, so that ``load_ros_map(save_ros_map(grid, p)) == grid``.

    Notes
    -----
    Occupied cells are written black (0), unknown ones 205 and free ones 254, with ``negate: 0``,
    ``occupied_thresh: 0.65``, ``free_thresh: 0.196`` and ``origin: [ox, oy, 0.0]``, as
    ROS ``map_saver`` does.
    """
    yaml_path = Path(yaml_path)
    image = image if image is not None else yaml_path.with_suffix(".pgm").name
    if not image.lower().endswith(".pgm"):
        raise ValueError(f"save_ros_map: image must be a .pgm file name (got {image!r})")
    image_path = yaml_path.parent / image
    image_path.parent.mkdir(parents=True, exist_ok=True)

    # Grid row 0 is the bottom; the image's first row is the top.
    pixels = np.where(grid.occupied, PGM_OCCUPIED, PGM_FREE).astype(np.uint8)
    if grid.unknown is not None:
        pixels[grid.unknown & ~grid.occupied] = PGM_UNKNOWN
    pixels = np.flipud(pixels)
    # mode "L" -> binary P5 PGM, written to a temporary file and renamed into place
    write_atomically(image_path, lambda tmp: Image.fromarray(pixels).save(tmp, format="PPM"))

    meta = {
        "image": image,
        "resolution": grid.resolution,
        "origin": [grid.origin[0], grid.origin[1], 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    # safe_dump writes floats with repr(), so they read back bit for bit.
    text = yaml.safe_dump(meta, sort_keys=False, default_flow_style=None)
    write_atomically(yaml_path, lambda tmp: tmp.write_text(text, encoding="utf-8"))
    return yaml_path
