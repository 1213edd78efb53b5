"""A mission's flight as an animation (``blfquad run MISSION --animate out.gif|out.mp4``).

:func:`animate_mission` draws, frame by frame, what :func:`~blfquad.analysis.mission_plots.
plot_path_3d` draws at the end: the reference, the obstacles, the drop targets and every
controller's path so far, with the position bounds as a box around the current reference point
(the tube the errors must stay in, swept along the reference as faint edges) and the mission's
payload events named as they happen.  A pure function of a
:class:`~blfquad.studies.MissionReport`: it flies nothing.

Frames are written with :mod:`matplotlib.animation`'s writers: ``PillowWriter`` for ``.gif``
(Pillow is a matplotlib dependency) and ``FFMpegWriter`` for ``.mp4``, which needs ``ffmpeg`` on
``PATH`` (:func:`check_animation_target` says so before anything is flown).  At most
:data:`MAX_FRAMES` frames, evenly spaced in time over the longest flight.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import numpy as np

from .. import layout as L
from ..atomic import atomic_write, check_target, make_folder
from .mission_plots import draw_world
from .plots import new_figure, style_of

#: The most frames an animation has (evenly spaced over the longest flight).
MAX_FRAMES = 150
#: Frames per second of the written file.
FPS = 15
#: The suffixes :func:`animate_mission` writes and the writer of each.
WRITERS = {".gif": "pillow", ".mp4": "ffmpeg"}
#: Seconds an event's name stays in the title after it happens.
EVENT_SHOWN = 2.0


def check_animation_target(path) -> Path:
    """``path`` as a Path if an animation can be written there, else ``ValueError`` in one line
    naming the problem: a suffix other than ``.gif``/``.mp4``, ``.mp4`` without ``ffmpeg`` on
    ``PATH``, or a target that is not a regular file (:func:`blfquad.atomic.check_target`)."""
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in WRITERS:
        raise ValueError(f"--animate {path}: the file must end in .gif or .mp4, got "
                         f"{p.suffix or 'no suffix'!r}")
    if suffix == ".mp4" and shutil.which("ffmpeg") is None:
        raise ValueError(f"--animate {path}: writing .mp4 needs ffmpeg on PATH, and there is "
                         f"none; install ffmpeg or write a .gif")
    return check_target(p)


def frame_times(t_end: float, max_frames: int = MAX_FRAMES) -> np.ndarray:
    """``min(max_frames, ...)`` frame times (s) evenly spaced from 0 to ``t_end``: one frame per
    ``1/FPS`` s of flight for a short flight, at most ``max_frames`` (>= 2)."""
    if not np.isfinite(t_end) or t_end < 0:
        raise ValueError(f"t_end must be a finite number >= 0 s, got {t_end!r}")
    if int(max_frames) < 2:
        raise ValueError(f"max_frames must be >= 2, got {max_frames!r}")
    n = int(min(int(max_frames), max(2, np.ceil(t_end * FPS) + 1)))
    return np.linspace(0.0, float(t_end), n)


def _box_edges(c, lo, hi):
    """The 12 edges of the box ``c + [lo, hi]`` (3 vectors, m) as (2, 3) segments."""
    corners = np.array([[c[0] + (hi[0] if i & 1 else lo[0]), c[1] + (hi[1] if i & 2 else lo[1]),
                         c[2] + (hi[2] if i & 4 else lo[2])] for i in range(8)])
    pairs = [(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1]
    return [corners[[a, b]] for a, b in pairs]


def animate_mission(report, path, *, max_frames: int = MAX_FRAMES, dpi: int = 80) -> Path:
    """Write the 3D flight of every controller of ``report`` as an animation at ``path``.

    Parameters
    ----------
    report : MissionReport
        What :func:`blfquad.studies.fly_mission` returns.
    path : str or Path
        ``.gif`` (Pillow) or ``.mp4`` (ffmpeg on ``PATH``); written atomically.
    max_frames : int
        At most this many frames (default :data:`MAX_FRAMES`), at :data:`FPS` frames per second.
    dpi : int
        Resolution of the 8 x 6.4 inch frames (80: 640 x 512 pixels).

    Returns
    -------
    Path
        ``path``.
    """
    from matplotlib import animation

    path = check_animation_target(path)
    make_folder(path.parent)  # inside a results folder: no link followed
    mission = report.mission
    flights = [f for f in report.flights if f.result.n]
    if not flights:
        raise ValueError(f"{mission.name}: no flight has records to animate")
    t_end = max(float(f.result.t[-1]) for f in flights)
    times = frame_times(t_end, max_frames)
    ref = mission.reference.evaluate(np.linspace(0.0, max(t_end, 1e-9), 600))[:, L.QR_POS]
    lo, hi = (np.asarray(b, float)[:3] for b in mission.bounds)
    lo, hi = np.where(np.isfinite(lo), lo, 0.0), np.where(np.isfinite(hi), hi, 0.0)

    fig = new_figure(8.0, 6.4, layout=None)
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.02, top=0.92)
    ax = fig.add_subplot(projection="3d")
    ax.plot(*ref.T, color="black", linewidth=0.8, linestyle=(0, (1, 1)), label="reference")
    for i in range(8):  # the bounds swept along the reference: each corner's line, faint
        corner = np.array([hi[0] if i & 1 else lo[0], hi[1] if i & 2 else lo[1],
                           hi[2] if i & 4 else lo[2]])
        ax.plot(*(ref + corner).T, color="#1f4e9e", linewidth=0.4, alpha=0.25,
                label="position bounds around the reference" if i == 0 else None)
    draw_world(ax, mission.world)
    flown = np.r_[ref + lo, ref + hi, *(f.result.x[:, L.QX_POS] for f in flights)]
    finite = flown[np.all(np.isfinite(flown), axis=1)]
    span_lo, span_hi = finite.min(axis=0) - 0.3, finite.max(axis=0) + 0.3
    th = np.linspace(0, 2 * np.pi, 40)
    for plan in mission.payloads:
        if plan.target_center is not None and np.all(
                (span_lo <= plan.target_center) & (plan.target_center <= span_hi)):
            c = plan.target_center
            ax.plot(c[0] + plan.target_radius * np.cos(th), c[1] + plan.target_radius * np.sin(th),
                    np.full_like(th, c[2]), color="#e6a000", linewidth=1.5)
            ax.text(c[0], c[1], c[2], f" target {plan.payload.name}", fontsize="small")
    box = [ax.plot([], [], [], color="#1f4e9e", linewidth=0.9)[0] for _ in range(12)]
    trails, heads, landed = [], [], []
    for j, f in enumerate(flights):
        colour, ls = style_of(j)
        trails.append(ax.plot([], [], [], color=colour, linestyle=ls, linewidth=1.4,
                              label=f.controller)[0])
        heads.append(ax.plot([], [], [], color=colour, marker="o", markersize=6,
                             linestyle="none")[0])
        landed.append([(float(d.release_time), d.landing.point,
                        ax.plot([], [], [], color=colour, marker="x", markersize=7,
                                linestyle="none")[0]) for d in f.drops])
    ax.set_xlim(span_lo[0], span_hi[0])
    ax.set_ylim(span_lo[1], span_hi[1])
    ax.set_zlim(span_lo[2], span_hi[2])
    ax.set_box_aspect(span_hi - span_lo)  # the view: the flight so far (obstacles clipped)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    for axis in ("x", "y", "z"):  # a flat box (a mission seen from afar) crowds its ticks
        ax.locator_params(axis=axis, nbins=4)
    ax.legend(loc="upper left", fontsize="small")
    events = [(float(e.time), e.label) for e in mission.events]
    title = fig.suptitle("")

    def draw(t: float) -> None:
        rc = mission.reference.evaluate(np.array([t]))[0, L.QR_POS]
        for line, seg in zip(box, _box_edges(rc, lo, hi)):
            line.set_data_3d(*seg.T)
        for j, f in enumerate(flights):
            k = int(np.searchsorted(f.result.t, t, side="right"))
            p = f.result.x[:k, L.QX_POS]
            trails[j].set_data_3d(*p.T)
            ended = f.ended and t >= float(f.result.t[-1])
            heads[j].set_data_3d(*(p[-1:].T if k else np.empty((3, 0))))
            heads[j].set_marker("X" if ended else "o")
            for t_drop, point, mark in landed[j]:
                on = t >= t_drop and point is not None
                mark.set_data_3d(*(np.asarray(point, float)[:, None] if on else np.empty((3, 0))))
        recent = [lab for te, lab in events if te <= t < te + EVENT_SHOWN]
        ended = [f.controller for f in flights if f.ended and t >= float(f.result.t[-1])]
        title.set_text(f"{mission.name}: t = {t:5.1f} s"
                       + (f" — {', '.join(recent)}" if recent else "")
                       + (f"\n(ended: {', '.join(ended)})" if ended else ""))

    suffix = path.suffix.lower()
    writer = (animation.PillowWriter(fps=FPS) if WRITERS[suffix] == "pillow" else
              animation.FFMpegWriter(fps=FPS))
    with tempfile.TemporaryDirectory(dir=path.parent, prefix=f".{path.name}.") as tmpdir:
        out = Path(tmpdir) / f"animation{suffix}"
        with writer.saving(fig, str(out), dpi):
            for t in times:
                draw(float(t))
                writer.grab_frame()
        def copy(tmp: str) -> None:
            shutil.copyfile(out, tmp)

        return atomic_write(path, copy)
