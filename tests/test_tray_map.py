"""The chapter-4 map (thesis.map_chapter4) through the campaign engine and the report's chapter-4
section (thesis.chapter4): the factorial flies every cell once, categories survive Parquet, an
interrupted map resumes without flying anything twice, a flight that ended before the release is
"not reached" and never compared, and the section renders (also in Chromium)."""

from __future__ import annotations

import itertools
import json
import re
from dataclasses import replace

import numpy as np
import pyarrow.parquet as pq
import pytest
from browser import needs_chromium, run_chromium, selfcheck

from blfquad.campaigns.parameters import run_overrides
from blfquad.campaigns.runner import CampaignError, InProcessExecutor
from blfquad.campaigns.spec import load_campaign
from blfquad.config import ConfigError
from blfquad.report.sections import chapter4_html
from blfquad.scenarios.mission import scenario_path
from blfquad.thesis import chapter4 as C4
from blfquad.thesis import map_chapter4 as T

#: mocap at 60 Hz (fsblf leaves its bounds at once: not reached; SMC reaches the release) and
#: onboard at 600 Hz (both complete), noiseless, one capture late, ε_p = 1, over 48 s: the 10 s
#: after the release at 37 s are flown.
SMALL = T.TrayMapSpec(rates={"mocap": (60,), "onboard": (600,)}, noises=(0.0,), latencies=(1,),
                      eps_p=(1.0,), saturations=("vector",), horizon=48.0, chunk_size=1)


@pytest.fixture(scope="module")
def small_map(tmp_path_factory):
    out = tmp_path_factory.mktemp("tray_map")
    return T.run_tray_map(out, SMALL, executor=InProcessExecutor(), progress=False)


@pytest.fixture(scope="module")
def section(small_map):
    return C4.build_section(small_map, small_map.out / "chapter4")


# --- the design ----------------------------------------------------------------------------------
def test_the_factorial_covers_every_cell_exactly_once():
    spec = T.FULL_TRAY_MAP
    cells = T.cells(spec)
    assert len(cells) == 2 * 2 * 3 * 3 * 2 * 2 == 144
    keys = [tuple(c.values()) for c in cells]
    assert len(set(keys)) == len(keys)
    want = {(a, r, n, lat, e, s) for a in T.ARCHITECTURES for r in spec.rates[a]
            for n, lat, e, s in itertools.product(spec.noises, spec.latencies, spec.eps_p,
                                                  spec.saturations)}
    assert set(keys) == want
    # the campaign's run i flies cell i, for both controllers, with the same (common) seed
    c = T.tray_map_campaign(spec)
    assert c.spec.runs == 144 and c.spec.common_seed
    assert set(c.seeds().tolist()) == {spec.seed}
    for i in (0, 37, 143):
        v = c.sample(c.seed_of(i), i)
        over = run_overrides(v, c.seed_of(i))
        assert over == {"seed": spec.seed, **T.cell_overrides(cells[i])}
    with pytest.raises(ValueError, match="index 0..143"):
        c.sample(0)


def test_bad_designs_are_refused_naming_the_field():
    path = scenario_path("tray")
    base = dict(name="t", runs=2, seed=0, controllers=["fsblf"])
    with pytest.raises(ConfigError, match=r"design.mocap.latency_samples has 1 values"):
        load_campaign(path, changes={**base, "design": {"mocap.latency_samples": [1.0]}})
    with pytest.raises(ConfigError, match=r"design.architecture: 0.5 is not an integer level"):
        load_campaign(path, changes={**base, "design": {"architecture": [0.0, 0.5]}})
    with pytest.raises(ConfigError, match=r"design.architecture: values in \[0, 2\]"):
        load_campaign(path, changes={**base, "design": {"architecture": [0.0, 2.0]}})
    # a rate the mission cannot fly fails before any flight, naming the run and the field
    bad = {"architecture": [1.0, 1.0], "law.rate": [600.0, 250.0]}
    with pytest.raises(ConfigError, match=r"design, run 1.*onboard.control_rate = 250 Hz does "
                                          r"not divide rates.physics = 1200 Hz"):
        load_campaign(path, changes={**base, "design": bad})
    with pytest.raises(ConfigError, match=r"design, run 0: law.rate needs architecture"):
        load_campaign(path, changes={**base, "design": {"law.rate": [600.0, 600.0]}})
    # the tray mission has no generic sensor (its own mocap chain) and starts at rest
    for name in ("sensor.std_position", "start.dvx"):
        with pytest.raises(ConfigError, match=rf"vary.{name}: {name} applies to waypoints "
                                              r"missions, not to this tray mission"):
            load_campaign(path, changes=base, vary={name: {"dist": "fixed", "value": 0.001}})
    with pytest.raises(ConfigError, match=r"vary.architecture: architecture applies to tray"):
        load_campaign(scenario_path("pipe"), changes={**base, "controllers": ["rsb"]},
                      vary={"architecture": {"dist": "fixed", "value": 0.0}})


# --- flying, Parquet, resume ---------------------------------------------------------------------
def test_categories_round_trip_through_parquet(small_map):
    t = pq.read_table(small_map.out / T.TABLE)
    assert t.num_rows == 2 * 2
    assert json.loads(t.schema.field("input.architecture").metadata[b"labels"]) == ["mocap",
                                                                                   "onboard"]
    assert t.schema.field("input.architecture").type == "double"  # a level index
    runs = t.column("run").to_pylist()
    want = [small_map.cells[r] for r in runs]
    assert T.decode(t, "architecture") == [c["architecture"] for c in want]
    assert T.decode(t, "gains.smc.saturation") == [c["saturation"] for c in want]
    assert T.decode(t, "law.rate") == [float(c["rate"]) for c in want]
    # the campaign's own chunks hold the same labels
    chunk = pq.read_table(next((small_map.out / "tray" / "chunks").glob("*.parquet")))
    assert b"labels" in chunk.schema.field("input.gains.fsblf.saturation").metadata
    again = T.load_tray_map(small_map.out)
    assert again.counts() == small_map.counts()


def test_the_map_flies_the_cells_as_blfquad_run_does(small_map):
    """Symbols as chapter4_findings.md has them for these cells, and the row of a cell is the
    flight of `blfquad run tray --set ...` with its values (the common seed)."""
    s = {c: small_map.symbols(c) for c in SMALL.controllers}
    assert s == {"fsblf": ["·", "C"], "smc": ["D", "C"]}
    row = small_map.rows("fsblf")[0]
    assert row["outcome"] == "bound violated" and not row["reached_release"]
    reports = C4.best_reports(small_map)
    run, cell, rep = reports["fsblf"]
    assert run == 1 and cell["architecture"] == "onboard"
    mine = small_map.rows("fsblf")[1]
    f = rep.flights[0]
    assert f.flown_s == mine["flown_s"] == 48.0
    np.testing.assert_allclose([m.rms for m in f.metrics[:3]],
                               [mine["rms.x"], mine["rms.y"], mine["rms.z"]], rtol=1e-12)
    assert f.drops[0].miss_distance == pytest.approx(mine["miss_m.payload"], rel=1e-12)


class _Stop(InProcessExecutor):
    """Flies ``n`` tasks, then behaves like Ctrl-C."""

    def __init__(self, n):
        self.n = n

    def execute(self, campaign, tasks):
        for k, ev in enumerate(super().execute(campaign, tasks)):
            if k == self.n:
                raise KeyboardInterrupt
            yield ev


class _Count(InProcessExecutor):
    def __init__(self):
        self.flown = []

    def execute(self, campaign, tasks):
        for t in tasks:
            self.flown += [(r, t.controller) for r in t.runs]
        yield from super().execute(campaign, tasks)


def test_an_interrupted_map_resumes_and_flies_nothing_twice(tmp_path):
    spec = replace(SMALL, horizon=0.5, saturations=T.SATURATIONS)  # 4 cells, 8 flights, 8 tasks
    with pytest.raises(CampaignError, match="interrupted"):
        T.run_tray_map(tmp_path, spec, executor=_Stop(3), progress=False)
    first = {p.name for p in (tmp_path / "tray" / "chunks").glob("*.parquet")}
    assert len(first) == 3
    count = _Count()
    r = T.run_tray_map(tmp_path, spec, executor=count, progress=False)
    assert len(count.flown) == 8 - 3 and len(set(count.flown)) == len(count.flown)
    keys = list(zip(r.table.column("run").to_pylist(), r.table.column("controller").to_pylist()))
    assert sorted(keys) == sorted(itertools.product(range(4), SMALL.controllers))
    again = _Count()
    T.run_tray_map(tmp_path, spec, executor=again, progress=False)
    assert again.flown == []


# --- the report section --------------------------------------------------------------------------
def test_a_flight_that_ended_before_the_release_is_not_reached_and_never_compared(section):
    rows = {r["run"]: r for r in section.transients}
    mocap = rows[0]
    assert mocap["fsblf_state"] == "not reached" and mocap["fsblf_note"].startswith(
        "not reached (ended at t = 0.")
    assert not any(k.startswith("fsblf_") and k.endswith(("miss_m", "rise", "peak"))
                   for k in mocap)
    assert mocap["smc_state"] == "partial" and "smc_rise" not in mocap  # ended inside the window
    assert np.isfinite(mocap["smc_miss_m"])  # its landing is shown
    onboard = rows[1]
    assert onboard["fsblf_state"] == onboard["smc_state"] == "window"
    # the release claims count only the cell where both reach the release (1 of 2)
    land, rise, order = section.claims
    assert "in the 1 of 2 cells where both reach the release" in land.evidence
    assert "Reached the release: fsblf 1, SMC 2 cells" in land.evidence
    assert "in the 1 cells where both fly the 10 s after the release" in rise.evidence
    # 48 s of the thesis's 76 s: the RMS ordering is not the mission's
    assert order.status == "not tested" and "shorter than the thesis's 76 s" in order.evidence
    # SMC does not land on the tray's edge here, fsblf lands on it: not "holds"
    assert land.status == "does not hold"
    html = chapter4_html(section, section.map.out)
    tr = re.search(r'<tr data-fsblf="not reached" data-smc="partial">(.*?)</tr>', html).group(1)
    assert re.search(r'data-col="fsblf_miss_m"></td>', tr)
    assert "not reached (ended at t = 0." in tr


def test_tables_4_1_and_4_2_hold_each_best_cell_beside_the_thesis(section):
    assert [t.key for t in section.tables] == ["table_4_1", "table_4_2"]
    t41 = section.tables[0]
    ours = [r for r in t41.rows if r["source"] == "ours"]
    assert [r["controller"] for r in ours] == ["fsblf", "smc"]
    assert {r["controller"] for r in t41.rows if r["source"] == "thesis"} == {"fsblf", "smc"}
    assert t41.csv.is_file()
    html = chapter4_html(section, section.map.out)
    # 48 s of the thesis's 76 s: shown, never marked against the thesis
    assert html.count('data-compared="no"') == 4
    assert "over 48 s of the thesis" in html
    assert 'data-table="tray-map"' in html and html.count('data-symbol="C"') == 2
    assert section.default_architecture == "onboard"


def _page(section, name):
    """A report page holding only the chapter-4 section (in the map's folder, which holds the
    section's CSV files)."""
    from blfquad.report.content import Reproduction
    from blfquad.report.html import write_report
    from blfquad.report.terminal import front_lines

    out = section.map.out
    rep = Reproduction(out, [], quick=False, chapter4=section)
    rep.front = front_lines(rep)
    return write_report(rep, out / name)


def test_the_section_renders_in_the_report(section):
    text = _page(section, "report.html").read_text(encoding="utf-8")
    assert '<a href="#chapter4">' in text and '<section id="chapter4">' in text
    assert text.count('data-table="tray-map"') == 1
    assert "chapter-4 map: [does not hold] the payload lands on the tray" in text


@needs_chromium
def test_the_section_renders_in_headless_chromium(section, tmp_path):
    url = _page(section, "chromium.html").resolve().as_uri()
    run = run_chromium(["--virtual-time-budget=10000", "--dump-dom", url], tmp_path / "profile")
    check = selfcheck(run)
    assert check["errors"] == [] and check["network"] == [], check
    dom = run.stdout[run.stdout.index('<section id="chapter4">'):]
    assert dom.count('data-symbol="') == 4 and 'data-table="tray-transients"' in dom


def test_the_rms_ordering_is_decided_only_where_both_fly_the_whole_horizon(small_map,
                                                                          monkeypatch):
    import blfquad.thesis.claims as claims

    monkeypatch.setattr(claims, "thesis_horizon", lambda study: 48.0)  # as if the thesis flew 48 s
    v = C4.ordering_claim(small_map)
    assert "in the 1 cells where both fly the whole 48 s" in v.evidence  # not the mocap cell
    p, s = small_map.rows("fsblf")[1], small_map.rows("smc")[1]
    lower = {a: p[f"rms.{a}"] < s[f"rms.{a}"] for a in ("x", "y", "z", "phi", "theta", "psi")}
    for a, ok in lower.items():
        assert f" {a} {int(ok)}" in v.evidence
    assert v.status == ("holds" if all(lower.values()) and all(
        p[f"rate_rms.{a}"] < s[f"rate_rms.{a}"] for a in C4.thesis_order()["4.2"])
        else "does not hold")


def test_each_claim_says_which_cells_decide_it_and_where_it_holds(section):
    land, rise, _ = section.claims
    assert land.decided_in == (1,) and rise.decided_in == (1,)  # the mocap cell: not reached
    assert land.holds_in == () and set(rise.holds_in) <= {1}
    assert section.summary()["claims"][0]["decided_in"] == [1]
