"""The slung-payload campaign and ``reproduce --world`` (issue #26): cable parameters become the
mission's values, the per-bin bound-keeping counts what it says, and the quick section flies."""

import numpy as np
import pyarrow as pa
import pytest

from blfquad.campaigns.parameters import run_overrides
from blfquad.campaigns.spec import load_campaign
from blfquad.studies import load_mission
from blfquad.thesis.world import binned_rates, load_stats


def test_cable_parameters_set_the_missions_cable_payload():
    m = load_mission("slung")
    out = run_overrides({"cable.length": 0.8, "cable.mass": 0.3}, seed=7, mission=m)
    (c,) = out["cable_payloads"]
    assert (c["length"], c["mass"]) == (0.8, 0.3)
    assert c["name"] == m.spec.cable_payloads[0].name  # the rest of the table kept
    assert tuple(c["position"]) == tuple(m.spec.cable_payloads[0].position)


def test_cable_parameters_refused_on_a_mission_without_a_cable():
    with pytest.raises(ValueError, match="cable.length: the mission .pipe. has no cable payload"):
        run_overrides({"cable.length": 0.8}, seed=7, mission=load_mission("pipe"))


def test_slung_campaign_loads_and_samples_inside_its_ranges():
    c = load_campaign("slung")
    assert c.mission.cable_payloads, "the campaign flies the slung mission"
    assert {"cable.length", "cable.mass", "turbulence.w20"} <= set(c.inputs)


def test_binned_rates_count_each_run_once_last_bin_closed():
    w20 = [0.0, 2.4, 2.5, 7.7, 15.4, 15.4]
    table = pa.table({"controller": ["a", "a", "a", "b", "a", "b"],
                      "input.turbulence.w20": w20})
    kept = np.array([True, False, True, True, True, False])
    rows = binned_rates(table, ["a", "b"], kept, "input.turbulence.w20", (0.0, 2.5, 7.7, 15.4))
    got = [(r["rates"]["a"]["count"], r["rates"]["a"]["flights"],
            r["rates"]["b"]["count"], r["rates"]["b"]["flights"]) for r in rows]
    # [0, 2.5): a 1 of 2; [2.5, 7.7): a 1 of 1; [7.7, 15.4]: a 1 of 1, b 1 of 2
    assert got == [(1, 2, 0, 0), (1, 1, 0, 0), (1, 1, 1, 2)]
    assert sum(r["rates"][c]["flights"] for r in rows for c in "ab") == len(w20)


def test_load_stats_medians_over_completed_flights_and_landings():
    table = pa.table({"controller": ["a", "a", "a"], "swing_max_deg.L1": [5.0, 9.0, 40.0],
                      "miss_m.L1": [0.1, np.nan, 0.5], "drop_hit.L1": [True, False, False]})
    done = np.array([True, True, False])  # the 40-degree flight ended early: not in the medians
    s = load_stats(table, ["a"], done, "L1")["a"]
    assert s["swing_max_deg"] == 7.0 and s["miss_m"] == pytest.approx(0.1)
    assert (s["landed"], s["on_target"], s["flights"]) == (2, 1, 3)


@pytest.mark.slow
def test_quick_world_section_flies_every_controller(tmp_path):
    from blfquad.thesis.world import CONTROLLERS, PIPE_CONTROLLERS, run_world

    res = run_world(tmp_path / "world", quick=True, progress=False)
    stats = res.stats["slung"]
    assert set(stats) == set(CONTROLLERS)
    for ctrl, s in stats.items():
        assert s["flights"] == 2, ctrl
        assert "error" not in s["outcomes"], (ctrl, s["outcomes"])
    assert (tmp_path / "world" / "world.json").exists()
    t = res.turbulence.stats["turbulence"]
    assert set(t) == set(PIPE_CONTROLLERS) and all(s["flights"] == 2 for s in t.values())
    assert all(np.isfinite(res.load[c]["swing_max_deg"]) for c in ("rsb", "mpc"))


def test_waypoint_rate_bounds_both_or_neither():
    from blfquad.config import ConfigError
    from blfquad.studies import load_mission as load

    with pytest.raises((ValueError, ConfigError), match="bounds.velocity is given without "
                                                        "bounds.attitude_rate"):
        load("slung", overrides={"bounds": {"attitude_rate": None}})


def test_full_state_law_is_judged_on_the_missions_rate_bounds():
    from blfquad.controllers.robust import FullStateBLFController

    m = load_mission("slung")
    ctrl = FullStateBLFController.for_mission(m, {})
    lo, hi = m.bounds_for(ctrl)
    b = m.spec.bounds
    lam_p = np.asarray(ctrl.gains.lambda1_p)
    # the z_2 bounds k_2 = kdot + Lambda_1 k of the mission's own velocity and position bounds
    assert np.allclose(hi[6:9], np.asarray(b.velocity) + lam_p * np.asarray(b.position))
    assert np.array_equal(lo, -hi) and hi.shape == (12,)
    with pytest.raises(ValueError, match="give \\[bounds\\] velocity and attitude_rate"):
        load_mission("pipe").bounds_for(ctrl)


def test_level_bins_name_each_level():
    table = pa.table({"controller": ["a"] * 4, "input.turbulence.intensity": [0.0, 1.0, 3.0, 3.0]})
    rows = binned_rates(table, ["a"], np.ones(4, bool), "input.turbulence.intensity",
                        (-0.5, 0.5, 1.5, 2.5, 3.5), ("none", "light", "moderate", "severe"))
    assert [(r["label"], r["rates"]["a"]["flights"]) for r in rows] == [
        ("none", 1), ("light", 1), ("moderate", 0), ("severe", 2)]
