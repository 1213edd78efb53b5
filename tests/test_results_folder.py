"""Inside a results folder blfquad follows no symbolic link it did not create (issue #27, item 2).

The folder given by ``--out`` is checked before any work (a link, FIFO or device anywhere inside
it is refused, as is an empty, unwritable or dangling path), and every folder written into under
it is made one level at a time, refusing a link planted at any level even after the check.
"""

from __future__ import annotations

import os

import pytest

from blfquad import cli
from blfquad.atomic import (
    TargetError,
    atomic_write_text,
    check_results_folder,
    make_folder,
    results_folder,
)


def _planted(tmp_path, where: str):
    """A results folder ``R`` with a link at ``R/<where>`` to a folder (or file) outside it."""
    root = tmp_path / "R"
    root.mkdir()
    outside = tmp_path / "OUTSIDE"
    outside.mkdir()
    (outside / "keep.txt").write_text("keep")
    link = root / where
    link.parent.mkdir(parents=True, exist_ok=True)
    link.symlink_to(outside / "keep.txt" if where.endswith(".html") else outside)
    return root, outside


def _untouched(outside) -> bool:
    return sorted(p.name for p in outside.iterdir()) == ["keep.txt"] and \
        (outside / "keep.txt").read_text() == "keep"


@pytest.mark.parametrize("where", ["map", "report.html", "baselines/pipe", "map/pipe/chunks"])
def test_a_planted_link_anywhere_in_the_folder_is_refused_before_work(tmp_path, where):
    root, outside = _planted(tmp_path, where)
    with pytest.raises(TargetError, match="symbolic link"):
        check_results_folder(root)
    assert _untouched(outside)


def test_a_link_planted_after_the_check_is_not_followed(tmp_path):
    """Every write under the folder (a file several levels down, a folder) refuses the link."""
    root = tmp_path / "R"
    outside = tmp_path / "OUTSIDE"
    outside.mkdir()
    with results_folder(root):
        atomic_write_text(root / "summary.json", "{}")  # made by blfquad: fine
        (root / "map").symlink_to(outside)  # planted meanwhile
        for write in (lambda: atomic_write_text(root / "map" / "pipe" / "chunks" / "c.txt", "x"),
                      lambda: atomic_write_text(root / "map" / "report.json", "x"),
                      lambda: make_folder(root / "map" / "figures")):
            with pytest.raises(TargetError, match="symbolic link inside the results folder"):
                write()
    assert list(outside.iterdir()) == []
    # outside a results folder the caller's own links are the caller's business
    atomic_write_text(root / "map" / "own.txt", "x")
    assert (outside / "own.txt").read_text() == "x"


def test_the_folder_itself_may_be_a_link_the_user_made(tmp_path):
    real = tmp_path / "real"
    real.mkdir()
    (tmp_path / "R").symlink_to(real)
    with results_folder(tmp_path / "R") as root:
        atomic_write_text(root / "a" / "b.txt", "x")
    assert (real / "a" / "b.txt").read_text() == "x"


@pytest.mark.parametrize("case", ["empty", "file", "under a file", "dangling", "read-only"])
def test_bad_folders_are_refused(tmp_path, case):
    (tmp_path / "f").write_text("x")
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere")
    path = {"empty": "", "file": tmp_path / "f", "under a file": tmp_path / "f" / "R",
            "dangling": tmp_path / "dangling", "read-only": "/sys/blfquad-results"}[case]
    with pytest.raises(TargetError, match="--out"):
        check_results_folder(path)


@pytest.mark.parametrize("argv", [
    ["reproduce", "--quick", "--only", "pipe", "--map", "--no-progress", "--out"],
    ["run", "pipe", "--duration", "1", "--out"],
    ["sweep", "pipe", "--runs", "1", "--duration", "0.5", "--no-progress", "--out"],
    ["replay", "pipe", "--run", "0", "--controller", "rsb", "--out"],
])
def test_every_command_with_out_refuses_a_planted_link_with_one_line_exit_2(tmp_path, capsys,
                                                                             argv):
    root, outside = _planted(tmp_path, "map")
    assert cli.main(argv + [str(root)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "symbolic link" in err[0] and str(root / "map") in err[0]
    assert _untouched(outside) and os.path.islink(root / "map")


@pytest.mark.parametrize("command", [["reproduce", "--only", "manipulator-sym"],
                                     ["run", "manipulator-sym"], ["sweep", "pipe"]])
def test_an_empty_out_is_refused(tmp_path, capsys, monkeypatch, command):
    monkeypatch.chdir(tmp_path)
    assert cli.main(command + ["--out", ""]) == 2
    assert "empty" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_ctrl_c_after_the_work_while_exiting_is_not_a_death_by_sigint(tmp_path):
    """A Ctrl-C once the command's work has ended (the process exiting: pools, caches) leaves
    the command's exit code, not rc -2 with no message (issue #27, item 8)."""
    import subprocess
    import sys

    code = ("import os, signal, sys, time\n"
            "from blfquad import cli\n"
            "sys.argv = ['blfquad', 'list']\n"
            "rc = cli.main()\n"
            "os.kill(os.getpid(), signal.SIGINT)\n"
            "time.sleep(0.2)\n"
            "sys.exit(rc)\n")
    import signal

    def default_sigint():  # as at a terminal (a background job's children inherit it ignored)
        signal.signal(signal.SIGINT, signal.SIG_DFL)

    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                       cwd=tmp_path, env=dict(os.environ), preexec_fn=default_sigint)
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stderr
