"""Choosing the boundary layer before flight: a discrete-time hover model of the robust laws.

The robust laws (:mod:`blfquad.controllers.robust`) fly ``−ρ sat(z_2, ε)``; inside the boundary
layer that is the linear feedback ``(ρ/ε) z_2``, so ``ε_p`` sets a velocity gain of the outer loop.
When that gain outruns the attitude loop, the motors and the sample-and-hold the loop
oscillates.  This module predicts where, from the vehicle file, the rates and the gains only —
nothing from flights — and states a design rule on it.  ``docs/design.md`` derives every
matrix; in short, per loop:

* **Hover point.** With ``m̄ ≠ m`` the law has no integral action, so the vehicle hovers where
  the z law supplies the weight: ``m̄ (g + ν_z(z*)) = m g`` with ``ν_z = ν̄_z − ρ_p sat(z_2z, ε_p)``
  at rest (:func:`hover_point`).  The horizontal loops are linearised there: the robust gain is
  ``ρ_p(‖ν̄*‖)`` (``‖ν̄*‖ = |ν̄_z(z*)|``, not 0 — the ``E_p ‖ν̄‖`` term is first order along z
  only) over ``max(|z_2z*|, ε_p)`` (vector saturation), and the thrust is ``m g``.
* **Horizontal axis** (x with pitch θ; y is its mirror with roll): plant state
  ``(p, v, θ, ω, M)``, input the moment command ``M_c``::

      ṗ = v,  v̇ = g θ − (c_v/m)(v + r_z ω),  θ̇ = ω,
      ω̇ = (M − r_z c_v (v + r_z ω)) / I,   Ṁ = (M_c − M)/τ̄

  (``c_v = 4 w* c_d`` the rotor-drag coefficient at the hover speed ``w*``, ``r_z`` the hub
  height above the centre of mass, ``τ̄ = (τ_up + τ_down)/2`` the motors, see below).  The law
  at the hover point, one control step, with the command filter's state ``(x_1, x_2, u)``::

      ν = −Λ1p v − B0p p − (Λ2p + κ_p)(v + Λ1p p),     θ_d = (m̄/(m g)) ν
      filter: (x_1 − u, x_2) ← Φ (x_1 − u, x_2),  q̇_d = x_2,
              q̈_d = ω_f²(θ_d − x_1) − 2ζω_f x_2,  u ← θ_d
      z_q = 2c(θ − θ_d),  ż_q = 2c(ω − q̇_d),  z_2q = ω + Λ1q z_q − q̇_d   (Euler rate ≈ ω)
      ν_q = −Λ1q ż_q + q̈_d − B0q z_q − (Λ2q + κ_q) z_2q,   M_c = J̄ ν_q

  with ``B0 = 1/k²`` (RSB), ``k_2²/k²`` (full state, ``k_2 = k̇ + Λ1 k``), 0 (SMC),
  ``κ_q = ρ_q(0)/ε_q`` and ``c`` the attitude-error factor (1 printed, ½ Mellinger).
* **z** ``(z, v_z, T)``: ``v̇_z = T/m``, ``Ṫ = (T_c − T)/τ̄``, ``T_c = m̄ (∂ν_z/∂z δz + ∂ν_z/∂v δv)``
  at ``z*`` (the barrier's and ``ρ_p(‖ν̄‖)``'s slopes included).  **Yaw** ``(ψ, r, M_z)``:
  ``ṙ = (M_z − c_ψ r)/I_z`` (``c_ψ = c_d w* Σ (r_x² + r_y²)``), the inner law without filter.
* **Motors.** A rotor obeys ``ẇ = (w_c − w)/τ(sign(w_c − w))``, i.e. ``w_c = w + τ(ẇ) ẇ``
  (``ẇ`` has the sign of ``w_c − w``).  For a periodic ``w``, ``ẇ`` has zero mean, and the
  first harmonic of ``τ(ẇ) ẇ`` for a sinusoidal ``ẇ`` is ``τ̄ ẇ`` with ``τ̄ = (τ_up + τ_down)/2``
  exactly (the describing function of a two-slope gain through the origin; the rest is a
  constant that shifts the mean speed).  So every rotor, and the moment of a differential
  pair, answers to first harmonic as the lag ``1/(τ̄ s + 1)`` — checked against the plant's
  motor model in ``tests/test_design.py``.
* **Timing.** The engine samples the sensor, computes the command from that sample and holds
  it one control period.  On the base tick ``1/lcm(f_c, f_s)`` the plant is discretised exactly
  (zero-order hold); a sensor tick captures ``C x`` into a FIFO of ``L`` captures (latency
  ``L/f_s``) and delivers the oldest, held until the next capture; a control tick computes the
  command from the held sample.  The product over one hyperperiod ``1/gcd(f_c, f_s)`` is the
  monodromy matrix ``Φ`` (:func:`closed_loop`); the loop is stable iff its spectral radius is
  below 1, reported per control period (:func:`spectral_radius`).

Neglected: the rolling moment ``c_r`` (couples a horizontal velocity into the *other* axis's
moment, ``4 w* c_r/I ≈ 0.18`` rad/s² per m/s on the Pelican), gyroscopic and ``ω × Iω`` terms
(second order), thrust limits (small signal), the onboard estimators of a mission (the
sensor is the sampled state), the adaptive gain's ``K̂`` (0 at hover: it only grows outside the
layer) and a funnel's ``κ̄`` (constant bounds).

The design rule (:func:`design`) keeps the outer loop's largest effective velocity gain
``G = (m̄/m)(Λ1p + Λ2p + ρ_p(0)/ε_p)`` (:func:`outer_gain`)
over the mission's mass range below ``G*/margin``, with ``G*`` the model's boundary
(:func:`loop_gain_boundary`) and ``margin = 2`` (6 dB): the classical gain margin of flight
control (MIL-F-9490D asks 6 dB and 45° for every loop), chosen before any flight.
"""

from __future__ import annotations

import functools
import itertools
import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numba import njit

from .._cache import is_cached
from ..background import one_blas_thread
from ..models.quadrotor import GRAVITY, QuadrotorConfig, load_vehicle
from .robust import (
    MODE_FULL_STATE,
    MODE_RSB,
    MODE_SMC,
    RHO_FORMS,
    RobustGains,
    barrier_gain,
    command_filter_transition,
    rho_p_bound,
)

#: The loops :func:`closed_loop` models: the two horizontal axes with their attitude loops, the
#: height and yaw loops, and the attitude loops alone (outer loop open: ``θ_d = 0``).
AXES = ("x", "y", "z", "yaw", "pitch", "roll")
MODES = {"smc": MODE_SMC, "rsb": MODE_RSB, "full_state": MODE_FULL_STATE}
#: Which measured channels a vehicle has fresh at every control tick (no latency), by name:
#: ``"none"`` (every state from the one sampled sensor), ``"rates"`` (body rates from an onboard
#: gyro: the tray's ``mocap`` architecture with ``gyro = true``), ``"attitude"`` (attitude and
#: rates from an onboard IMU and attitude filter: the tray's ``onboard`` architecture).  Values:
#: per loop kind, the rows of ``C`` (horizontal ``(p, v, θ, ω)``, attitude/yaw ``(angle, rate)``,
#: z ``(z, v_z)``).
FAST_CHANNELS: dict[str, dict[str, tuple[int, ...]]] = {"none": {"h": (), "a": (), "z": ()},
                 "rates": {"h": (3,), "a": (1,), "z": ()},
                 "attitude": {"h": (2, 3), "a": (0, 1), "z": ()}}

#: The a-priori gain margin of :func:`design`: 6 dB, the classical requirement of flight control.
DEFAULT_MARGIN = 2.0
#: Required ratio ``k_z / max|z|`` at a payload step, stated before flight (docs/design.md).
DEFAULT_Z_MARGIN = 2.0


def _mode(mode) -> int:
    if isinstance(mode, str):
        if mode not in MODES:
            raise ValueError(f"mode must be one of {sorted(MODES)} or 0, 1, 2, got {mode!r}")
        return MODES[mode]
    if mode not in (MODE_SMC, MODE_RSB, MODE_FULL_STATE):
        raise ValueError(f"mode must be one of {sorted(MODES)} or 0, 1, 2, got {mode!r}")
    return int(mode)


def _vehicle(vehicle) -> QuadrotorConfig:
    return load_vehicle(vehicle) if isinstance(vehicle, str) else vehicle


def _positive(name: str, value) -> float:
    v = float(value)
    if not np.isfinite(v) or v <= 0:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return v


def _rate(name: str, value) -> int:
    if isinstance(value, bool) or int(value) != value or value <= 0:
        raise ValueError(f"{name} must be a positive integer (Hz), got {value!r}")
    return int(value)


def inner_form(gains: RobustGains) -> str:
    """The inner-loop form of ``gains``: ``"printed"`` (``z_2q`` from Euler rates, the law of
    :mod:`~blfquad.controllers.robust`) unless the gains carry ``inner_loop``."""
    return str(getattr(gains, "inner_loop", "printed"))


# --------------------------------------------------------------------------------------------
# the hover point
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class HoverPoint:
    """Where the robust law hovers a vehicle of ``mass`` and its gains there.

    Attributes
    ----------
    z : float
        Height error ``z*`` (m) at which the z law supplies the weight, ``m̄(g + ν_z) = m g``.
    nu_bar_z : float
        ``ν̄_z(z*)``, m/s².
    rho_p : float
        ``ρ_p(‖ν̄*‖)``, m/s² (0 without the robust input).
    kappa_p : float
        Horizontal robust velocity gain ``ρ_p / max(|z_2z*|, ε_p)``, 1/s (per axis sat:
        ``ρ_p/ε_p``).
    dnu_dz, dnu_dv : float
        Slopes of ``ν_z`` at ``z*``: 1/s², 1/s.
    rho_q : float
        ``ρ_q`` at level hover, rad/s².
    kappa_q : float
        ``ρ_q / ε_q``, 1/s.
    """

    z: float
    nu_bar_z: float
    rho_p: float
    kappa_p: float
    dnu_dz: float
    dnu_dv: float
    rho_q: float
    kappa_q: float


def _barrier(mode: int, z: float, z2: float, k: float, kdot: float, lam: float) -> float:
    """``B`` of the barrier term ``−B z`` for one axis: the law's own
    :func:`~blfquad.controllers.robust.barrier_gain`."""
    return float(barrier_gain(mode, z, z2, k, kdot, lam))


def _nu_z(gains: RobustGains, mode: int, robust: bool, z: float, v: float,
          lam: float | None = None, l2: float | None = None) -> tuple[float, float, float]:
    """``(ν_z, ν̄_z, ρ_p)`` of the outer law along z at height error ``z``, rate ``v``, level, the
    horizontal errors zero (so ``‖ν̄‖ = |ν̄_z|`` and ``‖z_2‖ = |z_2z|``): :func:`_nu_z_law`;
    ``lam``, ``l2``: ``Λ1p,z``, ``Λ2p,z`` in place of the gains' own."""
    lam = gains.lambda1_p[2] if lam is None else lam
    l2 = gains.lambda2_p[2] if l2 is None else l2
    nu, nub, rho = _nu_z_law(float(z), float(v), float(lam), float(l2),
                             gains.position_bound[2], gains.velocity_bound[2], int(mode),
                             bool(robust), RHO_FORMS.index(gains.rho_form), gains.E_p,
                             gains.mass, gains.disturbance_p, gains.eps_p)
    return float(nu), float(nub), float(rho)


@njit(cache=True, inline="always")
def _nu_z_law(z, v, lam, l2, k, kdot, mode, robust, form, E_p, mbar, d_p, eps_p):
    """``(ν_z, ν̄_z, ρ_p)`` of the outer law along z (see :func:`_nu_z`) with gains ``lam =
    Λ1p,z``, ``l2 = Λ2p,z``, bounds ``k``, ``kdot`` and the law's own barrier and ``ρ_p``
    (:func:`~blfquad.controllers.robust.barrier_gain`, ``rho_p_bound``)."""
    z2 = v + lam * z
    nub = -lam * v - barrier_gain(mode, z, z2, k, kdot, lam) * z - l2 * z2
    if not robust:
        return nub, nub, 0.0
    rho = rho_p_bound(form, E_p, mbar, GRAVITY, d_p, abs(nub))
    return nub - rho * z2 / max(abs(z2), eps_p), nub, rho


def hover_point(gains: RobustGains, mode, mass: float, robust: bool = True) -> HoverPoint:
    """The hover point of the robust law on a vehicle of true ``mass`` (kg); see
    :class:`HoverPoint`.

    Raises
    ------
    ValueError
        When no height error inside the bound ``k_p,z`` supplies the weight (the law cannot
        hover this mass: a flight would leave the bound).
    """
    mode = _mode(mode)
    mass = _positive("mass", mass)
    k = gains.position_bound[2]
    z = _hover_z(gains, mode, mass, robust, gains.lambda1_p[2], gains.lambda2_p[2])
    _, nub, rho = _nu_z(gains, mode, robust, z, 0.0)
    z2 = gains.lambda1_p[2] * z
    wide = gains.saturation == "vector"
    kappa_p = rho / (max(abs(z2), gains.eps_p) if wide else gains.eps_p)
    d = 1e-7 * k if mode != MODE_SMC else 1e-7
    dz = ((_nu_z(gains, mode, robust, z + d, 0.0)[0] - _nu_z(gains, mode, robust, z - d, 0.0)[0])
          / (2 * d))
    dv = (_nu_z(gains, mode, robust, z, d)[0] - _nu_z(gains, mode, robust, z, -d)[0]) / (2 * d)
    rho_q = gains.rho_q(0.0, 0.0, 0.0, np.zeros(3)) if robust else 0.0
    return HoverPoint(z=float(z), nu_bar_z=float(nub), rho_p=float(rho), kappa_p=float(kappa_p),
                      dnu_dz=float(dz), dnu_dv=float(dv), rho_q=float(rho_q),
                      kappa_q=float(rho_q / gains.eps_q))


@functools.lru_cache(maxsize=8192)
def _hover_z(gains: RobustGains, mode: int, mass: float, robust: bool, lam: float,
             l2: float) -> float:
    """The height error (m) of :func:`hover_point` with ``Λ1p,z = lam``, ``Λ2p,z = l2``
    (``ValueError`` as there): the root of ``ν_z(z, 0) = g (m/m̄ − 1)`` inside the bound.

    Kept for each argument set (the gains are a frozen record): a design asks 12914 times for
    4700 distinct roots in the three missions' designed readings."""
    need = GRAVITY * (mass / gains.mass - 1.0)  # ν_z at the hover point
    k = gains.position_bound[2]
    span = k * (1.0 - 1e-9) if mode != MODE_SMC else 1e3
    h = lambda z: _nu_z(gains, mode, robust, z, 0.0, lam, l2)[0] - need  # noqa: E731
    lo, hi = -span, span
    if h(lo) * h(hi) > 0:
        raise ValueError(f"no hover point inside the height bound k_p,z = {k:g} m: the law needs "
                         f"ν_z = {need:.3g} m/s² to carry {mass:g} kg with m̄ = {gains.mass:g} kg")
    if need == 0.0:
        return 0.0
    from scipy.optimize import brentq

    return float(brentq(h, lo, hi, xtol=1e-14, rtol=1e-14))


# --------------------------------------------------------------------------------------------
# one loop: continuous plant, the law at the hover point
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LoopModel:
    """One loop about hover, continuous plant and discrete law.

    Attributes
    ----------
    axis : str
        One of :data:`AXES`.
    states : tuple of str
        Names of the plant state (SI units; for ``"y"``/``"roll"`` the roll angle and rate
        are mirrored, ``−φ``, ``−ω_x``, so the matrices read as the x axis's).
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, 1)
        ``ẋ = A x + B u`` with ``u`` the loop's actuator command (N·m or N).
    C : ndarray, shape (n_y, n)
        What the sensor measures (every state but the motor's).
    K : ndarray, shape (1, n_y + n_f)
        ``u = K (y, f)`` at a control step, ``f`` the command filter's memory before the step.
    F : ndarray, shape (n_f, n_y + n_f)
        ``f ← F (y, f)`` at a control step (``n_f = 3``: ``x_1, x_2, u`` of the filter; 0 for
        loops without it).
    hover : HoverPoint
    fast : tuple of int
        Rows of ``C`` measured afresh at every control tick, without latency (the onboard
        attitude filter's angles and the gyro's rates); the others are sampled at the sensor
        rate, ``L`` captures late, and held (:data:`FAST_CHANNELS`).
    E : ndarray, shape (n_e, n_y + n_f)
        The law's barriered errors as it computes them at a control step, rows over the same
        ``(y, f)`` as ``K``: ``(z_p, z_2p, z_q, z_2q)`` for a horizontal axis, ``(z_q, z_2q)``
        for an attitude loop, ``(z, z_2)`` for height (deviations from the hover point).
    errors : tuple of str
        Their names.
    ref : ndarray, shape (1 + n_f + n_e,)
        Coefficients of the set-point acceleration ``p̈_d`` (m/s²) in ``(K, F, E)`` (horizontal
        axes; zeros otherwise): the law's feed-forward ``α̇ = −Λ1 ż + p̈_d``.  The set-point's
        position and velocity enter as ``−1`` times the ``p`` and ``v`` columns.
    """

    axis: str
    states: tuple
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    K: np.ndarray
    F: np.ndarray
    hover: HoverPoint
    fast: tuple = ()
    E: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    errors: tuple = ()
    ref: np.ndarray = field(default_factory=lambda: np.zeros(0))


def motor_time_constant(vehicle, motor_scale: float = 1.0) -> float:
    """``τ̄ = s (τ_up + τ_down)/2`` (s): the first-harmonic time constant of a rotor with
    asymmetric lags (module docstring), ``s = motor_scale``."""
    v = _vehicle(vehicle)
    return _positive("motor_scale", motor_scale) * 0.5 * (v.time_constant_up + v.time_constant_down)


def _aero(v: QuadrotorConfig, mass: float) -> tuple[float, float, float]:
    """``(c_v, r_z, c_ψ)``: rotor-drag force per m/s (N·s/m) of the four rotors at the hover
    speed of ``mass``, the hubs' height above the centre of mass (m), yaw damping (N·m·s)."""
    w = math.sqrt(mass * v.gravity / (4.0 * v.motor_constant))
    r = v.rotor_positions() - v.com()
    cv = 4.0 * w * v.rotor_drag_coefficient
    rz = float(np.mean(r[:, 2]))
    cpsi = w * v.rotor_drag_coefficient * float(np.sum(r[:, 0] ** 2 + r[:, 1] ** 2))
    return cv, rz, cpsi


def _barrier0(mode: int, k: float, kdot: float, lam: float) -> float:
    return _barrier(mode, 0.0, 0.0, k, kdot, lam)


def loop_model(vehicle, gains: RobustGains, mode, mass: float, axis: str = "x",
               control_rate: int = 500, motor_scale: float = 1.0, inertia=None,
               robust: bool = True, fast: str = "none") -> LoopModel:
    """The loop ``axis`` of the robust law about hover (equations in the module docstring).

    Parameters
    ----------
    vehicle : QuadrotorConfig or str
        The true vehicle (rotor geometry, drag, motor lags, inertia).
    gains : RobustGains
        The law's gains and nominal model (``m̄ = gains.mass``, ``J̄ = gains.inertia``).
    mode : {"rsb", "smc", "full_state"} or int
    mass : float
        True mass, kg.
    axis : str
        One of :data:`AXES`.
    control_rate : int
        Hz (the command filter's ZOH step).
    motor_scale : float
        Factor on both motor time constants.
    inertia : array_like, shape (3,), optional
        True principal inertia, kg·m²; default the vehicle's about its centre of mass.
    robust : bool
        False: the law without the robust input (``ρ = 0``).
    fast : {"none", "rates", "attitude"}
        Which channels are measured afresh at every control tick (:data:`FAST_CHANNELS`).
    """
    if fast not in FAST_CHANNELS:
        raise ValueError(f"fast must be one of {sorted(FAST_CHANNELS)}, got {fast!r}")
    if axis not in AXES:
        raise ValueError(f"axis must be one of {AXES}, got {axis!r}")
    mode = _mode(mode)
    if inner_form(gains) != "printed":
        raise NotImplementedError(f"RobustGains.inner_loop = {inner_form(gains)!r} is not modelled "
                                  f"(only 'printed')")
    v = _vehicle(vehicle)
    mass = _positive("mass", mass)
    fc = _rate("control_rate", control_rate)
    J = (np.diag(v.inertia_about_com()) if inertia is None else
         np.asarray([_positive("inertia", a) for a in np.ravel(inertia)], float))
    if J.shape != (3,):
        raise ValueError(f"inertia must be 3 numbers (kg·m²), got {inertia!r}")
    hp = hover_point(gains, mode, mass, robust)
    tau = motor_time_constant(v, motor_scale)
    cv, rz, cpsi = _aero(v, mass)
    g = GRAVITY
    c = 0.5 if gains.attitude_error_half else 1.0
    if axis == "z":
        A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0 / mass], [0.0, 0.0, -1.0 / tau]])
        B = np.array([[0.0], [0.0], [1.0 / tau]])
        C = np.eye(2, 3)
        K = gains.mass * np.array([[hp.dnu_dz, hp.dnu_dv]])
        Ez = np.array([[1.0, 0.0], [gains.lambda1_p[2], 1.0]])
        return LoopModel(axis, ("z", "v_z", "T"), A, B, C, K, np.zeros((0, 2)), hp,
                         FAST_CHANNELS[fast]["z"], Ez, ("z", "z_2"))
    # attitude gains of the axis: pitch (1) for x, roll (0) for y, yaw (2)
    j = {"x": 1, "pitch": 1, "y": 0, "roll": 0, "yaw": 2}[axis]
    l1q, l2q = gains.lambda1_q[j], gains.lambda2_q[j]
    b0q = _barrier0(mode, gains.attitude_bound[j], gains.attitude_rate_bound[j], l1q)
    kq = hp.kappa_q
    Jb, Ij = gains.inertia[j], J[j]
    if axis in ("yaw", "pitch", "roll"):
        damp = cpsi if axis == "yaw" else rz * rz * cv
        A = np.array([[0.0, 1.0, 0.0], [0.0, -damp / Ij, 1.0 / Ij], [0.0, 0.0, -1.0 / tau]])
        B = np.array([[0.0], [0.0], [1.0 / tau]])
        C = np.eye(2, 3)
        # z_q = 2c ψ, ż_q = 2c r, z_2q = r + Λ1q z_q: ν = −Λ1q ż_q − B0 z_q − (Λ2q + κ_q) z_2q
        kpsi = -(b0q * 2 * c + (l2q + kq) * l1q * 2 * c)
        krate = -(l1q * 2 * c + (l2q + kq))
        K = Jb * np.array([[kpsi, krate]])
        name = {"yaw": "psi", "pitch": "theta", "roll": "-phi"}[axis]
        Ea = np.array([[2 * c, 0.0], [2 * c * l1q, 1.0]])
        return LoopModel(axis, (name, "rate", "M"), A, B, C, K, np.zeros((0, 2)), hp,
                         FAST_CHANNELS[fast]["a"], Ea, ("z_q", "z_2q"))
    # horizontal axis with its attitude loop
    i = 0 if axis == "x" else 1
    l1p, l2p = gains.lambda1_p[i], gains.lambda2_p[i]
    b0p = _barrier0(mode, gains.position_bound[i], gains.velocity_bound[i], l1p)
    kp = hp.kappa_p
    A = np.zeros((5, 5))
    A[0, 1] = 1.0
    A[1, 1], A[1, 2], A[1, 3] = -cv / mass, g, -cv * rz / mass
    A[2, 3] = 1.0
    A[3, 1], A[3, 3], A[3, 4] = -rz * cv / Ij, -rz * rz * cv / Ij, 1.0 / Ij
    A[4, 4] = -1.0 / tau
    B = np.zeros((5, 1))
    B[4, 0] = 1.0 / tau
    C = np.eye(4, 5)
    # the law as rows over w = (p, v, θ, ω | x1, x2, u)
    e = np.eye(8)  # the last: the set-point acceleration p̈_d (split off below)
    P, V, TH, OM, X1, X2, U, AD = e
    nu = AD - l1p * V - b0p * P - (l2p + kp) * (V + l1p * P)
    th_d = gains.mass / (mass * g) * nu
    Phi = np.empty((2, 2))
    command_filter_transition(gains.filter_frequency, gains.filter_damping, 1.0 / fc, Phi)
    x1n = U + Phi[0, 0] * (X1 - U) + Phi[0, 1] * X2
    x2n = Phi[1, 0] * (X1 - U) + Phi[1, 1] * X2
    wf, zf = gains.filter_frequency, gains.filter_damping
    qd, qdd = x2n, wf * wf * (th_d - x1n) - 2.0 * zf * wf * x2n
    zq = 2 * c * (TH - th_d)
    zqd = 2 * c * (OM - qd)
    z2q = OM + l1q * zq - qd
    nuq = -l1q * zqd + qdd - b0q * zq - (l2q + kq) * z2q
    K = (Jb * nuq)[None, :]
    F = np.vstack([x1n, x2n, th_d])
    states = (("p", "v", "theta", "omega", "M") if axis == "x" else
              ("p", "v", "-phi", "-omega", "-M"))
    Eh = np.vstack([P, V + l1p * P, zq, z2q])
    ref = np.r_[K[:, 7], F[:, 7], Eh[:, 7]]
    return LoopModel(axis, states, A, B, C, K[:, :7], F[:, :7], hp, FAST_CHANNELS[fast]["h"],
                     Eh[:, :7], ("z_p", "z_2p", "z_q", "z_2q"), ref)


# --------------------------------------------------------------------------------------------
# sampled closed loop
# --------------------------------------------------------------------------------------------
def zoh(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation over ``h`` s: ``(e^{Ah}, ∫_0^h e^{As} ds B)``
    (read-only arrays)."""
    A, B = np.asarray(A, float), np.asarray(B, float)
    return _zoh(A.tobytes(), B.tobytes(), B.shape[0], B.shape[1], float(h))


@functools.lru_cache(maxsize=256)
def _zoh(a: bytes, b: bytes, n: int, m: int, h: float) -> tuple[np.ndarray, np.ndarray]:
    # a design searches gains on a few plants: 9244 calls on 31 (A, B, h) for the three
    # missions' designed readings, each an expm
    from scipy.linalg import expm  # here: a mission whose design is kept never needs SciPy's

    M = np.zeros((n + m, n + m))
    M[:n, :n] = np.frombuffer(a).reshape(n, n)
    M[:n, n:] = np.frombuffer(b).reshape(n, m)
    E = expm(M * h)
    Ad, Bd = E[:n, :n].copy(), E[:n, n:].copy()
    Ad.flags.writeable = Bd.flags.writeable = False
    return Ad, Bd


def _latency_samples(latency: float, fs: int) -> int:
    lat = float(latency)
    if not np.isfinite(lat) or lat < 0:
        raise ValueError(f"latency must be a finite number >= 0 s, got {latency!r}")
    n = round(lat * fs)
    if abs(n - lat * fs) > 1e-6:
        raise ValueError(f"latency {lat:g} s is not a whole number of sensor periods at "
                         f"{fs} Hz (1/{fs} s each)")
    return int(n)


def sampled_loop(model: LoopModel, control_rate: int, sensor_rate: int | None = None,
                 latency: float = 0.0) -> tuple[np.ndarray, int]:
    """Monodromy matrix of a :class:`LoopModel` under the engine's timing, and the number of
    control periods it spans.

    State ``X = (x, u, y_held, capture FIFO (L × n_y), filter)``; on each base tick of
    ``1/lcm(f_c, f_s)`` s: a sensor tick pushes ``C x`` into the FIFO and delivers its oldest
    entry (latency ``L = latency f_s`` captures) into ``y_held``; a control tick sets
    ``u = K (y, f)`` and ``f ← F (y, f)`` with ``y`` the held sample on the slow channels and
    ``C x`` on the channels ``model.fast``; then ``x ← A_d x + B_d u`` (exact ZOH).

    Returns
    -------
    Phi : ndarray, shape (N, N)
        Product of the tick maps over one hyperperiod ``1/gcd(f_c, f_s)``.
    n_control : int
        Control periods in that hyperperiod.
    """
    fc = _rate("control_rate", control_rate)
    fs = fc if sensor_rate is None else _rate("sensor_rate", sensor_rate)
    L = _latency_samples(latency, fs)
    base = fc * fs // math.gcd(fc, fs)
    ce, se = base // fc, base // fs
    hyper = base // math.gcd(fc, fs)
    n, ny = model.A.shape[0], model.C.shape[0]
    nf = model.F.shape[0]
    ix = slice(0, n)
    iu = n
    iy = slice(n + 1, n + 1 + ny)
    ib = [slice(n + 1 + ny * (k + 1), n + 1 + ny * (k + 2)) for k in range(L)]
    i_f = slice(n + 1 + ny * (L + 1), n + 1 + ny * (L + 1) + nf)
    N = n + 1 + ny * (L + 1) + nf
    Ad, Bd = zoh(model.A, model.B, 1.0 / base)
    S = np.eye(N)  # sensor tick
    if L == 0:
        S[iy, :] = 0.0
        S[iy, ix] = model.C
    else:
        S[iy, :] = 0.0
        S[iy, ib[-1]] = np.eye(ny)
        for k in range(L - 1, 0, -1):
            S[ib[k], :] = 0.0
            S[ib[k], ib[k - 1]] = np.eye(ny)
        S[ib[0], :] = 0.0
        S[ib[0], ix] = model.C
    Ctl = np.eye(N)  # control tick
    yf = np.r_[np.arange(N)[iy], np.arange(N)[i_f]]
    # the law reads the held sample for slow channels and C x afresh for the fast ones
    fast = [int(j) for j in model.fast]
    Kx = model.K[:, fast] @ model.C[fast] if fast else np.zeros((1, n))
    Fx = model.F[:, fast] @ model.C[fast] if fast and nf else np.zeros((nf, n))
    Ky, Fy = model.K.copy(), model.F.copy()
    Ky[:, fast] = 0.0
    if nf:
        Fy[:, fast] = 0.0
    Ctl[iu, :] = 0.0
    Ctl[iu, yf] = Ky[0]
    Ctl[iu, ix] = Kx[0]
    if nf:
        Ctl[i_f, :] = 0.0
        Ctl[np.ix_(np.arange(N)[i_f], yf)] = Fy
        Ctl[i_f, ix] = Fx
    P = np.eye(N)  # plant tick
    P[ix, :] = 0.0
    P[ix, ix] = Ad
    P[ix, iu] = Bd[:, 0]
    Phi = np.eye(N)
    for k in range(hyper):
        M = np.eye(N)
        if k % se == 0:
            M = S @ M
        if k % ce == 0:
            M = Ctl @ M
        Phi = P @ M @ Phi
    return Phi, hyper // ce


def loop_radius(model: LoopModel, control_rate: int, sensor_rate: int | None = None,
                latency: float = 0.0) -> float:
    """Spectral radius per control period of :func:`sampled_loop` (``ρ(Φ)^(1/n)``,
    dimensionless; < 1 stable).  Kept per loop (its matrices and the timing): a design's
    searches meet the same loop again (9192 evaluations on 4987 loops for the three missions'
    designed readings; a yaw loop does not depend on ``ε_p``, for one)."""
    key = (model.A.shape, model.C.shape, model.F.shape, tuple(model.fast),
           *(np.ascontiguousarray(M, float).tobytes()
             for M in (model.A, model.B, model.C, model.K, model.F)),
           control_rate, sensor_rate, float(latency))
    r = _RADII.get(key)
    if r is None:
        Phi, n = sampled_loop(model, control_rate, sensor_rate, latency)
        r = float(np.max(np.abs(np.linalg.eigvals(Phi)))) ** (1.0 / n)
        if len(_RADII) >= 8192:  # a few MB at most
            _RADII.clear()
        _RADII[key] = r
    return r


_RADII: dict = {}


def closed_loop(vehicle, gains: RobustGains, mode, mass: float, control_rate: int,
                sensor_rate: int | None = None, latency: float = 0.0, motor_scale: float = 1.0,
                axis: str = "x", inertia=None, robust: bool = True,
                fast: str = "none") -> np.ndarray:
    """The sampled closed loop of ``axis`` about hover: its monodromy matrix ``Φ`` over one
    hyperperiod (one control period when the sensor runs at the control rate).

    Parameters as :func:`loop_model`, with ``sensor_rate`` (Hz, default the control rate) and
    ``latency`` (s, a whole number of sensor periods).  Returns ``Φ``, shape (N, N)."""
    model = loop_model(vehicle, gains, mode, mass, axis, control_rate, motor_scale, inertia, robust,
                       fast)
    return sampled_loop(model, control_rate, sensor_rate, latency)[0]


def spectral_radius(vehicle, gains: RobustGains, mode, mass: float, control_rate: int,
                    sensor_rate: int | None = None, latency: float = 0.0,
                    motor_scale: float = 1.0, axes=("x", "y", "z", "yaw"), inertia=None,
                    robust: bool = True, fast: str = "none") -> float:
    """Largest spectral radius per control period over ``axes`` (dimensionless; < 1 stable).

    A loop whose monodromy spans ``n`` control periods contributes ``ρ(Φ)^(1/n)``."""
    worst = 0.0
    for axis in axes:
        model = loop_model(vehicle, gains, mode, mass, axis, control_rate, motor_scale, inertia,
                           robust, fast)
        worst = max(worst, loop_radius(model, control_rate, sensor_rate, latency))
    return worst


def outer_gain(gains: RobustGains, mass: float, robust: bool = True) -> float:
    """``G = (m̄/m)(Λ1p + Λ2p + ρ_p(0)/ε_p)`` along x, 1/s: the outer loop's effective velocity
    gain at hover on a vehicle of ``mass`` kg."""
    rob = gains.rho_p(0.0) / gains.eps_p if robust else 0.0
    return float(gains.mass / mass * (gains.lambda1_p[0] + gains.lambda2_p[0] + rob))


def _eps_for_gain(gains: RobustGains, mass: float, G: float) -> float | None:
    """``ε_p`` at which :func:`outer_gain` is ``G``; None if ``G`` is at or below ``G(ε → ∞)``."""
    room = G * mass / gains.mass - gains.lambda1_p[0] - gains.lambda2_p[0]
    return gains.rho_p(0.0) / room if room > 0 else None


@dataclass(frozen=True)
class Boundary:
    """Where the sampled hover loop loses stability as ``ε_p`` shrinks.

    Attributes
    ----------
    G_star : float
        Outer gain :func:`outer_gain` at the crossing, 1/s; ``inf`` if stable down to
        ``ε_p = 10⁻⁴`` m/s, ``nan`` if unstable even at ``ε_p → ∞``.
    eps_star : float
        ``ε_p`` there, m/s (``nan`` if none).
    axis : str
        The loop that crosses first (``""`` if none).
    note : str
    """

    G_star: float
    eps_star: float
    axis: str
    note: str = ""


@one_blas_thread()
def loop_gain_boundary(vehicle, gains: RobustGains, mode, mass: float, control_rate: int,
                       sensor_rate: int | None = None, latency: float = 0.0,
                       motor_scale: float = 1.0, inertia=None, robust: bool = True,
                       rtol: float = 1e-3, fast: str = "none") -> Boundary:
    """The boundary ``G*`` (1/s): the outer gain at which the spectral radius of the sampled
    hover loop (x, y, z and yaw) crosses 1 as ``ε_p`` is varied, everything else fixed.

    Bisection on ``1/ε_p`` to a relative tolerance ``rtol`` in ``G``, after a geometric search
    for the first unstable ``ε_p`` (from ``ε_p = 10⁶`` down to ``10⁻⁴`` m/s)."""
    axes = ("x", "y", "z", "yaw")

    def radius(eps):
        g = replace(gains, eps_p=float(eps))
        return spectral_radius(vehicle, g, mode, mass, control_rate, sensor_rate, latency,
                               motor_scale, axes, inertia, robust, fast)

    def worst_axis(eps):
        g = replace(gains, eps_p=float(eps))
        rs = {a: spectral_radius(vehicle, g, mode, mass, control_rate, sensor_rate, latency,
                                 motor_scale, (a,), inertia, robust, fast) for a in axes}
        return max(rs, key=lambda a: rs[a])

    if not robust:
        r = radius(1.0)
        return Boundary(float("inf") if r < 1 else float("nan"), float("nan"),
                        "" if r < 1 else worst_axis(1.0), "no robust input: ε_p has no effect")
    if radius(1e6) >= 1.0:
        return Boundary(float("nan"), float("nan"), worst_axis(1e6),
                        "unstable even at ε_p → ∞ (the nominal part alone)")
    stable, unstable = 1e6, None
    eps = 10.0
    while eps >= 1e-4:
        if radius(eps) >= 1.0:
            unstable = eps
            break
        stable = eps
        eps /= 2.0
    if unstable is None:
        return Boundary(float("inf"), float("nan"), "", "stable down to ε_p = 1e-4 m/s")
    while outer_gain(replace(gains, eps_p=unstable), mass) > (1 + rtol) * outer_gain(
            replace(gains, eps_p=stable), mass):
        mid = 2.0 / (1.0 / stable + 1.0 / unstable)  # midpoint in 1/ε, i.e. in G
        if radius(mid) >= 1.0:
            unstable = mid
        else:
            stable = mid
    eps_star = 2.0 / (1.0 / stable + 1.0 / unstable)
    return Boundary(outer_gain(replace(gains, eps_p=eps_star), mass), eps_star,
                    worst_axis(unstable))


@one_blas_thread()
def gain_margin(vehicle, gains: RobustGains, mode, mass: float, control_rate: int,
                sensor_rate: int | None = None, latency: float = 0.0, motor_scale: float = 1.0,
                axis: str = "pitch", inertia=None, robust: bool = True, kmax: float = 100.0,
                fast: str = "none") -> float:
    """Classical gain margin of one loop at its actuator: the factor ``k`` on the command
    ``u = k K (y, f)`` at which the spectral radius crosses 1 (dimensionless; ``inf`` if it
    does not below ``kmax``, 0 if the loop is unstable as it is)."""
    model = loop_model(vehicle, gains, mode, mass, axis, control_rate, motor_scale, inertia, robust,
                       fast)

    def radius(k):
        return loop_radius(replace(model, K=model.K * k), control_rate, sensor_rate, latency)

    if radius(1.0) >= 1.0:
        return 0.0
    lo, hi = 1.0, 2.0
    while radius(hi) < 1.0:
        lo, hi = hi, hi * 2.0
        if hi > kmax:
            return float("inf")
    while hi / lo > 1.0 + 1e-4:
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if radius(mid) < 1.0 else (lo, mid)
    return math.sqrt(lo * hi)


# --------------------------------------------------------------------------------------------
# the design rule
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DesignResult:
    """What :func:`design` chose and why.

    Attributes
    ----------
    gains : dict
        The :class:`RobustGains` fields it sets (``mass``, ``inertia``, ``eps_p``, ``eps_q``,
        and ``lambda2_p`` / ``lambda1_q`` / ``lambda2_q`` only when the rule needs them).
    G_max : float
        Largest outer gain over the masses at the design, 1/s.
    G_star : float
        The model's boundary at the mass where ``G*/G`` is smallest, 1/s.
    margin : float
        Achieved ``min_m G*(m)/G(m)`` (≥ the requested margin unless a note says otherwise).
    spectral_radius : float
        Largest spectral radius per control period at the design over the masses and loops.
    inner_margin : float
        Smallest classical gain margin of the attitude and yaw loops alone over the masses.
    notes : tuple of str
        One sentence per choice.
    """

    gains: dict
    G_max: float
    G_star: float
    margin: float
    spectral_radius: float
    inner_margin: float
    notes: tuple = field(default_factory=tuple)
    #: The z loop's payload-step design (:func:`design_payload_z`), None without payload steps.
    z_design: Any = None

    def robust_gains(self, base: RobustGains | None = None) -> RobustGains:
        """``base`` (default :class:`RobustGains`) with the chosen fields."""
        b = base if base is not None else RobustGains()
        return replace(b, **self.gains)


def _stable_nominal_gain(g: RobustGains, masses, boundaries) -> float:
    """``m·G*`` (kg/s) at the largest ``Λ2p`` scale (down to 1/64) at which some mass has a
    finite boundary, for a law whose nominal part alone is unstable at every mass; ``nan`` if
    none has."""
    s = 1.0
    while s > 1 / 64:
        s /= 2
        bs = boundaries(replace(g, lambda2_p=tuple(s * a for a in g.lambda2_p)))
        found = [b.G_star * m for m, b in zip(masses, bs) if np.isfinite(b.G_star)]
        if found:
            return float(min(found))
    return math.nan


#: The grid of the bandwidth step (:func:`bandwidth_gains`), stated before flight, in units of the
#: motors' corner frequency ``ω_m = 1/τ̄`` (1/s): the roll/pitch ``Λ1q``, ``Λ2q`` and the x/y
#: ``Λ1p``, ``Λ2p`` (yaw and z keep theirs).  The same box bounds the refinement.
BANDWIDTH_GRID = {"lambda1_q": (0.03, 0.1, 0.3, 1.0, 3.0),
                  "lambda2_q": (1.0, 3.0, 10.0, 30.0, 100.0, 300.0),
                  "lambda1_p": (0.003, 0.01, 0.03, 0.1, 0.3, 1.0),
                  "lambda2_p": (0.1, 0.3, 1.0, 3.0, 10.0)}


@dataclass(frozen=True)
class BandwidthDesign:
    """What :func:`bandwidth_gains` chose.

    Attributes
    ----------
    lambda1_q, lambda2_q : float
        Roll/pitch ``Λ1q``, ``Λ2q``, 1/s.
    lambda1_p, lambda2_p : float
        x/y ``Λ1p``, ``Λ2p``, 1/s.
    radius : float
        The objective at the choice: the largest spectral radius per control period over the
        masses, the loops and the actuator gains ``{1/margin, 1, margin}`` (< 1: met).
    decay : float
        ``−ln(radius) f_c``, 1/s: the slowest decay rate over that set.
    loop, mass, factor : str, float, float
        Where the objective is attained (loop name, kg, actuator gain factor).
    note : str
    lambda1_z, lambda2_z : float or None
        ``Λ1p,z``, ``Λ2p,z`` (1/s) when the height loop is unstable at ``ε_p → ∞`` with its base
        gains and was chosen the same way on the ``z`` loop; None when kept.
    """

    lambda1_q: float
    lambda2_q: float
    lambda1_p: float
    lambda2_p: float
    radius: float
    decay: float
    loop: str
    mass: float
    factor: float
    note: str
    lambda1_z: float | None = None
    lambda2_z: float | None = None


@one_blas_thread()
def bandwidth_gains(vehicle, gains: RobustGains, mode, masses, control_rate: int,
                    sensor_rate: int | None = None, latency: float = 0.0,
                    margin: float = DEFAULT_MARGIN, motor_scale: float = 1.0, inertias=None,
                    robust: bool = True, fast: str = "none") -> BandwidthDesign:
    """Choose the horizontal loop gains from the vehicle's bandwidth, before flight, when the
    base gains leave no stable outer loop (docs/design.md, "Slow motors: the bandwidth step").

    The rule: with ``ε_p → ∞`` (the nominal part alone) and the gains' ``ε_q``, choose the
    roll/pitch ``(Λ1q, Λ2q)`` and x/y ``(Λ1p, Λ2p)`` that minimise the largest spectral radius per
    control period of the sampled hover loops ``x``, ``y`` and the attitude loops alone
    ``pitch``, ``roll``, over every mass and over the actuator gain ``k ∈ {1/margin, 1, margin}``
    on ``u = k K (y, f)`` (the gain margin both ways): the fastest slowest mode the model allows
    with the margin.  First the best point of :data:`BANDWIDTH_GRID` (times ``1/τ̄``; the first
    in grid order on a tie), then Nelder–Mead in ``log Λ`` from it, kept inside the grid's box.

    Raises
    ------
    ValueError
        When even the best gains leave the objective ``≥ 1``: the loop, the mass, the gain factor,
        the spectral radius, the barrier's stiffness ``1/k_p²`` and the motors' ``1/τ̄``.
    """
    from scipy.optimize import minimize

    mode_i = _mode(mode)
    masses = [_positive("masses", m) for m in np.atleast_1d(masses)]
    inertias = [None] * len(masses) if inertias is None else list(inertias)
    margin = _positive("margin", margin)
    v = _vehicle(vehicle)
    wm = 1.0 / motor_time_constant(v, motor_scale)
    keys = ("lambda1_q", "lambda2_q", "lambda1_p", "lambda2_p")
    base = replace(gains, eps_p=1e9 * max(gains.eps_p, 1.0)) if robust else gains
    Js = [np.diag(v.inertia_about_com()) if i is None else np.ravel(i) for i in inertias]
    mirror = (all(abs(J[0] - J[1]) <= 1e-12 * abs(J[1]) for J in Js)
              and abs(gains.inertia[0] - gains.inertia[1]) <= 1e-12 * abs(gains.inertia[1]))
    axes = ("x",) if mirror else ("x", "y")
    factors = (1.0 / margin, 1.0, margin)

    def radius(gg, axes_):
        out = (0.0, "", 0.0, 0.0)
        for m, inertia in zip(masses, inertias):
            for axis in axes_:
                model = loop_model(v, gg, mode_i, m, axis, control_rate, motor_scale, inertia,
                                   robust, fast)
                for k in factors:
                    r = loop_radius(replace(model, K=model.K * k), control_rate, sensor_rate,
                                    latency)
                    if r > out[0]:
                        out = (r, axis, m, k)
        return out

    def search(names, setter, axes_):
        """Grid then bounded Nelder–Mead in log Λ; the choice (4 significant digits) and its
        objective ``(radius, loop, mass, factor)``."""
        lo = np.log([wm * min(BANDWIDTH_GRID[k]) for k in names])
        hi = np.log([wm * max(BANDWIDTH_GRID[k]) for k in names])
        grid = [np.log([wm * a for a in p]) for p in
                itertools.product(*(BANDWIDTH_GRID[k] for k in names))]
        scores = [radius(setter(np.exp(x)), axes_)[0] for x in grid]
        x0 = grid[int(np.argmin(scores))]
        res = minimize(lambda x: radius(setter(np.exp(np.clip(x, lo, hi))), axes_)[0], x0,
                       method="Nelder-Mead", bounds=list(zip(lo, hi)),
                       options=dict(maxiter=800, xatol=1e-4, fatol=1e-9))
        x = np.clip(res.x, lo, hi) if res.fun < min(scores) else x0
        lam = [float(f"{a:.4g}") for a in np.exp(x)]
        return lam, radius(setter(np.array(lam)), axes_)

    def horizontal(lam, gg=base):
        l1q, l2q, l1p, l2p = (float(a) for a in lam)
        return replace(gg, lambda1_q=(l1q, l1q, gg.lambda1_q[2]),
                       lambda2_q=(l2q, l2q, gg.lambda2_q[2]),
                       lambda1_p=(l1p, l1p, gg.lambda1_p[2]),
                       lambda2_p=(l2p, l2p, gg.lambda2_p[2]))

    (l1q, l2q, l1p, l2p), (r, axis, m, k) = search(keys, horizontal, axes)
    gg = horizontal((l1q, l2q, l1p, l2p))
    b0p = _barrier0(mode_i, gg.position_bound[0], gg.velocity_bound[0], l1p)
    b0q = _barrier0(mode_i, gg.attitude_bound[1], gg.attitude_rate_bound[1], l1q)
    why = (f"the barrier's stiffness B0p = {b0p:.3g} 1/s² (√ = {math.sqrt(b0p):.3g} rad/s, "
           f"k_p = {gg.position_bound[0]:g} m) and B0q = {b0q:.3g} 1/s² against the motors' "
           f"corner 1/τ̄ = {wm:.3g} rad/s at {control_rate} Hz")

    def fail(what, r, axis, m, k):
        raise ValueError(f"no loop gains keep the {axis!r} loop stable with the gain margin "
                         f"{margin:g}: the best ({what} 1/s, on the grid BANDWIDTH_GRID × 1/τ̄ and "
                         f"its refinement) leaves the spectral radius {r:.6f} ≥ 1 per control "
                         f"period at m = {m:g} kg and actuator gain ×{k:g}; {why}")

    if r >= 1.0:
        fail(f"Λ1q = {l1q:.3g}, Λ2q = {l2q:.3g}, Λ1p = {l1p:.3g}, Λ2p = {l2p:.3g}", r, axis, m, k)
    decay = -math.log(r) * control_rate
    note = (f"the base Λ leave no stable outer loop at ε_p → ∞: Λ from the vehicle's bandwidth "
            f"(Λ1q = {l1q:.4g}, Λ2q = {l2q:.4g}, Λ1p = {l1p:.4g}, Λ2p = {l2p:.4g} 1/s for "
            f"roll/pitch and x/y): the fastest slowest mode over the masses and the actuator "
            f"gains ×{1 / margin:g}..×{margin:g}, spectral radius {r:.6f} per control period "
            f"(decay {decay:.3g} 1/s, binding on {axis!r} at {m:g} kg, ×{k:g}); {why}")
    lz: tuple = (None, None)
    if radius(base, ("z",))[0] >= 1.0:  # the height loop too needs its Λ from the bandwidth

        def vertical(lam):
            return replace(base, lambda1_p=(*base.lambda1_p[:2], float(lam[0])),
                           lambda2_p=(*base.lambda2_p[:2], float(lam[1])))

        lam, (rz, az, mz, kz) = search(("lambda1_p", "lambda2_p"), vertical, ("z",))
        if rz >= 1.0:
            fail(f"Λ1p,z = {lam[0]:.3g}, Λ2p,z = {lam[1]:.3g}", rz, az, mz, kz)
        lz = (lam[0], lam[1])
        note += (f"; z likewise: Λ1p,z = {lam[0]:.4g}, Λ2p,z = {lam[1]:.4g} 1/s (spectral "
                 f"radius {rz:.6f}, decay {-math.log(rz) * control_rate:.3g} 1/s)")
    return BandwidthDesign(l1q, l2q, l1p, l2p, r, decay, axis, m, k, note, *lz)


def _raise_disturbance(g: RobustGains, disturbance, notes: list, chosen: dict) -> RobustGains:
    """Step 0 of :func:`design`: ``g`` with ``disturbance_p``, ``disturbance_q`` raised to
    ``disturbance = (d_p N, d_q N·m)`` where larger; records them in ``chosen`` and ``notes``."""
    d_p, d_q = (float(x) for x in disturbance)
    if not (np.isfinite(d_p) and np.isfinite(d_q) and d_p >= 0 and d_q >= 0):
        raise ValueError(f"disturbance must be (d_p N, d_q N·m), finite and >= 0, got "
                         f"{disturbance!r}")
    for f, d, b, unit in (("disturbance_p", d_p, g.disturbance_p, "N"),
                          ("disturbance_q", d_q, g.disturbance_q, "N·m")):
        if d > b:
            notes.append(f"{f} raised to {d:.4g} {unit}: the mission's bound exceeds the base "
                         f"{b:.4g} {unit}")
        else:
            notes.append(f"{f} = {b:.4g} {unit} kept: the mission's bound is {d:.4g} {unit}")
    g = replace(g, disturbance_p=max(d_p, g.disturbance_p),
                disturbance_q=max(d_q, g.disturbance_q))
    chosen.update(disturbance_p=float(g.disturbance_p), disturbance_q=float(g.disturbance_q))
    return g


def _inner_step(g: RobustGains, inner_gm, margin: float, robust: bool, notes: list,
                chosen: dict) -> tuple[RobustGains, bool]:
    """Step 1 of :func:`design` (the attitude and yaw loops alone): ``(gains, scaled_out)``,
    ``scaled_out`` True when no common scale of ``Λ1q, Λ2q`` meets the margin (a robust law's
    roll/pitch Λ are then left to the bandwidth step)."""
    gm = inner_gm(g)
    scaled_out = False
    if gm >= margin:
        notes.append(f"ε_q = {g.eps_q:g} rad/s kept: the attitude and yaw loops alone have gain "
                     f"margin {gm:.2f} ≥ {margin:g}")
    else:
        ok = None
        for f in np.geomspace(1.0, 1e3, 31)[1:]:
            if robust and inner_gm(replace(g, eps_q=g.eps_q * f)) >= margin:
                ok = g.eps_q * f
                break
        if ok is not None:
            g = replace(g, eps_q=float(ok))
            notes.append(f"ε_q raised to {ok:.3g} rad/s: with the base value the inner loops' "
                         f"gain margin was {gm:.2f} < {margin:g}")
        else:
            g = replace(g, eps_q=g.eps_q * 1e3) if robust else g
            lo, hi = 0.0, 1.0
            for _ in range(30):
                s = 0.5 * (lo + hi)
                gs = replace(g, lambda1_q=tuple(s * a for a in g.lambda1_q),
                             lambda2_q=tuple(s * a for a in g.lambda2_q))
                lo, hi = (s, hi) if inner_gm(gs) >= margin else (lo, s)
            s = lo
            if s <= 0.0 and not robust:
                raise ValueError(f"the attitude and yaw loops alone keep no gain margin {margin:g} "
                                 f"at any scale of Λ1q, Λ2q: with the base gains it is {gm:.2f}")
            if s <= 0.0:  # no common scale: the roll/pitch Λ come from the bandwidth step
                scaled_out = True
                notes.append(f"inner loops lack margin ({gm:.2f} < {margin:g}) even with ε_q = "
                             f"{g.eps_q:.3g} rad/s at every scale of Λ1q, Λ2q: left to the "
                             f"bandwidth step")
            else:
                g = replace(g, lambda1_q=tuple(s * a for a in g.lambda1_q),
                            lambda2_q=tuple(s * a for a in g.lambda2_q))
                chosen.update(lambda1_q=list(g.lambda1_q), lambda2_q=list(g.lambda2_q))
                notes.append(f"inner loops lack margin ({gm:.2f} < {margin:g}) even with ε_q = "
                             f"{g.eps_q:.3g} rad/s: Λ1q, Λ2q scaled by {s:.3f}")
    return g, scaled_out


@one_blas_thread()  # small matrices: a second BLAS thread only spins
def design(vehicle, masses, nominal_mass: float, nominal_inertia, control_rate: int,
           sensor_rate: int | None = None, latency: float = 0.0,
           base_gains: RobustGains | None = None, mode="rsb", margin: float = DEFAULT_MARGIN,
           robust: bool = True, motor_scale: float = 1.0, inertias=None,
           fast: str = "none", payload_steps=None,
           margin_z: float = DEFAULT_Z_MARGIN, disturbance=None) -> DesignResult:
    """Choose ``ε_p`` (and ``ε_q``, and Λ's only if needed) before flight.

    The rule:

    0. *Disturbance bounds* (only with ``disturbance``): ``disturbance_p`` and ``disturbance_q``
       are raised to the mission's external force and moment bounds where these are larger
       (never lowered: the base values are the law's stated bounds, and a smaller ``ρ`` than the
       law was written with is not the rule's to choose); steps 1–3 then see the larger ``ρ``.
    1. *Inner loops.* Each attitude loop alone (outer loop open) and the yaw loop must keep the
       classical gain margin ``margin`` at their actuator for every mass.  ``ε_q`` stays the
       base value if they do (``ρ_q/ε_q`` is small beside ``Λ2q``; the rule does not strengthen
       it, since the inner loop's speed is what the outer boundary rests on); else ``ε_q`` grows
       up to ``10³ ε_q``; if that is not enough, ``Λ1q`` and ``Λ2q`` are scaled down together
       until it is.
    2. *Outer loop.* For every mass ``m``, ``G*(m)`` from :func:`loop_gain_boundary`; ``ε_p`` is
       the smallest value with ``G(m) ≤ G*(m)/margin`` for all ``m`` (the strongest robust term
       the margin allows).  If even ``ε_p → ∞`` cannot meet it, ``Λ2p`` is scaled so that the
       nominal part uses half the allowed gain, and ``G*`` recomputed.
    3. *Payload steps* (only with ``payload_steps``): ``Λ1p,z``, ``Λ2p,z`` by
       :func:`design_payload_z` (the z components only; the horizontal design stays), and the
       margins of step 2 re-evaluated with them.

    Parameters
    ----------
    vehicle : QuadrotorConfig or str
    masses : sequence of float
        The mission's true masses, kg.
    nominal_mass : float
        ``m̄``, kg.
    nominal_inertia : array_like, shape (3,)
        ``J̄`` diagonal, kg·m².
    control_rate : int
        Hz.
    sensor_rate : int, optional
        Hz (default the control rate).
    latency : float
        s, a whole number of sensor periods.
    base_gains : RobustGains, optional
        Everything the rule does not choose (default :class:`RobustGains`).
    mode : {"rsb", "smc", "full_state"} or int
    margin : float
        Required gain margin (default 2, 6 dB), stated before flight.
    robust : bool
        False for a law without the robust input (nothing to choose; the margins are reported).
    motor_scale : float
    inertias : sequence of array_like, optional
        True inertia per mass (kg·m²); default the vehicle's.
    fast : {"none", "rates", "attitude"}
        Channels measured afresh at every control tick (:data:`FAST_CHANNELS`).
    payload_steps : sequence of PayloadTransition, optional
        The mission's payload steps (e.g. over a payload mass range); None: no step 3.
    margin_z : float
        ``k_z / max|z|`` required at a payload step (default 2), stated before flight.
    disturbance : (float, float), optional
        ``(‖d_p‖ N, ‖d_q‖ N·m)`` the mission meets (e.g.
        :func:`blfquad.studies.design.mission_disturbance`); None: no step 0.
    """
    masses = [_positive("masses", m) for m in np.atleast_1d(masses)]
    if not masses:
        raise ValueError("masses must name at least one mass (kg)")
    margin = _positive("margin", margin)
    if margin < 1.0:
        raise ValueError(f"margin must be >= 1, got {margin!r}")
    if inertias is None:
        inertias = [None] * len(masses)
    base = base_gains if base_gains is not None else RobustGains()
    g = replace(base, mass=_positive("nominal_mass", nominal_mass),
                inertia=tuple(float(a) for a in nominal_inertia))
    notes: list[str] = []
    chosen: dict[str, Any] = {"mass": g.mass, "inertia": list(g.inertia)}
    if disturbance is not None:  # ---- step 0: the disturbance bounds only rise ----------
        g = _raise_disturbance(g, disturbance, notes, chosen)

    def inner_gm(gg):
        return min(gain_margin(vehicle, gg, mode, m, control_rate, sensor_rate, latency,
                               motor_scale, axis=a, inertia=inertia, robust=robust, fast=fast)
                   for m, inertia in zip(masses, inertias) for a in ("pitch", "roll", "yaw"))

    g, scaled_out = _inner_step(g, inner_gm, margin, robust, notes, chosen)
    chosen["eps_q"] = g.eps_q

    def boundaries(gg):
        return [loop_gain_boundary(vehicle, gg, mode, m, control_rate, sensor_rate, latency,
                                   motor_scale, inertia=inertia, robust=robust, fast=fast)
                for m, inertia in zip(masses, inertias)]

    bs = boundaries(g)
    bandwidth = False  # the horizontal Λ came from the bandwidth step
    if robust:
        need = [_eps_for_gain(g, m, b.G_star / margin) if np.isfinite(b.G_star) else
                (0.0 if b.G_star == float("inf") else None) for m, b in zip(masses, bs)]
        if any(e is None for e in need):
            worst = min((b.G_star * m for m, b in zip(masses, bs) if np.isfinite(b.G_star)),
                        default=math.nan)
            if math.isnan(worst) and not scaled_out:  # unstable at ε_p → ∞ at every mass
                worst = _stable_nominal_gain(g, masses, boundaries)
            if math.isnan(worst):  # at every Λ2p scale too: the Λ from the vehicle's bandwidth
                bw = bandwidth_gains(vehicle, g, mode, masses, control_rate, sensor_rate,
                                     latency, margin, motor_scale, inertias, robust, fast)
                lz = (g.lambda1_p[2], g.lambda2_p[2]) if bw.lambda1_z is None else (
                    bw.lambda1_z, bw.lambda2_z)
                g = replace(g, lambda1_q=(bw.lambda1_q, bw.lambda1_q, g.lambda1_q[2]),
                            lambda2_q=(bw.lambda2_q, bw.lambda2_q, g.lambda2_q[2]),
                            lambda1_p=(bw.lambda1_p, bw.lambda1_p, lz[0]),
                            lambda2_p=(bw.lambda2_p, bw.lambda2_p, lz[1]))
                chosen.update(lambda1_q=list(g.lambda1_q), lambda2_q=list(g.lambda2_q),
                              lambda1_p=list(g.lambda1_p), lambda2_p=list(g.lambda2_p))
                notes.append(bw.note)
                bandwidth = True
            else:
                budget = 0.5 * worst / (g.mass * margin)  # nominal part: half the allowed gain
                s = max((budget - g.lambda1_p[0]) / g.lambda2_p[0], 0.05)
                g = replace(g, lambda2_p=tuple(s * a for a in g.lambda2_p))
                chosen["lambda2_p"] = list(g.lambda2_p)
                notes.append(f"even ε_p → ∞ misses the margin: Λ2p scaled by {s:.3f} so the "
                             f"nominal part uses half of G*/margin")
            bs = boundaries(g)
            need = [_eps_for_gain(g, m, b.G_star / margin) if np.isfinite(b.G_star) else
                    (0.0 if b.G_star == float("inf") else None) for m, b in zip(masses, bs)]
        finite = [e for e in need if e is not None]
        if len(finite) < len(need) or not finite:
            eps = g.eps_p * 1e3
            notes.append("the margin cannot be met by ε_p: ε_p set to 1000 × base; see the margin")
        else:
            eps = max(max(finite), 1e-4)
            k = int(np.argmax(finite))
            notes.append(f"ε_p = {eps:.4g} m/s: the smallest with G ≤ G*/{margin:g} for every "
                         f"mass (binding at m = {masses[k]:g} kg, G* = {bs[k].G_star:.3g} 1/s)")
        g = replace(g, eps_p=float(eps))
        chosen["eps_p"] = g.eps_p
    # ---- step 3: the vertical loop's payload steps (docs/design.md "Payload steps") --------
    zd = None
    if payload_steps:
        zd = design_payload_z(vehicle, g, mode, payload_steps, control_rate, sensor_rate,
                              latency, margin, margin_z, motor_scale, robust)
        if (zd.lambda1_z, zd.lambda2_z) != (g.lambda1_p[2], g.lambda2_p[2]):
            g = replace(g, lambda1_p=(*g.lambda1_p[:2], zd.lambda1_z),
                        lambda2_p=(*g.lambda2_p[:2], zd.lambda2_z))
            chosen.update(lambda1_p=list(g.lambda1_p), lambda2_p=list(g.lambda2_p))
            bs = boundaries(g)
        notes.append(zd.note)
    # ---- end of step 3 ------------------------------------------------------------------
    Gs = [outer_gain(g, m, robust) for m in masses]
    ratios = [b.G_star / G for b, G in zip(bs, Gs)]
    k = int(np.argmin(ratios))
    rad = max(spectral_radius(vehicle, g, mode, m, control_rate, sensor_rate, latency,
                              motor_scale, inertia=inertia, robust=robust, fast=fast)
              for m, inertia in zip(masses, inertias))
    if bandwidth and rad >= 1.0:  # e.g. yaw, which the bandwidth step does not choose
        rs = {(a, m): spectral_radius(vehicle, g, mode, m, control_rate, sensor_rate, latency,
                                      motor_scale, (a,), inertia, robust, fast)
              for m, inertia in zip(masses, inertias) for a in ("x", "y", "z", "yaw")}
        a, m = max(rs, key=lambda key: rs[key])
        raise ValueError(f"the design leaves the {a!r} loop unstable at m = {m:g} kg: spectral "
                         f"radius {rs[(a, m)]:.6f} ≥ 1 per control period after the bandwidth "
                         f"step")
    return DesignResult(gains=chosen, G_max=float(max(Gs)), G_star=float(bs[k].G_star),
                        margin=float(ratios[k]), spectral_radius=float(rad),
                        inner_margin=float(inner_gm(g)), notes=tuple(notes), z_design=zd)


# --------------------------------------------------------------------------------------------
# sensor noise: the covariance of the barriered errors (issue #23, "bounds that hold")
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class OnboardNoise:
    """The noise of an onboard estimation stack (:class:`~blfquad.estimation.OnboardEstimator`)
    as the covariance model of :func:`noise_response` sees it.  SI units; every std is per
    sample at the stated rate.

    Attributes
    ----------
    imu_rate : int
        Hz: IMU, attitude filter and Kalman prediction (must equal the law's control rate).
    mocap_rate : int
        Hz: captures, and the rate at which position/velocity are published.
    latency_samples : int
        Captures between capture and delivery (0 or 1; the filter re-propagates, so with 1 the
        published estimate is the filter's prior before the newest capture).
    std_position : float
        Motion-capture position noise per capture, m (true).
    std_accel, std_gyro : float
        Accelerometer (m/s²) and gyro (rad/s) white noise per IMU sample (true).
    kf_std_position, kf_std_accel, kf_std_bias_walk, kf_std_bias0 : float
        What the position/velocity Kalman filter assumes (m, m/s² per step, m/s² per step, m/s²):
        its steady-state gain is computed from these, its error driven by the true noise.
    k_p, k_acc : float
        Mahony gains: the tilt estimate follows the accelerometer with bandwidth ``k_p k_acc``
        rad/s.
    ref_std_position, ref_jerk_density, ref_latency_samples : float, float, int
        A set-point measured by the same motion capture (the tray's ground robot,
        :class:`~blfquad.references.tracking.MocapTrackedReference` with ``estimator="kf"``):
        capture noise (m; 0: a noiseless set-point), the constant-acceleration filter's jerk
        density (m²/s⁵), captures of latency (0 or 1).
    """

    imu_rate: int
    mocap_rate: int
    latency_samples: int
    std_position: float
    std_accel: float
    std_gyro: float
    kf_std_position: float
    kf_std_accel: float
    kf_std_bias_walk: float = 0.0
    kf_std_bias0: float = 0.0
    k_p: float = 1.0
    k_acc: float = 1.0
    ref_std_position: float = 0.0
    ref_jerk_density: float = 0.05
    ref_latency_samples: int = 1

    @classmethod
    def of(cls, estimator, reference=None) -> OnboardNoise:
        """From an :class:`~blfquad.estimation.OnboardEstimator` (its own parameters) and,
        optionally, a :class:`~blfquad.references.tracking.MocapTrackedReference` flown with
        ``estimator="kf"`` (its capture noise, jerk density and latency)."""
        ref: dict[str, Any] = {}
        if reference is not None and getattr(reference, "estimator", None) == "kf":
            ref = dict(ref_std_position=float(reference.std_position),
                       ref_jerk_density=float(reference.jerk_density),
                       ref_latency_samples=int(reference.latency_samples))
        elif reference is not None and float(getattr(reference, "std_position", 0.0)) > 0:
            raise NotImplementedError("a noisy set-point is modelled only through the "
                                      "constant-acceleration filter (estimator='kf')")
        imu = estimator.imu
        bw = imu.accel_bias_walk / math.sqrt(imu.rate) if estimator.estimate_accel_bias else 0.0
        b0 = imu.accel_bias_range / math.sqrt(3.0) if estimator.estimate_accel_bias else 0.0
        return cls(int(imu.rate), int(estimator.mocap_rate), int(estimator.latency_samples),
                   float(estimator.std_position), float(imu.std_accel), float(imu.std_gyro),
                   float(estimator.kf_std_position), float(estimator.kf_std_accel), float(bw),
                   float(b0), float(estimator.gains[0]), float(estimator.gains[2]), **ref)


def reference_gain(noise: OnboardNoise) -> tuple[np.ndarray, np.ndarray]:
    """``(F, K)`` of the set-point's constant-acceleration filter at its steady state
    (:func:`blfquad.estimation.kalman.ca_kalman_track`: ``F`` over one capture, white jerk of
    density ``q``, ``R = max(σ, 10⁻⁶)²``), from the discrete Riccati equation."""
    from scipy.linalg import solve_discrete_are
    T = 1.0 / noise.mocap_rate
    F = np.array([[1.0, T, 0.5 * T * T], [0.0, 1.0, T], [0.0, 0.0, 1.0]])
    Q = noise.ref_jerk_density * np.array([[T**5 / 20, T**4 / 8, T**3 / 6],
                                           [T**4 / 8, T**3 / 3, T**2 / 2],
                                           [T**3 / 6, T**2 / 2, T]])
    H = np.array([[1.0, 0.0, 0.0]])
    R = np.array([[max(noise.ref_std_position, 1e-6) ** 2]])
    P = solve_discrete_are(F.T, H.T, Q, R)
    return F, (P @ H.T / (H @ P @ H.T + R))[:, 0]


def kalman_gain(noise: OnboardNoise) -> np.ndarray:
    """Steady-state gain ``K`` (3,) of one axis of the position/velocity/bias filter
    (:mod:`blfquad.estimation.kalman`) at a capture, from the filter's own ``Q`` and ``R``.

    The filter predicts ``dec = imu_rate/mocap_rate`` times per capture with
    ``F = [[1, T, −T²/2], [0, 1, −T], [0, 0, 1]]``, ``Q = σ_a² G Gᵀ + diag(0, 0, σ_b²)``; over a
    capture period that is ``F^dec`` and ``Σ_j F^j Q F^jᵀ``, whose discrete Riccati equation
    gives the prior covariance ``P`` and ``K = P Hᵀ/(H P Hᵀ + R)``, ``H = (1, 0, 0)``."""
    from scipy.linalg import solve_discrete_are
    T = 1.0 / noise.imu_rate
    dec = noise.imu_rate // noise.mocap_rate
    F = np.array([[1.0, T, -0.5 * T * T], [0.0, 1.0, -T], [0.0, 0.0, 1.0]])
    G = np.array([[0.5 * T * T], [T], [0.0]])
    Q = noise.kf_std_accel ** 2 * (G @ G.T) + np.diag([0.0, 0.0, noise.kf_std_bias_walk ** 2])
    Fd, Qd = np.eye(3), np.zeros((3, 3))
    for _ in range(dec):
        Qd = F @ Qd @ F.T + Q
        Fd = F @ Fd
    H = np.array([[1.0, 0.0, 0.0]])
    R = np.array([[noise.kf_std_position ** 2]])
    Qd = Qd + 1e-18 * np.eye(3)  # the bias walk may be 0: keep Q positive definite
    P = solve_discrete_are(Fd.T, H.T, Qd, R)
    return (P @ H.T / (H @ P @ H.T + R))[:, 0]


@dataclass(frozen=True)
class NoiseResponse:
    """Predicted statistics of one loop's barriered errors under sensor noise (stationary).

    Attributes
    ----------
    axis : str
    errors : tuple of str
        ``model.errors``.
    rms : ndarray, shape (n_e,)
        RMS about the hover point over the control ticks of a period (units of each error).
    rms_step : ndarray, shape (n_e,)
        RMS of the change over one control period.
    rate : ndarray, shape (n_e,)
        Rice's zero-crossing rate per side, ``(1/2π) σ_ż/σ`` with ``σ_ż = rms_step · f_c``, Hz.
    """

    axis: str
    errors: tuple
    rms: np.ndarray
    rms_step: np.ndarray
    rate: np.ndarray


@one_blas_thread()
def noise_response(model: LoopModel, control_rate: int,
                   noise: OnboardNoise | StateNoise) -> NoiseResponse:
    """Covariance of the barriered errors of ``model`` (its ``E`` rows, as the law computes them
    from its *estimates*) under the white noise of ``noise``, through the onboard estimator.

    The estimator enters as a linear system in its errors ``η`` (estimate − truth), exact for
    the linear filters at their steady-state gains, driven per IMU tick by the accelerometer
    noise ``n_f`` and the gyro noise ``n_g`` and per capture by the mocap noise ``n_p``:

    * tilt (Mahony, roll/pitch, gyro bias fixed): ``e_θ ← e_θ + T(n_g − k(e_θ + n_f/g))``,
      ``k = k_p k_acc`` (the accelerometer's tilt is ``−f_x/g``);
    * position/velocity/bias (Kalman, per axis): prediction with the acceleration error
      ``n_f + g e_θ − e_b`` (the world acceleration ``R̂ f_m − g e3``), then at a capture
      ``η ← (I − K H) η − K n_p`` with :func:`kalman_gain`;
    * published ``p̂ = p + e_p``, ``v̂ = v + e_v`` at the mocap rate and held (with one capture of
      latency the published estimate is the prior before the newest capture); the attitude and
      rate fresh at every tick, ``θ̂ = θ + e_θ``, ``ω̂ = ω + n_g``.

    The closed loop is :func:`sampled_loop`'s with these measurements; the periodic steady-state
    covariance solves the discrete Lyapunov equation of the monodromy over one capture period.
    Requires ``imu_rate = control_rate`` (one tick does IMU, estimator and law, as the tray's
    onboard stack) and a horizontal (``"x"``, ``"y"``) or the ``"z"`` loop.

    With a :class:`StateNoise` (a waypoint mission's state sensor) there is no estimator: each
    capture is ``C x + n`` with ``n`` white per sample (std per measured state,
    :meth:`StateNoise.channel_std`), sampled, delayed and held as :func:`sampled_loop` does;
    every loop of :data:`AXES` is modelled, and the statistics are over the control ticks of one
    hyperperiod.

    Returns
    -------
    NoiseResponse
    """
    if isinstance(noise, StateNoise):
        return _state_noise_response(model, control_rate, noise)
    fc = _rate("control_rate", control_rate)
    if noise.imu_rate != fc or fc % noise.mocap_rate:
        raise NotImplementedError(f"noise_response models imu_rate = control_rate with the "
                                  f"mocap rate dividing it; got IMU {noise.imu_rate} Hz, law "
                                  f"{fc} Hz, mocap {noise.mocap_rate} Hz")
    if noise.latency_samples not in (0, 1):
        raise NotImplementedError(f"latency_samples = {noise.latency_samples}: only 0 or 1 "
                                  f"capture is modelled")
    horizontal = model.axis in ("x", "y")
    if not horizontal and model.axis != "z":
        raise NotImplementedError(f"noise_response models the 'x', 'y' and 'z' loops, got "
                                  f"{model.axis!r}")
    T, g = 1.0 / fc, GRAVITY
    dec = fc // noise.mocap_rate
    n, ny, nf = model.A.shape[0], model.C.shape[0], model.F.shape[0]
    ne = model.E.shape[0]
    ne_eta = 4 if horizontal else 3  # (e_p, e_v, e_b[, e_θ])
    # Z = (x, u, y (held/fresh per channel), f, η, z_prev | w = (n_f, n_g, n_p))
    ix = np.arange(0, n)
    iu = n
    iy = np.arange(n + 1, n + 1 + ny)
    i_f = np.arange(n + 1 + ny, n + 1 + ny + nf)
    ie = np.arange(n + 1 + ny + nf, n + 1 + ny + nf + ne_eta)
    iz = np.arange(ie[-1] + 1, ie[-1] + 1 + ne)
    izeta = np.arange(iz[-1] + 1, iz[-1] + 4)  # the set-point filter's error (p, v, a)
    iref = np.arange(izeta[-1] + 1, izeta[-1] + 4)  # the held set-point error (p_d, v_d, a_d)
    Nx = iref[-1] + 1
    iw = np.arange(Nx, Nx + 4)
    NZ = Nx + 4
    ep, ev, eb = ie[0], ie[1], ie[2]
    eth = ie[3] if horizontal else None
    nfx, ng, npos, nref = iw
    with_ref = horizontal and noise.ref_std_position > 0

    def eye():
        return np.eye(NZ)

    # 1. IMU tick: Mahony, then the Kalman prediction with the new tilt error
    M1 = eye()
    if horizontal:
        k = noise.k_p * noise.k_acc
        M1[eth, :] = 0.0
        M1[eth, eth] = 1.0 - k * T
        M1[eth, ng] = T
        M1[eth, nfx] = -k * T / g
    M2 = eye()
    acc = np.zeros(NZ)  # acceleration error after the tilt update
    acc[nfx] = 1.0
    acc[eb] = -1.0
    if horizontal:
        acc[eth] = g
    M2[ev, :] = 0.0
    M2[ev, ev] = 1.0
    M2[ev] += T * acc
    M2[ep, :] = 0.0
    M2[ep, ep] = 1.0
    M2[ep, ev] += T
    M2[ep] += 0.5 * T * T * acc
    imu = M2 @ M1
    # 2. capture: Kalman update
    Kk = kalman_gain(noise)
    U = eye()
    for r, kk in zip((ep, ev, eb), Kk):
        U[r, ep] -= kk
        U[r, npos] = -kk
    # 3. publish p̂, v̂ (slow channels: every C row not in model.fast)
    slow = [j for j in range(ny) if j not in model.fast]
    pub = eye()
    for j in slow:
        pub[iy[j], :] = 0.0
        pub[iy[j], ix] = model.C[j]
        name = model.states[j].lstrip("-")
        pub[iy[j], {"p": ep, "z": ep, "v": ev, "v_z": ev}[name]] = 1.0
    # 4. fresh channels: attitude θ + e_θ, rate ω + n_g
    fr = eye()
    for j in model.fast:
        fr[iy[j], :] = 0.0
        fr[iy[j], ix] = model.C[j]
        fr[iy[j], eth if model.states[j].lstrip("-") in ("theta", "phi") else ng] = 1.0
    # 3b. the set-point: its filter's error, updated and held at each capture
    Rf = eye()
    Rf[izeta, :] = 0.0  # no noisy set-point: these states stay 0
    Rf[iref, :] = 0.0
    if with_ref:
        Rf = eye()
        Fr, Kr = reference_gain(noise)
        upd = np.eye(3) - np.outer(Kr, [1.0, 0.0, 0.0])
        Rf[np.ix_(izeta, izeta)] = upd @ Fr
        Rf[izeta, nref] = -Kr
        hold = Fr if noise.ref_latency_samples == 1 else np.eye(3)  # the prior, or the posterior
        Rp = eye()
        Rp[np.ix_(iref, izeta)] = hold
        Rp[np.ix_(iref, iref)] = 0.0
        Rf = Rf @ Rp if noise.ref_latency_samples == 1 else Rp @ Rf
    # 5. control: u = K (y − y_d, f) + k_a a_d; errors z = E (...); f ← F (...); z_prev ← z
    yf = np.r_[iy, i_f]
    rows = np.vstack([model.K, model.F, model.E]) if nf else np.vstack([model.K, model.E])
    law = np.zeros((rows.shape[0], NZ))
    law[:, yf] = rows
    if horizontal:  # y = (p, v, θ, ω): the set-point error enters against p and v
        law[:, iref[0]] = -rows[:, 0]
        law[:, iref[1]] = -rows[:, 1]
        law[:, iref[2]] = model.ref
    Ctl, Ez, Dz = _control_tick(law, nf, ne, NZ, iu, i_f, iz)  # Ez before step 5
    # 6. plant over one tick
    Ad, Bd = zoh(model.A, model.B, T)
    Pl = eye()
    Pl[np.ix_(ix, ix)] = Ad
    Pl[ix, iu] = Bd[:, 0]
    W = np.diag([noise.std_accel ** 2, noise.std_gyro ** 2, noise.std_position ** 2,
                 noise.ref_std_position ** 2])
    pre, post = [], []  # per tick: map to the control moment, and from it to the next tick
    for t in range(dec):
        m = imu
        if t == 0:
            m = U @ pub @ m if noise.latency_samples == 1 else pub @ U @ m
            m = Rf @ m
        pre.append(fr @ m)
        post.append(Pl @ Ctl)
    Wt = [W if t == 0 else np.diag([W[0, 0], W[1, 1], 0.0, 0.0]) for t in range(dec)]
    return _periodic_response(model, fc, Nx, pre, post, Wt, Ez, Dz, [True] * dec)


def _control_tick(law: np.ndarray, nf: int, ne: int, NZ: int, iu, i_f, iz):
    """The control tick's map of the augmented state from the law's rows ``law`` (u, then the
    filter's ``nf`` rows, then the ``ne`` errors): ``(Ctl, Ez, Dz)`` — the tick's matrix, the
    errors at the control moment and their change since the last control tick."""
    Ctl = np.eye(NZ)
    Ctl[iu, :] = law[0]
    if nf:
        Ctl[i_f, :] = law[1:1 + nf]
    Ctl[iz, :] = law[1 + nf:]
    Ez = law[1 + nf:].copy()
    Dz = Ez.copy()
    Dz[:, iz] -= np.eye(ne)
    return Ctl, Ez, Dz


def _periodic_response(model: LoopModel, fc: int, Nx: int, pre, post, Wt, Ez, Dz,
                       counted) -> NoiseResponse:
    """The steady noise response of a periodic sampled loop: over one period of ticks ``k``
    the augmented state ``Z = (X, w)`` maps by ``pre[k]`` to the tick's moment and by
    ``post[k]`` to the next tick, with white noise ``w`` of covariance ``Wt[k]``.  The
    monodromy on ``X = Z[:Nx]`` and the noise it gathers give the periodic Lyapunov solution;
    the errors' variance (``Ez``) and that of their change per control step (``Dz``) are
    averaged over the ticks where ``counted[k]`` (the control moments).  NaN when unstable."""
    from scipy.linalg import solve_discrete_lyapunov

    ne = Ez.shape[0]
    NZ = pre[0].shape[0]
    Phi, Q = np.eye(Nx), np.zeros((Nx, Nx))
    for k in range(len(pre)):
        M = post[k] @ pre[k]
        A_, B_ = M[:Nx, :Nx], M[:Nx, Nx:]
        Phi = A_ @ Phi
        Q = A_ @ Q @ A_.T + B_ @ Wt[k] @ B_.T
    if float(np.max(np.abs(np.linalg.eigvals(Phi)))) >= 1.0:
        nan = np.full(ne, np.nan)
        return NoiseResponse(model.axis, model.errors, nan, nan, nan)
    P = solve_discrete_lyapunov(Phi, Q)
    var, dvar = np.zeros(ne), np.zeros(ne)
    nc = sum(bool(c) for c in counted)
    for k in range(len(pre)):
        Sg = np.zeros((NZ, NZ))
        Sg[:Nx, :Nx], Sg[Nx:, Nx:] = P, Wt[k]
        if counted[k]:
            Sm = pre[k] @ Sg @ pre[k].T
            var += np.diag(Ez @ Sm @ Ez.T) / nc
            dvar += np.diag(Dz @ Sm @ Dz.T) / nc
        M = post[k] @ pre[k]
        P = M[:Nx] @ Sg @ M[:Nx].T
    rms, rstep = np.sqrt(np.maximum(var, 0.0)), np.sqrt(np.maximum(dvar, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        rate = np.where(rms > 0, rstep * fc / (2.0 * np.pi * rms), 0.0)
    return NoiseResponse(model.axis, model.errors, rms, rstep, rate)



@dataclass(frozen=True)
class StateNoise:
    """The white noise of a state sensor (:class:`~blfquad.sensors.state.QuadrotorSensor`, a
    waypoint mission's ``[sensor]``) as the covariance model of :func:`noise_response` sees it.

    The sensor measures every state directly — position, velocity (world frame, measured, not
    differenced), attitude (a small body rotation) and body rate — and adds to each sample an
    independent Gaussian draw of the stated standard deviation; the sample reaches the law
    ``latency_samples`` samples late and is held until the next.  SI units.

    Attributes
    ----------
    sensor_rate : int
        Hz: one noise draw per sample.
    std_position : float
        m, per axis.
    std_velocity : float
        m/s, per axis.
    std_attitude : float
        rad, the small body rotation per axis (at level: roll, pitch, yaw).
    std_rate : float
        rad/s, per body axis.
    latency_samples : int
        Samples between capture and delivery (0 for a waypoint mission's sensor).
    """

    sensor_rate: int
    std_position: float = 0.0
    std_velocity: float = 0.0
    std_attitude: float = 0.0
    std_rate: float = 0.0
    latency_samples: int = 0

    def __post_init__(self):
        _rate("StateNoise.sensor_rate", self.sensor_rate)
        for k in ("std_position", "std_velocity", "std_attitude", "std_rate"):
            v = getattr(self, k)
            if not np.isfinite(v) or v < 0:
                raise ValueError(f"StateNoise.{k} must be a finite number >= 0, got {v!r}")
        if int(self.latency_samples) != self.latency_samples or self.latency_samples < 0:
            raise ValueError(f"StateNoise.latency_samples must be an integer >= 0, got "
                             f"{self.latency_samples!r}")

    @property
    def noisy(self) -> bool:
        """Whether any channel carries noise."""
        return any((self.std_position, self.std_velocity, self.std_attitude, self.std_rate))

    @classmethod
    def of(cls, sensor, control_rate: int) -> StateNoise:
        """From a :class:`~blfquad.sensors.state.QuadrotorSensor` (its ``std`` per channel and
        its rate; ``rate = None`` samples at ``control_rate``, Hz)."""
        from ..sensors.state import STATE_NOISE, QuadrotorSensor
        if not isinstance(sensor, QuadrotorSensor):
            raise TypeError(f"StateNoise.of takes a QuadrotorSensor, got "
                            f"{type(sensor).__name__}")
        std = np.asarray(sensor.std, float)
        pos, vel, att, om = (float(np.max(std[STATE_NOISE.slice(f)]))
                             for f in ("pos", "vel", "att", "omega"))
        rate = control_rate if sensor.rate is None else sensor.rate
        return cls(int(rate), pos, vel, att, om)

    def channel_std(self, state: str) -> float:
        """The noise std of a :class:`LoopModel` measured state by name (``"p"``, ``"z"``: m;
        ``"v"``, ``"v_z"``: m/s; an angle: rad; a rate: rad/s; a mirrored ``"-…"`` alike)."""
        name = state.lstrip("-")
        if name in ("p", "z"):
            return float(self.std_position)
        if name in ("v", "v_z"):
            return float(self.std_velocity)
        if name in ("theta", "phi", "psi"):
            return float(self.std_attitude)
        if name in ("omega", "rate"):
            return float(self.std_rate)
        raise ValueError(f"StateNoise: no noise channel for the measured state {state!r}")


def _state_noise_response(model: LoopModel, control_rate: int,
                          noise: StateNoise) -> NoiseResponse:
    """:func:`noise_response` for a :class:`StateNoise` sensor: :func:`sampled_loop`'s timing
    (base tick ``1/lcm(f_c, f_s)``, a FIFO of ``L`` samples, the held sample read at each
    control tick) with the noise ``n`` added to each capture, ``y = C x + n``."""
    if model.fast:
        raise NotImplementedError(f"StateNoise: a state sensor has no fresh channels, the loop "
                                  f"model reads rows {model.fast} afresh")
    fc, fs = _rate("control_rate", control_rate), int(noise.sensor_rate)
    L = int(noise.latency_samples)
    base = fc * fs // math.gcd(fc, fs)
    ce, se = base // fc, base // fs
    hyper = base // math.gcd(fc, fs)
    n, ny, nf, ne = model.A.shape[0], model.C.shape[0], model.F.shape[0], model.E.shape[0]
    ix = np.arange(n)
    iu = n
    iy = np.arange(n + 1, n + 1 + ny)
    ib = [np.arange(n + 1 + ny * (k + 1), n + 1 + ny * (k + 2)) for k in range(L)]
    i_f = np.arange(n + 1 + ny * (L + 1), n + 1 + ny * (L + 1) + nf)
    iz = np.arange(n + 1 + ny * (L + 1) + nf, n + 1 + ny * (L + 1) + nf + ne)
    Nx = int(iz[-1]) + 1
    iw = np.arange(Nx, Nx + ny)
    NZ = Nx + ny
    std = np.array([noise.channel_std(model.states[j]) for j in range(ny)])
    S = np.eye(NZ)  # sensor tick: capture C x + n
    first = iy if L == 0 else ib[0]
    if L:
        S[iy, :] = 0.0
        S[iy, ib[-1]] = np.eye(ny)
        for k in range(L - 1, 0, -1):
            S[ib[k], :] = 0.0
            S[ib[k], ib[k - 1]] = np.eye(ny)
    S[first, :] = 0.0
    S[np.ix_(first, ix)] = model.C
    S[first, iw] = 1.0
    yf = np.r_[iy, i_f]
    rows = np.vstack([model.K, model.F, model.E]) if nf else np.vstack([model.K, model.E])
    law = np.zeros((rows.shape[0], NZ))
    law[:, yf] = rows
    Ctl, Ez, Dz = _control_tick(law, nf, ne, NZ, iu, i_f, iz)
    Ad, Bd = zoh(model.A, model.B, 1.0 / base)
    Pl = np.eye(NZ)
    Pl[np.ix_(ix, ix)] = Ad
    Pl[ix, iu] = Bd[:, 0]
    W = np.diag(std ** 2)
    zero = np.zeros((ny, ny))
    pre, post, Wt, ctl = [], [], [], []
    for k in range(hyper):
        pre.append(S if k % se == 0 else np.eye(NZ))
        Wt.append(W if k % se == 0 else zero)
        ctl.append(k % ce == 0)
        post.append(Pl @ Ctl if k % ce == 0 else Pl)
    return _periodic_response(model, fc, Nx, pre, post, Wt, Ez, Dz, ctl)


#: The noise condition's budget: expected exceedances of any barriered error per flight.
NOISE_BUDGET = 0.01


def expected_exceedances(sigma: float, rate: float, bound: float, mean: float,
                         duration: float) -> float:
    """Expected number of times a stationary Gaussian error of RMS ``sigma`` about ``mean``,
    with Rice's zero-crossing rate ``rate`` (Hz, per side), leaves ``(−bound, bound)`` in
    ``duration`` s: ``T ν (e^{−(k−μ)²/2σ²} + e^{−(k+μ)²/2σ²})`` (Rice's formula for the
    up-crossings of a level; each exit is one up-crossing of ``|e|``).  ``inf`` for a ``nan``
    sigma (an unstable loop)."""
    if not np.isfinite(sigma):
        return float("inf")
    if sigma <= 0:
        return 0.0 if abs(mean) < bound else float("inf")
    a = math.exp(-0.5 * ((bound - mean) / sigma) ** 2)
    b = math.exp(-0.5 * ((bound + mean) / sigma) ** 2)
    return float(duration * rate * (a + b))


# --------------------------------------------------------------------------------------------
# the vertical loop's payload transients (issue #23, docs/design.md "Payload steps")
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PayloadTransition:
    """One payload step of a mission, at rest and level: the true mass jumps ``before → after``.

    Attributes
    ----------
    kind : str
        ``"pick"`` (``after > before``) or ``"drop"``.
    mass_before, mass_after : float
        True total masses, kg.
    moment : tuple of float
        ``(M_x, M_y)`` (N·m, ≥ 0): the moment about ``O`` that holds the carried payload's
        centre of mass, ``Δm g (|r_y|, |r_x|)`` — what the attitude loop delivers up to the
        release and must still be able to deliver through it (the thrust floor of
        :func:`moment_thrust_floor`).
    label : str
    """

    kind: str
    mass_before: float
    mass_after: float
    moment: tuple = (0.0, 0.0)
    label: str = ""


@dataclass(frozen=True)
class PayloadResponse:
    """The z loop's predicted response to one :class:`PayloadTransition` (model, not a flight).

    Attributes
    ----------
    transition : PayloadTransition
    peak : float
        Largest ``|z|/k_z`` from the step until ``duration`` (dimensionless; ≥ 1: the bound is
        left, the flight would end there).
    z_before, z_after : float
        Hover points of the two masses, m (:func:`hover_point`).
    thrust_min, thrust_max : float
        Smallest and largest collective thrust the law commands, ``m̄ (g + ν_z)``, N (before
        the allocator's clip).
    w_min, w_max : float
        Smallest and largest rotor speed flown, rad/s (after the motor lag).
    thrust_floor : float
        The floor of :func:`moment_thrust_floor` for the transition's moment, N.
    """

    transition: PayloadTransition
    peak: float
    z_before: float
    z_after: float
    thrust_min: float
    thrust_max: float
    w_min: float
    w_max: float
    thrust_floor: float

    @property
    def usage(self) -> float:
        """How much of its allowance the step uses (dimensionless; ≤ 1 meets the rule).

        Pick-up: ``margin_z · peak`` is not known here, so this is ``2 · peak`` for
        ``margin_z = 2`` — use :func:`payload_usage` for another margin.  Drop:
        ``2 − T_min/T_floor`` (1 at the floor, 2 with no thrust left)."""
        return payload_usage(self, DEFAULT_Z_MARGIN)


def payload_usage(r: PayloadResponse, margin_z: float = DEFAULT_Z_MARGIN) -> float:
    """The allowance a :class:`PayloadResponse` uses: ``margin_z · peak`` at a pick-up (1 at
    ``k_z/margin_z``), ``max(margin_z · peak, 2 − T_min/T_floor)`` at a drop (1 at the floor,
    2 when the command reaches zero thrust).  Dimensionless, ≤ 1 meets the rule."""
    u = margin_z * r.peak
    if r.transition.kind == "drop":
        floor = max(r.thrust_floor, 1e-9)
        u = max(u, 2.0 - r.thrust_min / floor)
    return float(u)


def moment_thrust_floor(vehicle, moment) -> float:
    """The smallest collective thrust (N) at which the allocator can deliver ``±M_x, ±M_y``
    (yaw 0) with every rotor at or above ``w_min``.

    With ``A`` the allocation matrix (:func:`~blfquad.models.rotors.allocation_matrix`,
    ``wrench = A w²``), the rotors' squared speeds are ``w² = A⁻¹ (T, M_x, M_y, 0) =
    T a + b(M)``; every sign pattern of the moment needs ``T a_i + b_i ≥ w_min²``, so
    ``T_floor = max_{signs, i} (w_min² − b_i)/a_i``.  On a plus layout this is
    ``2 max(|M_x|, |M_y|)/l + 4 k_f w_min²``.

    Parameters
    ----------
    vehicle : QuadrotorConfig or str
    moment : array_like, shape (2,)
        ``(M_x, M_y)``, N·m.
    """
    from ..models.rotors import allocation_matrix

    v = _vehicle(vehicle)
    Ainv = np.linalg.inv(allocation_matrix(v))
    a = Ainv[:, 0]
    mx, my = (abs(float(x)) for x in np.ravel(moment))
    wmin2 = v.min_rot_velocity ** 2
    worst = 0.0
    for sx in (-1.0, 1.0):
        for sy in (-1.0, 1.0):
            b = Ainv @ np.array([0.0, sx * mx, sy * my, 0.0])
            worst = max(worst, float(np.max((wmin2 - b) / a)))
    return worst


@njit(cache=True)
def _payload_kernel(z, l1, l2, w0, a, k, kdot, mode, robust, form, E_p, mbar, d_p, eps_p, kf,
                    m1, wlo, whi, wlo2, whi2, tu, td, h, sub, steps, peak, tmin, tmax, wmin,
                    wmax):
    """The z loop of :func:`payload_responses` for each candidate ``i``: from height error
    ``z[i]`` at rest with rotor speeds ``w0`` (4,), ``steps`` control steps of the law with
    gains ``l1[i], l2[i]`` (``ν_z`` of :func:`_nu_z_law`, the error clipped inside the bound)
    held over ``sub`` RK4 steps of ``h`` s of ``m1 z̈ = k_f Σ w² − m1 g`` and the rotors' lags;
    writes the largest ``|z|/k`` (from ``peak[i]`` on), the commanded thrust's and the rotor
    speeds' extremes into ``peak, tmin, tmax, wmin, wmax`` (n,).  Compiled because it was most
    of a mission's design (as a numpy loop, 10 of the 14 s a warm ``blfquad reproduce`` spent
    designing, under cProfile)."""
    g = GRAVITY
    zmax = k * (1 - 1e-9)  # the law beyond the bound: see peak
    wc = np.empty(4)
    w = np.empty(4)
    kw = np.empty((4, 4))
    for i in range(z.shape[0]):
        lam, g2 = l1[i], l2[i]
        zi, vz = z[i], 0.0
        for j in range(4):
            w[j] = w0[j]
        pk, t_lo, t_hi, w_lo, w_hi = peak[i], np.inf, -np.inf, wmin[i], wmax[i]
        for _ in range(steps):
            zl = min(max(zi, -zmax), zmax)
            nu = _nu_z_law(zl, vz, lam, g2, k, kdot, mode, robust, form, E_p, mbar, d_p,
                           eps_p)[0]
            Tc = mbar * (g + nu)
            t_lo, t_hi = min(t_lo, Tc), max(t_hi, Tc)
            for j in range(4):
                c = math.sqrt(min(max(Tc * a[j], wlo2), whi2))
                wc[j] = min(max(c, wlo), whi)
            for _ in range(sub):
                # the four RK4 stages: z̈ in v1..v4 (m/s²), the rotors' rates in kw[s] (rad/s²)
                v1 = _payload_stage(vz, w, w, 0.0, wc, kf, m1, g, tu, td, kw, 0)
                v2 = _payload_stage(vz + 0.5 * h * v1, w, kw[0], 0.5 * h, wc, kf, m1, g, tu,
                                    td, kw, 1)
                v3 = _payload_stage(vz + 0.5 * h * v2, w, kw[1], 0.5 * h, wc, kf, m1, g, tu,
                                    td, kw, 2)
                v4 = _payload_stage(vz + h * v3, w, kw[2], h, wc, kf, m1, g, tu, td, kw, 3)
                zi = zi + h / 6 * (vz + 2 * (vz + 0.5 * h * v1) + 2 * (vz + 0.5 * h * v2)
                                   + (vz + h * v3))
                vz = vz + h / 6 * (v1 + 2 * v2 + 2 * v3 + v4)
                for j in range(4):
                    w[j] = w[j] + h / 6 * (kw[0, j] + 2 * kw[1, j] + 2 * kw[2, j] + kw[3, j])
                pk = max(pk, abs(zi) / k)
                w_lo = min(w_lo, min(w[0], w[1], w[2], w[3]))
                w_hi = max(w_hi, max(w[0], w[1], w[2], w[3]))
        peak[i], tmin[i], tmax[i], wmin[i], wmax[i] = pk, t_lo, t_hi, w_lo, w_hi


@njit(cache=True, inline="always")
def _payload_stage(vz, w, dw, step, wc, kf, m1, g, tu, td, kw, s):
    """One RK4 stage of :func:`_payload_kernel` at rotor speeds ``w + step · dw``: writes the
    rotors' rates into ``kw[s]`` and returns ``z̈`` (``vz`` is the stage's own ż)."""
    acc = 0.0
    for j in range(4):
        wj = w[j] + step * dw[j] if step != 0.0 else w[j]
        acc += wj * wj
        kw[s, j] = (wc[j] - wj) / (tu if wc[j] > wj else td)
    return kf * acc / m1 - g


def payload_responses(vehicle, gains: RobustGains, mode, transition: PayloadTransition,
                      control_rate: int, lambda1_z=None, lambda2_z=None,
                      physics_rate: int | None = None, duration: float = 2.0,
                      motor_scale: float = 1.0, robust: bool = True) -> list:
    """The z loop's response to a payload step, for one or many ``(Λ1p,z, Λ2p,z)``.

    A small nonlinear simulation of the vertical loop alone (docs/design.md "Payload steps"):
    level, horizontal errors zero, reference at rest, the vehicle at the hover point of
    ``mass_before`` with its rotors at the speed that carries it; at ``t = 0`` the mass becomes
    ``mass_after``.  The law is the RSB/full-state/SMC z law with its barrier, ``Λ1p,z``,
    ``Λ2p,z``, ``ρ_p(‖ν̄‖) sat(z_2, ε_p)`` in and outside the layer and ``m̄``, sampled and held
    at ``control_rate``; the command ``T_c = m̄ (g + ν_z)`` goes through the allocation
    (``w_c,i² = T_c (A⁻¹)_{i1}`` clipped to ``[w_min², w_max²]``) and each rotor's lag
    ``ẇ = (w_c − w)/τ_up|down``; ``m z̈ = k_f Σ w² − m g``, RK4 at ``physics_rate``.
    Neglected: the horizontal loops, attitude, the payload's centre-of-mass shift, wind,
    sensor noise and latency.

    Parameters
    ----------
    vehicle : QuadrotorConfig or str
    gains : RobustGains
    mode : {"rsb", "smc", "full_state"} or int
    transition : PayloadTransition
    control_rate, physics_rate : int
        Hz; the physics rate a multiple of the control rate (default the smallest one from
        1 kHz up).
    lambda1_z, lambda2_z : array_like, shape (n,), optional
        Candidate z gains (1/s); default the gains' own.
    duration : float
        s after the step.
    motor_scale : float
        Factor on both motor time constants.
    robust : bool

    Returns
    -------
    list of PayloadResponse
        One per candidate (``n``).  A candidate whose hover point does not exist for one of the
        masses gets ``peak = inf``.
    """
    from ..models.rotors import allocation_matrix

    mode = _mode(mode)
    v = _vehicle(vehicle)
    fc = _rate("control_rate", control_rate)
    # default: the smallest multiple of the control rate from 1 kHz up (RK4 at >= 1 kHz)
    fp = fc * max(1, -(-1000 // fc)) if physics_rate is None else _rate("physics_rate",
                                                                         physics_rate)
    if fp % fc:
        raise ValueError(f"physics_rate {fp} Hz is not a multiple of control_rate {fc} Hz")
    l1 = np.atleast_1d(np.asarray(gains.lambda1_p[2] if lambda1_z is None else lambda1_z, float))
    l2 = np.atleast_1d(np.asarray(gains.lambda2_p[2] if lambda2_z is None else lambda2_z, float))
    l1, l2 = np.broadcast_arrays(l1, l2)
    l1, l2 = l1.astype(float).copy(), l2.astype(float).copy()
    n = l1.size
    k = gains.position_bound[2]
    m0, m1 = (_positive("mass", x) for x in (transition.mass_before, transition.mass_after))
    tr = transition
    floor = moment_thrust_floor(v, tr.moment)
    a = np.linalg.inv(allocation_matrix(v))[:, 0]
    wlo, whi = v.min_rot_velocity, v.max_rot_velocity
    zb = np.full(n, np.nan)
    za = np.full(n, np.nan)
    valid = np.isfinite(l1) & np.isfinite(l2) & (l1 > 0) & (l2 > 0)  # RobustGains' rule
    for i in np.flatnonzero(valid):
        try:
            zb[i] = _hover_z(gains, mode, m0, robust, float(l1[i]), float(l2[i]))
            za[i] = _hover_z(gains, mode, m1, robust, float(l1[i]), float(l2[i]))
        except ValueError:
            pass
    ok = np.isfinite(zb) & np.isfinite(za)
    z = np.where(ok, zb, 0.0)
    wlo2, whi2 = wlo ** 2, whi ** 2
    w0 = np.sqrt(np.clip(m0 * GRAVITY * a, wlo2, whi2))  # carries m0 at rest
    peak = np.abs(z) / k
    tmin, tmax = np.full(n, np.inf), np.full(n, -np.inf)
    wmin, wmax = np.full(n, w0.min()), np.full(n, w0.max())
    _payload_kernel(z, l1, l2, w0, a, k, gains.velocity_bound[2], mode, robust,
                    RHO_FORMS.index(gains.rho_form), gains.E_p, gains.mass,
                    gains.disturbance_p, gains.eps_p, v.motor_constant, m1, wlo, whi, wlo2, whi2,
                    v.time_constant_up * motor_scale, v.time_constant_down * motor_scale,
                    1.0 / fp, fp // fc, int(round(duration * fc)), peak, tmin, tmax, wmin, wmax)
    peak = np.where(ok, peak, np.inf)
    return [PayloadResponse(tr, float(peak[i]), float(zb[i]), float(za[i]), float(tmin[i]),
                            float(tmax[i]), float(wmin[i]), float(wmax[i]), floor)
            for i in range(n)]


@dataclass(frozen=True)
class ZDesign:
    """What :func:`design_payload_z` chose for the z loop and why.

    Attributes
    ----------
    lambda1_z, lambda2_z : float
        The chosen ``Λ1p,z``, ``Λ2p,z``, 1/s.
    usage : float
        Worst :func:`payload_usage` over the transitions at the choice (≤ 1: the rule is met).
    gain_margin : float
        Smallest classical gain margin of the z loop over the transitions' masses.
    feasible : bool
        Whether some candidate met every requirement.
    responses : tuple of PayloadResponse
        At the choice, one per transition.
    note : str
    """

    lambda1_z: float
    lambda2_z: float
    usage: float
    gain_margin: float
    feasible: bool
    responses: tuple
    note: str


def z_candidates(gains: RobustGains) -> tuple[np.ndarray, np.ndarray]:
    """The grid :func:`design_payload_z` searches, stated before flight: ``Λ1p,z`` the base value
    and 0.25, 0.5, 1, 2, 4 1/s; ``Λ2p,z`` 16 values geometric from a quarter to 8 × the base
    (to 3 significant digits; both 1/s).  Returns the candidates as two arrays of the same shape
    (n,)."""
    l1 = np.unique(np.r_[gains.lambda1_p[2], 0.25, 0.5, 1.0, 2.0, 4.0])
    grid = np.geomspace(gains.lambda2_p[2] / 4, gains.lambda2_p[2] * 8, 16)
    l2 = np.unique(np.r_[gains.lambda2_p[2], [float(f"{x:.3g}") for x in grid]])
    a, b = np.meshgrid(l1, l2, indexing="ij")
    return a.ravel(), b.ravel()


@one_blas_thread()
def design_payload_z(vehicle, gains: RobustGains, mode, transitions, control_rate: int,
                     sensor_rate: int | None = None, latency: float = 0.0,
                     margin: float = DEFAULT_MARGIN, margin_z: float = DEFAULT_Z_MARGIN,
                     motor_scale: float = 1.0, robust: bool = True) -> ZDesign:
    """Choose ``Λ1p,z``, ``Λ2p,z`` for the mission's payload steps, before flight.

    The rule (docs/design.md "Payload steps"): over the grid of :func:`z_candidates`, keep the
    candidates whose z loop (:func:`loop_model` axis ``"z"``, sampled as flown) has the gain
    margin ``margin`` at every mass of the transitions; for each, predict every transition with
    :func:`payload_responses` and its :func:`payload_usage` (pick-up: ``margin_z · peak|z|/k_z``;
    drop: also ``2 − T_min/T_floor``, the thrust floor of :func:`moment_thrust_floor` for the
    transition's holding moment).  If some candidates meet every usage ≤ 1, the one with the
    smallest ``Λ1p,z`` (changed from the base only if needed), then the smallest ``Λ2p,z`` (the
    least gain that does, leaving the most room for what the model leaves out: sensor noise
    reaches the thrust in proportion to it); else the one with the smallest worst usage (the best
    compromise; ``feasible`` is False and the note says by how much it misses).

    Parameters
    ----------
    vehicle : QuadrotorConfig or str
    gains : RobustGains
        The law as designed so far (``ε_p`` chosen).
    mode : {"rsb", "smc", "full_state"} or int
    transitions : sequence of PayloadTransition
    control_rate : int
        Hz.
    sensor_rate : int, optional
        Hz, for the gain margin.
    latency : float
        s, for the gain margin.
    margin : float
        Required gain margin of the z loop (default 2, 6 dB).
    margin_z : float
        Required ``k_z / max|z|`` at a payload step (default 2).
    motor_scale : float
    robust : bool
    """
    trs = list(transitions)
    if not trs:
        raise ValueError("transitions must name at least one payload step")
    margin_z = _positive("margin_z", margin_z)
    l1, l2 = z_candidates(gains)
    masses = sorted({round(m, 9) for t in trs for m in (t.mass_before, t.mass_after)})
    resp = [payload_responses(vehicle, gains, mode, t, control_rate, l1, l2,
                              motor_scale=motor_scale, robust=robust) for t in trs]
    use = np.array([[payload_usage(r[j], margin_z) for r in resp] for j in range(l1.size)])
    worst = use.max(1)
    cache: dict[int, float] = {}

    def gm_of(i: int) -> float:  # the z loop's smallest gain margin over the masses
        if i not in cache:
            gi = replace(gains, lambda1_p=(*gains.lambda1_p[:2], float(l1[i])),
                         lambda2_p=(*gains.lambda2_p[:2], float(l2[i])))
            try:
                cache[i] = min(gain_margin(vehicle, gi, mode, m, control_rate, sensor_rate,
                                           latency, motor_scale, axis="z", robust=robust)
                               for m in masses)
            except ValueError:  # no hover point for a mass: the loop cannot carry it
                cache[i] = 0.0
        return cache[i]

    # preference: Λ1p,z changed only if needed (smallest first), then the least Λ2p,z
    met = sorted(np.flatnonzero(worst <= 1.0), key=lambda i: (l1[i], l2[i]))
    j = next((int(i) for i in met if gm_of(int(i)) >= margin), None)
    feasible = j is not None
    if j is None:
        j = next((int(i) for i in np.argsort(worst, kind="stable") if gm_of(int(i)) >= margin),
                 None)
    if j is None:
        raise ValueError(f"no z gains on the grid keep the z loop's gain margin {margin:g}")
    i = j
    rs = tuple(r[j] for r in resp)
    bad = max(range(len(trs)), key=lambda n: use[j, n])
    what = (f"peak |z|/k_z = {rs[bad].peak:.2f}" if trs[bad].kind == "pick" or
            margin_z * rs[bad].peak >= 2.0 - rs[bad].thrust_min / max(rs[bad].thrust_floor, 1e-9)
            else f"thrust command down to {rs[bad].thrust_min:.2f} N against the floor "
                 f"{rs[bad].thrust_floor:.2f} N")
    if feasible:
        note = (f"Λ1p,z = {l1[i]:.3g}, Λ2p,z = {l2[i]:.3g} 1/s: every payload step inside its "
                f"allowance (Λ1p,z changed only if needed, then the least Λ2p,z; worst "
                f"{use[j, bad]:.2f} at {trs[bad].label}: {what}; z gain margin {gm_of(i):.2f})")
    else:
        note = (f"no z gains meet every payload step (k_z/{margin_z:g} at each pick-up, the thrust "
                f"floor at each drop): best compromise Λ1p,z = {l1[i]:.3g}, Λ2p,z = {l2[i]:.3g} "
                f"1/s uses {use[j, bad]:.2f} of the allowance at {trs[bad].label} ({what}); "
                f"z gain margin {gm_of(i):.2f}")
    return ZDesign(float(l1[i]), float(l2[i]), float(worst[j]), float(gm_of(i)), feasible, rs,
                   note)


def compile_kernels() -> None:
    """Compile (or load from Numba's cache) what a design runs compiled: the payload-step
    kernel of :func:`payload_responses` and the z law's terms it calls from Python, by one
    short payload step of the default gains on the Pelican, typed as a design calls them.  A
    first run's warm-up calls it (:func:`blfquad.thesis.cli.warm_up`), so that the second
    process that designs afterwards (:class:`~blfquad.background.Beside`) finds them cached
    (:func:`kernel_cached`) instead of compiling them beside this one."""
    payload_responses("pelican", RobustGains(), "rsb", PayloadTransition("pick", 1.0, 1.2), 500,
                      duration=0.01)


def kernel_cached() -> bool:
    """Whether the design's compiled payload-step kernel (:func:`payload_responses`) is in
    Numba's on-disk cache, as this source compiles it (a design then compiles nothing)."""
    return is_cached(_payload_kernel) is True
