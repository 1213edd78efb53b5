"""The thesis's future work, compared (issue #16; ``thesis.future_work``, ``reproduce
--future-work``): campaigns monitor a funnel law against its own k(t), starts beyond the steady
bounds are flown and counted, the comparison runs end to end with the future-work controller
set, and its report section renders the measured numbers."""

from __future__ import annotations

import html
import re

import numpy as np
import pytest

from blfquad import layout as L
from blfquad.campaigns.flight import Flyer
from blfquad.campaigns.parameters import start_bounds
from blfquad.campaigns.runner import InProcessExecutor
from blfquad.campaigns.spec import load_campaign
from blfquad.config import ConfigError
from blfquad.report.sections import future_work_html, future_work_markdown
from blfquad.thesis.baselines import ComparisonSpec
from blfquad.thesis.future_work import (
    CONTROLLERS,
    INFEASIBLE,
    TRAY_CONTROLLERS,
    FutureWork,
    feasibility_stats,
    run_future_work,
)

K_Z = 0.16  # m, the pipe mission's steady altitude bound
SIGMA0 = 2.0  # the future_* campaigns' funnel factor at t = 0


def _campaign(dz: float, controllers=("rsb", "rsb-funnel"), duration: float = 1.0):
    return load_campaign(INFEASIBLE, changes={"runs": 1, "controllers": list(controllers)},
                         vary={"start.dz": {"dist": "fixed", "value": dz}},
                         overrides={"duration": duration})


def test_a_start_may_reach_the_funnels_k0_and_no_further():
    c = _campaign(0.2)
    kp, kq = start_bounds(c.mission)
    assert np.allclose(kp, SIGMA0 * np.asarray(c.mission.spec.bounds.position))
    assert np.allclose(kq, c.mission.spec.bounds.attitude)  # the schedule is on position only
    with pytest.raises(ConfigError, match="start.dz"):
        _campaign(SIGMA0 * K_Z + 0.01)
    with pytest.raises(ConfigError, match="start.dz"):  # without a schedule: the steady bound
        load_campaign("pipe", changes={"runs": 1},
                      vary={"start.dz": {"dist": "fixed", "value": K_Z + 0.01}})


def test_the_funnel_law_is_monitored_against_its_own_k_t_in_a_campaign():
    # altitude start error 1.3 k_z: outside the steady bound, inside k(0) = 2 k_z
    c = _campaign(1.3 * K_Z)
    flyer = Flyer(c)
    setup = flyer.setup(c.seed_of(0), run=0)
    funnel, kw_f = flyer.build("rsb-funnel", setup)
    static, kw_s = flyer.build("rsb", setup)
    assert kw_f["bounds"] == funnel.error_bounds_at  # Mission.bounds_for: k(t)
    lo, hi = kw_s["bounds"]
    assert np.allclose(hi[:3], c.mission.spec.bounds.position) and np.allclose(lo, -hi)

    row_s, _ = flyer.fly(0, c.seed_of(0), "rsb")
    row_f, res = flyer.fly(0, c.seed_of(0), "rsb-funnel")
    # the static law is refused at the start (a start beyond its bound), never flown
    assert row_s["outcome"] == "infeasible start" and row_s["infeasible_start"]
    # the funnel law flies it inside k(t) although |e_z| exceeds the steady k_z for a while
    assert row_f["outcome"] == "completed", row_f["message"]
    assert not row_f["bound_violated"] and not row_f["infeasible_start"]
    assert row_f["max_peak_ratio"] < 1.0 and row_f["time_outside_s.z"] == 0.0
    e_z = res.x[:, L.QX_POS][:, 2] - res.r[:, L.QR_POS][:, 2]
    assert abs(e_z[0]) > 1.25 * K_Z
    assert row_f["peak_ratio.z"] < abs(e_z[0]) / K_Z  # measured against k(t), not k_z
    # the same flight monitored against the steady bounds (what campaigns did before) would
    # have been refused: the monitoring, not the law, makes the difference in the row
    from blfquad.sim.simulate import simulate

    kw = dict(kw_f, bounds=c.mission.bounds)
    assert simulate(controller=funnel, **kw).outcome.kind.value == "infeasible start"


TINY = ComparisonSpec(missions=(INFEASIBLE,), controllers=CONTROLLERS, runs=3, rate=500,
                      horizon={INFEASIBLE: 1.0}, compute_steps=20, chunk_size=3, vary={})
TINY_TRAY = ComparisonSpec(missions=("future_tray",), controllers=TRAY_CONTROLLERS, runs=1,
                           rate=600, horizon={"future_tray": 0.5}, compute_steps=20,
                           chunk_size=1, vary={})


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> FutureWork:
    out = tmp_path_factory.mktemp("future")
    return run_future_work(out, main=TINY, tray=TINY_TRAY, executor=InProcessExecutor(),
                           progress=False)


def _col(table, name):
    return np.asarray(table.column(name).to_numpy(zero_copy_only=False))


def test_the_comparison_runs_end_to_end_with_the_future_work_controllers(tiny):
    t = tiny.main.table
    assert t.num_rows == TINY.runs * len(CONTROLLERS)
    assert list(tiny.main.stats[INFEASIBLE]) == list(CONTROLLERS)
    assert tiny.tray is not None and list(tiny.tray.stats["future_tray"]) == list(TRAY_CONTROLLERS)
    assert "error" not in set(_col(t, "outcome").astype(str))
    assert "error" not in set(_col(tiny.tray.table, "outcome").astype(str))
    # every controller flew the same sampled conditions
    ctrl = _col(t, "controller").astype(str)
    dz = _col(t, "input.start.dz").astype(float)
    for c in CONTROLLERS[1:]:
        assert np.array_equal(dz[ctrl == c], dz[ctrl == "rsb"])
    # a static law is refused exactly where the start is beyond its steady bound
    refused = _col(t, "infeasible_start").astype(bool)
    for c in ("rsb", "rsb-adaptive", "rsb-aw", "smc", "geometric"):
        assert np.array_equal(refused[ctrl == c], np.abs(dz[ctrl == c]) >= K_Z)
    assert not refused[ctrl == "rsb-funnel"].any()


def test_the_feasibility_count_follows_the_rows(tiny):
    fs = tiny.feasibility
    t = tiny.main.table
    ctrl = _col(t, "controller").astype(str)
    refused = _col(t, "infeasible_start").astype(bool)
    n_bad = int((refused & (ctrl == "rsb")).sum())
    assert fs["runs"] == TINY.runs and fs["infeasible"]["count"] == n_bad
    assert fs["started"]["count"] == n_bad and fs["started"]["flights"] == n_bad
    assert fs["kept"]["count"] <= fs["completed"]["count"] <= n_bad
    again = feasibility_stats(t, 1.0, 500)
    assert again == fs
    with pytest.raises(ValueError, match="no rows of"):
        feasibility_stats(t, 1.0, 500, funnel="fsblf-funnel")


def test_the_section_renders_the_measured_numbers(tiny):
    text = future_work_html(tiny, tiny.main.out)
    assert text.startswith('<section id="future-work">') and text.endswith("</section>")
    assert "The thesis&#x27;s future work, compared" in text
    assert "blfquad reproduce --only pipe --future-work" in text
    assert f'data-table="future-work-{INFEASIBLE}"' in text
    assert 'data-table="future-tray-future_tray"' in text
    assert 'data-table="future-feasibility"' in text
    for ctrl, s in tiny.main.stats[INFEASIBLE].items():
        m = re.search(rf'<tr data-controller="{re.escape(ctrl)}" data-kept="(\d+)" '
                      rf'data-n="(\d+)">', text)
        assert m and int(m.group(1)) == s["kept"]["count"] and int(m.group(2)) == TINY.runs
    fs = tiny.feasibility
    assert html.escape(f"({fs['infeasible']['count']}/{fs['runs']})") in text
    assert text.count("<section") == 1  # the tray tables sit inside this one section
    md = future_work_markdown(tiny)
    assert "| rsb-funnel |" in md and "| fsblf-funnel |" in md and "refused" in md


def test_each_mission_flies_at_its_own_rate_and_a_bad_rate_is_refused(tiny):
    assert np.all(_col(tiny.main.table, "input.rates.control") == TINY.rate)
    assert np.all(_col(tiny.tray.table, "input.law.rate") == TINY_TRAY.rate_of("future_tray"))
    assert ComparisonSpec(rates={"pipe": 250}).rate_of("pipe") == 250
    with pytest.raises(ValueError, match=r"rates\['pipe'\]"):
        ComparisonSpec(rates={"pipe": 0})
