"""Forked jobs (a mission's figures drawn while the next one flies) and the figure list known
before drawing."""
from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

from blfquad import background as B

linux = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="fork is used on Linux")


def _write_pid(path: Path) -> None:
    path.write_text(str(os.getpid()))


def _fail_in_child(parent: int, path: Path) -> None:
    if os.getpid() != parent:
        raise SystemExit(1)  # the child fails ...
    path.write_text("here")  # ... and the job is run again in the parent
    raise RuntimeError("the job's own error, raised in the parent")


@linux
def test_jobs_run_in_children_and_join_waits(tmp_path, monkeypatch):
    monkeypatch.setattr(B, "idle_core", lambda: True)
    files = [tmp_path / f"{i}.txt" for i in range(3)]
    with B.Forked(slots=2) as jobs:
        for f in files:
            jobs.submit(_write_pid, f)
    pids = {int(f.read_text()) for f in files}
    assert os.getpid() not in pids and len(pids) == 3


@linux
def test_a_failed_child_runs_its_job_here_and_raises_here(tmp_path, monkeypatch):
    monkeypatch.setattr(B, "idle_core", lambda: True)
    jobs = B.Forked(slots=1)
    jobs.submit(_fail_in_child, os.getpid(), tmp_path / "f.txt")
    with pytest.raises(RuntimeError, match="raised in the parent"):
        jobs.join()
    assert (tmp_path / "f.txt").read_text() == "here"


def test_no_idle_core_runs_the_job_here(tmp_path, monkeypatch):
    monkeypatch.setattr(B, "idle_core", lambda: False)
    with B.Forked(slots=1) as jobs:
        jobs.submit(_write_pid, tmp_path / "p.txt")
    assert int((tmp_path / "p.txt").read_text()) == os.getpid()


@pytest.mark.parametrize("mission", ["pipe", "tray"])
def test_the_figures_are_known_before_they_are_drawn(mission, tmp_path):
    from blfquad.analysis.mission_plots import mission_figure_paths, write_mission_figures
    from blfquad.studies import fly_mission, load_mission

    report = fly_mission(load_mission(mission, {"duration": 1.0}), ["smc", "geometric"])
    assert write_mission_figures(report, tmp_path) == mission_figure_paths(report, tmp_path)


def test_the_switch_keeps_everything_here(monkeypatch):
    monkeypatch.setenv("BLFQUAD_BACKGROUND", "0")
    assert not B.idle_core()
