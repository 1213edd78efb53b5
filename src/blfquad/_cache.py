"""Where Numba keeps blfquad's compiled code: beside the sources when they are writable (the
default), else in a user cache folder, so a read-only installation still imports and caches;
dropping that code when the packed layouts it froze in have changed; Python's garbage
collector while Numba compiles or loads compiled code (:func:`lighten_gc_while_compiling`); and
results worth keeping across runs, such as a mission's design (:func:`kept`).

Runs before any compiled module is imported (Numba reads ``NUMBA_CACHE_DIR`` when it loads).
"""

from __future__ import annotations

import contextvars
import functools
import gc
import hashlib
import json
import os
import pickle
import sys
import threading
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

PACKAGE = Path(__file__).parent


def user_cache_dir() -> Path:
    """``$XDG_CACHE_HOME/blfquad/numba`` (default ``~/.cache/blfquad/numba``)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "blfquad" / "numba"


def choose_cache_dir(package: Path = PACKAGE) -> Path | None:
    """The folder to give Numba, or None to keep its default (``__pycache__`` beside the
    sources).  A user's own ``NUMBA_CACHE_DIR`` always wins."""
    if os.environ.get("NUMBA_CACHE_DIR") or os.access(package, os.W_OK):
        return None
    return user_cache_dir()


def configure() -> None:
    """Point Numba at :func:`choose_cache_dir` if needed, and say where (once, as a warning);
    then :func:`drop_stale`."""
    folder = choose_cache_dir()
    if folder is not None:
        folder.mkdir(parents=True, exist_ok=True)
        os.environ["NUMBA_CACHE_DIR"] = str(folder)
        warnings.warn(f"blfquad's installation folder {PACKAGE} is not writable: compiled code "
                      f"is cached in {folder} (set NUMBA_CACHE_DIR to choose another)",
                      stacklevel=2)
    drop_stale()


def cache_subpath(py_file: str | Path) -> str:
    """The folder under ``NUMBA_CACHE_DIR`` where Numba caches a source's functions: its
    folder's name and the SHA-1 of its absolute path (as
    ``numba.core.caching.UserProvidedCacheLocator.get_suitable_cache_subpath``, which a test
    compares with; written here so that ``import blfquad`` does not import Numba)."""
    folder = os.path.dirname(os.path.abspath(py_file))
    return f"{os.path.split(folder)[-1]}_{hashlib.sha1(folder.encode()).hexdigest()}"


def _cache_files(package: Path, cache_dir: str | None):
    """blfquad's cached compiled code (``*.nbi``, ``*.nbc``): beside each source in
    ``__pycache__``, or where Numba puts a source's under ``cache_dir``."""
    for py in package.rglob("*.py"):
        folder = (Path(cache_dir) / cache_subpath(py) if cache_dir
                  else py.parent / "__pycache__")
        for pattern in (f"{py.stem}.*.nbi", f"{py.stem}.*.nbc"):
            yield from folder.glob(pattern)


def drop_stale(package: Path = PACKAGE) -> int:
    """Remove blfquad's cached compiled code if ``layout.py`` changed since it was cached; return
    how many files were removed.

    Numba checks a cached function against its own source file only, but the offsets of the
    packed vectors (:mod:`blfquad.layout`) are module constants it froze into the code: after an
    edit or a ``git pull`` that changes ``layout.py`` alone, a cached plant or law would read
    the old offsets.  A stamp of ``layout.py`` (SHA-256) beside the cache says which layout the
    cache was compiled against; a cache without a stamp is dropped too (it may be older than the
    stamps).  Folders that cannot be written are left alone.
    """
    cache_dir = os.environ.get("NUMBA_CACHE_DIR") or None
    stamp_dir = Path(cache_dir) if cache_dir else package / "__pycache__"
    # one stamp per installation: two of them sharing a NUMBA_CACHE_DIR keep their own
    stamp = stamp_dir / (f"blfquad-layout-{cache_subpath(package / 'layout.py')}.sha256"
                         if cache_dir else "blfquad-layout.sha256")
    try:
        want = hashlib.sha256((package / "layout.py").read_bytes()).hexdigest()
        have = stamp.read_text().strip() if stamp.exists() else None
        if have == want:
            return 0
        removed = 0
        for f in _cache_files(package, cache_dir):
            f.unlink(missing_ok=True)
            removed += 1
        stamp_dir.mkdir(parents=True, exist_ok=True)
        stamp.write_text(want + "\n")
        return removed
    except OSError:  # a read-only installation with a read-only cache: nothing to keep current
        return 0


def index_present(py_file: str | Path, function: str) -> bool:
    """Whether Numba's cache holds an index of the compiled ``function`` (its qualified name)
    of the source ``py_file``: a look at the files, importing neither Numba nor the source
    (:func:`is_cached` also checks the index against the source as it now is)."""
    py = Path(py_file)
    cache_dir = os.environ.get("NUMBA_CACHE_DIR")
    folder = Path(cache_dir) / cache_subpath(py) if cache_dir else py.parent / "__pycache__"
    return any(folder.glob(f"{py.stem}.{function}-*.nbi"))


def is_cached(dispatcher) -> bool | None:
    """Whether Numba's on-disk cache holds compiled code of ``dispatcher`` (an
    ``njit(cache=True)`` function) for its source as it now is (an index left by an older
    source reads as empty); None if it cannot tell (another Numba's internals, an uncached
    function)."""
    try:  # Numba's own index reader (private): it drops an index whose source stamp differs
        return bool(dispatcher._cache._cache_file._load_index())
    except AttributeError:  # pragma: no cover - depends on Numba's internals
        return None


#: Python's young-generation threshold while Numba holds its compiler lock (Python's default
#: is 700).  A cold compile keeps some 270,000 new objects alive (IR, types, overloads), so at
#: the default the collector keeps making full collections, each a walk over the whole heap:
#: 11 of them, 1.4-1.9 s of the 9.5-12.5 s of CPU a cold RSB flight's step, plant and engine
#: compile in; at this value none, the compile 1.17-1.20x faster, its peak memory 291 against
#: 268 MB (``python bench/bench_compile_gc.py``); a warm start makes one full collection fewer.
#: A speed setting, read off timings: it changes no compiled code.
COMPILE_GC_YOUNG = 20_000


_LISTENER: list = []  # the registered listener, if any


def lighten_gc_while_compiling(young: int | None = COMPILE_GC_YOUNG) -> None:
    """While Numba holds its compiler lock (it compiles, or loads compiled code from its cache),
    let Python's collector see the young generation every ``young`` allocations instead of
    every 700 (:data:`COMPILE_GC_YOUNG`); ``None`` leaves the collector as Python set it.
    Called when :mod:`blfquad.layout` is imported (every compiled module of blfquad imports it
    first), so it imports Numba only then; calling it again replaces the value."""
    from numba.core import event

    while _LISTENER:
        event.unregister("numba:compiler_lock", _LISTENER.pop())
    if young is None:
        return
    threshold = young

    class GCWhileCompiling(event.Listener):
        """The young threshold raised from the outermost hold of Numba's compiler lock to its
        release, the one set before restored after.  The lock is re-entrant and its event
        starts before a thread waits for it, so holds nest and overlap across threads: a
        count of them, under a lock of its own, says when the last one ends."""

        def __init__(self):
            self.depth = 0
            self.saved: tuple[int, ...] = ()
            self.guard = threading.Lock()

        def on_start(self, ev) -> None:
            with self.guard:
                if self.depth == 0:
                    self.saved = gc.get_threshold()
                    if 0 < self.saved[0] < threshold:  # 0: automatic collection is off
                        gc.set_threshold(threshold, *self.saved[1:])
                self.depth += 1

        def on_end(self, ev) -> None:
            with self.guard:
                self.depth -= 1
                if self.depth == 0:
                    gc.set_threshold(*self.saved)

    _LISTENER.append(GCWhileCompiling())
    event.register("numba:compiler_lock", _LISTENER[0])


# --- results kept across runs -----------------------------------------------------------------
T = TypeVar("T")

#: the libraries whose versions stamp a kept result (the numbers come from them too)
STAMPED_LIBRARIES = ("numpy", "scipy", "numba", "llvmlite")
#: kept results of one kind beyond this many: the oldest are removed
KEPT_PER_KIND = 256
#: the files read while a kept result is computed, with the SHA-256 of what was read (None:
#: nothing is computing one)
_READ: contextvars.ContextVar[dict[str, str | None] | None] = contextvars.ContextVar(
    "blfquad_read", default=None)


def results_cache_dir() -> Path | None:
    """Where :func:`kept` keeps results: ``$BLFQUAD_RESULT_CACHE`` if set (``0``: keep none,
    compute every time), else ``$XDG_CACHE_HOME/blfquad/results`` (default
    ``~/.cache/blfquad/results``)."""
    chosen = os.environ.get("BLFQUAD_RESULT_CACHE")
    if chosen is not None:
        return None if chosen.strip() in ("", "0") else Path(chosen)
    return user_cache_dir().parent / "results"


@functools.lru_cache(maxsize=1)
def code_stamp(package: Path = PACKAGE) -> str:
    """SHA-256 of blfquad's own sources and packaged data (every ``.py``, ``.toml`` and
    ``.json`` file of the package, by path and content), Python's version and the versions of
    :data:`STAMPED_LIBRARIES`: any edit, ``git pull`` or upgrade gives another stamp."""
    from importlib import import_module

    h = hashlib.sha256(sys.version.encode())
    for name in STAMPED_LIBRARIES:
        h.update(f"{name} {getattr(import_module(name), '__version__', '?')}".encode())
    files = [p for p in package.rglob("*") if p.suffix in (".py", ".toml", ".json")
             and "__pycache__" not in p.parts and p.is_file()]
    for p in sorted(files):
        h.update(str(p.relative_to(package)).encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()


def note_read(path: str | Path, data: bytes | None = None) -> None:
    """Say that a user's file was read, its content ``data`` (default: as it is now;
    ``config.read_text`` gives it for every configuration file): a result :func:`kept` while
    it computes depends on that content."""
    files = _READ.get()
    if files is not None:
        files[os.path.abspath(path)] = (_digest(path) if data is None
                                        else hashlib.sha256(data).hexdigest())


def _digest(path: str | Path) -> str | None:
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return None


def _plain(value: Any) -> Any:
    """``value`` for the key's JSON: paths as text, NumPy values as numbers and lists."""
    if isinstance(value, Path):
        return str(value)
    if hasattr(value, "tolist") and hasattr(value, "dtype"):  # a NumPy array or scalar
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not a key of a kept result")


def kept(kind: str, inputs: Any, compute: Callable[[], T]) -> T:
    """``compute()``, or the result a previous run kept for the same ``kind``, ``inputs``,
    code and files.

    A result is kept (pickled, written atomically) under :func:`results_cache_dir` by the
    SHA-256 of ``kind``, ``inputs`` (JSON: dicts, lists, numbers, text, paths, NumPy values)
    and :func:`code_stamp`, with the content of every file ``compute`` read
    (:func:`note_read`); it is used again only while each of those files is unchanged.  A
    ``compute`` that raises keeps nothing; an unreadable or stale entry, an unwritable folder,
    inputs that are not JSON are computed as if nothing were kept.  ``compute`` must be a
    function of its inputs, the code and the files it reads alone.
    """
    folder = results_cache_dir()
    if folder is None:
        return compute()
    try:
        text = json.dumps([kind, code_stamp(), inputs], sort_keys=True, default=_plain)
    except (TypeError, ValueError):
        return compute()
    path = folder / kind / f"{hashlib.sha256(text.encode()).hexdigest()}.pickle"
    outer = _READ.get()
    try:
        with open(path, "rb") as fh:
            entry = pickle.load(fh)
        if all(_digest(f) == d for f, d in entry["files"].items()):
            if outer is not None:
                outer.update(entry["files"])
            return entry["value"]
    except Exception:  # noqa: BLE001 - absent, half-written by another version, unpicklable
        pass
    files: dict[str, str | None] = {}
    token = _READ.set(files)
    try:
        value = compute()
    finally:
        _READ.reset(token)
    if outer is not None:
        outer.update(files)
    _keep(path, {"files": dict(sorted(files.items())), "value": value})
    return value


def _keep(path: Path, entry: dict) -> None:
    """Write ``entry`` at ``path`` atomically and drop the oldest beyond :data:`KEPT_PER_KIND`;
    a folder that cannot be written keeps nothing."""
    from .atomic import atomic_write

    def write(tmp: str) -> None:
        with open(tmp, "wb") as fh:
            pickle.dump(entry, fh, protocol=pickle.HIGHEST_PROTOCOL)

    try:
        atomic_write(path, write)
        others = sorted(path.parent.glob("*.pickle"), key=lambda p: p.stat().st_mtime_ns)
        for old in others[:-KEPT_PER_KIND]:
            old.unlink(missing_ok=True)
    except Exception:  # noqa: BLE001 - keeping is only for speed; the result is returned
        pass
