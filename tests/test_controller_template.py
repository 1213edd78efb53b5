"""The guide's template controller (docs/controllers.md), registered for the test and flown
through :mod:`blfquad.studies` on a short mission: adding a controller is one module and one
registry line.  The guide shows this code verbatim (checked below).
"""

import inspect
import re
from pathlib import Path

import numpy as np
import pytest
from numba import njit

from blfquad import layout as L
from blfquad.config import ConfigError
from blfquad.controllers import registry
from blfquad.controllers.base import Controller, nominal_values

GUIDE = Path(__file__).resolve().parents[1] / "docs" / "controllers.md"

# --- the template (docs/controllers.md shows this block) -------------------------------------
_Z = L.QX_POS.start + 2    # altitude, in y and in r
_VZ = L.QX_VEL.start + 2   # vertical speed, in y and in r
_AZ = L.QR_ACC.start + 2   # vertical acceleration of the reference
_QV = L.QX_QUAT.start + 1  # vector part (x, y, z) of the attitude quaternion (w, x, y, z)
_W = L.QX_OMEGA.start      # body rates


@njit(cache=True)
def altitude_pd_step(t, y, r, cp, mem, u, e):
    """Altitude PD on the nominal mass; level attitude by a PD on the quaternion, scaled by
    the nominal inertia.  ``cp = (m̄, J̄x, J̄y, J̄z, kp, kd, k_att, k_rate, g)``."""
    m, kp, kd, k_att, k_rate, g = cp[0], cp[4], cp[5], cp[6], cp[7], cp[8]
    u[L.QU_THRUST] = m * (g + r[_AZ] + kp * (r[_Z] - y[_Z]) + kd * (r[_VZ] - y[_VZ]))
    for i in range(3):
        u[1 + i] = -cp[1 + i] * (k_att * y[_QV + i] + k_rate * y[_W + i])  # N m
        e[i] = y[i] - r[i]                # position error, m (the mission's bounds refer to it)
        e[3 + i] = 2.0 * y[_QV + i]       # small-angle attitude error, rad


class AltitudePD(Controller):
    """A template: altitude PD, level attitude, on the mission's nominal model."""

    name, plant_kind, command_level = "altitude-pd", "quadrotor", "wrench"
    n_command, n_error, error_names = L.QU_N, L.QE_N, L.QE_NAMES

    def __init__(self, mass=1.0, inertia=(0.03, 0.03, 0.05), kp=4.0, kd=3.0, k_att=72.0,
                 k_rate=8.4):
        super().__init__()
        if not mass > 0:
            raise ValueError(f"AltitudePD.mass must be > 0 kg, got {mass!r}")
        self.mass, self.inertia = float(mass), tuple(float(j) for j in inertia)
        self.gains = dict(kp=kp, kd=kd, k_att=k_att, k_rate=k_rate)

    @classmethod
    def for_mission(cls, mission, gains):
        """The mission's nominal mass and inertia, unless ``[gains.altitude-pd]`` sets them."""
        return cls(**{"mass": mission.nominal.mass, "inertia": mission.nominal.inertia,
                      **gains})

    def nominal_model(self):
        return nominal_values(self.mass, self.inertia)

    @property
    def step_fn(self):
        return altitude_pd_step

    def params(self):
        g = self.gains
        return np.array([self.mass, *self.inertia, g["kp"], g["kd"], g["k_att"], g["k_rate"],
                         9.81])
# --- end of the template ---------------------------------------------------------------------


@pytest.fixture
def registered(monkeypatch):
    """The template's registry line, for this test only (monkeypatch takes it out again)."""
    monkeypatch.setitem(registry.QUADROTOR_CONTROLLERS, "altitude-pd", AltitudePD)


def test_the_template_flies_a_short_mission_through_studies(registered):
    from blfquad.sim.result import OutcomeKind
    from blfquad.studies import build_controller, fly_mission, load_mission

    mission = load_mission("pipe", {"duration": 2.0})
    ctrl = build_controller(mission, "altitude-pd")
    assert isinstance(ctrl, AltitudePD) and ctrl.mass == pytest.approx(mission.nominal.mass)
    report = fly_mission(mission, ["altitude-pd"], workers=1)
    (flight,) = report.flights
    res = flight.result
    assert res.outcome.kind is not OutcomeKind.CRASHED, res.outcome
    assert not res.ended and flight.flown_s == pytest.approx(2.0)
    assert flight.nominal == nominal_values(mission.nominal.mass, mission.nominal.inertia)
    assert np.all(np.isfinite(res.u)) and res.u.shape == (res.n, L.QU_N)
    # a bad gain in the mission's table is refused when the mission loads, as any controller's
    with pytest.raises(ConfigError, match="gains.altitude-pd"):
        load_mission("pipe", {"duration": 2.0, "gains": {"altitude-pd": {"mass": -1.0}}})


def test_the_registration_is_gone_after_the_test():
    assert "altitude-pd" not in registry.QUADROTOR_CONTROLLERS


def test_the_guide_shows_the_template_verbatim():
    src = Path(__file__).read_text(encoding="utf-8")
    block = src.split("# --- the template (docs/controllers.md shows this block) ")[1]
    block = block.split("\n", 1)[1].split("# --- end of the template")[0].strip()
    guide = GUIDE.read_text(encoding="utf-8")
    code = "\n".join(re.findall(r"```python\n(.*?)```", guide, re.S))
    assert block in code, "docs/controllers.md must show the template of this test verbatim"
    assert inspect.getsource(AltitudePD).strip() in code
