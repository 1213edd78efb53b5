"""The reproducibility map (thesis.map_chapter3): the new varied parameters reach the flight, the
claims are decided by their stated rules, and a coarse map flies, resumes, reloads and reaches the
report."""

from __future__ import annotations

import json
import math

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from blfquad.campaigns.flight import ERROR_OUTCOME, Flyer
from blfquad.campaigns.runner import InProcessExecutor
from blfquad.campaigns.spec import load_campaign
from blfquad.config import ConfigError
from blfquad.scenarios.mission import scenario_path
from blfquad.thesis import map_chapter3 as G


def _fixed(**values):
    return {k.replace("__", "."): {"dist": "fixed", "value": v} for k, v in values.items()}


def test_new_parameters_reach_the_controllers_the_plant_and_the_rates():
    vary = {"nominal.mass": {"dist": "fixed", "value": 1.33},
            "nominal.inertia_scale": {"dist": "fixed", "value": 0.5},
            "robust.eps_p": {"dist": "fixed", "value": 0.4},
            "robust.eps_q": {"dist": "fixed", "value": 0.3},
            "rates.control": {"dist": "fixed", "value": 250},
            "motors.time_constant_scale": {"dist": "fixed", "value": 2.0}}
    c = load_campaign(scenario_path("pipe"), changes={"runs": 1, "controllers":
                                                       ["rsb", "smc", "geometric"]},
                      vary=vary, overrides={"duration": 0.1})
    f = Flyer(c)
    s = f.setup(int(c.seeds()[0]))
    assert s.kwargs["control_rate"] == 250
    # every value is the run's mission's: the keys `blfquad run --set` would set
    assert s.mission.spec.rates.control == 250 and s.mission.nominal.mass == 1.33
    assert s.mission.spec.motors.time_constant_scale == 2.0
    vehicle = c.mission.vehicle
    assert s.kwargs["plant"].config.time_constant_up == pytest.approx(
        2.0 * vehicle.time_constant_up)
    assert s.kwargs["plant"].config.time_constant_down == pytest.approx(
        2.0 * vehicle.time_constant_down)
    printed = np.asarray(c.mission.nominal.inertia, float)
    for name in ("rsb", "smc"):
        g = f.controller(name, s).gains
        assert (g.mass, g.eps_p, g.eps_q) == (1.33, 0.4, 0.3)
        np.testing.assert_allclose(g.inertia, 0.5 * printed)
    geo = f.controller("geometric", s)
    assert geo.nominal.mass == 1.33
    np.testing.assert_allclose(geo.nominal.inertia, 0.5 * printed)
    # a controller's own gains.<name>.<keyword> wins over the shared value
    c2 = load_campaign(scenario_path("pipe"), changes={"runs": 1, "controllers": ["rsb"]},
                       vary={**vary, "gains.rsb.eps_p": {"dist": "fixed", "value": 0.7}},
                       overrides={"duration": 0.1})
    f2 = Flyer(c2)
    assert f2.controller("rsb", f2.setup(int(c2.seeds()[0]))).gains.eps_p == 0.7
    # the nominal model reaches the CBF filter and the MPC too (every model-based controller)
    c3 = load_campaign(scenario_path("pipe"), changes={"runs": 1, "controllers": ["cbf", "mpc"]},
                       vary=_fixed(nominal__mass=1.33), overrides={"duration": 0.1})
    f3 = Flyer(c3)
    s3 = f3.setup(int(c3.seeds()[0]))
    assert [f3.controller(n, s3).nominal.mass for n in ("cbf", "mpc")] == [1.33, 1.33]


def test_a_campaign_parameter_that_is_no_mission_key_is_refused_as_a_mission_value():
    with pytest.raises(ConfigError, match=r"robust\.eps_p is a campaign parameter.*"
                                          r"--vary robust\.eps_p=VALUE"):
        load_campaign(scenario_path("pipe"), changes={"runs": 1, "controllers": ["rsb"]},
                      overrides={"robust": {"eps_p": 0.2}})


def test_a_control_rate_that_does_not_divide_the_physics_rate_is_refused():
    c = load_campaign(scenario_path("pipe"), changes={"runs": 1, "controllers": ["rsb"]},
                      vary={"rates.control": {"dist": "fixed", "value": 300}},
                      overrides={"duration": 0.1})
    row, res = Flyer(c).fly(0, int(c.seeds()[0]), "rsb")
    assert res is None and row["outcome"] == ERROR_OUTCOME and "300" in row["message"]
    with pytest.raises(ValueError, match="do not divide"):
        G.map_campaign("pipe", G.MapSpec(runs=1, levels={"rates.control": (300.0,)}))


def _table(rows):
    base = {"mission": "pipe", "flown_s": 4.0, "rms.x": 0.1, "rms.y": 0.1, "rms.z": 0.1,
            "peak_ratio.x": 0.5, "peak_ratio.y": 0.5, "peak_ratio.z": 0.5,
            "max_peak_ratio": 0.5, "input.robust.eps_p": 0.1, "input.rates.control": 500.0}
    return pa.Table.from_pylist([{**base, **r} for r in rows])


def test_claims_follow_their_stated_rules():
    rows = [
        # run 0: RSB completes with lower RMS; SMC leaves the y bound
        dict(run=0, controller="rsb", outcome="completed"),
        dict(run=0, controller="smc", outcome="bound violated", **{"peak_ratio.y": 1.2,
                                                                   "rms.x": 0.3}),
        # run 1: RSB leaves a bound early; SMC completes
        dict(run=1, controller="rsb", outcome="bound violated", flown_s=0.1),
        dict(run=1, controller="smc", outcome="completed"),
        # run 2: both complete, SMC's RMS lower; SMC's attitude (not position) past its bound
        dict(run=2, controller="rsb", outcome="completed", **{"rms.z": 0.2}),
        dict(run=2, controller="smc", outcome="completed", max_peak_ratio=1.5),
        # run 3: RSB completes, SMC crashes early (its RMS over a short flight is not compared)
        dict(run=3, controller="rsb", outcome="completed", **{"rms.x": 0.5}),
        dict(run=3, controller="smc", outcome="crashed", flown_s=1.0, **{"peak_ratio.x": 3.0}),
    ]
    t = _table(rows)
    by = {c.key: c for c in G.CLAIMS}
    holds = {k: G.claim_rows(t, "pipe", by[k])["holds"].tolist()
             for k in ("rsb-inside", "smc-position", "rms-lower")}
    assert holds == {"rsb-inside": [True, False, True, True],
                     "smc-position": [True, False, False, True],
                     "rms-lower": [True, False, False, True]}
    assert G.claim_rows(t, "pipe", by["drop-b1"]) is None  # no drop in the horizon
    f = G.fraction(np.array(holds["rsb-inside"]))
    assert (f.k, f.n) == (3, 4) and f.low < 0.75 < f.high


def test_cells_project_every_run_once_and_find_the_best_cell():
    levels = {"robust.eps_p": (0.1, 0.5), "rates.control": (100.0, 500.0)}
    inputs = {"robust.eps_p": np.array([0.1, 0.1, 0.5, 0.5, 0.5]),
              "rates.control": np.array([100.0, 500.0, 500.0, 500.0, 100.0])}
    ok = np.array([False, False, True, True, False])
    ratio = np.array([2.0, 1.5, 0.3, 0.5, 1.1])
    cl = G.cells(inputs, ok, ratio, "robust.eps_p", "rates.control", levels)
    assert cl.n.sum() == 5 and cl.n.tolist() == [[1, 1], [1, 2]]   # rows = rate, cols = ε_p
    assert cl.ok.tolist() == [[0, 0], [0, 2]]
    assert cl.value[1, 1] == pytest.approx(0.4)
    assert cl.best() == (1, 1)
    assert G.nearest_level((100.0, 250.0, 500.0), 480.0) == 2


def test_reference_points_are_the_printed_values_and_the_designed_reading():
    ref = G.reference_points("pipe")
    assert ref["thesis"]["robust.eps_p"] == 0.1 and ref["thesis"]["nominal.mass"] == 2.0
    assert ref["thesis"]["rates.control"] == 500.0
    from blfquad.studies.readings import reading

    rsb = reading("pipe", "designed").overrides["gains"]["rsb"]
    assert ref["designed"]["robust.eps_p"] == rsb["eps_p"] > 0.1
    assert 1.055 < ref["designed"]["nominal.mass"] < 1.855
    assert math.isclose(ref["thesis"]["wind.speed"], 2.0, abs_tol=1e-3)


TINY = G.MapSpec(runs=3, horizon={"pipe": 0.5, "ring": 0.5}, chunk_size=2,
                 levels={"robust.eps_p": (0.1, 1.0), "rates.control": (100.0, 500.0),
                         "nominal.mass": (1.33, 2.0), "nominal.inertia_scale": (1.0,)})


@pytest.mark.slow  # seconds each; CI runs it (-m slow)
def test_a_coarse_map_flies_resumes_and_reloads(tmp_path):
    out = tmp_path / "map"
    m = G.run_map(out, TINY, executor=InProcessExecutor(), progress=False)
    t = pq.read_table(out / G.TABLE)
    assert t.num_rows == 2 * 3 * 2 and t.column_names[0] == "mission"
    assert {r.name for r in out.glob("*.parquet")} == {"map.parquet"}
    # the same draws in both missions, and for both controllers of a run
    d = t.select(["mission", "run", "controller", "input.robust.eps_p",
                  "input.rates.control"]).to_pylist()
    key = {(r["mission"], r["run"], r["controller"]):
           (r["input.robust.eps_p"], r["input.rates.control"]) for r in d}
    for run in range(3):
        vals = {key[(mi, run, c)] for mi in ("pipe", "ring") for c in ("rsb", "smc")}
        assert len(vals) == 1
    assert set(m.fractions) == {"pipe", "ring"}
    assert all(f.n == 3 for fr in m.fractions.values() for f in fr.values())
    assert len(m.figures) >= 2 * (2 + 3) and all(p.stat().st_size > 1000 for _, p in m.figures)
    saved = json.loads((out / G.SUMMARY).read_text())
    assert saved["fractions"]["pipe"]["rsb-inside"]["k"] == m.fractions["pipe"]["rsb-inside"].k
    again = G.load_map(out)
    assert again.lines() == m.lines()
    # a rerun reuses every flight (the campaigns resume)
    events = []
    from blfquad.campaigns.runner import run_campaign

    rep = run_campaign(G.map_campaign("pipe", TINY), out / "pipe",
                       executor=InProcessExecutor(), progress=False, on_event=events.append)
    assert rep.flown == 0 and rep.reused == 6 and not events


@pytest.mark.slow  # seconds each; CI runs it (-m slow)
def test_reproduce_map_writes_the_table_and_the_figures_into_the_report(tmp_path):
    from blfquad.thesis.reproduction import reproduce

    spec = G.MapSpec(runs=2, horizon={"pipe": 0.3}, missions=("pipe",), chunk_size=2,
                     levels={"robust.eps_p": (0.1, 1.0), "rates.control": (100.0, 500.0)})
    rep = reproduce(only=["pipe"], out=tmp_path, durations={"pipe": 0.3}, progress=False,
                    map=True, map_spec=spec, executor=InProcessExecutor())
    assert rep.map is not None and (tmp_path / "map" / "map.parquet").exists()
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["map"]["table"] == "map/map.parquet"
    assert set(summary["map"]["fractions"]["pipe"]) == {"rsb-inside", "smc-position",
                                                        "rms-lower"}
    html = (tmp_path / "report.html").read_text()
    assert 'id="map"' in html and 'data-table="map-claims"' in html
    assert html.count('alt="pipe, RSB: median largest') == 1
    assert html.count("<img class=\"figure\"") >= len(rep.map.figures)
