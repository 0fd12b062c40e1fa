"""ROS maps read by nav2_map_server's rules: hand-computed cells on tiny images made here."""

import math
import warnings

from hypothesis import given, settings, strategies as st
from hypothesis.extra.numpy import arrays
import numpy as np
from PIL import Image
import pytest
import yaml

from lmcore.scenarios import rosmap
from lmcore.labs.plotting import grid_image
from lmcore.method.world import OccupancyGrid
from lmcore.scenarios.rosmap import MapError, MapWarning, RosMapMeta, grey_and_alpha, load_ros_map, occupancy_values, read_map_yaml, rotate_into_world, save_ros_map


def _write(tmp_path, pixels, image_name="map.png", mode_of_image=None, **overrides):
    """``map.yaml`` (map_saver's defaults unless overridden) and its image; the YAML's path."""
    if pixels is not None:
        image = Image.fromarray(pixels, mode_of_image) if mode_of_image else Image.fromarray(pixels)
        image.save(tmp_path / image_name)
    meta = {"image": image_name, "resolution": 1.0, "origin": [0.0, 0.0, 0.0], "negate": 0,
            "occupied_thresh": 0.65, "free_thresh": 0.196, **overrides}
    path = tmp_path / "map.yaml"
    path.write_text(yaml.safe_dump(meta))
    return path


def _meta(mode="trinary", negate=False, occupied_thresh=0.65, free_thresh=0.196):
    return RosMapMeta(image_path=None, resolution=1.0, origin=(0.0, 0.0, 0.0), negate=negate,
                      occupied_thresh=occupied_thresh, free_thresh=free_thresh, mode=mode)


# -- trinary and scale ----------------------------------------------------------------------


def test_trinary_thresholds_are_inclusive_and_free_wins():
    # negate 0, p = 1 - v/255: v = 0 -> p = 1 >= 0.65 occupied (100); v = 89 -> p = 0.651 occupied;
    # v = 90 -> p = 0.647 unknown; v = 205 -> p = 0.196 = free_thresh in float32? 1 - 205/255 =
    # 0.19607843 > float32(0.196) = 0.19599999, so unknown; v = 206 -> p = 0.192 free (0).
    grey = np.array([[0, 89, 90, 205, 206]], dtype=np.uint8)
    assert occupancy_values(grey, None, _meta()).tolist() == [[100, 100, -1, -1, 0]]
    # occupied_thresh = free_thresh = 0.6: v = 102 gives p = 0.6 (float32), both hold, free wins.
    assert occupancy_values(np.array([[102]], np.uint8), None,
                            _meta(occupied_thresh=0.6, free_thresh=0.6)).tolist() == [[0]]


def test_occupied_thresh_one_still_makes_black_occupied():
    # nav2's warehouse_speed.yaml has occupied_thresh 1.0: p = 1 for v = 0, and 1 >= 1.
    grey = np.array([[0, 1, 255]], dtype=np.uint8)
    values = occupancy_values(grey, None, _meta(occupied_thresh=1.0, free_thresh=0.0))
    assert values.tolist() == [[100, -1, 0]]  # v = 1: p = 0.996 in between; v = 255: p = 0 <= 0


def test_negate_makes_white_occupied():
    # negate: p = v/255; v = 255 -> 1 occupied, v = 0 -> 0 free, v = 128 -> 0.502 unknown.
    grey = np.array([[255, 0, 128]], dtype=np.uint8)
    assert occupancy_values(grey, None, _meta(negate=True)).tolist() == [[100, 0, -1]]


def test_scale_mode_costs_in_between():
    # negate 1 so p = v/255, thresholds 0.25 / 0.75: v = 153 -> p = 0.6 -> 100 (0.6 - 0.25)/0.5 = 70;
    # v = 51 -> p = 0.2 <= 0.25 free; v = 204 -> 0.8 occupied; v = 191 -> p = 0.749 ->
    # 100 * 0.499 / 0.5 = 99.8 -> 100, in between yet a full cost, so the grid counts it occupied.
    grey = np.array([[153, 51, 204, 191]], dtype=np.uint8)
    meta = _meta(mode="scale", negate=True, occupied_thresh=0.75, free_thresh=0.25)
    values = occupancy_values(grey, None, meta)
    assert values.tolist() == [[70, 0, 100, 100]]
    grid = rosmap.grid_from_values(values, 1.0, (0.0, 0.0, 0.0))
    assert grid.occupied.tolist() == [[False, False, True, True]] and not grid.unknown.any()


def test_alpha_below_255_is_unknown_in_trinary_and_scale():
    # Opaque black stays occupied; black with alpha 254 or 0 is unknown; white with alpha 0 too.
    grey = np.array([[0, 0, 0, 255]], dtype=np.uint8)
    alpha = np.array([[255, 254, 0, 0]], dtype=np.uint8)
    for mode in ("trinary", "scale"):
        assert occupancy_values(grey, alpha, _meta(mode=mode)).tolist() == [[100, -1, -1, -1]]


# -- raw ------------------------------------------------------------------------------------


def test_raw_mode_keeps_0_to_100_and_ignores_negate_and_alpha():
    # raw: v in 0..100 is the value itself, 101..255 (int8 -1..-128 or > 100) unknown.
    grey = np.array([[0, 50, 100, 101, 200, 255]], dtype=np.uint8)
    alpha = np.zeros_like(grey)
    for negate in (False, True):
        values = occupancy_values(grey, alpha, _meta(mode="raw", negate=negate))
        assert values.tolist() == [[0, 50, 100, -1, -1, -1]]


def test_mode_ignores_case_as_nav2(tmp_path):
    pixels = np.array([[0, 255]], dtype=np.uint8)
    for mode in ("Trinary", "SCALE", "Raw"):
        assert read_map_yaml(_write(tmp_path, pixels, mode=mode)).mode == mode.lower()
    # Raw: 0 is a free cell, 255 unknown (not > 100 occupied).
    grid = load_ros_map(_write(tmp_path, pixels, mode="RAW"))
    assert grid.occupied.tolist() == [[False, False]] and grid.unknown.tolist() == [[False, True]]


def test_negate_is_any_integer_or_boolean(tmp_path):
    pixels = np.array([[255]], dtype=np.uint8)
    for negate, occupied in ((True, True), (False, False), (2, True), (0, False)):
        assert load_ros_map(_write(tmp_path, pixels, negate=negate)).occupied[0, 0] == occupied


# -- image formats --------------------------------------------------------------------------


def test_sixteen_bit_grey(tmp_path):
    # 16-bit v -> 8-bit floor(v / 257): 0 -> 0, 32896 = 128 * 257 -> 128, 65535 -> 255, 1000 -> 3.
    pixels = np.array([[0, 32896, 65535, 1000]], dtype=np.uint16)
    Image.fromarray(pixels).save(tmp_path / "deep.png")
    with Image.open(tmp_path / "deep.png") as image:
        grey, alpha = grey_and_alpha(image)
    assert grey.tolist() == [[0, 128, 255, 3]] and alpha is None
    # trinary: 0 occupied, 128 (p = 0.498) unknown, 255 free, 3 (p = 0.988) occupied.
    grid = load_ros_map(_write(tmp_path, None, image_name="deep.png"))
    assert grid.occupied.tolist() == [[True, False, False, True]]


def test_colour_uses_imagemagick_luma():
    # y = 0.212656 R + 0.715158 G + 0.072186 B, then floor(round(257 y) / 257):
    # red 54.23 -> 54, green 182.37 -> 182, blue 18.41 -> 18, (100, 150, 200) 142.98 -> 142,
    # (1, 43, 139) 40.998 -> round(10536.56) = 10537, / 257 = 41.0004 -> 41.
    rgb = np.array([[[255, 0, 0], [0, 255, 0], [0, 0, 255], [100, 150, 200], [1, 43, 139]]],
                   dtype=np.uint8)
    grey, alpha = grey_and_alpha(Image.fromarray(rgb))
    assert grey.tolist() == [[54, 182, 18, 142, 41]] and alpha is None


def test_palette_transparency_and_bilevel(tmp_path):
    palette = Image.new("P", (2, 1))
    palette.putpalette([0, 0, 0, 255, 255, 255])
    palette.putdata([0, 1])
    palette.info["transparency"] = 1  # the white entry is transparent
    grey, alpha = grey_and_alpha(palette)
    assert grey.tolist() == [[0, 255]] and alpha.tolist() == [[255, 0]]
    bilevel = Image.fromarray(np.array([[True, False]]))
    assert grey_and_alpha(bilevel)[0].tolist() == [[255, 0]]


# -- origin yaw -----------------------------------------------------------------------------


def test_quarter_turn_turns_the_map_cell_for_cell():
    # A 1 x 2 map (row 0 = bottom) at 1 m, yaw pi/2 about (0, 0): its x axis points up, so it
    # covers x in [-1, 0], y in [0, 2]; map cell [0, 0] is world cell row 0, [0, 1] row 1.
    values = np.array([[100, 0]], dtype=np.int8)
    out, origin = rotate_into_world(values, 1.0, (0.0, 0.0, math.pi / 2))
    assert out.tolist() == [[100], [0]]
    assert origin[0] == pytest.approx(-1.0) and origin[1] == pytest.approx(0.0)


def test_eighth_turn_resamples_and_pads_with_unknown():
    # One 1 m cell turned by 45 deg: corners (0, 0), (0.707, 0.707), (-0.707, 0.707), (0, 1.414);
    # bounding box 1.414 m square -> 2 x 2 cells from (-0.707, 0). Only the centre
    # (-0.207, 0.5) maps into the cell (map frame (0.207, 0.5)); (0.793, 0.5) maps to
    # (0.914, -0.207), the others beyond y = 1: unknown.
    out, origin = rotate_into_world(np.array([[100]], dtype=np.int8), 1.0, (0.0, 0.0, math.pi / 4))
    assert out.tolist() == [[100, -1], [-1, -1]]
    assert origin == pytest.approx((-math.sqrt(0.5), 0.0))


def test_tiny_yaw_changes_nothing(tmp_path):
    rng = np.random.default_rng(4)
    pixels = np.where(rng.random((30, 40)) < 0.3, 0, 254).astype(np.uint8)
    flat = load_ros_map(_write(tmp_path, pixels, resolution=0.05, origin=[1.0, 2.0, 0.0]))
    tilted = load_ros_map(_write(tmp_path, pixels, resolution=0.05, origin=[1.0, 2.0, 1e-9]))
    assert tilted.shape == flat.shape and np.array_equal(tilted.occupied, flat.occupied)
    assert tilted.origin == pytest.approx(flat.origin)


def test_rotated_map_puts_a_pixel_where_nav2_does(tmp_path):
    # nav2's test map has yaw 1.0. A 5 x 4 image at 0.5 m, origin (2, 1, yaw 1.0) with one black
    # pixel: image row 1, col 3 -> map cell row 3 (of 5, from the bottom), col 3, centre
    # (3.5 * 0.5, 3.5 * 0.5) = (1.75, 1.75) in the map frame -> world
    # (2 + 1.75 (0.54030 - 0.84147), 1 + 1.75 (0.84147 + 0.54030)) = (1.47295, 3.41810).
    pixels = np.full((5, 4), 254, dtype=np.uint8)
    pixels[1, 3] = 0
    grid = load_ros_map(_write(tmp_path, pixels, resolution=0.5, origin=[2.0, 1.0, 1.0]))
    x = 2 + 1.75 * math.cos(1.0) - 1.75 * math.sin(1.0)
    y = 1 + 1.75 * math.sin(1.0) + 1.75 * math.cos(1.0)
    assert (x, y) == pytest.approx((1.47295, 3.41810), abs=1e-5)
    assert grid.is_occupied((x, y)) and grid.occupied.sum() == 1
    assert not grid.is_unknown((x, y))
    # A corner of the bounding box lies outside the turned map: unknown.
    assert grid.unknown[0, 0] and grid.unknown[-1, -1]


# -- unknown mask and round trip ------------------------------------------------------------


def test_save_load_round_trip_keeps_unknown(tmp_path):
    occupied = np.array([[True, False, False]])
    unknown = np.array([[False, True, False]])
    grid = OccupancyGrid(occupied, 0.1, (0.0, 0.0), unknown)
    path = save_ros_map(grid, tmp_path / "u.yaml")
    back = load_ros_map(path)
    assert back == grid and back.unknown.tolist() == unknown.tolist()
    # 205 is map_saver's unknown grey: p = 50/255 = 0.19608 > 0.196.
    assert np.frombuffer((tmp_path / "u.pgm").read_bytes()[-3:], np.uint8).tolist() == [0, 205, 254]


def test_unknown_mask_api():
    grid = OccupancyGrid(np.array([[False, True]]), 1.0, (0.0, 0.0), np.array([[True, False]]))
    assert grid.is_unknown((0.5, 0.5)) and not grid.is_unknown((1.5, 0.5))
    assert not grid.is_unknown((5.0, 0.5))  # outside the map
    assert grid.with_unknown_occupied().occupied.tolist() == [[True, True]]
    assert OccupancyGrid(np.array([[True]]), 1.0) == OccupancyGrid(
        np.array([[True]]), 1.0, (0.0, 0.0), np.array([[False]]))
    with pytest.raises(ValueError, match="unknown must be a bool array"):
        OccupancyGrid(np.array([[True]]), 1.0, (0.0, 0.0), np.array([[1, 0]]))


# -- errors: one line each, with a hint -----------------------------------------------------


def _message(path) -> str:
    with pytest.raises(MapError) as info:
        load_ros_map(path)
    text = str(info.value)
    assert "\n" not in text
    return text


def test_image_given_instead_of_the_yaml(tmp_path):
    Image.fromarray(np.zeros((2, 2), np.uint8)).save(tmp_path / "m.png")
    Image.fromarray(np.zeros((2, 2), np.uint8)).save(tmp_path / "m.pgm")
    for name in ("m.png", "m.pgm"):
        assert "try the .yaml" in _message(tmp_path / name)


def test_yaml_not_utf8_and_syntax_error(tmp_path):
    (tmp_path / "latin.yaml").write_bytes(b"image: caf\xe9.pgm\n")
    assert "not a UTF-8 text file (bad byte at offset 10)" in _message(tmp_path / "latin.yaml")
    (tmp_path / "bad.yaml").write_text("image: m.pgm\nresolution: [0.05\n")
    text = _message(tmp_path / "bad.yaml")
    assert text.startswith(f"{tmp_path / 'bad.yaml'}: invalid YAML at line ") and "<unicode" not in text


def test_image_that_is_a_folder(tmp_path):
    (tmp_path / "folder.pgm").mkdir()
    assert "folder.pgm is a folder, not an image file" in _message(_write(tmp_path, None, "folder.pgm"))
    assert "is a folder, not a map YAML file" in _message(tmp_path)


def test_absolute_image_path_is_looked_for_beside_the_yaml(tmp_path):
    pixels = np.array([[0, 254]], dtype=np.uint8)
    Image.fromarray(pixels).save(tmp_path / "moved.pgm")
    path = _write(tmp_path, None, image_name="/home/someone/maps/moved.pgm")
    with pytest.warns(MapWarning, match="does not exist; using .*moved.pgm, the file of that name beside"):
        grid = load_ros_map(path)
    assert grid.occupied.tolist() == [[True, False]]
    path = _write(tmp_path, None, image_name="/home/someone/maps/gone.pgm")
    assert "also looked beside the YAML for" in _message(path)


def test_map_size_cap_is_read_from_the_header(tmp_path, monkeypatch):
    # A PGM header claiming 10000 x 6000 = 60 M cells and no pixel data: the cap (50 M) speaks
    # before Pillow would fail to decode the missing data.
    (tmp_path / "big.pgm").write_bytes(b"P5\n10000 6000\n255\n")
    text = _message(_write(tmp_path, None, image_name="big.pgm"))
    assert "10000 x 6000 = 60,000,000 cells, more than the 50,000,000 lmcore loads" in text
    # 12000 x 9000 = 108 M pixels: Pillow warns (DecompressionBombWarning) at open; nothing leaks.
    (tmp_path / "big.pgm").write_bytes(b"P5\n12000 9000\n255\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert "108,000,000 cells" in _message(_write(tmp_path, None, image_name="big.pgm"))
    # 20000 x 20000: Pillow refuses at open; still one line of ours.
    (tmp_path / "big.pgm").write_bytes(b"P5\n20000 20000\n255\n")
    assert "lmcore loads" in _message(_write(tmp_path, None, image_name="big.pgm"))
    # The cap is lmcore.scenarios.limits.MAX_MAP_CELLS, read when loading.
    monkeypatch.setattr(rosmap, "MAX_MAP_CELLS", 3)
    pixels = np.zeros((2, 2), dtype=np.uint8)
    assert "2 x 2 = 4 cells, more than the 3" in _message(_write(tmp_path, pixels))


# -- properties -----------------------------------------------------------------------------

_values = arrays(np.int8, st.tuples(st.integers(1, 7), st.integers(1, 7)),
                 elements=st.sampled_from([-1, 0, 37, 100]))


@settings(max_examples=60, deadline=None)
@given(_values, st.integers(-4, 4), st.floats(-50, 50), st.floats(-50, 50))
def test_quarter_turns_are_exact_rotations(values, k, ox, oy):
    # Row 0 at the bottom: a counter-clockwise quarter turn of the world is np.rot90(., -1).
    out, _origin = rotate_into_world(values, 0.25, (ox, oy, k * math.pi / 2))
    assert np.array_equal(out, np.rot90(values, -k))


@settings(max_examples=60, deadline=None)
@given(arrays(np.bool_, st.tuples(st.integers(1, 12), st.integers(1, 12))),
       st.integers(0, 2**31 - 1), st.integers(1, 6))
def test_downsampled_pixel_is_occupied_iff_a_cell_under_it_is(occupied, seed, max_pixels):
    unknown = np.random.default_rng(seed).random(occupied.shape) < 0.3
    grid = OccupancyGrid(occupied, 0.1, (0.0, 0.0), unknown)
    rgba, _ = grid_image(grid, max_pixels=max_pixels)
    rows, cols = occupied.shape
    k = -(-max(rows, cols) // max_pixels)
    assert rgba.shape[:2] == (-(-rows // k), -(-cols // k))
    for r in range(rgba.shape[0]):
        for c in range(rgba.shape[1]):
            block = np.s_[r * k:(r + 1) * k, c * k:(c + 1) * k]
            assert (rgba[r, c, 3] == 255) == bool(occupied[block].any())
            assert (rgba[r, c, 3] == 0) == (not occupied[block].any() and not unknown[block].any())
