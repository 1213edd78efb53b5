"""Verdicts over the part of a flight that can decide them, and the report's marking of runs
that ended early.

Everything here is built from small stand-ins with only the attributes ``claims.py`` and
``html.py`` read (nothing is flown): a flight's record ``t`` / ``e``, its outcome, its metrics,
drops, clearances.  The thesis's horizons (pipe 64 s, ring 124 s, tray 76 s) come from the
packaged scenario files, as in a real run.
"""

from __future__ import annotations

from html.parser import HTMLParser
from pathlib import Path
from types import SimpleNamespace as NS

import numpy as np
import pytest

from blfquad.analysis.tables import Column
from blfquad.report.html import ended_from_summary, not_compared, table_html
from blfquad.sim.result import Outcome, OutcomeKind
from blfquad.thesis import claims as C

REC = 0.02  # s, the scenarios' 50 Hz recording
BOUNDS = (np.array([-0.3, -0.3, -0.16, -0.5, -0.5, -0.25]),
          np.array([0.3, 0.3, 0.16, 0.5, 0.5, 0.25]))


class _Kind:
    """An outcome kind by its value only (``crashed`` is not in the engine's enum yet)."""

    def __init__(self, value):
        self.value = value


def _outcome(kind: str, time=None, message="") -> object:
    try:  # the engine's own Outcome where the kind exists, so its ``.kind.value`` is what we read
        return Outcome(OutcomeKind(kind), message or kind, time)
    except ValueError:
        return NS(kind=_Kind(kind), time=time, message=message or kind)


def _flight(name, end, kind="completed", time=None, ratios=(0.5,) * 6, rms=(1.0,) * 6,
            events=(), drops=(), transient=None, hits=(), clearance=1.0, rates=None,
            message="", stopped=None):
    """A flight recorded at 50 Hz up to ``end`` s.

    ``ratios`` are the engine's largest |e|/bound per axis; ``events`` are ``(axis, t0, t1,
    ratio)``: the recorded error of ``axis`` is ``ratio`` x its upper bound in ``[t0, t1]`` (zero
    elsewhere).  ``stopped``: the engine stopped it at the outcome ``time`` (``stopped_at``);
    by default when the kind always ends a flight, or a bound violated at the record's end."""
    t = np.round(np.arange(0.0, end + 1e-9, REC), 6)
    e = np.zeros((t.size, 6))
    for ax, t0, t1, r in events:
        e[(t >= t0) & (t <= t1), ax] = r * BOUNDS[1][ax]
    if stopped is None:
        stopped = time is not None and (OutcomeKind(kind).ends_flight or (
            kind == "bound violated" and abs(time - end) <= REC))
    res = NS(t=t, e=e, n=t.size, outcome=_outcome(kind, time, message),
             stopped_at=float(time) if stopped else None)
    metrics = [NS(name=a, rms=float(v), peak=float(v), peak_ratio=float(r), duration=end)
               for a, v, r in zip(C.AXES, rms, ratios)]
    return NS(controller=name, result=res, metrics=metrics, drops=list(drops),
              drop_transient=dict(transient or {}),
              min_clearance={"ground": 1.0, "obstacle": clearance}, hit_obstacles=list(hits),
              rate_metrics=list(rates or []))


def _drop(target, hit, t):
    return NS(target=target, hit=hit, miss_distance=0.05 if hit else 0.9, release_time=t)


def _plan(name, pick, drop):
    return NS(payload=NS(name=name), pick_time=pick, drop_time=drop)


def _report(name, horizon, flights, payloads, proposed="rsb", bounds=BOUNDS):
    mission = NS(name=name, spec=NS(duration=horizon), payloads=payloads, bounds=bounds)
    return NS(mission=mission, flights=list(flights), thesis_proposed=proposed)


PIPE_PLANS = [_plan("B1", 15.0, 34.5), _plan("B2", 40.0, 59.5)]
RING_PLANS = [_plan("B1", 2.0, 59.5), _plan("B2", 62.0, 119.5)]


def _pipe(flights, horizon=64.0):
    return _report("pipe", horizon, flights, PIPE_PLANS)


def _by_start(verdicts) -> dict:
    keys = {"inside": "the proposed controller (rsb) keeps", "smc": "SMC violates",
            "att": "SMC stays inside", "rms": "the proposed controller (rsb) has lower",
            "drop": "B1 lands", "pass": "the vehicle passes"}
    return {k: next(v for v in verdicts if v.claim.startswith(s)) for k, s in keys.items()}


def _good_rsb(**kw):
    kw.setdefault("ratios", (0.5, 0.4, 0.6, 0.3, 0.3, 0.2))
    kw.setdefault("rms", (0.01, 0.01, 0.02, 1.0, 1.0, 0.05))
    kw.setdefault("drops", [_drop("B1", True, 34.5)])
    return _flight("rsb", kw.pop("end", 64.0), **kw)


def _bad_smc(**kw):
    kw.setdefault("ratios", (1.5, 1.2, 2.0, 0.4, 0.5, 0.1))
    kw.setdefault("rms", (0.5, 0.2, 0.3, 3.0, 4.0, 0.2))
    kw.setdefault("drops", [_drop("B1", False, 34.5)])
    kw.setdefault("hits", ["pipe 1"])
    kw.setdefault("kind", "bound violated")
    kw.setdefault("time", 23.9)  # first violation; SMC flies on to the end
    return _flight("smc", kw.pop("end", 64.0), **kw)


# --- the rule ----------------------------------------------------------------------------------
def test_span_of_a_flight_that_flew_on_after_a_violation_is_the_whole_horizon():
    span = C.flight_span(_bad_smc().result, 64.0, 64.0)
    assert not span.ended and span.end == pytest.approx(64.0)
    assert span.full and span.like_for_like and not span.lost and not span.left_bound


def test_span_of_a_whole_flight_reaches_the_horizon_between_samples():
    f = _flight("rsb", 63.99)  # last sample at 63.98 s of a 63.99 s horizon
    span = C.flight_span(f.result, 63.99, 63.99)
    assert not span.ended and span.end == 63.99 and span.like_for_like


def test_span_of_a_flight_stopped_at_its_bound_ends_at_the_outcome_time():
    f = _flight("rsb", 0.52, kind="bound violated", time=0.528)
    span = C.flight_span(f.result, 64.0, 64.0)
    assert span.ended and span.left_bound and not span.lost
    assert span.end == pytest.approx(0.528)
    assert span.stop_text() == "ended at t = 0.53 s (bound violated)"
    assert not span.covers(1.0) and span.covers(0.5)


def test_span_of_a_quick_run_does_not_cover_the_thesis():
    span = C.flight_span(_good_rsb(end=20.0).result, 20.0, 64.0)
    assert not span.ended and not span.full and not span.like_for_like
    assert span.short_of("rsb") == "the run covers 20 s of the thesis's 64 s"


def test_crashed_is_lost_whenever_it_happens():
    at_end = C.flight_span(_flight("rsb", 64.0, kind="crashed", time=64.0, stopped=False).result,
                           64.0, 64.0)  # at the last step: the engine flew every step
    early = C.flight_span(_flight("rsb", 12.0, kind="crashed", time=12.01).result, 64.0, 64.0)
    assert at_end.lost and not at_end.ended
    assert early.lost and early.ended and early.end == pytest.approx(12.01)


def test_thesis_horizons_are_the_scenario_files_durations():
    assert (C.thesis_horizon("pipe"), C.thesis_horizon("ring"), C.thesis_horizon("tray")) == \
        (64.0, 124.0, 76.0)
    assert C.thesis_horizon("no-such-study") is None


# --- whole flights: graded as before -----------------------------------------------------------
def test_full_runs_hold_where_the_numbers_say_so():
    v = _by_start(C.mission_claims(_pipe([_good_rsb(), _bad_smc()])))
    assert v["inside"].status == C.HOLDS and "0.600 (z)" in v["inside"].evidence
    assert v["smc"].status == C.HOLDS and "x 1.50, y 1.20, z 2.00" in v["smc"].evidence
    assert v["att"].status == C.HOLDS
    assert v["rms"].status == C.HOLDS and "6 of 6" in v["rms"].evidence
    assert v["drop"].status == C.HOLDS
    assert v["pass"].status == C.HOLDS


def test_full_runs_grade_partly_and_does_not_hold():
    rsb = _good_rsb(ratios=(0.5, 0.4, 1.0, 0.3, 0.3, 0.2),  # z reached its bound
                    rms=(0.01, 0.5, 0.02, 5.0, 1.0, 0.05),  # worse than SMC on y and phi
                    drops=[_drop("B1", False, 34.5)], hits=["pipe 2"])
    smc = _bad_smc(ratios=(0.4, 0.3, 2.0, 0.4, 0.5, 0.1), drops=[_drop("B1", False, 34.5)])
    v = _by_start(C.mission_claims(_pipe([rsb, smc])))
    assert v["inside"].status == C.FAILS
    assert v["smc"].status == C.PARTLY and "z 2.00" in v["smc"].evidence
    assert v["rms"].status == C.PARTLY and "4 of 6" in v["rms"].evidence
    assert v["drop"].status == C.PARTLY  # SMC missed (as claimed), rsb missed too
    assert v["pass"].status == C.PARTLY  # both hit a pipe
    smc_good = _bad_smc(ratios=(0.4, 0.3, 0.5, 0.4, 0.5, 0.1), kind="completed", time=None)
    assert _by_start(C.mission_claims(_pipe([rsb, smc_good])))["smc"].status == C.FAILS


# --- the proposed controller ended early --------------------------------------------------------
@pytest.fixture
def ended_rsb():
    """The RSB stopped at 0.528 s when phi left its bound (the engine's own Outcome)."""
    return _flight("rsb", 0.52, kind="bound violated", time=0.528,
                   message="phi left its bounds (-0.5, 0.5) first at t = 0.528 s",
                   ratios=(0.01, 0.01, 0.5, 1.07, 0.2, 0.1), rms=(0.002,) * 6)


def test_an_early_end_at_a_bound_decides_stays_inside(ended_rsb):
    for rep in (_pipe([ended_rsb, _bad_smc()]), _pipe([ended_rsb, _bad_smc(end=20.0)], 20.0)):
        v = _by_start(C.mission_claims(rep))
        # position ratios are all < 1: the end itself decides it
        assert v["inside"].status == C.FAILS, v["inside"]
        assert "0.53" in v["inside"].evidence and "phi left its bounds" in v["inside"].evidence


def test_an_early_end_leaves_comparisons_and_landing_not_tested(ended_rsb):
    v = _by_start(C.mission_claims(_pipe([ended_rsb, _bad_smc()])))
    for key in ("rms", "att", "drop", "pass"):
        assert v[key].status == C.UNTESTED, v[key]
        assert "rsb ended at t = 0.53 s (bound violated)" in v[key].evidence, v[key]
    assert "×" not in v["rms"].evidence and "of 6 axes" not in v["rms"].evidence
    assert "34.5" in v["drop"].evidence  # before the release
    assert v["smc"].status == C.HOLDS  # SMC's own flight still decides its claim


def test_a_crash_decides_stays_inside_and_passes_but_not_the_landing():
    rsb = _good_rsb(end=30.0, kind="crashed", time=30.01, drops=[],
                    message="the vehicle hit the ground at t = 30.010 s")
    v = _by_start(C.mission_claims(_pipe([rsb, _bad_smc()])))
    assert v["inside"].status == C.FAILS and "crashed" in v["inside"].evidence
    # passes: decided for both (rsb lost, SMC hit a pipe): one of two as claimed
    assert v["pass"].status == C.PARTLY and "ended at t = 30.01 s (crashed)" in v["pass"].evidence
    assert v["drop"].status == C.UNTESTED and "before 34.5 s" in v["drop"].evidence
    assert v["rms"].status == C.UNTESTED and "30.01" in v["rms"].evidence


def test_a_crash_after_the_release_leaves_the_landing_decided():
    rsb = _good_rsb(end=40.0, kind="crashed", time=40.0)
    v = _by_start(C.mission_claims(_pipe([rsb, _bad_smc()])))
    assert v["drop"].status == C.HOLDS  # both flew past 34.5 s: rsb on target, SMC off
    assert v["inside"].status == C.FAILS


def test_a_non_finite_command_loses_the_vehicle_and_decides_stays_inside():
    # the controller failed: a real vehicle's motors get no usable command (OutcomeKind rule)
    rsb = _good_rsb(end=10.0, kind="command not finite", time=10.0)
    v = _by_start(C.mission_claims(_pipe([rsb, _bad_smc()])))
    assert v["inside"].status == C.FAILS and "command not finite" in v["inside"].evidence


def test_an_infeasible_start_is_not_tested():
    rsb = _good_rsb(end=0.0, kind="infeasible start", time=0.0, ratios=(2.0,) + (0.0,) * 5)
    rsb.result.n = 1
    v = _by_start(C.mission_claims(_pipe([rsb, _bad_smc()])))
    # the start outside the bounds (ratio 2 at t = 0) is outside the claim's premise
    assert v["inside"].status == C.UNTESTED and "infeasible start" in v["inside"].evidence
    assert "theorem assumes a start inside" in v["inside"].evidence


# --- SMC ended before the claim's window --------------------------------------------------------
def test_smc_that_ended_before_the_window_is_not_tested():
    smc = _bad_smc(end=10.0, kind="crashed", time=10.0, ratios=(0.4, 0.3, 0.5, 0.1, 0.1, 0.1),
                   hits=[], drops=[])
    v = _by_start(C.mission_claims(_pipe([_good_rsb(), smc])))
    assert v["smc"].status == C.UNTESTED, v["smc"]
    assert "SMC ended at t = 10.00 s (crashed), before 64 s" in v["smc"].evidence
    # a part seen (z) does not decide the others (x, y) of a flight that stopped
    smc.metrics[2].peak_ratio = 3.0
    assert _by_start(C.mission_claims(_pipe([_good_rsb(), smc])))["smc"].status == C.UNTESTED
    # SMC's crash decides its passes part (it did not pass): rsb passed, SMC did not
    assert v["pass"].status == C.HOLDS
    assert v["drop"].status == C.UNTESTED and "smc ended at t = 10.00 s" in v["drop"].evidence


def test_smc_violations_seen_before_it_ended_decide_the_claim():
    smc = _bad_smc(end=30.0, kind="crashed", time=30.0,
                   events=[(0, 20, 25, 1.5), (1, 24, 26, 1.2), (2, 24, 29, 2.0)])
    v = _by_start(C.mission_claims(_pipe([_good_rsb(), smc])))
    assert v["smc"].status == C.HOLDS and "z 2.00 (first at 24.0 s)" in v["smc"].evidence


def test_ring_window_claims_need_the_window():
    rsb = _good_rsb(end=124.0, drops=[_drop("B1", True, 59.5)])
    # SMC broke z while carrying B1 (2-59.5 s), then crashed at 50 s, before B2 (62-119.5 s)
    smc = _bad_smc(end=50.0, kind="crashed", time=50.0, events=[(2, 10, 12, 1.4)],
                   drops=[], hits=[])
    vs = C.mission_claims(_report("ring", 124.0, [rsb, smc], RING_PLANS))
    b1 = next(v for v in vs if "carrying B1" in v.claim)
    b2 = next(v for v in vs if "carrying B2" in v.claim)
    assert b1.status == C.HOLDS and "first at 10.0 s" in b1.evidence
    assert b2.status == C.UNTESTED and "ended at t = 50.00 s (crashed), before 62 s" in b2.evidence
    # the same SMC without the violation: the B1 window (to 59.5 s) was not flown to its end
    smc.result.e[:] = 0.0
    vs = C.mission_claims(_report("ring", 124.0, [rsb, smc], RING_PLANS))
    b1 = next(v for v in vs if "carrying B1" in v.claim)
    assert b1.status == C.UNTESTED and "before 59.5 s" in b1.evidence
    # and a whole SMC flight without it: decided, does not hold
    smc_full = _bad_smc(end=124.0, kind="completed", time=None, ratios=(0.5,) * 6)
    vs = C.mission_claims(_report("ring", 124.0, [rsb, smc_full], RING_PLANS))
    assert next(v for v in vs if "carrying B1" in v.claim).status == C.FAILS


# --- a shortened (quick) horizon ---------------------------------------------------------------
def test_a_quick_horizon_decides_only_what_it_saw():
    rsb, smc = _good_rsb(end=20.0, drops=[]), _bad_smc(end=20.0, drops=[])
    v = _by_start(C.mission_claims(_pipe([rsb, smc], 20.0)))
    assert v["inside"].status == C.UNTESTED
    assert "the run covers 20 s of the thesis's 64 s" in v["inside"].evidence
    assert v["smc"].status == C.HOLDS  # all three were seen broken in the 20 s flown
    assert v["rms"].status == C.UNTESTED and "20 s of the thesis's 64 s" in v["rms"].evidence
    assert v["drop"].status == C.UNTESTED and "34.5" in v["drop"].evidence
    rsb.metrics[1].peak_ratio = 1.2  # a violation within the 20 s decides stays-inside
    assert _by_start(C.mission_claims(_pipe([rsb, smc], 20.0)))["inside"].status == C.FAILS


def test_a_controller_not_run_leaves_its_claims_not_tested():
    v = _by_start(C.mission_claims(_pipe([_bad_smc()])))
    for key in ("inside", "att", "rms", "drop", "pass"):
        assert v[key].status == C.UNTESTED and "rsb" in v[key].evidence, v[key]


# --- tray: rates and the release transient ----------------------------------------------------
TRAY_BOUNDS = (-np.array([0.2, 0.2, 0.2, 0.174, 0.174, 0.174]),
               np.array([0.2, 0.2, 0.2, 0.174, 0.174, 0.174]))


def _tray(flights, horizon=76.0):
    return _report("tray", horizon, flights, [_plan("payload", 0.0, 37.0)], proposed="fsblf",
                   bounds=TRAY_BOUNDS)


def _by_claim(vs, start):
    return next(v for v in vs if v.claim.startswith(start))


def test_tray_release_transient_needs_the_window_after_the_release():
    rates = [dict(time_outside=0.0)] * 6
    fs = _flight("fsblf", 76.0, rates=rates, transient={"payload": {"max_excursion": 0.05}},
                 drops=[_drop("payload", True, 37.0)])
    smc = _flight("smc", 76.0, transient={"payload": {"max_excursion": 0.35}},
                  drops=[_drop("payload", False, 37.0)], ratios=(2.0,) * 6)
    vs = C.mission_claims(_tray([fs, smc]))
    assert _by_claim(vs, "SMC climbs").status == C.HOLDS
    assert _by_claim(vs, "the proposed controller (fsblf) keeps the velocity").status == C.HOLDS
    assert _by_claim(vs, "payload lands").status == C.HOLDS
    # a fall is not a climb
    smc.drop_transient["payload"]["max_excursion"] = -0.35
    assert _by_claim(C.mission_claims(_tray([fs, smc])), "SMC climbs").status == C.PARTLY
    # the proposed flight stopped 2 s after the release: "holds altitude" is not decided
    short = _flight("fsblf", 39.0, kind="bound violated", time=39.0, rates=rates,
                    transient={"payload": {"max_excursion": 0.05}},
                    drops=[_drop("payload", True, 37.0)])
    smc.drop_transient["payload"]["max_excursion"] = 0.35
    vs = C.mission_claims(_tray([short, smc]))
    alt = _by_claim(vs, "SMC climbs")
    assert alt.status == C.UNTESTED and "fsblf ended at t = 39.00 s" in alt.evidence
    assert _by_claim(vs, "payload lands").status == C.HOLDS  # it reached the release
    assert _by_claim(vs, "the proposed controller (fsblf) keeps the velocity").status == C.FAILS


def test_tray_early_end_is_not_a_verdict_on_the_landing():
    fs = _flight("fsblf", 0.02, kind="bound violated", time=0.033, ratios=(0.1,) * 6,
                 rates=[dict(time_outside=float("nan"))] * 6,
                 message="z2_theta left its bounds (-3.91, 3.91) first at t = 0.033 s")
    smc = _flight("smc", 76.0, transient={"payload": {"max_excursion": 0.35}}, drops=[],
                  ratios=(2.0,) * 6)
    vs = C.mission_claims(_tray([fs, smc]))
    assert _by_claim(vs, "the proposed controller (fsblf) keeps the position").status == C.FAILS
    rate = _by_claim(vs, "the proposed controller (fsblf) keeps the velocity")
    assert rate.status == C.FAILS and "z2_theta" in rate.evidence
    land = _by_claim(vs, "payload lands")
    assert land.status == C.UNTESTED and "fsblf ended at t = 0.03 s" in land.evidence
    assert "smc flew past the release" in land.evidence  # SMC's part is decided
    assert _by_claim(vs, "SMC climbs").status == C.UNTESTED
    assert _by_claim(vs, "SMC breaches").status == C.HOLDS


# --- chapter 2 -------------------------------------------------------------------------------
def _manip_run(label, end, kind="completed", left=False, ratio=0.5):
    res = NS(t=np.arange(0.0, end + 1e-9, 0.001), n=int(end / 0.001) + 1,
             outcome=_outcome(kind, None if kind == "completed" else end),
             stopped_at=None if kind == "completed" else end)
    ms = [NS(name=q, peak_ratio=ratio, left_bounds=left) for q in ("q1", "q2")]
    return NS(label=label, result=res, metrics=ms)


def test_manipulator_pid_that_stopped_early_without_a_violation_is_not_tested():
    study = NS(name="manipulator-sym", duration=5.0,
               runs=[_manip_run("BLF", 5.0), _manip_run("PID (matched)", 2.0, "diverged")])
    blf, pid = C.manipulator_claims(study)
    assert blf.status == C.HOLDS
    assert pid.status == C.UNTESTED and "PID ended at t = 2.00 s (diverged)" in pid.evidence
    study.runs[1] = _manip_run("PID (matched)", 2.0, "diverged", left=True, ratio=1.3)
    assert C.manipulator_claims(study)[1].status == C.HOLDS


# --- report.html: an ended row is shown uncoloured ---------------------------------------------
class _Cells(HTMLParser):
    """Per table row (by data-csv-row): its attributes, its cells' classes and spans."""

    def __init__(self):
        super().__init__()
        self.rows, self._row, self._cell = {}, None, None
        self.paragraphs, self._p = [], None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "tr" and "data-csv-row" in a:
            self._row = int(a["data-csv-row"])
            self.rows[self._row] = dict(attrs=a, cells={}, spans=[])
        elif tag == "td" and self._row is not None:
            self._cell = a["data-col"]
            self.rows[self._row]["cells"][self._cell] = a.get("class", "").split()
        elif tag == "span" and self._row is not None:
            self.rows[self._row]["spans"].append([a.get("class"), ""])
        elif tag == "p":
            self._p = [a.get("class"), ""]
            self.paragraphs.append(self._p)

    def handle_endtag(self, tag):
        if tag == "tr":
            self._row = None
        elif tag == "p":
            self._p = None

    def handle_data(self, data):
        if self._row is not None and self.rows[self._row]["spans"]:
            self.rows[self._row]["spans"][-1][1] += data
        if self._p is not None:
            self._p[1] += data


COLS = [Column("source", "source"), Column("controller", "controller")] + [
    Column(f"rms_{a}", f"rms {a}", ".3f") for a in ("x", "y")]


def _rows(**ours_extra):
    thesis = [dict(source="thesis", controller="smc", rms_x=1.28, rms_y=0.16),
              dict(source="thesis", controller="rsb", rms_x=0.03, rms_y=0.03)]
    ours = [dict(source="ours", controller="rsb", rms_x=0.002, rms_y=0.002,
                 **ours_extra.get("rsb", {})),
            dict(source="ours", controller="smc", rms_x=0.064, rms_y=0.5,
                 **ours_extra.get("smc", {}))]
    return ours + thesis


def _render(tmp_path, rows, **kw) -> _Cells:
    table = NS(key="errors", title="errors", csv=tmp_path / "pipe" / "errors.csv", columns=COLS,
               rows=rows, compare=True)
    page = _Cells()
    page.feed(table_html(table, Path(tmp_path), **kw))
    return page


def _num_classes(row) -> set:
    return {c for col, cls in row["cells"].items() if col.startswith("rms_") for c in cls}


def test_html_leaves_an_ended_row_uncoloured(tmp_path):
    rows = _rows(rsb=dict(flown_s=0.528, horizon_s=64.0,
                          ended="ended at t = 0.53 s (bound violated)"),
                 smc=dict(flown_s=64.0, horizon_s=64.0, ended=""))
    page = _render(tmp_path, rows, thesis=64.0)
    rsb, smc = page.rows[0], page.rows[1]
    assert rsb["attrs"].get("data-compared") == "no"
    assert _num_classes(rsb) == {"num"}  # no worse / better / close
    assert not any(cls == "ratio" for cls, _ in rsb["spans"])
    assert ["note", "ended at t = 0.53 s (bound violated)"] in rsb["spans"]
    # the whole flight beside it is compared: ×ratio and a colour on every number
    assert "data-compared" not in smc["attrs"]
    assert _num_classes(smc) - {"num"} and _num_classes(smc) <= {"num", "worse", "better",
                                                                 "close"}
    ratios = [t for cls, t in smc["spans"] if cls == "ratio"]
    assert len(ratios) == 2 and all(t.startswith("×") for t in ratios)
    assert smc["cells"]["rms_y"] == ["num", "worse"]  # 0.5 against the thesis's 0.16
    caption = [t for cls, t in page.paragraphs if cls == "uncompared"]
    assert caption and "rsb ended at t = 0.53 s" in caption[0] and "smc" not in caption[0]


def test_html_does_not_compare_a_shortened_horizon(tmp_path):
    rows = _rows(rsb=dict(flown_s=20.0, horizon_s=20.0, ended=""),
                 smc=dict(flown_s=20.0, horizon_s=20.0, ended=""))
    page = _render(tmp_path, rows, thesis=64.0)
    for i in (0, 1):
        assert _num_classes(page.rows[i]) == {"num"}
        assert ["note", "over 20 s of the thesis's 64 s"] in page.rows[i]["spans"]
    for i in (2, 3):  # the thesis's own rows are never marked
        assert "data-compared" not in page.rows[i]["attrs"]


def test_html_rows_without_the_new_keys(tmp_path):
    # today's rows: no flown_s / horizon_s / ended. Alone they are treated as not ended ...
    page = _render(tmp_path, _rows(), thesis=64.0, horizon=64.0)
    assert all(_num_classes(page.rows[i]) - {"num"} for i in (0, 1))
    # ... and the study's summary rows, when given, say which flight ended
    summary = [dict(controller="rsb", outcome="bound violated", flown_s=0.52),
               dict(controller="smc", outcome="bound violated", flown_s=64.0)]
    ended = ended_from_summary(summary, 64.0)
    assert ended == {"rsb": "ended at t = 0.52 s (bound violated)"}
    page = _render(tmp_path, _rows(), thesis=64.0, horizon=64.0, ended=ended)
    assert _num_classes(page.rows[0]) == {"num"} and _num_classes(page.rows[1]) - {"num"}
    # a quick run's horizon without the keys: nothing compared
    page = _render(tmp_path, _rows(), thesis=64.0, horizon=20.0)
    assert all(_num_classes(page.rows[i]) == {"num"} for i in (0, 1))


def test_not_compared_prefers_the_rows_own_keys():
    row = dict(source="ours", controller="rsb", flown_s=64.0, horizon_s=64.0, ended="")
    assert not_compared(row, horizon=20.0, thesis=64.0, ended={"rsb": "ended at t = 1 s"}) == ""
    row = dict(source="ours", controller="rsb", flown_s=3.0, horizon_s=64.0)
    assert not_compared(row, thesis=64.0) == "ended at t = 3.00 s"
    assert not_compared(dict(controller="x", horizon_s=80.0), thesis=64.0) == \
        "over 80 s; the thesis flew 64 s"


# --- the footnote: the BLF law without its robust term ------------------------------------------
def _with_moment(flight, moment):
    flight.result.u = np.tile([10.0, moment, 0.0, 0.0], (flight.result.n, 1))
    return flight


def _footnote(flights):
    (v,) = [v for v in C.mission_claims(_report("pipe", 64.0, flights, PIPE_PLANS))
            if "without the robust term" in v.claim]
    return v


def test_footnote_holds_where_the_nominal_law_leaves_a_bound_while_the_robust_one_flies_on():
    v = _footnote([_with_moment(_flight("rsb", 64.0), 0.5),
                   _with_moment(_flight("blf-nominal", 3.0, "bound violated", 3.0), 2.0)])
    assert v.status == C.HOLDS and "bound violated" in v.evidence


def test_footnote_is_not_tested_when_both_laws_stop_at_once():
    v = _footnote([_with_moment(_flight("rsb", 0.08, "bound violated", 0.08), 0.5),
                   _with_moment(_flight("blf-nominal", 0.08, "bound violated", 0.08), 2.0)])
    assert v.status == C.UNTESTED and "cannot isolate" in v.evidence


def test_footnote_does_not_hold_where_the_nominal_law_flies_inside_with_less_effort():
    v = _footnote([_with_moment(_flight("rsb", 64.0, ratios=(0.6,) * 6), 0.6),
                   _with_moment(_flight("blf-nominal", 64.0, ratios=(0.4,) * 6), 0.3)])
    assert v.status == C.FAILS and "0.400" in v.evidence


def test_footnote_is_partly_when_the_nominal_law_nears_its_bounds_but_needs_less_moment():
    v = _footnote([_with_moment(_flight("rsb", 64.0, ratios=(0.45,) * 6), 0.6),
                   _with_moment(_flight("blf-nominal", 64.0, ratios=(0.7,) * 6), 0.3)])
    assert v.status == C.PARTLY
