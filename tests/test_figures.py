"""Figure defects of issue #28, item 6: the legend above the panels (covering no data or bound),
distinct (colour, style) per run, the gain study's pairs, delivered (not commanded) thrust, and
an attitude-rate axis clipped with what is beyond it named."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from blfquad import layout as L
from blfquad.analysis.mission_plots import delivered_thrust
from blfquad.analysis.plots import STYLES, plot_errors, style_of
from blfquad.models.quadrotor import load_vehicle
from blfquad.sim.simulate import Event
from blfquad.studies.outputs import gain_study_styles


def _run(e: np.ndarray, bound: float):
    """What plot_errors reads of a run: times, errors and their bounds."""
    return SimpleNamespace(t=np.linspace(0.0, 1.0, len(e)), e=e, n=len(e), bounds_t=None,
                           error_lower=np.full(e.shape[1], -bound),
                           error_upper=np.full(e.shape[1], bound))


def test_no_two_of_the_first_36_runs_share_colour_and_style():
    styles = [style_of(j) for j in range(36)]
    assert len({(c, str(s)) for c, s in styles}) == 36
    assert styles[:len(STYLES)] == list(STYLES)


def test_gain_study_pairs_share_a_colour_and_differ_in_style():
    labels = ["BLF K1=450, K2=1.6", "PID matched to K1=450, K2=1.6", "BLF K1=13500, K2=48",
              "PID matched to K1=13500, K2=48", "PID matched to the default gains"]
    st = gain_study_styles(labels)
    assert st[0][0] == st[1][0] and st[0][1] != st[1][1]  # a pair: one colour, two styles
    assert st[2][0] == st[3][0] != st[0][0]  # the K1 = 13500 pair: another colour
    assert st[4][0] not in (st[0][0], st[2][0])
    assert len({(c, str(s)) for c, s in st}) == len(st)


def test_the_legend_of_nine_runs_sits_above_the_first_panel():
    rng = np.random.default_rng(3)
    runs = [(f"run {k}", _run(0.05 * rng.standard_normal((50, 2)), 0.1)) for k in range(9)]
    fig = plot_errors(runs, title="nine runs")
    fig.canvas.draw()
    (legend,) = fig.legends
    top_panel = fig.axes[0].get_window_extent()
    assert legend.get_window_extent().y0 >= top_panel.y1  # above the panel: covers nothing
    assert legend.get_window_extent().y1 <= fig.bbox.y1
    assert len(legend.get_texts()) == 10  # nine runs and the bound


def test_a_clipped_axis_names_the_range_beyond_it():
    e = np.zeros((40, 1))
    e[10, 0], e[20, 0] = 5.0, -3.0  # a 50 x bound spike
    fig = plot_errors([("noisy", _run(e, 0.1))], clip=4.0)
    ax = fig.axes[0]
    assert np.allclose(ax.get_ylim(), (-0.42, 0.42))
    title = ax.get_title(loc="left")
    assert "clipped at ±0.4" in title and "noisy -3 to 5" in title
    unclipped = plot_errors([("quiet", _run(0.05 * np.ones((40, 1)), 0.1))], clip=4.0)
    assert unclipped.axes[0].get_title(loc="left") == ""  # nothing beyond: nothing said


def test_delivered_thrust_is_the_rotors_thrust_after_a_fault():
    cfg = load_vehicle("pelican")
    w0 = cfg.hover_rotor_speed()
    t = np.linspace(0.0, 2.0, 21)
    x = np.zeros((len(t), L.QX_N))
    x[:, L.QX_ROTOR] = w0
    fault = Event(1.0, lambda c: c.with_rotor_efficiency(0, 0.5), "rotor 0 at 50%", kind="fault")
    mission = SimpleNamespace(vehicle=cfg, events=[fault])
    f = delivered_thrust(mission, SimpleNamespace(t=t, x=x))
    one = float(cfg.rotor_thrust(w0))
    assert np.allclose(f[t < 1.0], 4 * one) and np.allclose(f[t >= 1.0], 3.5 * one)
    assert np.isclose(4 * one, cfg.total_mass() * 9.81, rtol=0.01)  # hover carries the weight
    x[:, L.QX_ROTOR] = 0.0  # stopped rotors deliver nothing, whatever a law commands
    assert np.all(delivered_thrust(SimpleNamespace(vehicle=cfg, events=[]),
                                   SimpleNamespace(t=t, x=x)) == 0.0)


def test_a_saved_figure_has_the_pixels_of_matplotlibs_own_png(tmp_path):
    """``save_figure`` encodes at a faster zlib level (PNG_COMPRESS_LEVEL); PNG is lossless, so
    the decoded pixels are those of ``Figure.savefig``'s default, and the file is a PNG."""
    from PIL import Image

    from blfquad.analysis.plots import save_figure

    rng = np.random.default_rng(7)
    e = np.cumsum(rng.normal(size=(400, 3)), axis=0) * 1e-3
    fig = plot_errors([("a", _run(e, 0.05))], unit="m")
    ours = save_figure(fig, tmp_path / "ours.png", dpi=80)
    fig.savefig(tmp_path / "default.png", dpi=80, format="png")
    assert ours.read_bytes() != (tmp_path / "default.png").read_bytes()  # encoded otherwise
    with Image.open(ours) as a, Image.open(tmp_path / "default.png") as b:
        assert a.format == "PNG" and a.size == b.size
        assert np.array_equal(np.asarray(a), np.asarray(b))
