"""Work beside the main process on an idle core: the cores this process may use, whether one is
idle, and :class:`Beside`, pure calls computed in a second process (the engine's first compile,
:func:`blfquad.sim.engine.compile_in_background`; the designed readings and missions' figures
of ``blfquad reproduce``, :func:`blfquad.thesis.reproduction.reproduce`).

Drawing a mission's figures in forked children while the next mission flies was measured and
left out: ``blfquad reproduce`` took 14.0-14.7 s with it against 12.9 s without, the main
process waiting 7.6 s of it for a free child.  A child drew the ring's figures in 1.37 s (1.15 s
after the parent had drawn once) against 0.97 s in a parent that had: each child redoes
matplotlib's warm-up and copies the memory pages it touches.  What is kept: the one
:class:`Beside` process draws a mission's figures while the main process flies the next
(``reproduce`` 14.1-15.5 s against 16.2-18.9 s, four interleaved pairs, when it took them only
once idle).  Since then it takes its calls from a queue, one at a time, and the main process makes
those it has not begun when it needs them (the designed readings, then the figures from the last
back): the main process no longer draws a mission's figures because the second process was busy
when they were ready.  Ten interleaved pairs: 10.01-14.21 s (median 10.75 s) against
10.20-15.32 s (median 11.09 s), 0.47 s less on average, within this machine's noise.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from collections.abc import Iterator, Mapping
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from concurrent.futures import Future


def cores() -> int:
    """Cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


def fork_safe() -> bool:
    """Whether this process may fork a child that goes on running Python (no ``exec``): on
    Linux (macOS's system libraries are not fork-safe, which is why Python spawns there), with no
    other thread running (a lock one of them holds would stay locked in the child) and Numba's
    parallel threads not launched (they are not in the child, whose first parallel call would
    wait for them)."""
    if not sys.platform.startswith("linux") or threading.active_count() > 1:
        return False
    parallel = sys.modules.get("numba.np.ufunc.parallel")
    return parallel is None or not getattr(parallel, "_is_initialized", True)


#: The variables that size a process's BLAS thread pools (numpy's and scipy's OpenBLAS, each
#: with its own pool; MKL where numpy is built on it).  An OpenBLAS pool's threads spin for a
#: while when it starts, before they sleep: a fresh interpreter importing what a campaign worker
#: imports spent 0.83 s of CPU with the default pools against 0.60 s with one thread each, here
#: (numpy's pool starts at its import, scipy's when Numba imports ``scipy.linalg``).
BLAS_THREADS = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def child_environment(processes: int, env: Mapping[str, str] | None = None) -> dict[str, str]:
    """``env`` (default this process's environment) for a child process that shares the cores
    with ``processes - 1`` others: its BLAS pools sized ``cores() // processes`` threads (at
    least 1; the rule of joblib's workers), where ``env`` does not size them itself.

    Our child processes (campaign workers, the engine's compile, :class:`Beside`) fly and
    compile; none multiplies matrices large enough for BLAS threads, which would only compete
    with their siblings for the cores."""
    out = dict(os.environ if env is None else env)
    n = str(max(1, cores() // max(1, processes)))
    for name in BLAS_THREADS:
        out.setdefault(name, n)
    return out


@contextlib.contextmanager
def children_environment(processes: int) -> Iterator[None]:
    """While starting child processes that copy this process's environment (``multiprocessing``'s
    ``spawn``), the variables :func:`child_environment` adds; removed again after, so this
    process's own environment is as it was (its BLAS pools were sized when it started)."""
    added = {k: v for k, v in child_environment(processes).items() if k not in os.environ}
    os.environ.update(added)
    try:
        yield
    finally:
        for k in added:
            os.environ.pop(k, None)


@contextlib.contextmanager
def sigint_ignored() -> Iterator[None]:
    """Ignore SIGINT while starting child processes, so that they ignore it from birth (a
    spawned Python keeps an ignored SIGINT ignored): Ctrl-C is this process's to handle, and a
    child that got it too printed its own ``KeyboardInterrupt`` traceback.  Only in the main
    thread, where signal handlers are set; elsewhere a no-op."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


_BLAS_LOCK = threading.Lock()
#: the open one_blas_thread blocks, the first one's limiter, and threadpoolctl's view of this
#: process's BLAS libraries (a scan of the loaded libraries, 5 ms: taken once, at the first block)
_BLAS: dict = {"open": 0, "limiter": None, "controller": None}


@contextlib.contextmanager
def one_blas_thread() -> Iterator[None]:
    """While the block runs, every BLAS library of this process (numpy's and scipy's OpenBLAS
    each have their own pool) uses one thread; the sizes they had are restored when the last open
    block ends (nested blocks, and blocks open in other threads, share the first one's limit:
    the sizes are the process's).  Also a decorator: ``@one_blas_thread()``.  The libraries are
    those loaded when the first block of the process opened (the design rule's module loads
    scipy's).

    For our small linear algebra, the design rule's 4×4 to 6×6 matrix exponentials, solves and
    eigenvalues (:mod:`blfquad.controllers.design`): there a pool's second thread only spins
    beside the first.  Designing the pipe mission from Python (``bench/bench_design_blas.py``,
    this 2-core machine) took twice the CPU with the default pools (1.59 against 0.80 s), and
    with the other core busy twice as long (1.73 against 0.83 s).  The command line sizes its
    own process's pools before numpy loads (``cli._one_blas_thread``); this is for the Python
    API, whose caller owns the environment."""
    with _BLAS_LOCK:
        if _BLAS["open"] == 0:
            if _BLAS["controller"] is None:
                from threadpoolctl import ThreadpoolController

                _BLAS["controller"] = ThreadpoolController()
            _BLAS["limiter"] = _for_the_process(
                lambda: _BLAS["controller"].limit(limits=1, user_api="blas"))
        _BLAS["open"] += 1
    try:
        yield
    finally:
        with _BLAS_LOCK:
            _BLAS["open"] -= 1
            if _BLAS["open"] == 0:
                _for_the_process(_BLAS["limiter"].restore_original_limits)
                _BLAS["limiter"] = None


def _for_the_process(act):
    """``act()``, a sizing of the BLAS pools, from whichever thread calls it.  A pthreads
    OpenBLAS has one pool for the process; since threadpoolctl 3.8 only the first thread to
    size it may (others are silently ignored), so a block opened in one thread and closed last
    in another left the pools at one thread for good.  Our blocks size the process's pools:
    they take that control for the call and leave it held by none."""
    try:
        from threadpoolctl import OpenBLASController

        release = OpenBLASController.clear_controlling_thread
    except (ImportError, AttributeError):  # threadpoolctl < 3.8: any thread sizes the pools
        return act()
    release(force=True)
    try:
        return act()
    finally:
        release(force=True)


#: Set to ``0`` in the environment, nothing runs beside the main process (no engine compiled in
#: a second process).
ENV = "BLFQUAD_BACKGROUND"


def idle_core() -> bool:
    """Whether a core is free for a second process: two or more cores and, where the system
    reports it, a 1-minute load average below ``cores - 0.5`` (this process's own work counts
    about 1 in it; on a busy machine a second process only competes with this one, and starting
    it makes the work slower); always False when the environment sets ``BLFQUAD_BACKGROUND=0``."""
    if os.environ.get(ENV) == "0":
        return False
    n = cores()
    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):  # pragma: no cover - no load average (Windows)
        load = 0.0
    return n >= 2 and load < n - 0.5


def import_modules(*names: str) -> None:
    """Import the modules ``names``: a call for a second process that starts while this one
    imports the same (:class:`Beside`), so that its first real call does not wait for them."""
    import importlib

    for name in names:
        importlib.import_module(name)


class Beside:
    """Calls computed in one second process while this one goes on, where a core is idle.

    :meth:`submit` queues a call and returns a function that gives its result.  The second
    process takes the queued calls one at a time, in the order they were submitted; a call it
    has not taken when its result is asked for is taken back and made here, so this process never
    waits for a call that has not started (it waits only for the one running there).  The calls
    must be pure (their result depends on their arguments only; the files they write, such as
    a study's figures, are their own, written atomically) and their arguments and results
    picklable; the second process is started with ``spawn`` (a fresh interpreter: nothing of this
    process's threads or compiled state is copied).  A second process that dies or cannot start
    leaves the call to this process.  Use it as a context manager: leaving it drops what was not
    asked for.

    Parameters
    ----------
    enabled : bool
        False: every call is made here (as if no core were idle).
    """

    def __init__(self, enabled: bool = True) -> None:
        import multiprocessing

        self._pool = None
        self._lock = threading.RLock()  # the pool's thread sends the next call (_send)
        self._queue: list[_Call] = []  # submitted, not yet sent
        self._running: _Call | None = None  # sent, not yet finished
        self._started = False
        # not from a worker process: its own workers would compete with its parent's
        if enabled and multiprocessing.parent_process() is None and idle_core():
            from concurrent.futures import ProcessPoolExecutor

            try:
                self._pool = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"))
            except (OSError, ImportError, NotImplementedError):  # no process support here
                self._pool = None

    @property
    def active(self) -> bool:
        """Whether calls go to the second process (else each is made here when asked for)."""
        return self._pool is not None

    @property
    def started(self) -> bool:
        """Whether the second process has been given a call (it starts, or runs)."""
        return self._pool is not None and self._started

    def idle(self) -> bool:
        """Whether the second process runs and has finished every call submitted to it (and
        not taken back): a call submitted now starts at once there.  False before the first
        call, which starts the process (a fresh interpreter's imports, seconds before it
        computes)."""
        with self._lock:
            return self.started and self._running is None and not self._queue

    def submit(self, fn, *args, **kwargs):
        """Queue ``fn(*args, **kwargs)`` for the second process; returns a function of no
        arguments that gives its result (or raises its error), made here if the second process
        has not taken the call by then; its ``done()`` says whether the second process has
        finished it."""
        call = _Call(fn, args, kwargs)
        if self._pool is not None:
            with self._lock:
                self._queue.append(call)
                self._send()
        return call.result_from(self)

    def _send(self) -> None:
        """Send the next queued call if none runs there (under the lock; again from the pool's
        thread when a call finishes)."""
        if self._running is not None or not self._queue or self._pool is None:
            return
        call = self._queue.pop(0)
        try:
            with contextlib.ExitStack() as starting:
                if not self._started:  # the pool starts its process at the first submit
                    starting.enter_context(sigint_ignored())
                    starting.enter_context(children_environment(2))
                future = self._pool.submit(call.fn, *call.args, **call.kwargs)
        except RuntimeError:  # a broken or shut-down pool: each call is made here
            self._queue.clear()
            return
        call.future = future
        self._started = True
        self._running = call
        future.add_done_callback(self._finished)

    def _finished(self, _future) -> None:
        with self._lock:
            self._running = None
            self._send()

    def _take_back(self, call: _Call) -> bool:
        """Whether ``call`` was still queued here (it is then removed: made by the caller)."""
        with self._lock:
            if call in self._queue:
                self._queue.remove(call)
                return True
            return False

    def close(self) -> None:
        """Stop the second process; calls not yet asked for are dropped.  An idle process is
        ended at once (a running call is left to finish: it may be writing a file): its own
        exit, its last collections over its heap, kept this one's exit 0.65 s longer."""
        with self._lock:
            self._queue.clear()
            pool, self._pool = self._pool, None
            idle = self._running is None
        if pool is None:
            return
        # no public way to end them before Python 3.14's terminate_workers; shutdown drops these
        processes = list((getattr(pool, "_processes", None) or {}).values()) if idle else []
        pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            process.terminate()

    def __enter__(self) -> Beside:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class _Call:
    """One call submitted to :class:`Beside`: its function and arguments, and the future of
    the second process once sent there."""

    def __init__(self, fn, args, kwargs) -> None:
        self.fn, self.args, self.kwargs = fn, args, kwargs
        self.future: Future | None = None

    def result_from(self, beside: Beside):
        def result():
            from concurrent.futures.process import BrokenProcessPool

            if not beside._take_back(self) and self.future is not None:
                try:
                    return self.future.result()
                except BrokenProcessPool:  # the second process died: compute it here
                    pass
            return self.fn(*self.args, **self.kwargs)

        def done() -> bool:
            """Whether the second process has finished the call (asking does not wait)."""
            return self.future is not None and self.future.done()

        result.done = done  # type: ignore[attr-defined]
        return result
