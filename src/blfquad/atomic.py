"""Atomic file writes: nothing a user computed is left half-written.

:func:`atomic_write` fills a temporary file beside the target, flushes it to disk, gives it the
permissions a plain ``open`` would (``mkstemp`` makes 0600 files) and renames it over the target,
so readers see either the old file or the new one, never a partial one.

It replaces only what blfquad may overwrite: nothing, or a regular file.  A symlink (even to a
regular file), a folder, a device, a FIFO or a socket at the target is refused with
:class:`TargetError` before anything is written, so an output path can never replace a device
node or write through a link.
"""

from __future__ import annotations

import os
import stat
import tempfile
from collections.abc import Callable
from pathlib import Path


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_FILE_MODE = 0o666 & ~_umask()  # what open() would give: mkstemp's files are 0600


class TargetError(ValueError):
    """An output path that is not a regular file blfquad may replace (the message says what it
    is); a ``ValueError``, so the command line reports it as bad input (exit 2)."""


#: what each non-regular kind of file is called in :class:`TargetError`'s message
_KINDS = ((stat.S_ISLNK, "a symbolic link"), (stat.S_ISDIR, "a folder"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISFIFO, "a FIFO"), (stat.S_ISSOCK, "a socket"))


def check_target(path: str | Path) -> Path:
    """``path`` if blfquad may write it: nothing there yet, or a regular file (not a link to
    one); :class:`TargetError` naming the path and what it is otherwise."""
    if not str(path).strip():  # before Path(), which reads "" as "."
        raise TargetError("an empty output path: give a file name")
    path = Path(path)
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        return path
    except NotADirectoryError:
        raise TargetError(f"cannot write {path}: a part of its folder is a file") from None
    if stat.S_ISREG(mode):
        return path
    what = next((name for test, name in _KINDS if test(mode)), "not a regular file")
    raise TargetError(f"refusing to replace {path}: it is {what} (blfquad replaces only regular "
                      f"files)")


def atomic_write(path: Path, write: Callable[[str], None]) -> Path:
    """Write ``path`` atomically: ``write(tmp)`` fills a temporary file beside it, then replace.

    Raises
    ------
    TargetError
        ``path`` is a symlink, folder, device, FIFO or socket (:func:`check_target`).
    """
    path = check_target(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        write(tmp)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.chmod(tmp, _FILE_MODE)
        check_target(path)  # again: something may have been put there meanwhile
        os.replace(tmp, path)
        _fsync_dir(path.parent)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    def write(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)

    return atomic_write(Path(path), write)
