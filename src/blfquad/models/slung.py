"""A quadrotor carrying a point-mass payload on a massless cable: hybrid taut / slack dynamics.

The vehicle is :mod:`blfquad.models.quadrotor`'s rigid body, unchanged; a point mass ``m_L`` hangs
from the body point ``r_a`` (body axes, from the state's point O) on a massless, inextensible
cable of length ``L``.  The formulation is the one of Sreenath, Michael & Kumar (2013), "Geometric
control and differential flatness of a quadrotor UAV with a cable-suspended load" (IEEE CDC):
a unilateral distance constraint with its tension as a Lagrange multiplier, extended to an
attach point off the centre of mass, and with the pick-up phases of Cruz & Fierro (2017),
"Cable-suspended load lifting by a quadrotor UAV: hybrid model, trajectory generation, and
control" (Autonomous Robots 41): load on the ground with the cable slack, cable taut with the
load still on the ground, load in the air.

Notation (world frame ENU, SI): ``R`` the body -> world rotation, ``c`` the composite COM from O
(body), ``ρ = r_a - c`` the attach point from the COM, ``A = p_O + R r_a`` the attach point,
``d = x_L - A`` the cable (|d| = L when taut), ``n = d / |d|`` the unit vector from the vehicle
to the load, ``n_b = Rᵀ n``.

Taut
    The vehicle's accelerations without the cable (``a_O0``, ``ω̇0``) come from
    :func:`~blfquad.models.quadrotor.quadrotor_deriv`; the tension ``T n`` on the vehicle at the
    attach point adds ``T n / m`` to its COM's acceleration and ``T J⁻¹ (ρ × n_b)`` to ``ω̇``
    (``J`` about the COM); the load feels ``-T n``.  Both are linear in ``T``, and the
    constraint's second derivative ``n · d̈ = -|ḋ|² / |d|`` gives::

        T = (|ḋ|²/|d| + n · (a_L0 - a_A0)) / (1/m_L + 1/m + (ρ × n_b)ᵀ J⁻¹ (ρ × n_b))

    with ``a_A0 = a_O0 + R(ω̇0 × r_a + ω × (ω × r_a))`` the attach point's and
    ``a_L0 = -g e_z + F_drag / m_L`` the load's acceleration without the cable.  A cable cannot
    push: the derivative applies ``max(T, 0)``.
Slack
    The load flies freely under gravity (and an optional quadratic drag on its airspeed,
    ``-k |v_L - wind| (v_L - wind)``, off by default).
Switching (in :func:`slung_post_step`, after every physics step)
    taut -> slack when the tension of the state just reached is negative (so within one step of
    its zero crossing); slack -> taut when ``|d|`` reaches ``L`` with the load moving away
    (``n · ḋ > 0``): the load is put back on the sphere and a perfectly inelastic impulse
    ``P = (n · ḋ) / (1/m_L + 1/m + (ρ × n_b)ᵀ J⁻¹ (ρ × n_b))`` along the cable cancels the
    separating speed (it changes the vehicle's velocity and its angular velocity, by
    ``P J⁻¹ (ρ × n_b)``).  While taut, the step's drift off the sphere is projected away
    (position of the load, and the radial speed by the same impulse formula).
Ground
    A load at or below ``ground_height`` moving down stops there (an inelastic landing that sets
    the cable slack) and rests, velocity zero, held in place by friction.  With the cable taut on
    a resting load (Cruz & Fierro's "pull" phase) the load is fixed: the tension is the one above
    with ``1/m_L = 0``, the re-tension impulse too (the ground takes the jerk), and the load lifts
    off when the tension's vertical component ``-T n_z`` exceeds its weight ``m_L g``.
Detached (``cable_attached`` 0: before a pick-up, after a release)
    No cable: the load falls ballistically and rests where it lands.

The switch test of :func:`slung_post_step` evaluates the tension at the rotors' present speeds
(it has no command): exact unless the vehicle has rotor inertia (the rotors' spin-up reaction, a
yaw torque, is the only term of the derivative that depends on the command).

The state is :data:`blfquad.layout.QUAD_STATE` (unchanged, first: sensors, controllers, worlds
and results read those 17 entries) followed by the load's position, velocity and two phase flags
whose derivative is zero (:data:`SLUNG_STATE`).  The parameter vector is
:data:`blfquad.layout.QUAD_PARAMS` followed by the cable's fields (:data:`SLUNG_PARAMS`); mission
events replace the first entries of the vector, so pick-up and release are parameter changes
(``cable_attached``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .. import layout as L
from ..rotations import quat_to_rot_np, quat_to_rot_scalars
from .quadrotor import (
    QuadrotorConfig,
    QuadrotorPlant,
    load_vehicle,
    pack_quadrotor,
    quadrotor_deriv,
    quadrotor_post_step,
)

# --- the packed vectors -------------------------------------------------------------------
#: the plant state (declared in :mod:`blfquad.layout`: results name its columns)
SLUNG_STATE = L.SLUNG_STATE
#: the cable's own parameters, after every fixed field of the quadrotor's
CABLE_FIELDS = (
    L.Field("cable_length", (), "m", "cable length L (massless, inextensible)"),
    L.Field("load_mass", (), "kg", "payload mass m_L (a point mass)"),
    L.Field("attach", 3, "m", "attach point r_a from O, body axes"),
    L.Field("cable_attached", (), "flag", "1 the payload hangs on the cable, 0 detached"),
    L.Field("ground_height", (), "m", "height the payload rests at on the ground, world z"),
    L.Field("load_drag", (), "N/(m/s)^2", "payload drag k: force -k |v_air| v_air (0: off)"),
)
SLUNG_PARAMS = L.Layout("slung.params",
                        "cable-suspended payload plant parameters: the quadrotor's, then the "
                        "cable's", [*(f for f in L.QUAD_PARAMS.fields if not f.rest),
                                    *CABLE_FIELDS])
SX_N = L.SX_N
SP_N = SLUNG_PARAMS.n
SX_LOAD_POS = SLUNG_STATE.slice("load_pos")
SX_LOAD_VEL = SLUNG_STATE.slice("load_vel")
SX_TAUT = SLUNG_STATE.offset("cable_taut")
SX_GROUNDED = SLUNG_STATE.offset("load_grounded")
#: where the quadrotor's fixed fields end in the parameter vector (the cable's start there)
SP_CABLE0 = SLUNG_PARAMS.offset("cable_length")

_LP, _LV = SLUNG_STATE.offsets("load_pos", "load_vel")
_TAUT, _GND = SX_TAUT, SX_GROUNDED
_CL, _ML, _RA, _ATT, _ZG, _KD = SLUNG_PARAMS.offsets(
    "cable_length", "load_mass", "attach", "cable_attached", "ground_height", "load_drag")
_P, _V, _Q, _W, _RO = L.QX_P0, L.QX_V0, L.QX_Q0, L.QX_W0, L.QX_ROTOR0
_NQ = L.QX_N


# --- configuration --------------------------------------------------------------------------
@dataclass(frozen=True)
class Cable:
    """A point-mass payload on a massless cable.

    Parameters
    ----------
    length : float
        Cable length ``L``, m, > 0.
    mass : float
        Payload mass ``m_L``, kg, > 0.
    attach : tuple of 3 float, default (0, 0, 0)
        Attach point ``r_a`` from O, body axes, m.
    attached : bool, default True
        Whether the payload hangs on the cable (False: before a pick-up or after a release).
    ground_height : float, default 0
        World height (m) the payload rests at when it is on the ground.
    drag : float, default 0
        Payload drag coefficient ``k`` (N/(m/s)²; the force is ``-k |v_air| v_air``); 0: none.
    name : str, default "load"
        Label for tables and events.
    """

    length: float
    mass: float
    attach: tuple[float, float, float] = (0.0, 0.0, 0.0)
    attached: bool = True
    ground_height: float = 0.0
    drag: float = 0.0
    name: str = "load"

    def __post_init__(self):
        for field, value, low in (("length", self.length, 0.0), ("mass", self.mass, 0.0)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > low):
                raise ValueError(f"Cable.{field} must be a finite number > 0, got {value!r}")
        a = np.asarray(self.attach, float)
        if a.shape != (3,) or not np.all(np.isfinite(a)):
            raise ValueError(f"Cable.attach must be 3 finite numbers (m, body axes), got "
                             f"{self.attach!r}")
        object.__setattr__(self, "attach", (float(a[0]), float(a[1]), float(a[2])))
        if not math.isfinite(self.ground_height):
            raise ValueError(f"Cable.ground_height must be finite (m), got {self.ground_height!r}")
        if not (math.isfinite(self.drag) and self.drag >= 0.0):
            raise ValueError(f"Cable.drag must be >= 0 N/(m/s)^2, got {self.drag!r}")


@dataclass(frozen=True)
class SlungConfig(QuadrotorConfig):
    """A :class:`~blfquad.models.quadrotor.QuadrotorConfig` with a cable payload.

    Every ``with_*`` copy of the quadrotor's (rigid payloads, wind, faults, pushes) keeps the
    cable; :meth:`with_cable_attached` is what pick-up and release events apply.
    """

    cable: Cable | None = None

    def __post_init__(self):
        super().__post_init__()
        if not isinstance(self.cable, Cable):
            raise ValueError(f"SlungConfig.cable must be a Cable, got {self.cable!r}")

    @classmethod
    def of(cls, config: QuadrotorConfig, cable: Cable) -> SlungConfig:
        """The quadrotor ``config`` with ``cable``."""
        values = {f.name: getattr(config, f.name) for f in dataclasses.fields(QuadrotorConfig)}
        return cls(**values, cable=cable)

    def with_cable_attached(self, attached: bool) -> SlungConfig:
        """A copy whose payload is hooked on (True) or released (False)."""
        assert self.cable is not None
        return dataclasses.replace(self, cable=dataclasses.replace(self.cable,
                                                                   attached=bool(attached)))


def pack_slung(cfg: SlungConfig) -> np.ndarray:
    """Parameter vector (layout :data:`SLUNG_PARAMS`) of a configuration."""
    if not isinstance(cfg, SlungConfig) or cfg.cable is None:
        raise TypeError(f"pack_slung needs a SlungConfig, got {type(cfg).__name__}")
    pp = np.zeros(SP_N)
    pp[:SP_CABLE0] = pack_quadrotor(cfg)[:SP_CABLE0]
    cab = cfg.cable
    pp[_CL] = cab.length
    pp[_ML] = cab.mass
    pp[SLUNG_PARAMS.slice("attach")] = cab.attach
    pp[_ATT] = 1.0 if cab.attached else 0.0
    pp[_ZG] = cab.ground_height
    pp[_KD] = cab.drag
    return pp


# --- compiled dynamics ----------------------------------------------------------------------
@njit(cache=True, inline="always")
def _rot(x):
    return quat_to_rot_scalars(x[_Q], x[_Q + 1], x[_Q + 2], x[_Q + 3])


@njit(cache=True)
def _cable_geometry(x, pp, r00, r01, r02, r10, r11, r12, r20, r21, r22):
    """The cable's unit vector ``n``, length ``|d|``, relative velocity ``ḋ`` (world) and the
    vehicle's response per unit tension: ``g = J⁻¹ (ρ × n_b)`` (body, 1/(kg m)) and
    ``b = (ρ × n_b) · g`` (1/kg)."""
    rax, ray, raz = pp[_RA], pp[_RA + 1], pp[_RA + 2]
    wx, wy, wz = x[_W], x[_W + 1], x[_W + 2]
    # attach point A = p + R r_a and its velocity v + R (ω × r_a)
    ux = wy * raz - wz * ray
    uy = wz * rax - wx * raz
    uz = wx * ray - wy * rax
    dx = x[_LP] - (x[_P] + r00 * rax + r01 * ray + r02 * raz)
    dy = x[_LP + 1] - (x[_P + 1] + r10 * rax + r11 * ray + r12 * raz)
    dz = x[_LP + 2] - (x[_P + 2] + r20 * rax + r21 * ray + r22 * raz)
    ddx = x[_LV] - (x[_V] + r00 * ux + r01 * uy + r02 * uz)
    ddy = x[_LV + 1] - (x[_V + 1] + r10 * ux + r11 * uy + r12 * uz)
    ddz = x[_LV + 2] - (x[_V + 2] + r20 * ux + r21 * uy + r22 * uz)
    dist = np.sqrt(dx * dx + dy * dy + dz * dz)
    nx, ny, nz = dx / dist, dy / dist, dz / dist
    nbx = r00 * nx + r10 * ny + r20 * nz
    nby = r01 * nx + r11 * ny + r21 * nz
    nbz = r02 * nx + r12 * ny + r22 * nz
    px = rax - pp[L.QP_COM0]
    py = ray - pp[L.QP_COM0 + 1]
    pz = raz - pp[L.QP_COM0 + 2]
    sx = py * nbz - pz * nby
    sy = pz * nbx - px * nbz
    sz = px * nby - py * nbx
    J0 = L.QP_IINV0
    gx = pp[J0] * sx + pp[J0 + 1] * sy + pp[J0 + 2] * sz
    gy = pp[J0 + 3] * sx + pp[J0 + 4] * sy + pp[J0 + 5] * sz
    gz = pp[J0 + 6] * sx + pp[J0 + 7] * sy + pp[J0 + 8] * sz
    b = sx * gx + sy * gy + sz * gz
    return dist, nx, ny, nz, ddx, ddy, ddz, gx, gy, gz, b


@njit(cache=True, inline="always")
def _free_load_acc(x, pp):
    """The load's acceleration without the cable (gravity and its drag), world, m/s²."""
    ax, ay, az = 0.0, 0.0, -pp[L.QP_GRAVITY]
    k = pp[_KD]
    if k != 0.0:
        vx = x[_LV] - pp[L.QP_WIND0]
        vy = x[_LV + 1] - pp[L.QP_WIND0 + 1]
        vz = x[_LV + 2] - pp[L.QP_WIND0 + 2]
        s = -k * np.sqrt(vx * vx + vy * vy + vz * vz) / pp[_ML]
        ax += s * vx
        ay += s * vy
        az += s * vz
    return ax, ay, az


@njit(cache=True)
def _tension(x, pp, dq, grounded, r00, r01, r02, r10, r11, r12, r20, r21, r22):
    """The taut cable's tension (N, negative where the cable would have to push) given the
    vehicle's derivative without the cable ``dq`` (its velocity and ω̇ entries), and the
    geometry of :func:`_cable_geometry`."""
    dist, nx, ny, nz, ddx, ddy, ddz, gx, gy, gz, b = _cable_geometry(
        x, pp, r00, r01, r02, r10, r11, r12, r20, r21, r22)
    rax, ray, raz = pp[_RA], pp[_RA + 1], pp[_RA + 2]
    wx, wy, wz = x[_W], x[_W + 1], x[_W + 2]
    ax0, ay0, az0 = dq[_W], dq[_W + 1], dq[_W + 2]  # ω̇ without the cable
    # ω̇0 × r_a + ω × (ω × r_a), body
    ux = wy * raz - wz * ray
    uy = wz * rax - wx * raz
    uz = wx * ray - wy * rax
    ex = (ay0 * raz - az0 * ray) + (wy * uz - wz * uy)
    ey = (az0 * rax - ax0 * raz) + (wz * ux - wx * uz)
    ez = (ax0 * ray - ay0 * rax) + (wx * uy - wy * ux)
    aAx = dq[_V] + r00 * ex + r01 * ey + r02 * ez
    aAy = dq[_V + 1] + r10 * ex + r11 * ey + r12 * ez
    aAz = dq[_V + 2] + r20 * ex + r21 * ey + r22 * ez
    if grounded:
        aLx, aLy, aLz = 0.0, 0.0, 0.0
        inv_ml = 0.0
    else:
        aLx, aLy, aLz = _free_load_acc(x, pp)
        inv_ml = 1.0 / pp[_ML]
    dd2 = ddx * ddx + ddy * ddy + ddz * ddz
    rhs = dd2 / dist + nx * (aLx - aAx) + ny * (aLy - aAy) + nz * (aLz - aAz)
    T = rhs / (inv_ml + 1.0 / pp[L.QP_MASS] + b)
    return T, nx, ny, nz, gx, gy, gz, aLx, aLy, aLz


@njit(cache=True)
def slung_deriv(t, x, w_cmd, pp, out):
    """State derivative of the vehicle with its cable payload (engine ``deriv`` signature;
    equations in the module docstring)."""
    quadrotor_deriv(t, x, w_cmd, pp, out)
    out[_TAUT] = 0.0
    out[_GND] = 0.0
    grounded = x[_GND] != 0.0
    if grounded:
        for i in range(3):
            out[_LP + i] = 0.0
            out[_LV + i] = 0.0
    else:
        for i in range(3):
            out[_LP + i] = x[_LV + i]
    if pp[_ATT] != 0.0 and x[_TAUT] != 0.0:
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = _rot(x)
        T, nx, ny, nz, gx, gy, gz, aLx, aLy, aLz = _tension(
            x, pp, out, grounded, r00, r01, r02, r10, r11, r12, r20, r21, r22)
        if T < 0.0:  # a cable cannot push (the post-step makes it slack)
            T = 0.0
        _pull_vehicle(out, T, nx, ny, nz, gx, gy, gz, pp, r00, r01, r02, r10, r11, r12,
                      r20, r21, r22)
        if not grounded:
            tl = T / pp[_ML]
            out[_LV] = aLx - tl * nx
            out[_LV + 1] = aLy - tl * ny
            out[_LV + 2] = aLz - tl * nz
    elif not grounded:
        aLx, aLy, aLz = _free_load_acc(x, pp)
        out[_LV] = aLx
        out[_LV + 1] = aLy
        out[_LV + 2] = aLz


@njit(cache=True, inline="always")
def _pull_vehicle(a, T, nx, ny, nz, gx, gy, gz, pp, r00, r01, r02, r10, r11, r12, r20, r21, r22):
    """Add to the vehicle's rates in ``a`` (a derivative, or the state for an impulse) what a
    pull ``T`` along the unit ``n`` (world) at the attach point does: ``ω̇ += T g`` (``g =
    J⁻¹(r_a × Rᵀn)``, :func:`_cable_geometry`) and ``a_O += T n / m − R (T g × c)`` (O is not the
    COM ``c``)."""
    dwx, dwy, dwz = T * gx, T * gy, T * gz
    a[_W] += dwx
    a[_W + 1] += dwy
    a[_W + 2] += dwz
    cx, cy, cz = pp[L.QP_COM0], pp[L.QP_COM0 + 1], pp[L.QP_COM0 + 2]
    ex = dwy * cz - dwz * cy
    ey = dwz * cx - dwx * cz
    ez = dwx * cy - dwy * cx
    tm = T / pp[L.QP_MASS]
    a[_V] += tm * nx - (r00 * ex + r01 * ey + r02 * ez)
    a[_V + 1] += tm * ny - (r10 * ex + r11 * ey + r12 * ez)
    a[_V + 2] += tm * nz - (r20 * ex + r21 * ey + r22 * ez)


@njit(cache=True)
def _cable_impulse(x, pp, grounded, r00, r01, r02, r10, r11, r12, r20, r21, r22):
    """Put the load back at distance L (the vehicle, if the load rests on the ground) and cancel
    the cable's radial relative speed by an impulse along it (inelastic); returns the impulse
    (N s, negative: the drift correction of a closing speed)."""
    dist, nx, ny, nz, ddx, ddy, ddz, gx, gy, gz, b = _cable_geometry(
        x, pp, r00, r01, r02, r10, r11, r12, r20, r21, r22)
    length = pp[_CL]
    gap = dist - length
    if grounded:  # the load stays: the vehicle moves along the cable
        x[_P] += gap * nx
        x[_P + 1] += gap * ny
        x[_P + 2] += gap * nz
        inv_ml = 0.0
    else:
        x[_LP] -= gap * nx
        x[_LP + 1] -= gap * ny
        x[_LP + 2] -= gap * nz
        inv_ml = 1.0 / pp[_ML]
    w = nx * ddx + ny * ddy + nz * ddz
    P = w / (inv_ml + 1.0 / pp[L.QP_MASS] + b)
    # the vehicle as by a force P along n (an impulse: x's rates); load: v_L -= P n / m_L
    _pull_vehicle(x, P, nx, ny, nz, gx, gy, gz, pp, r00, r01, r02, r10, r11, r12, r20, r21, r22)
    if not grounded:
        pl = P * inv_ml
        x[_LV] -= pl * nx
        x[_LV + 1] -= pl * ny
        x[_LV + 2] -= pl * nz
    return P


@njit(cache=True)
def slung_tension(x, pp):
    """The tension (N) a taut cable carries in state ``x`` at the rotors' present speeds
    (negative: the cable would have to push, so it goes slack); NaN when the payload is detached
    or the cable slack."""
    if pp[_ATT] == 0.0 or x[_TAUT] == 0.0:
        return np.nan
    dq = np.empty(x.shape[0])
    quadrotor_deriv(0.0, x, x[_RO:_RO + 4], pp, dq)
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = _rot(x)
    T = _tension(x, pp, dq, x[_GND] != 0.0, r00, r01, r02, r10, r11, r12, r20, r21, r22)[0]
    return T


@njit(cache=True)
def slung_post_step(x, pp):
    """After every physics step: renormalise the quaternion, then the cable's switches
    (landing, slack -> taut with its impulse, taut -> slack, lift-off) and the projection back
    onto the sphere while taut (module docstring)."""
    quadrotor_post_step(x, pp)
    zg = pp[_ZG]
    if x[_GND] == 0.0 and x[_LP + 2] <= zg and x[_LV + 2] <= 0.0:  # lands and rests
        x[_LP + 2] = zg
        for i in range(3):
            x[_LV + i] = 0.0
        x[_GND] = 1.0
        x[_TAUT] = 0.0
    if pp[_ATT] == 0.0:
        x[_TAUT] = 0.0
        return
    grounded = x[_GND] != 0.0
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = _rot(x)
    if x[_TAUT] == 0.0:
        dist, nx, ny, nz, ddx, ddy, ddz, gx, gy, gz, b = _cable_geometry(
            x, pp, r00, r01, r02, r10, r11, r12, r20, r21, r22)
        if dist >= pp[_CL] and nx * ddx + ny * ddy + nz * ddz > 0.0:
            _cable_impulse(x, pp, grounded, r00, r01, r02, r10, r11, r12, r20, r21, r22)
            x[_TAUT] = 1.0
        return
    T = slung_tension(x, pp)
    if T < 0.0:
        x[_TAUT] = 0.0
        return
    _cable_impulse(x, pp, grounded, r00, r01, r02, r10, r11, r12, r20, r21, r22)
    if grounded:
        nz = _cable_geometry(x, pp, r00, r01, r02, r10, r11, r12, r20, r21, r22)[3]
        if -T * nz > pp[_ML] * pp[L.QP_GRAVITY]:
            x[_GND] = 0.0  # lift-off


# --- the plant ------------------------------------------------------------------------------
class SlungQuadrotorPlant(QuadrotorPlant):
    """The simulated quadrotor with a point-mass payload on a cable (module docstring).

    Parameters
    ----------
    config : SlungConfig, or QuadrotorConfig / vehicle name with ``cable``
        The vehicle and its cable payload.
    cable : Cable, optional
        The cable payload, when ``config`` is a plain quadrotor configuration or name.
    turbulence : Dryden, optional
        Atmospheric turbulence on the vehicle, as for :class:`QuadrotorPlant` (the payload's
        own drag, off by default, sees the mean wind only).

    Notes
    -----
    Sensors, controllers, worlds and results read the state's first 17 entries (the quadrotor's);
    the controllers are not told about the payload (an unknown disturbance).  ``hover_state``
    places the payload hanging at rest under the attach point with the rotors carrying both.
    """

    nx = SX_N

    def __init__(self, config: SlungConfig | QuadrotorConfig | str = "pelican",
                 cable: Cable | None = None, turbulence=None):
        self.turbulence = turbulence
        if isinstance(config, str):
            config = load_vehicle(config)
        if not isinstance(config, SlungConfig):
            if cable is None:
                raise ValueError("SlungQuadrotorPlant needs a cable (Cable) or a SlungConfig")
            config = SlungConfig.of(config, cable)
        elif cable is not None:
            config = dataclasses.replace(config, cable=cable)
        self.config = config
        self.name = config.name

    @property
    def cable(self) -> Cable:
        """The cable payload of the plant's configuration."""
        assert isinstance(self.config, SlungConfig) and self.config.cable is not None
        return self.config.cable

    @property
    def deriv(self):
        return slung_deriv

    @property
    def post_step(self):
        return slung_post_step

    def pack(self, config) -> np.ndarray:
        return pack_slung(config)

    def load_state(self, x_quad, load_position=None, load_velocity=(0.0, 0.0, 0.0)) -> np.ndarray:
        """The full state from a quadrotor state (17,) and the payload's.

        Parameters
        ----------
        x_quad : array_like, shape (17,)
            The vehicle's state (``layout.QUAD_STATE``).
        load_position : array_like, shape (3,), optional
            Payload position (m, world).  Default: hanging at rest at distance L straight below
            the attach point, cable taut.  Given, the cable is taut when the payload is at
            distance L (within 1e-9 m) and attached, slack otherwise; the payload rests on the
            ground when it is at ``ground_height`` with no vertical velocity.
        load_velocity : array_like, shape (3,)
            Payload velocity, m/s (world).

        Returns
        -------
        ndarray, shape (SX_N,)
        """
        xq = np.asarray(x_quad, float)
        if xq.shape != (_NQ,):
            raise ValueError(f"x_quad must be a quadrotor state of shape ({_NQ},), got "
                             f"{xq.shape}")
        cab = self.cable
        x = np.zeros(SX_N)
        x[:_NQ] = xq
        anchor = xq[L.QX_POS] + quat_to_rot_np(xq[L.QX_QUAT]) @ np.asarray(cab.attach)
        if load_position is None:
            x[SX_LOAD_POS] = anchor - np.array([0.0, 0.0, cab.length])
            x[SX_LOAD_VEL] = xq[L.QX_VEL]
            if x[SX_LOAD_POS][2] < cab.ground_height:
                raise ValueError(f"the payload hanging {cab.length} m below the attach point "
                                 f"(z = {anchor[2]:.4g} m) would be below the ground "
                                 f"(ground_height {cab.ground_height} m)")
            x[_TAUT] = 1.0 if cab.attached else 0.0
            return x
        p = np.asarray(load_position, float)
        v = np.asarray(load_velocity, float)
        if p.shape != (3,) or v.shape != (3,) or not np.all(np.isfinite(p)) or not np.all(
                np.isfinite(v)):
            raise ValueError(f"load_position and load_velocity must be 3 finite numbers each, "
                             f"got {load_position!r}, {load_velocity!r}")
        dist = float(np.linalg.norm(p - anchor))
        if cab.attached and dist > cab.length + 1e-9:
            raise ValueError(f"load_position {list(p)} is {dist:.4g} m from the attach point, "
                             f"beyond the cable length {cab.length} m")
        if p[2] < cab.ground_height - 1e-12:
            raise ValueError(f"load_position z = {p[2]:.4g} m is below the ground "
                             f"(ground_height {cab.ground_height} m)")
        x[SX_LOAD_POS] = p
        x[SX_LOAD_VEL] = v
        x[_TAUT] = 1.0 if cab.attached and abs(dist - cab.length) <= 1e-9 else 0.0
        if p[2] <= cab.ground_height + 1e-12 and v[2] <= 0.0:
            x[SX_LOAD_POS.start + 2] = cab.ground_height
            x[SX_LOAD_VEL] = 0.0
            x[_GND] = 1.0
        return x

    def hover_state(self, position=(0.0, 0.0, 0.0), yaw: float = 0.0) -> np.ndarray:
        """At rest at ``position`` (m), heading ``yaw`` (rad), the payload at rest under the
        attach point: hanging on the taut cable with the rotors carrying both, or, detached or
        where the cable reaches the ground, resting on the ground below (rotors carrying the
        vehicle alone).

        An equilibrium when the COM and the attach point lie under the rotor plane's centre.
        """
        xq = super().hover_state(position, yaw)
        cfg, cab = self.config, self.cable
        anchor = xq[L.QX_POS] + quat_to_rot_np(xq[L.QX_QUAT]) @ np.asarray(cab.attach)
        if cab.attached and anchor[2] - cab.length >= cab.ground_height:
            weight = (cfg.total_mass() + cab.mass) * cfg.gravity / 4.0
            xq[L.QX_ROTOR] = cfg.rotor_speed_for_thrust(weight)
            return self.load_state(xq)
        if anchor[2] < cab.ground_height:
            raise ValueError(f"the attach point (z = {anchor[2]:.4g} m) is below the ground "
                             f"(ground_height {cab.ground_height} m)")
        return self.load_state(xq, (anchor[0], anchor[1], cab.ground_height))


def swing_angle(x: np.ndarray, attach=(0.0, 0.0, 0.0)) -> np.ndarray:
    """The cable's angle from the downward vertical (rad) of states ``x`` (N, SX_N).

    Parameters
    ----------
    x : array_like, shape (N, SX_N)
        States (layout :data:`SLUNG_STATE`).
    attach : array_like, shape (3,)
        The cable's attach point from O, body axes, m.

    Returns
    -------
    ndarray, shape (N,)
        The angle between the cable (attach point -> payload) and the downward vertical, rad;
        NaN where the payload rests on the ground or the cable is slack (no swing).
    """
    x = np.atleast_2d(np.asarray(x, float))
    anchor = x[:, L.QX_POS] + quat_to_rot_np(x[:, L.QX_QUAT]) @ np.asarray(attach, float)
    d = x[:, SX_LOAD_POS] - anchor
    ang = np.arctan2(np.hypot(d[:, 0], d[:, 1]), -d[:, 2])
    return np.where((x[:, _TAUT] != 0.0) & (x[:, _GND] == 0.0), ang, np.nan)
