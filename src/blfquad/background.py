"""Work beside the main process on an idle core: the cores this process may use, whether one is
idle, and :class:`Forked`, which runs jobs (drawing a mission's figures while the next mission
flies) in forked children.

A forked child starts as a copy of this process, so a job's arguments are neither pickled nor
rebuilt; it writes files and exits.  Children are forked only on Linux (where ``fork`` is the
platform's own process start) and only while a core is idle; otherwise, or when a child fails,
the job runs in this process, so a job's error is raised here with its traceback.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable


def cores() -> int:
    """Cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


#: Set to ``0`` in the environment, nothing runs beside the main process (no forked figures,
#: no engine compiled in a second process).
ENV = "BLFQUAD_BACKGROUND"


def idle_core() -> bool:
    """Whether a core is free for a second process: two or more cores and, where the system
    reports it, a load average leaving one idle (on a busy machine a second process only
    competes with this one, and starting it makes the work slower); always False when the
    environment sets ``BLFQUAD_BACKGROUND=0``."""
    if os.environ.get(ENV) == "0":
        return False
    n = cores()
    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):  # pragma: no cover - no load average (Windows)
        load = 0.0
    return n >= 2 and load <= n - 1


class Forked:
    """Run jobs in forked children, at most ``slots`` at a time; :meth:`join` waits for them.

    Parameters
    ----------
    slots : int, optional
        Children at once; default one fewer than :func:`cores`.  0 runs every job at once in
        this process.

    Notes
    -----
    A job must only write files (its return value is dropped) and must not start threads or
    use Numba's parallel kernels: the child has only the forking thread.  A child that fails
    is reported by its exit code and its job is run again here by :meth:`join`.
    """

    def __init__(self, slots: int | None = None):
        self.slots = max(0, cores() - 1) if slots is None else int(slots)
        if not sys.platform.startswith("linux"):
            self.slots = 0
        self._running: dict[int, tuple[Callable, tuple]] = {}
        self._failed: list[tuple[Callable, tuple]] = []

    def submit(self, fn: Callable, *args) -> None:
        """Run ``fn(*args)`` in a child, or here if no slot and core are free."""
        if self.slots == 0 or not idle_core():
            fn(*args)
            return
        while len(self._running) >= self.slots:
            self._reap(block=True)
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:  # the child: run the job, leave without the parent's clean-up
            code = 1
            try:
                fn(*args)
                code = 0
            finally:
                os._exit(code)
        self._running[pid] = (fn, args)

    def _reap(self, block: bool) -> None:
        for pid in list(self._running):
            done, status = os.waitpid(pid, 0 if block else os.WNOHANG)
            if done == 0:
                continue
            job = self._running.pop(pid)
            if os.waitstatus_to_exitcode(status) != 0:
                self._failed.append(job)
            if block:
                return

    def join(self) -> None:
        """Wait for every child; run here again the jobs whose child failed (their error is
        raised here)."""
        while self._running:
            self._reap(block=True)
        failed, self._failed = self._failed, []
        for fn, args in failed:
            fn(*args)

    def __enter__(self) -> Forked:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.join()
        else:  # the caller failed: wait for the children, re-run nothing
            while self._running:
                self._reap(block=True)
