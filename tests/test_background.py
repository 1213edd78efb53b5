"""Whether a core is idle for background work, and the work beside: the engine's first compile and
the designed readings of `blfquad reproduce` in a second process."""
from __future__ import annotations

import multiprocessing
import os
import time

import pytest

from blfquad import background as B


def test_the_switch_keeps_everything_here(monkeypatch):
    monkeypatch.setenv("BLFQUAD_BACKGROUND", "0")
    assert not B.idle_core()


def test_a_busy_machine_has_no_idle_core(monkeypatch):
    monkeypatch.delenv("BLFQUAD_BACKGROUND", raising=False)
    monkeypatch.setattr(B, "cores", lambda: 2)
    monkeypatch.setattr(os, "getloadavg", lambda: (1.6, 1.0, 1.0))
    assert not B.idle_core()
    monkeypatch.setattr(os, "getloadavg", lambda: (1.2, 1.0, 1.0))  # this process's own ~1
    assert B.idle_core()
    monkeypatch.setattr(B, "cores", lambda: 1)
    assert not B.idle_core()


# --- Beside: pure calls computed in a second process --------------------------------------------
def _where(x):
    """``(x², pid)``: the result, and which process computed it."""
    return x * x, os.getpid()


def _dies_in_a_child(x):
    """Kills the second process; in the main process a plain call."""
    if multiprocessing.parent_process() is not None:
        os._exit(3)
    return 2 * x


def _fails(x):
    raise ValueError(f"bad x {x!r}")


def _until_idle(beside, timeout=60.0):
    """Wait (without asking for a result, which would take a queued call back) until the
    second process has run every call."""
    end = time.monotonic() + timeout
    while not beside.idle() and time.monotonic() < end:
        time.sleep(0.02)
    assert beside.idle()


def test_beside_computes_in_a_second_process_what_a_call_here_gives(monkeypatch):
    monkeypatch.setattr(B, "idle_core", lambda: True)
    with B.Beside() as beside:
        got = [beside.submit(_where, x) for x in (3, 4)]
        _until_idle(beside)
        (a, pid_a), (b, pid_b) = got[0](), got[1]()
    assert (a, b) == (9, 16)
    assert pid_a == pid_b != os.getpid()  # one second process for both, in turn


def test_a_call_the_second_process_has_not_begun_is_made_here_when_asked_for(monkeypatch):
    """The second process takes one call at a time: while it runs the first (or still starts),
    the second call waits in this process's queue, and asking for it takes it back."""
    monkeypatch.setattr(B, "idle_core", lambda: True)
    with B.Beside() as beside:
        first = beside.submit(_sleeps, 0.5)
        second, third = beside.submit(_where, 6), beside.submit(_where, 7)
        assert second() == (36, os.getpid())  # taken back: never waited for there
        assert first() == 0.5  # the running call is waited for
        _until_idle(beside)  # the third was sent once the first finished
        value, pid = third()
    assert value == 49 and pid != os.getpid()


def _sleeps(s):
    time.sleep(s)
    return s


def test_beside_is_idle_when_every_call_it_took_has_finished(monkeypatch):
    monkeypatch.setattr(B, "idle_core", lambda: True)
    with B.Beside() as beside:
        assert beside.active and not beside.idle()  # its process starts with the first call
        done = beside.submit(_sleeps, 0.5)
        assert not beside.idle()  # the call runs (or the process still starts)
        assert done() == 0.5 and beside.idle()
    assert not B.Beside(enabled=False).idle()  # no second process: never idle there


def test_a_call_is_done_once_the_second_process_has_finished_it(monkeypatch):
    monkeypatch.setattr(B, "idle_core", lambda: True)
    with B.Beside() as beside:
        running, queued = beside.submit(_sleeps, 0.5), beside.submit(_where, 3)
        assert not running.done() and not queued.done()
        _until_idle(beside)
        assert running.done() and queued.done()
        assert queued()[1] != os.getpid()  # done there: asking took nothing back
    assert not B.Beside(enabled=False).submit(_where, 2).done()  # made here when asked for


def test_beside_without_an_idle_core_or_disabled_calls_here(monkeypatch):
    monkeypatch.setattr(B, "idle_core", lambda: False)
    assert B.Beside().submit(_where, 5)() == (25, os.getpid())
    monkeypatch.setattr(B, "idle_core", lambda: True)
    assert B.Beside(enabled=False).submit(_where, 5)() == (25, os.getpid())


def test_beside_gives_the_call_its_own_error_and_survives_a_dead_process(monkeypatch):
    monkeypatch.setattr(B, "idle_core", lambda: True)
    with B.Beside() as beside:
        with pytest.raises(ValueError, match="bad x 7"):
            beside.submit(_fails, 7)()
        # the second process dies: the call is made here, and so is every later one
        assert beside.submit(_dies_in_a_child, 21)() == 42
        assert beside.submit(_where, 2)() == (4, os.getpid())


def test_reproduce_starts_its_second_process_before_its_imports_only_where_it_may_design(
        monkeypatch):
    """``cli.early_beside``: for ``blfquad reproduce`` with the design's kernel indexed in
    Numba's cache and a core idle, a second process already importing (its first call); none
    for another command, ``--help``, the thesis reading alone, or an empty cache."""
    from blfquad import _cache, cli

    monkeypatch.setattr(B, "idle_core", lambda: True)
    monkeypatch.setattr(_cache, "index_present", lambda py, fn: True)
    for argv in (["run", "pipe"], ["reproduce", "--help"], ["reproduce", "--reading", "thesis"],
                 ["reproduce", "--reading=thesis"]):
        assert cli.early_beside(argv) is None, argv
    beside = cli.early_beside(["reproduce", "--reading", "designed", "--out", "x"])
    try:
        assert beside is not None and beside.started
        _until_idle(beside)  # the imports were its call
        assert beside.submit(_where, 3)()[1] != os.getpid()
    finally:
        beside.close()
    monkeypatch.setattr(_cache, "index_present", lambda py, fn: False)  # a first run
    assert cli.early_beside(["reproduce"]) is None


def _sigint_disposition():
    import signal

    return signal.getsignal(signal.SIGINT) == signal.SIG_IGN


def test_the_second_process_leaves_ctrl_c_to_this_one(monkeypatch):
    """Born ignoring SIGINT (a Ctrl-C reaches the whole process group: the second process had
    printed its own KeyboardInterrupt traceback under the command's one line); this process's
    own handler is as it was."""
    import signal

    monkeypatch.setattr(B, "idle_core", lambda: True)
    before = signal.getsignal(signal.SIGINT)
    with B.Beside() as beside:
        assert beside.submit(_sigint_disposition)() is True
    assert signal.getsignal(signal.SIGINT) is before and not _sigint_disposition()


def _children(beside) -> list:
    return list(beside._pool._processes.values())


def _exit_code(process, timeout=30.0):
    """The process's exit code once it has ended (the pool's own thread may reap it)."""
    end = time.monotonic() + timeout
    while process.exitcode is None and time.monotonic() < end:
        time.sleep(0.05)
    return process.exitcode


def test_closing_ends_an_idle_second_process_at_once_and_lets_a_running_call_finish(
        monkeypatch):
    """An idle second process is ended when closed (its own exit kept the command's 0.65 s
    longer); one with a call running is left to finish it (it may be writing a file)."""
    monkeypatch.setattr(B, "idle_core", lambda: True)
    beside = B.Beside()
    assert beside.submit(_where, 2)()[0] == 4
    (process,) = _children(beside)
    beside.close()
    assert _exit_code(process) == -15  # SIGTERM, not a normal exit
    beside = B.Beside()
    beside.submit(_sleeps, 1.0)
    (process,) = _children(beside)
    beside.close()
    assert process.is_alive()  # starting or sleeping: not ended
    assert _exit_code(process) == 0


def test_the_command_freezes_its_heap_before_python_exits():
    """As the command, ``main`` freezes the collector's objects at its end: Python's last
    collections at exit then skip them (0.7-0.9 s after a reproduce)."""
    import subprocess
    import sys

    code = ("import gc, sys; from blfquad import cli; sys.argv = ['blfquad', 'list']; "
            "c = cli.main(); print(c, gc.get_freeze_count() > 0)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out[-2:] == ["0", "True"]


# --- the BLAS thread pools of our child processes -------------------------------------------
def _blas_env():
    """The BLAS sizes this process was started with, and its thread count after importing
    numpy (numpy's OpenBLAS starts its pool at import)."""
    import numpy  # noqa: F401

    tasks = len(os.listdir("/proc/self/task")) if os.path.isdir("/proc/self/task") else None
    return {k: os.environ.get(k) for k in B.BLAS_THREADS}, tasks


def test_a_child_gets_cores_over_processes_blas_threads_unless_the_user_sized_them(monkeypatch):
    monkeypatch.setattr(B, "cores", lambda: 8)
    assert B.child_environment(2, {}) == dict.fromkeys(B.BLAS_THREADS, "4")
    assert B.child_environment(16, {}) == dict.fromkeys(B.BLAS_THREADS, "1")  # at least one
    mine = B.child_environment(2, {"OPENBLAS_NUM_THREADS": "3", "PATH": "/bin"})
    assert mine == {"OPENBLAS_NUM_THREADS": "3", "MKL_NUM_THREADS": "4", "PATH": "/bin"}


def test_children_environment_leaves_this_process_as_it_was(monkeypatch):
    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    monkeypatch.setenv("MKL_NUM_THREADS", "5")
    with B.children_environment(B.cores()):
        assert os.environ["OPENBLAS_NUM_THREADS"] == "1"
        assert os.environ["MKL_NUM_THREADS"] == "5"  # the user's own size is kept
    assert "OPENBLAS_NUM_THREADS" not in os.environ and os.environ["MKL_NUM_THREADS"] == "5"


def test_the_second_process_starts_with_one_blas_thread_on_two_cores(monkeypatch):
    for k in B.BLAS_THREADS:
        monkeypatch.delenv(k, raising=False)
    monkeypatch.setattr(B, "idle_core", lambda: True)
    with B.Beside() as beside:
        env, tasks = beside.submit(_blas_env)()
    assert env == dict.fromkeys(B.BLAS_THREADS, str(max(1, B.cores() // 2)))
    assert all(k not in os.environ for k in B.BLAS_THREADS)
    if tasks is not None and B.cores() == 2:  # numpy's pool started no thread beside the main
        assert tasks == 1


def test_the_engines_spawned_compile_gets_the_child_environment(monkeypatch):
    from blfquad.sim import engine

    seen = {}
    monkeypatch.setattr(engine.subprocess, "Popen", lambda *a, **kw: seen.update(kw["env"]))
    for k in B.BLAS_THREADS:
        monkeypatch.delenv(k, raising=False)
    engine._spawn_child("claims")
    assert seen["BLFQUAD_BACKGROUND"] == "0"
    assert all(seen[k] == str(max(1, B.cores() // 2)) for k in B.BLAS_THREADS)


def _blas_threads() -> list[int]:
    from threadpoolctl import threadpool_info

    return [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"]


@pytest.fixture
def two_blas_threads():
    """Every BLAS pool of this process at two threads for the test (whatever this machine's
    default), so a pool at one thread is told apart from one left alone."""
    import scipy.linalg  # noqa: F401 - scipy's own pool, loaded before the sizes are taken
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=2, user_api="blas"):
        before = _blas_threads()
        if not before or min(before) < 2:
            pytest.skip(f"no BLAS pool here that can be sized to two threads ({before})")
        yield before


def test_one_blas_thread_sizes_every_pool_one_and_the_last_block_restores_them(two_blas_threads):
    with B.one_blas_thread():
        assert set(_blas_threads()) == {1}
        with B.one_blas_thread():
            assert set(_blas_threads()) == {1}
        assert set(_blas_threads()) == {1}  # the inner block's end leaves the outer's limit
    assert _blas_threads() == two_blas_threads

    @B.one_blas_thread()
    def solve():
        return _blas_threads()

    assert set(solve()) == {1}
    assert _blas_threads() == two_blas_threads
    with pytest.raises(ArithmeticError), B.one_blas_thread():  # an error leaves the block
        raise ArithmeticError
    assert _blas_threads() == two_blas_threads


def test_one_blas_thread_blocks_in_two_threads_share_the_limit(two_blas_threads):
    import threading

    inside, leave, seen = threading.Event(), threading.Event(), []

    def other():
        with B.one_blas_thread():
            inside.set()
            leave.wait(10)
            seen.append(_blas_threads())

    t = threading.Thread(target=other)
    t.start()
    inside.wait(10)
    with B.one_blas_thread():  # opened and closed while the other thread's block is open
        pass
    leave.set()
    t.join(10)
    assert seen and set(seen[0]) == {1}
    assert _blas_threads() == two_blas_threads


def test_a_block_closed_last_in_another_thread_restores_the_pools(two_blas_threads):
    """Opened first here, closed last in another thread: the pools are the process's, so the
    sizes come back (threadpoolctl >= 3.8 ignores sizings from a thread that does not control
    OpenBLAS unless the block takes that control)."""
    import threading

    inside, leave = threading.Event(), threading.Event()

    def other():
        with B.one_blas_thread():
            inside.set()
            leave.wait(10)

    block = B.one_blas_thread()
    block.__enter__()
    t = threading.Thread(target=other)
    t.start()
    inside.wait(10)
    block.__exit__(None, None, None)  # the other thread's block is still open
    assert set(_blas_threads()) == {1}
    leave.set()
    t.join(10)
    assert _blas_threads() == two_blas_threads


def test_the_design_rule_runs_with_one_blas_thread(two_blas_threads, monkeypatch):
    from blfquad.controllers import design as D
    from blfquad.controllers.robust import RobustGains

    seen, outside = [], []

    def expm(M):  # the sizes at the first call; every call inside a block
        if not seen:
            seen.append(_blas_threads())
        if B._BLAS["open"] == 0:
            outside.append(M)
        return real(M)

    import scipy.linalg

    real = scipy.linalg.expm
    monkeypatch.setattr(scipy.linalg, "expm", expm)  # the design imports it where it calls it
    D.design("pelican", [1.3], 1.345, (0.02, 0.02, 0.04), 500, base_gains=RobustGains())
    assert seen and set(seen[0]) == {1} and not outside
    assert _blas_threads() == two_blas_threads
