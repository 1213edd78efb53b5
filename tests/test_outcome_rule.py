"""The one outcome rule (``sim/result.py``): what ends a flight, what loses the vehicle, which
span a run flew -- one real short flight per :class:`OutcomeKind`, and the rule on the outcome
strings of campaign rows.

Most flights are of the scalar plant ``x' = x² + u`` of ``test_engine.py`` (cheap to compile and
fly); the contact and the crash are free falls of the pelican with its rotors stopped (as in
``test_crash.py``).
"""

import numpy as np
import pytest
from numba import njit
from test_engine import _Scalar, _ZeroRef  # the scalar plant x' = x² + u and its zero reference

from blfquad import layout as L
from blfquad.controllers.base import Controller
from blfquad.controllers.open_loop import ConstantWrench
from blfquad.references.quadrotor import HoverReference
from blfquad.scenarios.world import Ground, World
from blfquad.sim.result import ERROR_OUTCOME, OutcomeKind
from blfquad.sim.simulate import simulate


@njit(cache=True)
def _zero_ctrl(t, y, r, cp, mem, u, e):
    u[0] = 0.0 if t < cp[0] else np.nan  # a non-finite command from t = cp[0] on
    e[0] = y[0] - r[0]


class _Zero(Controller):
    name, plant_kind, command_level, n_command, n_error = "zero", "scalar", "joint_torque", 1, 1
    step_fn = property(lambda self: _zero_ctrl)

    def __init__(self, nan_from=np.inf, stop=False):
        super().__init__()
        self.nan_from, self.stop_on_violation = float(nan_from), bool(stop)

    def params(self):
        return np.array([self.nan_from])


def _scalar(x0, duration, bounds=(-1.0, 1.0), **ctrl):
    return simulate(_Scalar(), _Zero(**ctrl), _ZeroRef(), np.array([x0]), duration,
                    physics_rate=100, bounds=bounds)


def _fall(pelican, ground, duration, **kw):
    x0 = pelican.hover_state((0.0, 0.0, 2.0))
    x0[L.QX_ROTOR] = 0.0  # rotors stopped: a free fall
    return simulate(pelican, ConstantWrench(), HoverReference((0, 0, 2.0)), x0, duration,
                    world=World((ground,)), **kw)


#: kind -> (ends_flight, loses_vehicle, fails_numerically)
RULE = {
    OutcomeKind.COMPLETED: (False, False, False),
    OutcomeKind.BOUND_VIOLATED: (False, False, False),
    OutcomeKind.DIVERGED: (True, True, True),
    OutcomeKind.INFEASIBLE_START: (True, False, False),
    OutcomeKind.COMMAND_NOT_FINITE: (True, True, True),
    OutcomeKind.COLLIDED: (False, False, False),
    OutcomeKind.CRASHED: (True, True, False),
}


def test_the_table_covers_every_kind():
    assert set(RULE) == set(OutcomeKind)


@pytest.mark.parametrize("kind", list(OutcomeKind), ids=lambda k: k.value)
def test_the_rule_of_each_kind_and_of_its_campaign_string(kind):
    ends, loses, fails = RULE[kind]
    assert (kind.ends_flight, kind.loses_vehicle, kind.fails_numerically) == (ends, loses, fails)
    row = OutcomeKind.of(kind.value)  # a campaign row's outcome string asks the same rule
    assert (row.ends_flight, row.loses_vehicle, row.fails_numerically) == (ends, loses, fails)


def test_a_campaign_error_ends_and_fails_but_does_not_lose_the_vehicle():
    row = OutcomeKind.of(ERROR_OUTCOME)
    assert (row.ends_flight, row.loses_vehicle, row.fails_numerically) == (True, False, True)
    with pytest.raises(ValueError):
        OutcomeKind.of("no such outcome")


def _flights(pelican):
    """kind -> (result, ended, lost) of real short flights (some kinds twice)."""
    yield OutcomeKind.COMPLETED, _scalar(0.0, 1.0), False, False
    # x(t) = 0.5 / (1 - 0.5 t) reaches the bound 1 at t = 1 s; monitored only, it flies on
    yield OutcomeKind.BOUND_VIOLATED, _scalar(0.5, 1.5), False, False
    yield OutcomeKind.BOUND_VIOLATED, _scalar(0.5, 1.5, stop=True), True, False
    yield OutcomeKind.DIVERGED, _scalar(1.0, 2.0, bounds=(-np.inf, np.inf)), True, True
    yield OutcomeKind.INFEASIBLE_START, _scalar(2.0, 1.0), True, False
    yield OutcomeKind.COMMAND_NOT_FINITE, _scalar(0.0, 1.0, nan_from=0.5), True, True
    soft = Ground(1.0, ends_flight=False)
    yield OutcomeKind.COLLIDED, _fall(pelican, soft, 1.0), False, False
    yield OutcomeKind.COLLIDED, _fall(pelican, soft, 1.0, stop_on_collision=True), True, True
    yield OutcomeKind.CRASHED, _fall(pelican, Ground(1.0), 1.0), True, True


def test_real_flights_of_every_kind_end_and_lose_by_the_rule(pelican):
    seen = set()
    for kind, res, ended, lost in _flights(pelican):
        seen.add(kind)
        what = f"{kind.value}: {res.outcome.message}"
        assert res.outcome.kind is kind, what
        assert (res.ended, res.lost) == (ended, lost), what
        if kind.ends_flight:
            assert res.ended, what  # these kinds always stop the engine (here, before the end)
        if ended:  # flown up to where the engine stopped it, nothing recorded after
            assert res.flown_span() == pytest.approx(res.outcome.time), what
            assert res.flown_span() < res.horizon and (res.n == 0 or res.t[-1] <= res.stopped_at)
        else:
            assert res.stopped_at is None and res.flown_span() == res.horizon, what
            assert res.flown_span(0.5) == 0.5  # the caller's horizon where it gives one
    assert seen == set(OutcomeKind)
