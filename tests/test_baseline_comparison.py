"""The controller comparison (``thesis.baselines``, ``reproduce --baselines``): the same runs at
one control rate for every controller, compute per step measured in the flight's process, early
ended runs never counted or compared as full ones, and a report section that renders."""

from __future__ import annotations

import html
import json
import math
import re

import numpy as np
import pyarrow as pa
import pytest

pytest.importorskip("osqp")

from browser import needs_chromium, run_chromium, selfcheck  # noqa: E402

from blfquad.campaigns.runner import InProcessExecutor  # noqa: E402
from blfquad.controllers.base import step_times_us  # noqa: E402
from blfquad.report.sections import baselines_html  # noqa: E402
from blfquad.thesis.baselines import (  # noqa: E402
    ComparisonSpec,
    comparison_campaign,
    comparison_stats,
    completed_mask,
    faults_within,
    load_comparison,
    run_comparison,
)

CONTROLLERS = ("rsb", "cbf", "mpc", "smc", "geometric")
#: 2 runs, 1.5 s of pipe with the printed ε_p = 0.1 for the robust laws (at 100 Hz their outer
#: loop is far beyond the design model's boundary, docs/design.md): the RSB leaves its attitude
#: bound within 0.2 s (seeded), the other laws fly the horizon
TINY = ComparisonSpec(missions=("pipe",), controllers=CONTROLLERS, runs=2, rate=100,
                      horizon={"pipe": 1.5}, compute_steps=60, chunk_size=2,
                      vary={**faults_within(1.5), "robust.eps_p": {"dist": "fixed", "value": 0.1}})


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("comparison")
    return run_comparison(out, TINY, executor=InProcessExecutor(), progress=False)


def _col(table, name):
    return np.asarray(table.column(name).to_numpy(zero_copy_only=False))


def test_the_comparison_runs_end_to_end(tiny):
    t = tiny.table
    assert t.num_rows == TINY.runs * len(CONTROLLERS)
    assert set(_col(t, "controller").astype(str)) == set(CONTROLLERS)
    assert set(_col(t, "outcome").astype(str)) - {"completed", "bound violated", "collided",
                                                   "crashed", "command not finite"} == set()
    for name in ("comparison.parquet", "comparison.json", "comparison.png", "pipe"):
        assert (tiny.out / name).exists(), name
    saved = json.loads((tiny.out / "comparison.json").read_text())
    assert saved["spec"] == TINY.as_dict() and saved["horizons"] == {"pipe": 1.5}
    assert list(tiny.stats["pipe"]) == list(CONTROLLERS)


def test_every_controller_flies_the_same_conditions_at_the_same_rate(tiny):
    t = tiny.table
    ctrl = _col(t, "controller").astype(str)
    inputs = [c for c in t.column_names if c.startswith("input.")]
    assert {"input.rates.control", "input.payload.mass_scale", "input.wind.speed", "input.start.dx",
            "input.fault.rotor_efficiency"} <= set(inputs)  # the campaign's draws and a fault
    assert np.all(_col(t, "input.rates.control") == TINY.rate)
    ref = {int(r): i for i, r in enumerate(_col(t, "run")) if ctrl[i] == CONTROLLERS[0]}
    assert sorted(ref) == list(range(TINY.runs))
    for i in range(t.num_rows):
        j = ref[int(_col(t, "run")[i])]
        assert _col(t, "seed")[i] == _col(t, "seed")[j]
        for c in inputs + ["payload_mass_max_kg", "wind_speed_mps"]:
            assert _col(t, c)[i] == _col(t, c)[j], (c, ctrl[i])
    # two runs, two different conditions
    assert _col(t, "seed")[ref[0]] != _col(t, "seed")[ref[1]]
    # and the campaign is the packaged one (its randomisation) at the comparison's rate
    c = comparison_campaign("pipe", TINY)
    assert c.spec.record_rate == TINY.rate and c.spec.vary["rates.control"].value == TINY.rate
    assert "wind.speed" in c.spec.vary and "start.dx" in c.spec.vary


def test_compute_statistics_are_finite_and_positive(tiny):
    t = tiny.table
    med, p99 = _col(t, "compute_median_us"), _col(t, "compute_p99_us")
    steps = _col(t, "compute_steps")
    assert np.all(np.isfinite(med)) and np.all(med > 0) and np.all(p99 >= med)
    flown = _col(t, "flown_s")
    # every flight is timed on its own recorded control steps: as many as it flew (up to 60)
    expected = np.minimum(TINY.compute_steps, np.floor(flown * TINY.rate + 1e-9) + 1)
    assert np.all(steps >= 1) and np.all(steps <= expected)
    for s in tiny.stats["pipe"].values():
        assert s["compute_median_us"] > 0 and s["compute_p99_us"] >= s["compute_median_us"]
    st = tiny.stats["pipe"]
    # an OSQP solve per step costs more than a compiled law's step
    assert min(st["cbf"]["compute_median_us"], st["mpc"]["compute_median_us"]) > \
        max(st["geometric"]["compute_median_us"], st["rsb"]["compute_median_us"])


def test_an_early_ended_run_is_not_completed_nor_compared(tiny):
    st = tiny.stats["pipe"]
    t = tiny.table
    rsb = _col(t, "controller").astype(str) == "rsb"
    ended = _col(t, "flown_s")[rsb] < 1.5 - 1e-9
    assert ended.all()  # seeded: both rsb flights leave the attitude bound early
    assert st["rsb"]["completed"]["count"] == 0 and st["rsb"]["kept"]["count"] == 0
    assert math.isnan(st["rsb"]["rms_position_m"]) and math.isnan(st["rsb"]["peak_ratio"])


def _rows(flown, outcome, violated, rms):
    n = len(flown)
    cols = {"controller": pa.array(["a"] * n), "flown_s": pa.array(flown, pa.float64()),
            "outcome": pa.array(outcome), "bound_violated": pa.array(violated),
            "collided": pa.array([False] * n), "max_peak_ratio": pa.array([0.5] * n),
            "saturation_fraction": pa.array([0.0] * n),
            "compute_median_us": pa.array([1.0] * n), "compute_p99_us": pa.array([2.0] * n),
            "compute_steps": pa.array([10] * n)}
    for a in "xyz":
        cols[f"rms.{a}"] = pa.array(rms, pa.float64())
    return pa.table(cols)


def test_completion_needs_the_whole_horizon_and_no_stop():
    t = _rows([10.0, 10.0, 4.0, 10.0, 9.995], ["completed", "bound violated", "bound violated",
                                               "crashed", "completed"],
              [False, True, True, False, False], [0.1, 0.1, 0.001, 0.1, 0.1])
    assert completed_mask(t, 10.0, 100).tolist() == [True, True, False, False, True]
    s = comparison_stats(t, ["a"], 10.0, 100)["a"]
    assert s["completed"]["count"] == 3 and s["kept"]["count"] == 2 and s["flights"] == 5
    # the early-ended run's tiny RMS (4 s flown) is not in the median of the full ones
    assert s["rms_position_m"] == pytest.approx(math.sqrt(3) * 0.1)
    assert s["kept"]["low"] < 0.4 < s["kept"]["high"]


def test_reloading_gives_the_same_statistics(tiny):
    again = load_comparison(tiny.out)
    assert again.spec == TINY
    assert json.dumps(again.stats, default=str) == json.dumps(tiny.stats, default=str)


def test_bad_specs_name_the_field():
    with pytest.raises(ValueError, match="controllers: unknown"):
        ComparisonSpec(controllers=("rsb", "nope"))
    with pytest.raises(ValueError, match="rate must be an integer"):
        ComparisonSpec(rate=0)
    with pytest.raises(ValueError, match=r"horizon\['pipe'\]"):
        ComparisonSpec(horizon={"pipe": -1.0})


def test_step_times_follow_the_inputs_and_refuse_mismatched_lengths():
    from blfquad import layout as L
    from blfquad.controllers.geometric import GeometricController

    ctrl = GeometricController()
    n = 50
    y = np.zeros((n, L.QY_N))
    y[:, 6] = 1.0
    r = np.zeros((n, L.QR_N))
    us = step_times_us(ctrl, np.arange(n) * 0.01, y, r)
    assert us.shape == (n,) and np.all(np.isfinite(us)) and np.all(us > 0)
    with pytest.raises(ValueError, match="same number of steps"):
        step_times_us(ctrl, np.arange(n - 1) * 0.01, y, r)


def test_the_section_shows_the_measured_table(tiny):
    text = baselines_html(tiny, tiny.out)
    assert text.startswith('<section id="baselines">') and text.endswith("</section>")
    assert 'data-table="baselines-pipe"' in text and "comparison.png" in text
    for ctrl, s in tiny.stats["pipe"].items():
        m = re.search(rf'<tr data-controller="{ctrl}" data-kept="(\d+)" data-n="(\d+)">', text)
        assert m and int(m.group(1)) == s["kept"]["count"] and int(m.group(2)) == TINY.runs
    assert f"{TINY.rate} Hz" in text and html.escape(TINY.tuning) in text
    assert "fault.rotor_time" in text


@needs_chromium
def test_the_report_page_with_the_section_renders_in_chromium(tiny, tmp_path):
    from blfquad.report.content import Reproduction
    from blfquad.report.html import write_report

    rep = Reproduction(tiny.out, [], quick=True, baselines=tiny)
    page = write_report(rep, tiny.out / "report.html")
    run = run_chromium(["--virtual-time-budget=10000", "--dump-dom", page.resolve().as_uri()],
                       tmp_path / "profile", timeout=120)
    check = selfcheck(run)
    assert check["errors"] == [] and check["network"] == [], check
    assert check["figures"] == 1 and check["figures_ok"] == 1, check  # the figure is not blank
    assert 'id="baselines"' in run.stdout and 'href="#baselines"' in run.stdout


def test_the_figure_draws_rates_of_none_and_all(tmp_path):
    # 0/10 and 13/13: Wilson limits a rounding error inside the rate broke the error bars
    from blfquad.thesis.baselines import ComparisonResult, rate_stats, write_comparison_figure

    def entry(k, n, us):
        return dict(kept=rate_stats(k, n), compute_median_us=us, compute_p99_us=3 * us)

    stats = {"pipe": {"a": entry(0, 10, 1.0), "b": entry(13, 13, 500.0)}}
    res = ComparisonResult(tmp_path, TINY, pa.table({"x": [1]}), stats, {"pipe": 64.0})
    png = write_comparison_figure(res)
    from PIL import Image

    img = np.asarray(Image.open(png).convert("L"), float)
    assert img.std() > 10.0  # drawn, not blank


def test_compute_columns_only_where_asked_and_part_of_the_fingerprint():
    from blfquad.campaigns import load_campaign
    from blfquad.campaigns.flight import COMPUTE_COLUMNS, row_schema

    plain = load_campaign("pipe", changes={"runs": 2})
    timed = load_campaign("pipe", changes={"runs": 2, "compute_steps": 50})
    assert not set(COMPUTE_COLUMNS) & set(row_schema(plain).names)
    assert set(COMPUTE_COLUMNS) <= set(row_schema(timed).names)
    # older results (no compute columns) keep their fingerprint; timed ones cannot merge with them
    assert "compute_steps" not in plain.identity()
    assert plain.fingerprint != timed.fingerprint


def test_reproduce_has_a_baselines_option():
    import argparse

    from blfquad.thesis.cli import add_reproduce

    p = argparse.ArgumentParser()
    add_reproduce(p.add_subparsers())
    assert p.parse_args(["reproduce", "--baselines"]).baselines is True
    assert p.parse_args(["reproduce"]).baselines is False


def test_the_tray_comparison_sits_inside_the_baselines_section(tiny, tmp_path):
    """``--baselines`` also flies chapter 4's law with the baselines on the tray campaign at its
    own law rate; its tables are a block of the one baselines section, not a second section."""
    from blfquad.report.content import Reproduction
    from blfquad.report.html import build_html
    from blfquad.thesis.baselines import QUICK_TRAY_COMPARISON, TRAY_COMPARISON

    assert TRAY_COMPARISON.controllers[0] == "fsblf"
    assert TRAY_COMPARISON.rate_of("future_tray") == 600
    spec = ComparisonSpec(missions=("future_tray",), controllers=("fsblf", "geometric"), runs=1,
                          horizon={"future_tray": 0.5}, compute_steps=20, chunk_size=1,
                          rates=dict(QUICK_TRAY_COMPARISON.rates), vary={})
    tray = run_comparison(tmp_path / "tray", spec, executor=InProcessExecutor(), progress=False,
                          figure=False)
    assert tray.table.num_rows == 2 and set(tray.stats["future_tray"]) == {"fsblf", "geometric"}
    page = build_html(Reproduction(tiny.out, [], quick=True, baselines=tiny, baselines_tray=tray))
    assert page.count('<section id="baselines') == 1
    assert 'data-table="baselines-pipe"' in page and "future_tray" in page
    kept = tray.stats["future_tray"]["fsblf"]["kept"]["count"]
    assert f'<tr data-controller="fsblf" data-kept="{kept}" data-n="1">' in page
