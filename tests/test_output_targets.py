"""Every file blfquad writes goes through :func:`blfquad.atomic.atomic_write`, which replaces
only a regular file: a symlink, folder, FIFO or device at the target is refused, untouched."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from blfquad.atomic import TargetError, atomic_write_text, check_target


def _targets(tmp_path):
    """One path of each kind blfquad must not replace, with how to tell it is untouched."""
    outside = tmp_path / "outside.txt"
    outside.write_text("keep me")
    link = tmp_path / "link.json"
    link.symlink_to(outside)
    folder = tmp_path / "folder"
    folder.mkdir()
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    dangling = tmp_path / "dangling.json"
    dangling.symlink_to(tmp_path / "nowhere.json")
    return {"a symbolic link": link, "a folder": folder, "a FIFO": fifo,
            "a symbolic link ": dangling}


def test_only_a_regular_file_is_replaced(tmp_path):
    for what, path in _targets(tmp_path).items():
        with pytest.raises(TargetError, match=f"it is {what.strip()}"):
            atomic_write_text(path, "new")
    assert (tmp_path / "outside.txt").read_text() == "keep me"
    assert (tmp_path / "link.json").is_symlink() and (tmp_path / "fifo").exists()
    assert not (tmp_path / "nowhere.json").exists()
    regular = tmp_path / "regular.json"
    regular.write_text("old")
    atomic_write_text(regular, "new")
    assert regular.read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []  # no tmp


@pytest.mark.skipif(os.geteuid() != 0, reason="making a device node needs root")
def test_a_device_node_is_refused(tmp_path):
    dev = tmp_path / "null"
    os.mknod(dev, 0o666 | 0o020000, os.makedev(1, 3))  # a character device, as /dev/null
    with pytest.raises(TargetError, match="a character device"):
        atomic_write_text(dev, "new")
    assert os.path.exists(dev) and not dev.is_file()


def test_empty_and_file_parent_paths_are_refused(tmp_path):
    with pytest.raises(TargetError, match="empty"):
        check_target("")
    (tmp_path / "f").write_text("x")
    with pytest.raises(TargetError, match="part of its folder is a file"):
        check_target(tmp_path / "f" / "out.json")


def test_a_results_table_is_not_written_through_a_link(tmp_path):
    from blfquad.controllers.geometric import GeometricController
    from blfquad.models.quadrotor import QuadrotorPlant
    from blfquad.references.quadrotor import HoverReference
    from blfquad.sim.simulate import simulate

    plant = QuadrotorPlant("pelican")
    res = simulate(plant, GeometricController(), HoverReference((0, 0, 1)),
                   plant.hover_state((0, 0, 1)), 0.05)
    link = _targets(tmp_path)["a symbolic link"]
    with pytest.raises(TargetError):
        res.to_parquet(link)
    assert (tmp_path / "outside.txt").read_text() == "keep me"
    res.to_parquet(tmp_path / "run.parquet")
    assert np.isfinite((tmp_path / "run.parquet").stat().st_size)


def test_the_command_line_refuses_with_one_line_and_exit_2(tmp_path):
    link = _targets(tmp_path)["a symbolic link"]
    done = subprocess.run([sys.executable, "-m", "blfquad", "feasibility", "pipe",
                           "--controllers", "rsb", "--json", str(link)],
                          capture_output=True, text=True)
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip().count("\n") == 0 and "refusing to replace" in done.stderr
    assert (tmp_path / "outside.txt").read_text() == "keep me"
