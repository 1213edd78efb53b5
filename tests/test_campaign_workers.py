"""The local executor's warm workers: started once, reused by every campaign of the process,
replaced when they die or when the environment they were started in changed, never handing a
stopped run's rows to the next one; and the tasks split so that the workers end together.

Every campaign here is the 10 s hover-drop mission of ``test_campaigns`` (a flight takes
~10 ms); the tests that start worker processes take seconds each and are marked ``slow`` (the
default run deselects them, ``-m slow`` runs them).  Nothing here measures wall-clock time.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from test_campaigns import assert_tables_identical, write_campaign

from blfquad.background import fork_safe
from blfquad.campaigns.runner import (
    LOCK,
    CampaignError,
    InProcessExecutor,
    LocalExecutor,
    Task,
    balance_tasks,
    plan_tasks,
    run_campaign,
    start_workers,
    stop_workers,
)
from blfquad.campaigns.spec import Campaign, load_campaign


def _gone(pid: int, timeout: float = 10.0) -> bool:
    """Whether process ``pid`` (a child, reaped when stopped) no longer exists."""
    deadline = time.monotonic() + timeout
    while Path(f"/proc/{pid}").exists():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """6 runs × rsb and geometric of the hover-drop campaign (12 flights)."""
    return load_campaign(write_campaign(tmp_path_factory.mktemp("workers")),
                         changes={"runs": 6})


@pytest.fixture(scope="module")
def in_process(small, tmp_path_factory):
    """The rows of ``small`` and of the same campaign with the next seed, flown here."""
    out = tmp_path_factory.mktemp("in_process")
    other = small.with_changes(seed=small.spec.seed + 1)
    return {c.spec.seed: run_campaign(c, out / str(c.spec.seed), executor=InProcessExecutor(),
                                      progress=False).table for c in (small, other)}


def test_small_campaigns_are_split_evenly_and_large_ones_keep_their_chunks():
    planned = [Task("rsb", tuple(range(0, 25))), Task("rsb", tuple(range(25, 40)))]
    pieces = balance_tasks(planned, 2)
    # every run once, in order, each piece inside the task it came from
    assert [r for t in pieces for r in t.runs] == list(range(40))
    assert all(set(p.runs) <= set(planned[0].runs) or set(p.runs) <= set(planned[1].runs)
               for p in pieces)
    assert [len(p) for p in pieces] == [5] * 8  # not 25 against 15 on two workers
    # two controllers: pieces stay within one controller
    mixed = balance_tasks([Task("rsb", (0, 1, 2)), Task("smc", (0, 1, 2))], 4)
    assert [(t.controller, t.runs) for t in mixed] == [
        ("rsb", (0,)), ("rsb", (1,)), ("rsb", (2,)), ("smc", (0,)), ("smc", (1,)), ("smc", (2,))]
    big = [Task("rsb", tuple(range(s, s + 25))) for s in range(0, 2000, 25)]
    assert balance_tasks(big, 2) == big  # enough chunks for the workers to end together


@pytest.mark.slow  # starts worker processes
def test_warm_workers_fly_every_campaign_of_the_process_and_give_the_same_rows(
        small, in_process, tmp_path):
    start_workers(2)  # ahead of the campaigns, as `blfquad sweep` does
    first = LocalExecutor(2)
    a = run_campaign(small, tmp_path / "a", executor=first, progress=False)
    other = small.with_changes(seed=small.spec.seed + 1)  # another campaign: another mission
    second = LocalExecutor(2)
    b = run_campaign(other, tmp_path / "b", executor=second, progress=False)
    assert a.complete and b.complete and not a.retries and not b.retries
    assert len(set(first.worker_pids)) == 2
    assert set(second.worker_pids) == set(first.worker_pids)  # the same two processes
    assert_tables_identical(a.table, in_process[small.spec.seed])
    assert_tables_identical(b.table, in_process[other.spec.seed])
    # back to the first campaign: its mission is still built in the workers; same rows
    again = run_campaign(small, tmp_path / "again", executor=LocalExecutor(2), progress=False)
    assert_tables_identical(again.table, in_process[small.spec.seed])


def _is_spawned(pid: int) -> bool:
    """Whether worker ``pid`` is a fresh interpreter (``multiprocessing``'s spawn runs
    ``spawn_main``); a fork keeps this process's command line."""
    return b"spawn_main" in Path(f"/proc/{pid}/cmdline").read_bytes()


def test_no_fork_while_another_thread_runs():
    release = threading.Event()
    other = threading.Thread(target=release.wait)
    other.start()
    try:
        assert not fork_safe()  # a lock the thread holds would stay locked in the child
    finally:
        release.set()
        other.join()


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc, and fork is Linux's")
def test_forked_and_spawned_workers_fly_the_same_rows(small, in_process, tmp_path):
    stop_workers()  # a fresh pool: the default forks its workers after the warm-up if it can
    forks = fork_safe()  # False once a test here has launched Numba's parallel threads
    forked = LocalExecutor(2)
    a = run_campaign(small, tmp_path / "a", executor=forked, progress=False)
    assert [_is_spawned(pid) for pid in set(forked.worker_pids)] == [not forks] * 2
    spawned = LocalExecutor(2, start_method="spawn")
    b = run_campaign(small, tmp_path / "b", executor=spawned, progress=False)
    assert all(_is_spawned(pid) for pid in set(spawned.worker_pids))
    assert_tables_identical(a.table, in_process[small.spec.seed])
    assert_tables_identical(b.table, in_process[small.spec.seed])
    stop_workers()


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc, and fork is Linux's")
def test_a_results_folder_is_free_once_its_campaign_ends_while_its_workers_live_on(
        small, tmp_path):
    # a fork whatever this process's threads (the default would spawn once Numba's parallel
    # threads run here, and a spawned worker holds no copy of the lock's descriptor)
    executor = LocalExecutor(1, start_method="fork")
    run_campaign(small, tmp_path / "a", executor=executor, progress=False)
    pids = set(executor.worker_pids)
    assert pids and all(Path(f"/proc/{pid}").exists() and not _is_spawned(pid)
                        for pid in pids)  # warm, kept, forks of this process
    # another process takes the folder's lock (a fork holds a copy of the descriptor)
    take = ("import fcntl, os, sys; fd = os.open(sys.argv[1], os.O_RDWR); "
            "fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)")
    subprocess.run([sys.executable, "-c", take, str(tmp_path / "a" / LOCK)], check=True)
    stop_workers()


@pytest.mark.slow
def test_a_worker_killed_between_campaigns_is_replaced_without_a_retry(
        small, in_process, tmp_path):
    first = LocalExecutor(2)
    run_campaign(small, tmp_path / "a", executor=first, progress=False)
    dead, kept = sorted(set(first.worker_pids))
    os.kill(dead, signal.SIGKILL)
    time.sleep(0.2)  # dead, not yet reaped: the next campaign finds out
    second = LocalExecutor(2)
    report = run_campaign(small, tmp_path / "b", executor=second, progress=False)
    assert report.complete and not report.retries and not report.failures
    assert dead not in second.worker_pids and kept in second.worker_pids
    assert_tables_identical(report.table, in_process[small.spec.seed])


@pytest.mark.slow
def test_a_run_stopped_mid_task_stops_its_busy_workers_and_the_next_run_gets_no_late_rows(
        small, in_process, tmp_path):
    executor = LocalExecutor(2)
    events = executor.execute(small, plan_tasks(small, set()))
    for ev in events:
        if ev.kind == "tick":  # both workers hold a task (6 tasks of 2 flights)
            break
    events.close()  # what Ctrl-C inside the run does
    assert all(_gone(pid) for pid in executor.worker_pids)
    report = run_campaign(small, tmp_path / "after", executor=LocalExecutor(2), progress=False)
    assert report.complete and not report.retries
    assert_tables_identical(report.table, in_process[small.spec.seed])


@pytest.mark.slow
def test_workers_started_in_another_environment_are_not_reused(small, tmp_path, monkeypatch):
    first = LocalExecutor(1)
    run_campaign(small, tmp_path / "a", executor=first, progress=False)
    monkeypatch.setenv("BLFQUAD_TEST_WORKER_ENV", "changed")  # a spawned worker keeps its own
    second = LocalExecutor(1)
    run_campaign(small, tmp_path / "b", executor=second, progress=False)
    assert not set(first.worker_pids) & set(second.worker_pids)
    assert all(_gone(pid) for pid in first.worker_pids)


@pytest.mark.slow
def test_a_campaign_started_while_another_flies_gets_workers_of_its_own(
        small, in_process, tmp_path):
    other = small.with_changes(seed=small.spec.seed + 1)
    inner: dict = {}

    def on_event(ev):
        if not inner:  # the outer campaign is flying on the shared workers
            executor = LocalExecutor(1)
            inner["report"] = run_campaign(other, tmp_path / "inner", executor=executor,
                                           progress=False)
            inner["pids"] = executor.worker_pids

    outer = LocalExecutor(1)
    report = run_campaign(small, tmp_path / "outer", executor=outer, progress=False,
                          on_event=on_event)
    assert report.complete and inner["report"].complete
    assert not set(inner["pids"]) & set(outer.worker_pids)
    assert all(_gone(pid) for pid in inner["pids"])  # its own, stopped when it ended
    assert_tables_identical(report.table, in_process[small.spec.seed])
    assert_tables_identical(inner["report"].table, in_process[other.spec.seed])


@pytest.mark.parametrize("preset, expected", [(None, "1"), ("3", "3")])
def test_the_command_gives_openblas_one_thread_unless_the_user_chose(preset, expected):
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    if preset is not None:
        env["OPENBLAS_NUM_THREADS"] = preset
    code = ("import os, sys; from blfquad.cli import _one_blas_thread; _one_blas_thread(); "
            "print(os.environ.get('OPENBLAS_NUM_THREADS'), 'numpy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == [expected, "False"]  # set before NumPy (and OpenBLAS) is loaded


@pytest.mark.slow
def test_a_campaign_its_workers_cannot_build_ends_in_an_error_and_the_next_one_flies(
        small, in_process, tmp_path):
    broken = Campaign(small.spec, "this is [not a mission", small.scenario_path, small.source)
    executor = LocalExecutor(1, warm_up=False)  # the parent would find out first otherwise
    with pytest.raises(CampaignError, match="workers could not start"):
        run_campaign(broken, tmp_path / "broken", executor=executor, progress=False)
    assert len(set(executor.worker_pids)) == 3  # each exited after saying why; replaced twice
    assert all(_gone(pid) for pid in executor.worker_pids)
    report = run_campaign(small, tmp_path / "good", executor=LocalExecutor(1), progress=False)
    assert report.complete and not report.retries
    assert_tables_identical(report.table, in_process[small.spec.seed])
