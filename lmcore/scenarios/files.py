"""Reading and writing files safely: only regular files are read, and no file is ever lost.

Every file lmcore writes (saved scenarios, ROS maps, figures, benchmark results) goes through
:func:`write_atomically`: the content is written to a temporary file in the destination's
folder and renamed over the destination (``os.replace``), so an interrupted or failed write
(Ctrl-C, a full disk, a bug while drawing) leaves the old file as it was and no half-written
file behind. Every file lmcore reads from a user's path goes through :func:`read_regular_text`,
which refuses a FIFO, a device or a folder before opening it (``lmcore run some.fifo`` would
otherwise block forever, ``/dev/zero`` read without end) and a file larger than its limit.
"""

from __future__ import annotations

import os
from pathlib import Path
import stat
import tempfile
from typing import Callable

__all__ = ["FileRefused", "png_text", "shown_name", "shown_text", "read_regular_bytes", "read_regular_text",
           "write_atomically"]


class FileRefused(OSError):
    """A path lmcore will not read or write; ``str(error)`` is one line for the user."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else "file refused"


def _escaped(text: str) -> tuple[str, bool]:
    """``text`` with every character a terminal would act on escaped as ``repr`` does
    (``\\n``, ``\\x1b``, ``\\x00``), a byte of a non-UTF-8 file name (a lone surrogate of
    ``os.fsdecode``) as ``\\xe9``; and whether anything was escaped."""
    if text.isprintable() and not any("\ud800" <= c <= "\udfff" for c in text):
        return text, False
    out = []
    for c in text:
        if "\udc80" <= c <= "\udcff":  # surrogateescape: the file name's raw byte
            out.append(f"\\x{ord(c) - 0xdc00:02x}")
        elif c.isprintable() and not "\ud800" <= c <= "\udfff":
            out.append(c)
        else:
            out.append(repr(c)[1:-1])
    return "".join(out), True


def shown_name(name) -> str:
    """A file name for a message: as it is when it holds only printable text, else quoted
    with control characters escaped (``'bad\\nname.json'``), so that a name never splits a
    message over lines nor sends escape sequences or NUL to the terminal."""
    try:
        text = os.fspath(name)
    except TypeError:
        text = str(name)
    if isinstance(text, bytes):
        text = os.fsdecode(text)
    shown, escaped = _escaped(text)
    return f"'{shown}'" if escaped else shown


def shown_text(text: str) -> str:
    """One line of a message with any control character left in it escaped (the last
    guard before the terminal: names should already have gone through :func:`shown_name`)."""
    return _escaped(str(text))[0]


def _kind(mode: int) -> str:
    """What a non-regular file is, in words."""
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def read_regular_bytes(path: str | os.PathLike, max_bytes: int) -> bytes:
    """The bytes of a regular file of at most ``max_bytes`` bytes.

    The file's kind and size are checked with ``os.stat`` before it is opened, so a FIFO is
    never opened (opening one blocks until a writer appears) and a device is never read.

    Parameters
    ----------
    path : str or path-like
    max_bytes : int
        Largest accepted size in bytes.

    Returns
    -------
    bytes

    Raises
    ------
    FileNotFoundError, PermissionError, OSError
        As ``os.stat`` and ``open`` raise them.
    FileRefused
        For a folder, FIFO, device or socket, or a file larger than ``max_bytes``.
    """
    info = os.stat(path)
    if not stat.S_ISREG(info.st_mode):
        raise FileRefused(f"is {_kind(info.st_mode)}, not a regular file")
    if info.st_size > max_bytes:
        raise FileRefused(f"is {info.st_size:,} bytes, more than the {max_bytes:,} accepted")
    with open(path, "rb") as f:
        data = f.read(max_bytes + 1)  # the file may have grown since the stat
    if len(data) > max_bytes:
        raise FileRefused(f"is more than the {max_bytes:,} bytes accepted")
    return data


def read_regular_text(path: str | os.PathLike, max_bytes: int) -> str:
    """The UTF-8 text of a regular file of at most ``max_bytes`` bytes
    (:func:`read_regular_bytes`, decoded).

    Raises
    ------
    FileNotFoundError, PermissionError, OSError, FileRefused
        As :func:`read_regular_bytes` raises them.
    UnicodeDecodeError
        When the file is not UTF-8.
    """
    return read_regular_bytes(path, max_bytes).decode("utf-8")


_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def png_text(path: str | os.PathLike, keyword: str) -> str | None:
    """The text of the ``tEXt`` chunk ``keyword`` before a PNG's image data, or None (not a
    regular file, not a PNG, no such chunk). Reads the chunk headers only."""
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):
            return None
        with open(path, "rb") as f:
            if f.read(8) != _PNG_SIGNATURE:
                return None
            for _ in range(100):  # the text chunks come first; IDAT ends the search
                head = f.read(8)
                if len(head) < 8 or head[4:] in (b"IDAT", b"IEND"):
                    return None
                length = int.from_bytes(head[:4], "big")
                if head[4:] == b"tEXt" and length <= 65_536:
                    key, _, text = f.read(length).partition(b"\0")
                    if key == keyword.encode("latin-1"):
                        return text.decode("latin-1")
                    f.seek(4, os.SEEK_CUR)  # the CRC
                else:
                    f.seek(length + 4, os.SEEK_CUR)
    except (OSError, ValueError):
        return None
    return None


#: Temporary files of :func:`write_atomically` are ``.lmcore-PID-XXXXXXXX.tmp``.
_TEMP_PREFIX = ".lmcore-"
#: A temporary of a process that no longer runs is removed once it is this old (seconds); one
#: of a pid that runs (perhaps a new process with a reused pid) once it is a day old.
_STALE_AFTER_S = 60.0
_STALE_ANYWAY_S = 86_400.0


def _remove_stale_temporaries(folder: Path) -> None:
    """Remove the temporaries a killed write left in ``folder`` (``kill -9`` during
    ``--plot``): only lmcore's, by their name, of a process that no longer runs, and old."""
    import time

    try:
        names = [n for n in os.listdir(folder) if n.startswith(_TEMP_PREFIX) and n.endswith(".tmp")]
    except OSError:
        return
    now = time.time()
    for name in names:
        pid_text = name[len(_TEMP_PREFIX):].split("-", 1)[0]
        if not pid_text.isdigit():
            continue
        target = os.path.join(folder, name)
        try:
            info = os.lstat(target)
            if not stat.S_ISREG(info.st_mode) or info.st_uid != os.getuid():
                continue
            age = now - info.st_mtime
            if age > _STALE_ANYWAY_S or (age > _STALE_AFTER_S and not _runs(int(pid_text))):
                os.unlink(target)
        except OSError:
            continue


def _runs(pid: int) -> bool:
    """Whether a process ``pid`` exists."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        return True
    return True


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_atomically(path: str | os.PathLike, write: Callable[[Path], object], *,
                     overwrite: bool = True) -> Path:
    """Write a file through a temporary file in its folder, then rename it into place.

    Parameters
    ----------
    path : str or path-like
        The destination. Its folder must exist.
    write : callable
        ``write(temporary_path)`` writes the whole content to ``temporary_path`` (a fresh,
        empty file in the destination's folder whose name ends in ``.tmp``), e.g.
        ``lambda p: p.write_text(text)`` or ``lambda p: fig.savefig(p, format="png")``:
        give the format explicitly, the suffix is not the destination's.
    overwrite : bool
        When False, an existing destination is an error and is left untouched (the rename
        then uses ``os.link``, which never replaces a file, so a file appearing meanwhile is
        kept too).

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    FileExistsError
        When ``overwrite`` is False and the destination exists.
    FileRefused
        When the destination exists and is not a regular file (a folder, a device, a FIFO:
        replacing ``/dev/null`` by a PNG would be a disaster when running as root).
    OSError
        From the folder, the writing or the rename; the temporary file is removed and the
        destination is as it was.
    """
    path = Path(path)
    try:
        info = os.stat(path)
    except FileNotFoundError:
        pass
    else:
        if not stat.S_ISREG(info.st_mode):
            raise FileRefused(f"{path}: is {_kind(info.st_mode)}, not a regular file")
        if not overwrite:
            raise FileExistsError(17, "file exists (pass overwrite=True to replace it)", str(path))
    _remove_stale_temporaries(path.parent)
    # a short name, whatever the destination's (a 252-character name is valid; its temporary
    # must be too), naming the writing process so that a later write can tell it is gone
    fd, temporary = tempfile.mkstemp(dir=path.parent, prefix=f"{_TEMP_PREFIX}{os.getpid()}-",
                                     suffix=".tmp")
    os.close(fd)
    temporary = Path(temporary)
    os.chmod(temporary, 0o666 & ~_umask())  # mkstemp makes it 0600; a new file's usual mode
    try:
        write(temporary)
        with open(temporary, "rb+") as f:  # the content is on disk before the name points at it
            os.fsync(f.fileno())
        if overwrite:
            os.replace(temporary, path)
        else:
            os.link(temporary, path)  # fails with FileExistsError rather than replacing
    finally:
        # BaseException included: Ctrl-C while writing leaves neither a half file nor a temp
        try:
            os.unlink(temporary)
        except FileNotFoundError:
            pass
    return path
