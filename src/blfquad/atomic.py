"""Atomic file writes: nothing a user computed is left half-written.

:func:`atomic_write` fills a temporary file beside the target, flushes it to disk, gives it the
permissions a plain ``open`` would (``mkstemp`` makes 0600 files) and renames it over the target,
so readers see either the old file or the new one, never a partial one.

It replaces only what blfquad may overwrite: nothing, or a regular file.  A symlink (even to a
regular file), a folder, a device, a FIFO or a socket at the target is refused with
:class:`TargetError` before anything is written, so an output path can never replace a device
node or write through a link.

Inside a *results folder* (:func:`results_folder`, entered by every command that takes
``--out``), blfquad also follows no symbolic link it did not create: the folder is checked before
any work (:func:`check_results_folder`: no link, FIFO, socket or device anywhere inside it), and
every folder written into under it is made one level at a time by :func:`make_folder`, which
refuses a link at any level (so a link planted meanwhile is refused too).  The results folder
itself may be a link the user made.
"""

from __future__ import annotations

import contextlib
import contextvars
import os
import stat
import tempfile
from collections.abc import Callable, Iterator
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


#: the results folders entered (:func:`results_folder`), innermost last, absolute
_ROOTS: contextvars.ContextVar[tuple[Path, ...]] = contextvars.ContextVar("blfquad_results",
                                                                          default=())


def _absolute(path: str | Path) -> Path:
    """``path`` made absolute without following any link (``..`` is resolved by name)."""
    return Path(os.path.abspath(path))


def _root_of(path: Path) -> Path | None:
    """The innermost results folder that holds ``path`` (by name), None outside them."""
    for root in reversed(_ROOTS.get()):
        if path == root or root in path.parents:
            return root
    return None


def results_root(path: str | Path) -> Path | None:
    """The results folder (:func:`results_folder`) that holds ``path`` here, None outside them:
    for work handed to another process, which re-enters it."""
    return _root_of(_absolute(path))


def _check_writable(folder: Path, what: str) -> None:
    """:class:`TargetError` unless a file can be made in ``folder`` (tried: ``os.access`` is
    no guide for root or on a read-only filesystem); the probe is removed at once."""
    try:
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".blfquad-probe-")
    except OSError as err:
        raise TargetError(f"{what}: cannot write into {folder} ({err.strerror or err}): "
                          f"choose another place") from None
    os.close(fd)
    os.unlink(probe)


def check_writable(path: str | Path, flag: str) -> Path:
    """``path`` (a file to write later) if :func:`check_target` allows it and its nearest
    existing folder takes a new file; :class:`TargetError` naming ``flag`` otherwise.  For a
    command to refuse an unwritable output before its work rather than after."""
    try:
        path = check_target(path)
    except TargetError as err:
        raise TargetError(f"{flag}: {err}") from None
    folder = _absolute(path).parent
    while not os.path.lexists(folder):
        folder = folder.parent
    if not folder.is_dir():
        raise TargetError(f"{flag} {path}: {folder} is not a folder")
    _check_writable(folder, f"{flag} {path}")
    return path


def check_results_folder(root: str | Path, flag: str = "--out") -> Path:
    """``root`` if blfquad may write a results folder there; :class:`TargetError` otherwise.

    Refused: an empty path; a path that exists and is not a folder (a file, a dangling link);
    a path under a file; a path whose nearest existing folder is not writable (a read-only
    filesystem or system folder); and a folder holding a symbolic link, FIFO, socket or device
    anywhere inside it (blfquad follows no link it did not create: remove it or choose another
    folder).  The message names ``flag`` and the path.
    """
    if not str(root).strip():
        raise TargetError(f"{flag}: empty path (give a folder, e.g. {flag} results/mine)")
    path = Path(root)
    if os.path.islink(path) and not path.exists():
        raise TargetError(f"{flag} {path}: a symbolic link to nothing ({os.readlink(path)})")
    if path.exists() and not path.is_dir():
        raise TargetError(f"{flag} {path} exists and is not a folder")
    probe = _absolute(path)
    while not probe.exists():
        if os.path.lexists(probe):
            raise TargetError(f"{flag} {path}: {probe} is a symbolic link to nothing")
        probe = probe.parent
    if not probe.is_dir():
        raise TargetError(f"{flag} {path}: {probe} is a file, not a folder")
    _check_writable(probe, f"{flag} {path}")
    if probe == _absolute(path):
        for folder, dirs, files in os.walk(path):
            for name in dirs + files:
                inside = Path(folder) / name
                mode = os.lstat(inside).st_mode
                if stat.S_ISDIR(mode) or stat.S_ISREG(mode):
                    continue
                what = next((n for test, n in _KINDS if test(mode)), "not a regular file")
                raise TargetError(f"{flag} {path}: {inside} is {what}; blfquad follows no link "
                                  f"and replaces no special file inside a results folder "
                                  f"(remove it or choose another folder)")
    return path


@contextlib.contextmanager
def results_folder(root: str | Path | None, flag: str = "--out") -> Iterator[Path | None]:
    """Within this block, ``root`` is a results folder: checked first
    (:func:`check_results_folder`), and every folder :func:`atomic_write` or
    :func:`make_folder` writes into under it is made without following a link.  ``None``: no
    results folder (a no-op)."""
    if root is None:
        yield None
        return
    path = check_results_folder(root, flag)
    token = _ROOTS.set(_ROOTS.get() + (_absolute(path),))
    try:
        yield path
    finally:
        _ROOTS.reset(token)


def make_folder(path: str | Path) -> Path:
    """``mkdir -p path``; inside a results folder each level below it is made (or checked) in
    turn and a symbolic link or a file at any level is refused (:class:`TargetError`)."""
    path = Path(path)
    absolute = _absolute(path)
    root = _root_of(absolute)
    if root is None:
        path.mkdir(parents=True, exist_ok=True)
        return path
    if not os.path.lexists(root):
        os.makedirs(root, exist_ok=True)
    level = root
    for part in absolute.relative_to(root).parts:
        level = level / part
        try:
            os.mkdir(level)
            continue
        except FileExistsError:
            pass
        mode = os.lstat(level).st_mode
        if stat.S_ISLNK(mode):
            raise TargetError(f"refusing to write into {level}: it is a symbolic link inside "
                              f"the results folder {root} (blfquad follows no link it did not "
                              f"create)")
        if not stat.S_ISDIR(mode):
            raise TargetError(f"cannot write into {level}: it is not a folder")
    return path


def atomic_write(path: Path, write: Callable[[str], None]) -> Path:
    """Write ``path`` atomically: ``write(tmp)`` fills a temporary file beside it, then replace.

    Raises
    ------
    TargetError
        ``path`` is a symlink, folder, device, FIFO or socket (:func:`check_target`), or a
        folder above it inside a results folder is a symlink (:func:`make_folder`).
    """
    path = check_target(path)
    make_folder(path.parent)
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
