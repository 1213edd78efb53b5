"""``blfquad run MISSION --animate``: the 3D flight as a GIF (analysis.animation)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from blfquad.analysis import animation as A
from blfquad.cli import main


def test_frame_times_are_capped_and_span_the_flight():
    t = A.frame_times(600.0)
    assert len(t) == A.MAX_FRAMES and t[0] == 0.0 and t[-1] == 600.0
    assert np.allclose(np.diff(t), 600.0 / (A.MAX_FRAMES - 1))
    short = A.frame_times(1.0)  # a short flight: one frame per 1/FPS s, not the cap
    assert len(short) == A.FPS + 1
    with pytest.raises(ValueError, match="max_frames"):
        A.frame_times(1.0, max_frames=1)


def test_box_edges_are_the_twelve_edges_of_the_bound_box():
    edges = A._box_edges(np.array([1.0, 2.0, 3.0]), np.array([-0.1, -0.2, -0.3]),
                         np.array([0.1, 0.2, 0.4]))
    lengths = sorted(round(float(np.linalg.norm(e[1] - e[0])), 9) for e in edges)
    assert lengths == [0.2] * 4 + [0.4] * 4 + [0.7] * 4


def test_a_target_other_than_gif_or_mp4_is_refused(tmp_path):
    with pytest.raises(ValueError, match=r"\.gif or \.mp4.*'\.avi'"):
        A.check_animation_target(tmp_path / "flight.avi")


def test_mp4_without_ffmpeg_is_one_line_and_exit_2(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(A.shutil, "which", lambda name: None)
    code = main(["run", "pipe", "--duration", "0.2", "--out", str(tmp_path / "out"),
                 "--animate", str(tmp_path / "flight.mp4")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "ffmpeg" in err
    assert not (tmp_path / "out").exists()  # refused before flying


def test_run_writes_a_gif_that_opens_with_several_frames(tmp_path):
    from PIL import Image, ImageChops

    gif = tmp_path / "flight.gif"
    code = main(["run", "pipe", "--duration", "0.5", "--controllers", "rsb,smc",
                 "--out", str(tmp_path / "out"), "--animate", str(gif)])
    assert code == 0
    with Image.open(gif) as im:
        assert im.format == "GIF" and im.n_frames == math.ceil(0.5 * A.FPS) + 1 > 1
        im.seek(0)
        first = im.convert("RGB")
        im.seek(im.n_frames - 1)
        last = im.convert("RGB")
    assert ImageChops.difference(first, last).getbbox() is not None  # the flight moves
