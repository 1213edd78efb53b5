"""Where Numba keeps blfquad's compiled code: beside the sources when they are writable (the
default), else in a user cache folder, so a read-only installation still imports and caches.

Runs before any compiled module is imported (Numba reads ``NUMBA_CACHE_DIR`` when it loads).
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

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
    """Point Numba at :func:`choose_cache_dir` if needed, and say where (once, as a warning)."""
    folder = choose_cache_dir()
    if folder is None:
        return
    folder.mkdir(parents=True, exist_ok=True)
    os.environ["NUMBA_CACHE_DIR"] = str(folder)
    warnings.warn(f"blfquad's installation folder {PACKAGE} is not writable: compiled code is "
                  f"cached in {folder} (set NUMBA_CACHE_DIR to choose another)", stacklevel=2)
