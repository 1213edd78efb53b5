"""The pre-flight check's start transient, loop-gain margin and confusion matrix (issue #23)."""

from __future__ import annotations

import numpy as np
import pytest

from blfquad import layout as L
from blfquad.analysis.feasibility import (
    LOOP_MARGIN_FLAG,
    RotorLimits,
    check_feasibility,
    moment_authority,
    start_demand,
)
from blfquad.analysis.loop import loop_margin
from blfquad.campaigns.preflight import confusion, reason_kind
from blfquad.models.rotors import allocate, pack_allocation
from blfquad.scenarios.mission import start_state
from blfquad.studies import build_controller
from blfquad.studies.readings import load_reading


@pytest.fixture(scope="module")
def thesis_pipe():
    """The pipe mission in the thesis reading, without and with its packaged [engage]."""
    bare, _ = load_reading("pipe", "thesis", {"engage": {"time": 0.0}})
    engaged, _ = load_reading("pipe", "thesis")
    assert bare.engage is None and engaged.engage is not None
    return bare, engaged


def _offset_start(mission):
    """The mission's start moved 0.1 m in x and y and turned 0.1 rad in yaw (inside the bounds
    0.3 m and 0.25 rad of the pipe mission, as the old campaign sampled them)."""
    p, yaw, _, _ = mission.start_pose()
    return start_state(mission.plant, p + np.array([0.1, 0.1, 0.0]), yaw + 0.1)


def test_a_start_the_law_cannot_take_at_once_is_flagged_without_engage_only(thesis_pipe):
    bare, engaged = thesis_pipe
    x0 = _offset_start(bare)
    ctrl = build_controller(bare, "rsb")
    st = start_demand(bare, ctrl, x0)
    assert not st.engaged and st.ratio > 1.0 and not st.ok
    # ... and the mission's engage makes the same start a hover at the measured state
    law = build_controller(engaged, "rsb")
    st2 = start_demand(engaged, law, x0)
    assert st2.engaged and st2.ok
    assert max(st2.moment_ratios) < 1e-6  # no error at engage: no moment demanded
    # the law's own hover: its nominal mass times g (the start is at rest)
    assert st2.thrust == pytest.approx(law.gains.mass * 9.81, rel=1e-6)


def test_moment_authority_is_the_largest_moment_the_allocation_delivers(thesis_pipe):
    veh = thesis_pipe[0].vehicle
    lim = RotorLimits.of(veh)
    T = 0.6 * lim.max_thrust()
    for allocation in ("clip", "attitude-priority"):
        ap = pack_allocation(veh, allocation)
        rng, auth, _ = moment_authority(lim, [T, 1.0, -1.0, 1.0], allocation)
        assert rng[1] == pytest.approx(lim.max_thrust())
        for j in range(3):
            for scale, exact in ((0.999, True), (1.01, False)):
                u = np.zeros(4)
                u[0] = T
                u[1 + j] = (1.0 if j != 1 else -1.0) * auth[j] * scale
                w, sat = np.empty(4), np.zeros(L.SAT_N)
                allocate(u, ap, w, sat)
                delivered = lim.A @ w ** 2
                # below the authority the moment is delivered, above it it is not
                assert np.isclose(delivered[1 + j], u[1 + j], rtol=1e-6) == exact, \
                    (allocation, j, scale)


def test_a_loop_far_beyond_the_model_boundary_is_flagged(thesis_pipe):
    _, mission = thesis_pipe
    tight = build_controller(mission, "rsb", {"eps_p": 0.005})
    lm = loop_margin(mission, tight)
    assert lm is not None and lm.margin < 0.5 < LOOP_MARGIN_FLAG
    rep = check_feasibility(mission, tight, rate=0.25, fractions=False)
    assert not rep.achievable and any(reason_kind(r) == "loop gain" for r in rep.flags())
    wide = build_controller(mission, "rsb", {"eps_p": 50.0})
    assert loop_margin(mission, wide).margin > LOOP_MARGIN_FLAG


def test_the_confusion_matrix_of_hand_made_rows():
    pre = [dict(run=0, controller="a", flagged=True, reasons=["start transient (Mz 2.00x)"]),
           dict(run=1, controller="a", flagged=True, reasons=["loop gain (G*/G 0.50 < 1.16)",
                                                              "start transient (Mx 1.5x)"]),
           dict(run=2, controller="a", flagged=False, reasons=[]),
           dict(run=3, controller="a", flagged=False, reasons=[]),
           dict(run=4, controller="a", flagged=True, reasons=["thrust at phase 0-1 s, 2 kg"]),
           dict(run=5, controller="a", flagged=False, reasons=[]),
           dict(run=0, controller="b", flagged=False, reasons=[]),
           dict(run=9, controller="a", flagged=True, reasons=["start transient"])]  # not flown
    ok = dict(bound_violated=False, collided=False, crashed=False, failed=False)
    flights = [dict(ok, run=0, controller="a", bound_violated=True),
               dict(ok, run=1, controller="a", crashed=True),
               dict(ok, run=2, controller="a", collided=True),
               dict(ok, run=3, controller="a"),
               dict(ok, run=4, controller="a"),
               dict(ok, run=5, controller="a", failed=True, infeasible_start=True),  # left out
               dict(ok, run=0, controller="b", bound_violated=True)]
    a, b = confusion(pre, flights)
    assert (a.controller, a.flagged_failed, a.flagged_flew, a.passed_failed, a.passed_flew) == \
        ("a", 2, 1, 1, 1)
    assert a.reasons_failed == {"start transient": 2, "loop gain": 1}
    assert a.reasons_flew == {"thrust": 1}
    assert a.missed == (2,) and a.false_alarms == (4,)
    assert a.sensitivity == pytest.approx(2 / 3) and a.false_alarm_rate == pytest.approx(0.5)
    assert (b.flagged_failed, b.flagged_flew, b.passed_failed, b.passed_flew) == (0, 0, 1, 0)


def test_confusion_refuses_results_of_another_campaign():
    pre = [dict(run=0, controller="a", seed=1, flagged=False, reasons=[])]
    ok = dict(bound_violated=False, collided=False, crashed=False, failed=False)
    with pytest.raises(ValueError, match="seed"):
        confusion(pre, [dict(ok, run=0, controller="a", seed=2)])
    with pytest.raises(ValueError, match="no run"):
        confusion(pre, [dict(ok, run=7, controller="a")])
    with pytest.raises(ValueError, match="lacks"):
        confusion(pre, [dict(run=0, controller="a")])
