"""Geometric tracking controller on SE(3) (Lee, Leok & McClamroch 2010), as RotorS flies it.

The standard baseline of the field, following RotorS's ``lee_position_controller``::

    F = −k_x ∘ e_p − k_v ∘ e_v + m̄ g e3 + m̄ a_d          (world)
    T = F · R e3,   R_d = desired_attitude(F, ψ_d)
    e_R = ½ (R_dᵀR − RᵀR_d)^∨,   e_Ω = ω − RᵀR_d (0, 0, ψ̇_d)
    M = −k_R ∘ e_R − k_Ω ∘ e_Ω + ω × J̄ ω

RotorS scales its attitude gains by J⁻¹ and multiplies by J in the mixer, which for a diagonal
inertia is the elementwise moment law above.  We add Lee et al.'s gyroscopic feed-forward
``ω × J̄ω`` (RotorS writes ``ω × ω``, which is zero); the ``J(ω̂ RᵀR_dΩ_d − RᵀR_dΩ̇_d)`` term is
omitted as in RotorS.  Default gains: RotorS ``rotors_gazebo/resource/lee_controller_pelican.yaml``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numba import carray, njit

from .. import layout as L
from ..models.quadrotor import GRAVITY, QuadrotorConfig, load_vehicle
from ..rotations import quat_to_rot
from ..sim.scratch import stack_f64
from .attitude import attitude_error, desired_attitude
from .base import Controller, MissionLike, nominal_values, three_numbers

#: parameter vector ``cp`` of :func:`geometric_step`
GEOMETRIC_PARAMS = L.Layout("geometric.params", "parameters of geometric_step (SE(3) baseline)", [
    L.Field("k_x", 3, "N/m", "position gain"),
    L.Field("k_v", 3, "N s/m", "velocity gain"),
    L.Field("k_R", 3, "N m/rad", "attitude gain"),
    L.Field("k_w", 3, "N m s/rad", "body-rate gain"),
    L.Field("mass", (), "kg", "nominal mass m̄"),
    L.Field("inertia", (3, 3), "kg m^2", "nominal inertia J̄, row-major"),
    L.Field("gravity", (), "m/s^2", "gravity the law assumes"),
])
_KX, _KV = GEOMETRIC_PARAMS.offsets("k_x", "k_v")
_KR, _KW = GEOMETRIC_PARAMS.offsets("k_R", "k_w")
_M, _J, _G = GEOMETRIC_PARAMS.offsets("mass", "inertia", "gravity")
_NP = GEOMETRIC_PARAMS.n


@njit(cache=True)
def geometric_step(t, y, r, cp, mem, u, e):
    R = carray(stack_f64(9), (3, 3))
    Rd = carray(stack_f64(9), (3, 3))
    quat_to_rot(y[L.QX_Q0:L.QX_Q0 + 4], R)
    m = cp[_M]
    f = carray(stack_f64(3), (3,))
    for i in range(3):
        ep = y[i] - r[i]
        ev = y[L.QX_V0 + i] - r[L.QR_V0 + i]
        e[i] = ep
        f[i] = -cp[_KX + i] * ep - cp[_KV + i] * ev + m * r[L.QR_A0 + i]
    f[2] += m * cp[_G]
    desired_attitude(f[0], f[1], f[2], r[L.QR_YAW], Rd)
    u[L.QU_THRUST] = f[0] * R[0, 2] + f[1] * R[1, 2] + f[2] * R[2, 2]
    eR = carray(stack_f64(3), (3,))
    attitude_error(Rd, R, eR)
    # RᵀR_d (0, 0, ψ̇_d) = ψ̇_d Rᵀ (R_d e3)
    yr = r[L.QR_YAW_RATE]
    w = y[L.QX_W0:L.QX_W0 + 3]
    Jw = carray(stack_f64(3), (3,))
    for i in range(3):
        Jw[i] = cp[_J + 3 * i] * w[0] + cp[_J + 3 * i + 1] * w[1] + cp[_J + 3 * i + 2] * w[2]
    for i in range(3):
        wd = yr * (R[0, i] * Rd[0, 2] + R[1, i] * Rd[1, 2] + R[2, i] * Rd[2, 2])
        e[L.QE_ATT0 + i] = eR[i]
        u[L.QU_M0 + i] = -cp[_KR + i] * eR[i] - cp[_KW + i] * (w[i] - wd)
    u[L.QU_M0] += w[1] * Jw[2] - w[2] * Jw[1]
    u[L.QU_M0 + 1] += w[2] * Jw[0] - w[0] * Jw[2]
    u[L.QU_M0 + 2] += w[0] * Jw[1] - w[1] * Jw[0]


def mission_nominal(mission: MissionLike, gains: dict) -> QuadrotorConfig:
    """The nominal vehicle a model-based controller flies on ``mission``: the mission's vehicle
    (its rotor limits) with the mission's nominal mass and inertia, or the controller's own
    ``mass`` / ``inertia`` gains, which this takes out of ``gains``."""
    nominal = load_vehicle(mission.spec.vehicle)
    return dataclasses.replace(nominal, mass=float(gains.pop("mass", mission.nominal.mass)),
                               inertia=tuple(gains.pop("inertia", mission.nominal.inertia)))


class GeometricController(Controller):
    """SE(3) geometric tracking controller (see module docstring).

    Parameters
    ----------
    nominal : QuadrotorConfig or str, default "pelican"
        The vehicle model the controller believes in (mass, inertia); payloads are unknown to it.
    position_gain, velocity_gain : array_like of 3
        ``k_x`` (N/m), ``k_v`` (N·s/m).  Default RotorS Pelican: 4, 2.7.
    attitude_gain, rate_gain : array_like of 3
        ``k_R`` (N·m/rad), ``k_Ω`` (N·m·s/rad).  Default RotorS Pelican: (1, 1, 0.035),
        (0.22, 0.22, 0.01).

    Examples
    --------
    >>> from blfquad.models.quadrotor import QuadrotorPlant
    >>> ctrl = GeometricController()
    >>> plant = QuadrotorPlant()
    >>> y = plant.hover_state((0, 0, 1))[:13]
    >>> r = np.zeros(18); r[2] = 1.0
    >>> cmd = ctrl.update(0.0, y, r)
    >>> round(float(cmd.values[0]), 4)  # thrust = m̄ g at hover
    10.3496
    """

    name = "geometric"
    plant_kind = "quadrotor"
    command_level = "wrench"
    n_command = L.QU_N
    n_error = L.QE_N
    error_names = L.QE_NAMES

    def __init__(self, nominal: QuadrotorConfig | str = "pelican",
                 position_gain=(4.0, 4.0, 4.0), velocity_gain=(2.7, 2.7, 2.7),
                 attitude_gain=(1.0, 1.0, 0.035), rate_gain=(0.22, 0.22, 0.01)):
        super().__init__()
        self.nominal = load_vehicle(nominal) if isinstance(nominal, str) else nominal
        self.gains = {}
        for name, v in dict(position_gain=position_gain, velocity_gain=velocity_gain,
                            attitude_gain=attitude_gain, rate_gain=rate_gain).items():
            self.gains[name] = three_numbers(v, f"GeometricController.{name}")

    @classmethod
    def for_mission(cls, mission: MissionLike, gains) -> GeometricController:
        """On the mission's nominal model (:func:`mission_nominal`), with ``gains``."""
        gains = dict(gains)
        return cls(nominal=mission_nominal(mission, gains), **gains)

    def nominal_model(self) -> dict:
        return nominal_values(self.nominal.mass, self.nominal.inertia)

    def params(self) -> np.ndarray:
        cp = np.zeros(_NP)
        cp[_KX:_KX + 3] = self.gains["position_gain"]
        cp[_KV:_KV + 3] = self.gains["velocity_gain"]
        cp[_KR:_KR + 3] = self.gains["attitude_gain"]
        cp[_KW:_KW + 3] = self.gains["rate_gain"]
        cp[_M] = self.nominal.total_mass()
        cp[_J:_J + 9] = np.diag(self.nominal.inertia).ravel()
        cp[_G] = GRAVITY
        return cp

    @property
    def step_fn(self):
        return geometric_step
