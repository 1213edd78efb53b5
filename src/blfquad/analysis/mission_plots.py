"""Figures of a quadrotor mission in the style of the thesis's: path with the obstacles drawn,
position and attitude errors with their bound lines, control inputs.

Built on :class:`matplotlib.figure.Figure` with the Agg canvas (no display, the user's backend
untouched); controllers in the colours *and* line styles of :data:`plots.STYLES`.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .. import layout as L
from .plots import (
    LEGEND_ROW,
    legend_above,
    legend_rows,
    new_figure,
    plot_errors,
    save_figure,
    stacked_axes,
    style_of,
)

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def _save(fig, path, dpi):
    if path is not None:
        save_figure(fig, path, dpi)
    return fig


def draw_world(ax, world) -> None:
    """Draw the obstacles of ``world`` (pipes, rings, boxes) on the 3D axes ``ax``."""
    from ..scenarios import world as W
    from ..scenarios.world import plane_basis

    th = np.linspace(0, 2 * np.pi, 40)
    for ob in world.obstacles:
        if isinstance(ob, W.Pipe):
            u, v = plane_basis(ob.axis_direction)
            a = np.asarray(ob.axis_direction, float) / np.linalg.norm(ob.axis_direction)
            r = ob.inner_diameter / 2
            for s in np.linspace(0.0, ob.length, 7):
                c = np.asarray(ob.start) + s * a
                pts = c[:, None] + r * (np.outer(u, np.cos(th)) + np.outer(v, np.sin(th)))
                ax.plot(*pts, color="0.45", linewidth=0.8 if s in (0.0, ob.length) else 0.4)
            for ang in th[::5]:
                p0 = np.asarray(ob.start) + r * (u * np.cos(ang) + v * np.sin(ang))
                p1 = p0 + ob.length * a
                ax.plot(*np.c_[p0, p1], color="0.6", linewidth=0.4)
        elif isinstance(ob, W.Ring):
            u, v = plane_basis(ob.normal)
            r = ob.diameter / 2 + ob.tube_radius  # tube centre line
            pts = (np.asarray(ob.center)[:, None]
                   + r * (np.outer(u, np.cos(th)) + np.outer(v, np.sin(th))))
            ax.plot(*pts, color="0.3", linewidth=2.5)
        elif isinstance(ob, W.Box):
            c, s = np.asarray(ob.center), np.asarray(ob.size) / 2
            for dx in (-1, 1):
                for dy in (-1, 1):
                    ax.plot([c[0] + dx * s[0]] * 2, [c[1] + dy * s[1]] * 2,
                            [c[2] - s[2], c[2] + s[2]], color="0.5", linewidth=0.6)


def plot_path_3d(report, path=None, dpi=150) -> Figure:
    """3D paths of every controller with the reference, the obstacles and the drop targets."""
    mission = report.mission
    fig = new_figure(9.0, 7.0, layout=None)  # one 3D box: fixed margins (see stacked_axes)
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.02, top=0.95)
    ax = fig.add_subplot(projection="3d")
    ref = mission.reference.evaluate(np.linspace(0, mission.spec.duration, 800))
    ax.plot(*ref[:, L.QR_POS].T, color="black", linewidth=0.8, linestyle=(0, (1, 1)),
            label="reference")
    draw_world(ax, mission.world)
    th = np.linspace(0, 2 * np.pi, 40)
    cables = getattr(mission, "cable_payloads", [])
    targets = [(p.payload.name, p) for p in mission.payloads] + [(p.name, p) for p in cables]
    for name, plan in targets:
        if plan.target_center is not None:
            c = plan.target_center
            ax.plot(c[0] + plan.target_radius * np.cos(th), c[1] + plan.target_radius * np.sin(th),
                    np.full_like(th, c[2]), color="#e6a000", linewidth=1.5)
            ax.text(c[0], c[1], c[2], f" target {name}", fontsize="small")
    for j, f in enumerate(report.flights):
        colour, ls = style_of(j)
        p = f.result.x[:, L.QX_POS]
        ax.plot(*p.T, color=colour, linestyle=ls, linewidth=1.4, label=f.controller)
        if cables and f.result.x.shape[1] == L.SX_N:  # the cable payload's path, thin
            ax.plot(*f.result.x[:, L.SLUNG_STATE.slice("load_pos")].T, color=colour,
                    linestyle=ls, linewidth=0.6, alpha=0.7)
        for d in f.drops:
            ax.scatter(*d.landing.point, color=colour, marker="x", s=40)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.locator_params(axis="z", nbins=4)  # a flat mission's box crowds its z ticks
    ax.set_title(f"{mission.name}: paths (x: where each dropped payload landed"
                 + ("; thin: the cable payload's" if cables else "") + ")")
    ax.legend(loc="upper left", fontsize="small")
    try:
        flown = [f.result.x[:, L.QX_POS] for f in report.flights]
        ax.set_box_aspect(np.ptp(np.r_[ref[:, L.QR_POS], *flown],
                                 axis=0) + 0.5)
    except (ValueError, TypeError):
        pass
    return _save(fig, path, dpi)


def _first_errors(res, ne):
    """``res`` with only its first ``ne`` error components (to plot controllers together)."""
    import dataclasses

    if res.e.shape[1] == ne:
        return res
    tv = None if res.bounds_t is None else (res.bounds_t[0][:, :ne], res.bounds_t[1][:, :ne])
    return dataclasses.replace(
        res, e=res.e[:, :ne], error_lower=res.error_lower[:ne], error_upper=res.error_upper[:ne],
        bounds_t=tv)


def plot_mission_errors(report, out_dir, dpi=150) -> list[Path]:
    """Position errors (m) and attitude errors (deg) of every controller with bound lines."""
    out_dir = Path(out_dir)
    runs = [(f.controller, f.result) for f in report.flights if f.result.n]
    if not runs:
        return []
    names: tuple[str, ...] = ("x", "y", "z", "φ", "θ", "ψ", "vx", "vy", "vz", "φ rate", "θ rate",
                              "ψ rate")
    ne = min(6, *(r.e.shape[1] for _, r in runs))  # position and attitude errors only
    runs = [(label, _first_errors(r, ne)) for label, r in runs]
    lo, hi = (b[:ne] for b in report.mission.bounds)
    names = names[:ne]
    paths = [out_dir / "position_errors.png", out_dir / "attitude_errors.png"]
    plot_errors(runs, names=names, unit="m", bounds=(lo, hi), components=(0, 1, 2),
                title=f"{report.mission.name}: position errors", path=paths[0], dpi=dpi)
    plot_errors(runs, names=names, unit="deg", scale=np.degrees(1.0), bounds=(lo, hi),
                components=(3, 4, 5), title=f"{report.mission.name}: attitude errors",
                path=paths[1], dpi=dpi)
    return paths


def plot_rate_errors(report, out_dir, dpi=150) -> list[Path]:
    """Velocity errors (m/s) and attitude-error rates (deg/s) with the mission's ``k̇`` bounds.

    Only for missions that state rate bounds (the tray); the same definitions as the rate table
    of :func:`blfquad.analysis.missions.rate_metrics`, for every controller.
    """
    import dataclasses

    kdot = report.mission.rate_bounds
    runs = [(f.controller, f.result) for f in report.flights if f.result.n >= 3]
    if kdot is None or not runs:
        return []
    rate_runs = []
    for label, res in runs:
        ev = res.x[:, L.QX_VEL] - res.r[:, L.QR_VEL]
        eq = np.gradient(res.e[:, L.QE_ATT], res.t, axis=0)
        rate_runs.append((label, dataclasses.replace(
            res, e=np.c_[ev, eq], error_lower=-kdot, error_upper=kdot)))
    names = ("vx", "vy", "vz", "φ rate", "θ rate", "ψ rate")
    out_dir = Path(out_dir)
    paths = [out_dir / "velocity_errors.png", out_dir / "attitude_rate_errors.png"]
    plot_errors(rate_runs, names=names, unit="m/s", bounds=(-kdot, kdot), components=(0, 1, 2),
                title=f"{report.mission.name}: velocity errors", path=paths[0], dpi=dpi)
    plot_errors(rate_runs, names=names, unit="deg/s", scale=np.degrees(1.0), bounds=(-kdot, kdot),
                components=(3, 4, 5), title=f"{report.mission.name}: attitude-rate errors "
                f"(finite differences of the recorded attitude error)", path=paths[1], dpi=dpi,
                clip=RATE_CLIP, linewidth=0.7)
    return paths


#: The attitude-rate figure shows ±this many times each bound (the finite differences of a
#: noisy attitude reach ±200 deg/s and would hide the bounds); the panel names what is beyond.
RATE_CLIP = 4.0


def delivered_thrust(mission, result) -> np.ndarray:
    """Collective thrust the rotors deliver at each record, N: ``Σ η_i f(w_i)`` of the recorded
    rotor speeds (``QuadrotorConfig.rotor_thrust``), ``η_i`` each rotor's efficiency after the
    mission's rotor-fault events up to that time.  Never negative for a rotor thrust
    ``k_f w²``; the commanded ``u1`` of a law can be (the allocation clips it)."""
    cfg = mission.vehicle
    w = np.asarray(result.x[:, L.QX_ROTOR], float)
    f = cfg.rotor_thrust(w)
    eff = np.ones_like(f)
    for ev in sorted((e for e in mission.events if e.kind == "fault"), key=lambda e: e.time):
        new = ev.apply(cfg)
        if hasattr(new, "rotor_efficiency"):
            cfg = new
            eff[np.asarray(result.t) >= ev.time - 1e-12] = cfg.rotor_efficiency
    return np.sum(eff * f, axis=1)


def plot_control_inputs(report, path=None, dpi=150) -> Figure:
    """The collective thrust the rotors deliver (N, :func:`delivered_thrust`) and the body
    moments (N·m) each controller commands; the legend above the panels."""
    rows = legend_rows(len(report.flights))
    fig, axes = stacked_axes(4, 2.1, top_extra=rows * LEGEND_ROW)
    labels = ("delivered thrust [N]", "roll moment u2 [N m]", "pitch moment u3 [N m]",
              "yaw moment u4 [N m]")
    for j, f in enumerate(report.flights):
        colour, ls = style_of(j)
        kw = dict(color=colour, linestyle=ls, linewidth=1.0, label=f.controller,
                  zorder=2 + len(report.flights) - j)
        if f.result.n:
            axes[0].plot(f.result.t, delivered_thrust(report.mission, f.result), **kw)
        for i, ax in enumerate(axes[1:], start=1):
            ax.plot(f.result.t, f.result.u[:, i], **kw)
    for ax, lab in zip(axes, labels):
        ax.set_ylabel(lab)
        ax.grid(True, linewidth=0.4, alpha=0.5)
    t_end = max((float(f.result.t[-1]) for f in report.flights if f.result.n), default=0.0)
    for t, label in report.mission.events and [(e.time, e.label) for e in report.mission.events]:
        if label.startswith(("pick", "drop")) and t <= t_end:  # not past the flights' end
            for ax in axes:
                ax.axvline(t, color="0.7", linewidth=0.6)
            axes[0].text(t, axes[0].get_ylim()[1], label, rotation=90, fontsize="x-small",
                         va="top")
    axes[-1].set_xlabel("time [s]")
    legend_above(fig, axes[:1], rows)
    fig.suptitle(f"{report.mission.name}: delivered thrust (of the rotor speeds), commanded "
                 f"moments", y=1 - 0.08 / fig.get_figheight(), va="top")
    return _save(fig, path, dpi)


def write_mission_figures(report, out_dir, dpi=150) -> list[Path]:
    """All figures of a mission report into ``out_dir``; returns their paths."""
    out_dir = Path(out_dir)
    paths = [out_dir / "path3d.png"]
    plot_path_3d(report, paths[0], dpi)
    paths += plot_mission_errors(report, out_dir, dpi)
    paths += plot_rate_errors(report, out_dir, dpi)
    paths.append(out_dir / "control_inputs.png")
    plot_control_inputs(report, paths[-1], dpi)
    return paths
