"""Pre-flight feasibility of a mission against the vehicle's rotor-speed limits (issue #16).

A barrier-Lyapunov law demands unbounded input as an error nears its bound; the rotors clip it
and the theorem's guarantee is void from then on.  This module says, before flying, how much of
each bound a controller can use before its demand leaves the rotors' range, and whether the
mission is achievable at all.  It evaluates the controller's own compiled step (the function
that flies in the engine, :attr:`Controller.step_fn`, with fresh memory at each evaluation) on
chosen states and maps each wrench to rotor speeds through the vehicle's allocation
(:func:`blfquad.models.rotors.allocation_matrix`).

What "worst case" covers — three questions, each along the mission's reference sampled at
``rate`` Hz:

1. **Physics** (per payload phase, true mass): the wrench the *vehicle* needs to follow the
   reference, whatever the controller — thrust ``‖m (a_d + g e3) − F_drag − F_ext‖`` and the
   moment ``c × T e3`` about the hub plane's centre that holds the payload's centre-of-mass
   offset ``c`` — with the rotor H-force drag ``F_drag = −4 ω_h c_d (v_d − w)`` (horizontal part,
   hover rotor speed ``ω_h``) in the strongest wind the mission states (its mean and each gust or
   gust fault, wherever it occurs), mapped to rotor speeds.  A negative margin here means no
   controller can fly the mission.
2. **The law on the reference**: the controller's wrench with zero tracking error (position and
   velocity on the reference, attitude equal to the law's own desired attitude, body rates from
   the reference's yaw rate).
3. **The law at its bounds** (the *feasible fraction*): for each error axis and both signs, the
   error is pushed from zero toward its bound — a position offset along that world axis with the
   attitude following the law's desired attitude (the reference's attitude where the law's force
   points down: rotors cannot pull, and turning over is not flying), or a rotation of the body about
   that body axis away from the desired attitude — and the fraction ``|e_i| / k_i`` of the bound
   (the error *the controller reports*) at which the demand first leaves ``[ω_min, ω_max]`` is found
   by a scan and bisection (to about 1e-3 of the bound).  A fraction of 1 means the demand stays
   within the rotors up to 0.999 of the bound (up to where the law is defined).

4. **The start transient**: the law's command at the first control step, from the mission's start
   (or a given one) and under its ``[engage]`` if any (:meth:`~blfquad.sim.engage.Engage.at_engage`:
   the law then flies a reference through the measured state), mapped through the vehicle's
   allocation (``"clip"`` or ``"attitude-priority"``, :mod:`blfquad.models.rotors`): per body
   axis the commanded moment against the largest moment about that axis alone deliverable at
   the collective the allocation flies (the commanded one clamped to the rotors' range under
   ``"clip"``; any collective under ``"attitude-priority"``, which shifts it to make room), the
   three moments at once the same way, and the thrust against the rotors' range.  A ratio above
   1 is a demand the rotors cannot deliver at engage (:class:`StartDemand`).
5. **The loop-gain margin** of a robust law (:func:`blfquad.analysis.loop.loop_margin`): ``G*/G``
   of the hover loop model at the payload phase where it is smallest, flagged below
   :data:`LOOP_MARGIN_FLAG`.

Also reported per phase is the **operating fraction**: the vertical error (fraction of ``k_z``,
negative below the reference) at which the law's vertical force balances the true required one —
where a law flying a nominal mass ``m̄ ≠ m`` settles on a hover.  Above 1 in magnitude the law
cannot carry the phase's load inside its bound.

What it does **not** cover: velocity and body-rate errors (they are zero in every probe), several
errors at once, the command filter's transients (its memory starts at rest at every evaluation,
so ``q̇_d`` of roll and pitch is zero), rotor lag, sensor noise, the transient of a payload pick-up
or drop, the rotors' rolling moments and the attitude-dependence of the drag.  The outer loop's
force vector is recovered from three evaluations at attitudes with independent body z axes;
that uses the one property every wrench law of blfquad has, that the collective thrust is the
law's force projected on the current body z axis (``u1 = τ_p · R e3``) and that the force does not
depend on the attitude — checked at each point (:class:`FeasibilityError` otherwise).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial
from typing import Any

import numpy as np

from .. import layout as L
from ..config import check_feasibility_size
from ..controllers.attitude import desired_attitude
from ..models.quadrotor import GRAVITY
from ..models.rotors import ALLOCATIONS, allocation_matrix, virtual_speed
from ..rotations import euler_to_quat_np, quat_to_rot_np
from .loop import LoopMargin, loop_margin, mission_payload_transitions, mission_timing

#: fractions of the bound scanned before the bisection (the law is undefined at 1)
SCAN = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.85, 0.9, 0.95, 0.97, 0.99, 0.995, 0.999)


#: ``G*/G`` of the hover loop model below which a robust law's loop is flagged.  The hover model
#: is within 5 % of flown *hover* boundaries, but the pipe mission's flown boundary lies 0–16 %
#: below the model's (docs/design.md, "The pipe mission's boundary": model / mission up to 1.16),
#: so a loop is passed only when the model's margin covers the largest measured gap to a flown
#: mission; set from those boundary scans, before any campaign was judged against it.
LOOP_MARGIN_FLAG = 1.16

#: A start demand (thrust or moment over what the rotors deliver) above this ratio is flagged:
#: 1 is the rotors' authority itself.
START_RATIO_FLAG = 1.0


class FeasibilityError(ValueError):
    """The check cannot evaluate this controller or mission (the message says why)."""


@dataclass(frozen=True)
class RotorLimits:
    """The allocation and the rotor-speed range of a vehicle.

    Attributes
    ----------
    A : ndarray, shape (4, 4)
        ``wrench = A @ w**2`` (N, N·m from (rad/s)²).
    w_min, w_max : float
        Rotor-speed limits, rad/s: for a vehicle whose thrust is a polynomial (the Crazyflies)
        the *virtual* speeds ``sqrt(g(w))`` of :mod:`blfquad.models.rotors`, in which
        ``wrench = A @ v**2`` holds exactly.
    """

    A: np.ndarray
    w_min: float
    w_max: float

    @property
    def A_inv(self) -> np.ndarray:
        inv = self.__dict__.get("_A_inv")
        if inv is None:
            inv = np.linalg.inv(self.A)
            object.__setattr__(self, "_A_inv", inv)
        return inv

    @classmethod
    def of(cls, vehicle) -> RotorLimits:
        """The limits of a :class:`~blfquad.models.rotors.RotorGeometry` (a vehicle config)."""
        if getattr(vehicle, "thrust_linear", 0.0) or getattr(vehicle, "thrust_offset", 0.0):
            lo, hi = virtual_speed(vehicle, [vehicle.min_rot_velocity, vehicle.max_rot_velocity])
            return cls(allocation_matrix(vehicle), float(lo), float(hi))
        return cls(allocation_matrix(vehicle), float(vehicle.min_rot_velocity),
                   float(vehicle.max_rot_velocity))

    def speeds(self, wrench) -> np.ndarray:
        """Signed rotor speeds (4,), rad/s, that deliver ``wrench`` unclipped:
        ``sign(w²) √|w²|`` with ``w² = A⁻¹ wrench`` (negative: a rotor would have to push down)."""
        w2 = self.A_inv @ np.asarray(wrench, float)
        return np.sign(w2) * np.sqrt(np.abs(w2))

    def margins(self, wrench) -> tuple[float, float]:
        """``(w_max − max_i w_i, min_i w_i − w_min)``, rad/s: negative where a limit is exceeded."""
        w = self.speeds(wrench)
        return float(self.w_max - w.max()), float(w.min() - self.w_min)

    def max_thrust(self) -> float:
        """Largest collective thrust with zero moments, N (every rotor at ``w_max``)."""
        return float(self.A[0].sum() * self.w_max ** 2)


@dataclass(frozen=True)
class PhaseDemand:
    """What one payload phase needs of the rotors (true mass, strongest stated wind).

    Attributes
    ----------
    t_start, t_end : float
        The phase, s.
    mass : float
        True total mass, kg.
    thrust_max : float
        Largest required thrust along the reference, N.
    time_worst : float
        When the smallest margin occurs, s.
    margin_max, margin_min : float
        Smallest ``w_max − w_i`` and ``w_i − w_min`` over the phase, rad/s.
    operating_fraction : float
        Vertical error / ``k_z`` at which the law's thrust balances the requirement (largest in
        magnitude over the phase; negative: below the reference; NaN without a position bound;
        ``±inf`` if no error inside the bound balances it).
    """

    t_start: float
    t_end: float
    mass: float
    thrust_max: float
    time_worst: float
    margin_max: float
    margin_min: float
    operating_fraction: float

    @property
    def ok(self) -> bool:
        return self.margin_max >= 0.0 and self.margin_min >= 0.0


@dataclass(frozen=True)
class AxisFraction:
    """The feasible fraction of one error axis in one direction.

    Attributes
    ----------
    axis : str
        ``x y z phi theta psi``.
    sign : int
        +1 or −1: the direction the error was pushed.
    fraction : float
        ``|e| / k`` at which the demand first leaves the rotors' range (smallest over the
        reference samples); 1.0: it never does up to 0.999 of the bound.
    time : float
        The reference time where that smallest fraction occurs, s.
    limit : str
        ``"max"`` or ``"min"``: the rotor limit crossed first (``""`` if none).
    """

    axis: str
    sign: int
    fraction: float
    time: float
    limit: str


@dataclass(frozen=True)
class StartDemand:
    """What the law commands at the first control step and what the rotors can deliver then.

    Attributes
    ----------
    thrust : float
        Commanded collective thrust, N.
    thrust_range : tuple of 2 float
        Collective thrust the rotors deliver with zero moments, ``(T_lo, T_hi)``, N.
    moment : tuple of 3 float
        Commanded body moments about O (x, y, z), N·m.
    authority : tuple of 3 float
        Largest moment about each body axis alone, in the commanded direction, the rotors
        deliver at the allocation's collective (see the module docstring), N·m.
    combined : float
        Commanded moments / the largest multiple of them deliverable at once (1: just fits).
    allocation : str
        ``"clip"`` or ``"attitude-priority"``.
    engaged : bool
        Whether the mission's ``[engage]`` set the reference (the law flies through the measured
        state at ``t = 0``).
    """

    thrust: float
    thrust_range: tuple[float, float]
    moment: tuple[float, float, float]
    authority: tuple[float, float, float]
    combined: float
    allocation: str
    engaged: bool

    @property
    def thrust_ratio(self) -> float:
        """``T / T_hi`` (above 1: more than the rotors give; ``inf`` for ``T < T_lo``)."""
        lo, hi = self.thrust_range
        if self.thrust < lo:
            return float("inf")
        return float(self.thrust / hi)

    @property
    def moment_ratios(self) -> tuple[float, float, float]:
        """``|M_j| / authority_j`` per body axis (0 for no moment, ``inf`` for no authority)."""
        out = []
        for m, a in zip(self.moment, self.authority):
            out.append(0.0 if m == 0.0 else (float("inf") if a <= 0.0 else abs(m) / a))
        return (out[0], out[1], out[2])

    @property
    def ratio(self) -> float:
        """The largest of the thrust, per-axis and combined ratios."""
        return float(max(self.thrust_ratio, *self.moment_ratios, self.combined))

    @property
    def ok(self) -> bool:
        return self.ratio <= START_RATIO_FLAG

    def worst(self) -> str:
        """Which demand gives :attr:`ratio`: ``thrust``, ``Mx``, ``My``, ``Mz`` or ``moments``."""
        names = ("thrust", "Mx", "My", "Mz", "moments")
        vals = (self.thrust_ratio, *self.moment_ratios, self.combined)
        return names[int(np.argmax(vals))]

    def as_dict(self) -> dict[str, Any]:
        return dict(thrust=self.thrust, thrust_range=list(self.thrust_range),
                    moment=list(self.moment), authority=list(self.authority),
                    thrust_ratio=self.thrust_ratio, moment_ratios=list(self.moment_ratios),
                    combined=self.combined, ratio=self.ratio, allocation=self.allocation,
                    engaged=self.engaged, ok=self.ok)


@dataclass
class FeasibilityReport:
    """The result of :func:`check_feasibility` (see the module docstring for what it covers)."""

    mission: str
    controller: str
    limits: RotorLimits
    rate: float
    reference_margin_max: float
    reference_margin_min: float
    reference_time_worst: float
    phases: list[PhaseDemand]
    fractions: list[AxisFraction]
    notes: list[str] = field(default_factory=list)
    start: StartDemand | None = None
    loop: LoopMargin | None = None
    #: the z loop's predicted response to each payload step (controllers.design.PayloadResponse)
    payload_steps: list = field(default_factory=list)
    #: Assumption 2's ``E_p`` of a robust law (NaN otherwise), against each phase's mass ratio
    E_p: float = float("nan")
    nominal_mass: float = float("nan")

    @property
    def start_ok(self) -> bool:
        """The start demand is within the rotors (True when not checked)."""
        return self.start is None or self.start.ok

    @property
    def loop_ok(self) -> bool:
        """``G*/G ≥`` :data:`LOOP_MARGIN_FLAG` (True for a law without a loop model)."""
        return self.loop is None or self.loop.margin >= LOOP_MARGIN_FLAG

    def flags(self) -> list[str]:
        """One short reason per failed check (empty: every check passes)."""
        out = []
        if self.start is not None and not self.start.ok:
            out.append(f"start transient ({self.start.worst()} {self.start.ratio:.2f}x)")
        if self.loop is not None and not self.loop_ok:
            out.append(f"loop gain (G*/G {self.loop.margin:.2f} < {LOOP_MARGIN_FLAG:g} at "
                       f"{self.loop.mass:.3f} kg)")
        if not self.law_feasible_on_reference:
            out.append("law on the reference beyond the rotors")
        for p in self.phases:
            where = f"phase {p.t_start:g}-{p.t_end:g} s, {p.mass:.3f} kg"
            if not p.ok:
                out.append(f"thrust at {where}")
            if abs(p.operating_fraction) >= 1.0:  # NaN compares False: no vertical bound
                out.append(f"operating point at {where} ({p.operating_fraction:+.2f})")
        for r in self.payload_steps:
            if not r.peak < 1.0:  # the z model leaves the bound (inf: no hover point)
                out.append(f"payload step ({r.transition.label}: the z model reaches "
                           f"|z|/k_z {r.peak:.2f})")
        return out

    def warnings(self) -> list[str]:
        """What the theorem's guarantee does not cover although no check predicts a failure:
        Assumption 2's mass ratio per phase (the flights of docs/actuator_limits.md fly through
        it as often as not, so it is reported beside the flags, not among them)."""
        return [f"Assumption 2 mass at phase {p.t_start:g}-{p.t_end:g} s, {p.mass:.3f} kg "
                f"(|m̄/m-1| {self.mass_ratio(p):.3f} > E_p {self.E_p:g})"
                for p in self.phases if not self.assumption2_ok(p)]

    def mass_ratio(self, phase: PhaseDemand) -> float:
        """``|m̄/m − 1|`` of ``phase`` (NaN for a law without a nominal mass)."""
        return float(abs(self.nominal_mass / phase.mass - 1.0))

    def assumption2_ok(self, phase: PhaseDemand) -> bool:
        """Assumption 2 on the mass, ``|m̄/m − 1| ≤ E_p``, holds in ``phase`` (True without
        ``E_p``)."""
        return bool(np.isnan(self.E_p) or self.mass_ratio(phase) <= self.E_p)

    @property
    def physically_feasible(self) -> bool:
        """Every phase's required wrench is within the rotor range."""
        return all(p.ok for p in self.phases)

    @property
    def law_feasible_on_reference(self) -> bool:
        return self.reference_margin_max >= 0.0 and self.reference_margin_min >= 0.0

    @property
    def achievable(self) -> bool:
        """Every check passes (:meth:`flags` is empty): physics and the law on the reference
        are within the rotors, the law's operating point of every phase lies inside its vertical
        bound, the start demand is within the rotors, the loop-gain margin is at least
        :data:`LOOP_MARGIN_FLAG` and the z loop's model keeps every payload step inside the
        bound.  (Assumption 2 is in :meth:`warnings`: no guarantee, but no predicted failure.)"""
        return not self.flags()

    def feasible_fraction(self, axis: str) -> float:
        """The smaller of the two directions' feasible fractions of ``axis``."""
        fs = [f.fraction for f in self.fractions if f.axis == axis]
        if not fs:
            raise KeyError(f"no feasible fraction for axis {axis!r} (known: "
                           f"{sorted({f.axis for f in self.fractions})})")
        return min(fs)

    def phase_rows(self) -> list[dict[str, Any]]:
        g = GRAVITY
        return [dict(phase=f"{p.t_start:g}-{p.t_end:g} s", mass=p.mass, thrust=p.thrust_max,
                     thrust_weight=self.limits.max_thrust() / (p.mass * g),
                     margin_max=p.margin_max, margin_min=p.margin_min, time=p.time_worst,
                     operating=p.operating_fraction, mass_ratio=self.mass_ratio(p),
                     assumption2=self.assumption2_ok(p), ok=p.ok) for p in self.phases]

    def fraction_rows(self) -> list[dict[str, Any]]:
        return [dict(axis=f.axis, sign="+" if f.sign > 0 else "-", fraction=f.fraction,
                     time=f.time, limit=f.limit or "none") for f in self.fractions]

    def as_dict(self) -> dict[str, Any]:
        return dict(mission=self.mission, controller=self.controller, rate_hz=self.rate,
                    w_min=self.limits.w_min, w_max=self.limits.w_max,
                    max_thrust=self.limits.max_thrust(), achievable=self.achievable,
                    physically_feasible=self.physically_feasible,
                    law_feasible_on_reference=self.law_feasible_on_reference,
                    reference_margin_max=self.reference_margin_max,
                    reference_margin_min=self.reference_margin_min,
                    reference_time_worst=self.reference_time_worst,
                    phases=self.phase_rows(), fractions=self.fraction_rows(),
                    feasible_fraction={a: self.feasible_fraction(a) for a in
                                       dict.fromkeys(f.axis for f in self.fractions)},
                    start=None if self.start is None else self.start.as_dict(),
                    loop=None if self.loop is None else dict(
                        G=self.loop.G, G_star=self.loop.G_star, mass=self.loop.mass,
                        margin=self.loop.margin, flag_below=LOOP_MARGIN_FLAG, ok=self.loop_ok),
                    E_p=self.E_p, nominal_mass=self.nominal_mass, flags=self.flags(),
                    warnings=self.warnings(),
                    payload_steps=[dict(step=r.transition.label, peak=r.peak,
                                        thrust_min=r.thrust_min, thrust_max=r.thrust_max,
                                        w_min=r.w_min, w_max=r.w_max)
                                   for r in self.payload_steps],
                    notes=list(self.notes))


# --- evaluating the law ------------------------------------------------------------------------
class _Law:
    """The controller's compiled step, evaluated with fresh memory at each call."""

    def __init__(self, controller):
        if getattr(controller, "plant_kind", None) != "quadrotor" or \
                getattr(controller, "command_level", None) != "wrench":
            raise FeasibilityError(f"controller {getattr(controller, 'name', controller)!r}: the "
                                   f"check needs a quadrotor wrench-level controller")
        if getattr(controller, "python_level", False):
            raise FeasibilityError(f"controller {getattr(controller, 'name', controller)!r}: "
                                   f"a Python-level law (an optimisation solved per step), "
                                   f"which the check cannot evaluate at its thousands of "
                                   f"probes; it checks compiled wrench-level laws (rsb, smc, "
                                   f"fsblf, geometric, ...)")
        self.c = controller
        self.fn = controller.step_fn
        self.cp = controller.params()
        self.u = np.empty(controller.n_command)
        self.e = np.empty(controller.n_error)

    def __call__(self, t, y, r) -> tuple[np.ndarray, np.ndarray]:
        mem = self.c.initial_memory()
        self.fn(float(t), y, r, self.cp, mem, self.u, self.e)
        return self.u.copy(), self.e.copy()


#: three attitudes with independent body z axes (level, pitched +45°, rolled −45°; quaternions
#: w, x, y, z) and the matrix of those axes, rows: ``u1 = F · R e3`` at each gives ``F``
_PROBE_QUATS = (np.array([1.0, 0.0, 0.0, 0.0]),
                np.array([np.cos(np.pi / 8), 0.0, np.sin(np.pi / 8), 0.0]),
                np.array([np.cos(np.pi / 8), -np.sin(np.pi / 8), 0.0, 0.0]))
_PROBE_AXES_INV = np.linalg.inv(np.array([quat_to_rot_np(q)[:, 2] for q in _PROBE_QUATS]))


def _state(p, v, quat, omega) -> np.ndarray:
    y = np.zeros(L.QY_N)
    y[L.QX_POS], y[L.QX_VEL], y[L.QX_QUAT], y[L.QX_OMEGA] = p, v, quat, omega
    return y


def _roll_pitch(R: np.ndarray) -> tuple[float, float]:
    return (float(np.arctan2(R[2, 1], R[2, 2])),
            float(np.arcsin(min(1.0, max(-1.0, -float(R[2, 0]))))))


def _quat_of(R: np.ndarray) -> np.ndarray:
    phi, theta = _roll_pitch(R)
    return euler_to_quat_np(phi, theta, float(np.arctan2(R[1, 0], R[0, 0])))


def _axis_rotation(axis: int, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    i, j = (axis + 1) % 3, (axis + 2) % 3
    R = np.eye(3)
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    return R


class _Probe:
    """States around the reference at one time, and the law's wrench there."""

    def __init__(self, law: _Law, t: float, r: np.ndarray):
        self.law, self.t, self.r = law, t, r
        self.R0: np.ndarray | None = None  # the law's desired attitude on the reference

    def force(self, p, v) -> np.ndarray:
        """The outer loop's force vector (world, N) at position ``p`` and velocity ``v``."""
        u1 = [self.law(self.t, _state(p, v, q, np.zeros(3)), self.r)[0][0] for q in _PROBE_QUATS]
        return _PROBE_AXES_INV @ np.asarray(u1)

    def aligned(self, p, v) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(wrench, error, R_d)`` with the body on the law's desired attitude at ``(p, v)``."""
        f = self.force(p, v)
        Rd = np.empty((3, 3))
        if f[2] <= 0.0 and self.R0 is not None:
            # a force that points down cannot be flown by turning over: the body keeps the
            # attitude of the reference and the law's thrust there is f · R e3 < 0
            u, e = self.law(self.t, self._y(p, v, self.R0), self.r)
            return u, e, self.R0
        desired_attitude(f[0], f[1], f[2], self.r[L.QR_YAW], Rd)
        u, e = self.law(self.t, self._y(p, v, Rd), self.r)
        fn = float(np.linalg.norm(f))
        if abs(float(u[0]) - fn) > 1e-6 * max(1.0, fn):
            raise FeasibilityError(
                f"controller {self.law.c.name!r}: its thrust {u[0]:.6g} N on its own desired "
                f"attitude is not the norm {fn:.6g} N of the force recovered from "
                f"three attitudes (t = {self.t:g} s): the check needs u1 = F · R e3 with F "
                f"independent of the attitude")
        return u, e, Rd

    def _y(self, p, v, R) -> np.ndarray:
        phi, theta = _roll_pitch(R)
        # body rates of the reference's yaw rate: ω = W(φ, θ) (0, 0, ψ̇_d)
        yr = self.r[L.QR_YAW_RATE]
        omega = yr * np.array([-np.sin(theta), np.sin(phi) * np.cos(theta),
                               np.cos(phi) * np.cos(theta)])
        return _state(p, v, _quat_of(R), omega)

    def pushed(self, limits: RotorLimits, i: int, sign: int, s: float
               ) -> tuple[float, str, float]:
        """Error axis ``i`` pushed by ``s`` (m along world axis ``i`` with the body on the law's
        desired attitude, or rad about body axis ``i − 3`` away from it) in direction ``sign``:
        ``(excess beyond the rotor limits rad/s, the limit, |e_i| as the law reports it)``."""
        p, v = self.r[L.QR_POS].copy(), self.r[L.QR_VEL].copy()
        if i < 3:
            p[i] += sign * s
            u, e, _ = self.aligned(p, v)
        else:
            if self.R0 is None:
                raise FeasibilityError("pushed: the reference attitude R0 is not set")
            u, e = self.rotated(self.R0, i - 3, sign * s)
        ex, lim = _excess(limits, u)
        return ex, lim, abs(float(e[i]))

    def rotated(self, Rd, axis: int, angle: float) -> tuple[np.ndarray, np.ndarray]:
        """``(wrench, error)`` on the reference with the body rotated by ``angle`` (rad) about
        body axis ``axis`` away from ``Rd``."""
        R = Rd @ _axis_rotation(axis, angle)
        return self.law(self.t, self._y(self.r[L.QR_POS], self.r[L.QR_VEL], R), self.r)


def _excess(limits: RotorLimits, u) -> tuple[float, str]:
    """How far (rad/s) the wrench's rotor speeds are beyond the limits (≤ 0 inside)."""
    mx, mn = limits.margins(u)
    return (-mx, "max") if -mx >= -mn else (-mn, "min")


def _first_crossing(evaluate, k: float, s_max: float, n_bisect: int = 12):
    """Smallest reported fraction ``|e|/k`` at which ``evaluate(s)`` first leaves the rotor range.

    ``evaluate(s) -> (excess rad/s, limit, |e|)`` for a push parameter ``s`` in ``[0, s_max]``;
    the scan stops where ``|e| ≥ 0.999 k``.  Returns ``(fraction, limit)`` (1.0, "" if never).
    """
    prev = 0.0
    for frac in SCAN[1:]:
        s = frac * s_max
        ex, lim, err = evaluate(s)
        if err >= 0.999 * k:
            return 1.0, ""
        if ex > 0.0:
            lo, hi = prev, s
            for _ in range(n_bisect):
                mid = 0.5 * (lo + hi)
                ex_m, lim_m, _ = evaluate(mid)
                if ex_m > 0.0:
                    hi, lim = mid, lim_m
                else:
                    lo = mid
            _, _, err = evaluate(hi)
            return min(1.0, err / k), lim
        prev = s
    return 1.0, ""


# --- the physics of a phase ---------------------------------------------------------------------
def stated_winds(mission, cfg) -> list[tuple[np.ndarray, np.ndarray]]:
    """``(wind m/s, external force N)`` pairs the mission states: the phase's own and each gust
    or push event applied to it (wherever it occurs in time: the worst is taken)."""
    out = [(np.asarray(cfg.wind, float), np.asarray(cfg.force_ext, float))]
    for ev in mission.events:
        if ev.kind in ("gust", "fault", "push"):
            try:
                c2 = ev.apply(cfg)
            except ValueError:
                continue
            out.append((np.asarray(c2.wind, float), np.asarray(c2.force_ext, float)))
    return out


def rotor_drag(cfg, v, wind) -> tuple[np.ndarray, np.ndarray]:
    """The rotors' aerodynamic wrench on ``cfg`` flying level at velocity ``v`` (world, m/s) in
    ``wind`` (world, m/s), all four rotors at the hover speed ``ω_h`` of ``cfg``.

    Force (world, N): the H-forces ``F_drag = −4 ω_h c_d v⊥`` with ``v⊥ = (v − w)`` without its
    vertical part (the plant's ``h_i = −|w_i| c_d v⊥,i``, :mod:`blfquad.models.quadrotor`).
    Moment about the composite centre of mass ``c`` (N·m, axes of a level body): the H-forces
    act at the hubs, whose mean is ``h e3`` (``h`` the rotor offset above O), so
    ``Σ (r_i − c) × h_i = (h e3 − c) × F_drag``, plus the rolling moments
    ``Σ ℓ_i = −4 ω_h c_r v⊥``.  Returns ``(force, moment)``.
    """
    air = np.asarray(v, float) - np.asarray(wind, float)
    air[2] = 0.0
    wh = cfg.hover_rotor_speed()
    force = -4.0 * wh * cfg.rotor_drag_coefficient * air
    arm = np.array([0.0, 0.0, cfg.rotor_offset_top]) - cfg.com()
    moment = np.cross(arm, force) - 4.0 * wh * cfg.rolling_moment_coefficient * air
    return force, moment


def required_wrench(cfg, r: np.ndarray, wind, force_ext, vertical: bool = False):
    """The wrench (T N, body moments about O N·m) the vehicle ``cfg`` (true mass, payloads) needs
    to follow reference sample ``r`` in ``wind`` (world, m/s) under ``force_ext`` (world, N).

    Thrust: ``‖m (a_d + g e3) − F_drag − F_ext‖`` with the rotor H-force drag ``F_drag`` of
    :func:`rotor_drag` at ``v_d``; moments: ``c × (T e3)`` about O in body axes, which holds
    the composite centre of mass ``c`` (the payload's offset) with the thrust through the hub
    plane.  With
    ``vertical``, returns ``(wrench, F_z)``: also the vertical component of the required force,
    N (the law's operating point compares its own vertical force with it)."""
    m = cfg.total_mass()
    drag = rotor_drag(cfg, r[L.QR_VEL], wind)[0]
    F = m * (np.asarray(r[L.QR_ACC], float) + np.array([0.0, 0.0, cfg.gravity])) - drag \
        - np.asarray(force_ext, float)
    T = float(np.linalg.norm(F))
    c = cfg.com()
    w = np.array([T, c[1] * T, -c[0] * T, 0.0])
    return (w, float(F[2])) if vertical else w


# --- the start transient ----------------------------------------------------------------------
def _largest_scale(b: np.ndarray, d: np.ndarray, lo: float, hi: float,
                   collective: float | None) -> float:
    """The largest ``t ≥ 0`` with every ``b_i c + t d_i`` in ``[lo, hi]`` ((rad/s)²): at the
    given ``collective`` ``c`` (N), or for some ``c`` (``None``); ``inf`` if ``d`` is zero."""
    t = np.inf
    if collective is not None:
        base = b * collective
        if np.any(base < lo * (1 - 1e-12)) or np.any(base > hi * (1 + 1e-12)):
            return 0.0
        for bi, di in zip(base, d):
            if di > 0.0:
                t = min(t, (hi - bi) / di)
            elif di < 0.0:
                t = min(t, (lo - bi) / di)
        return float(max(t, 0.0))
    # some c fits iff (lo - t d_i)/b_i <= (hi - t d_j)/b_j for every pair (i, j)
    for i in range(4):
        for j in range(4):
            h = d[j] / b[j] - d[i] / b[i]
            if h > 0.0:
                t = min(t, (hi / b[j] - lo / b[i]) / h)
    return float(max(t, 0.0))


def moment_authority(limits: RotorLimits, wrench, allocation: str
                     ) -> tuple[tuple[float, float], tuple[float, float, float], float]:
    """What the rotors deliver against a commanded ``wrench`` (4,) (N, N·m).

    Returns
    -------
    thrust_range : (float, float)
        Collective thrust deliverable with zero moments, N.
    authority : (float, float, float)
        Largest moment about each body axis alone, in the commanded direction, N·m: at the
        commanded collective clamped to ``thrust_range`` under ``"clip"`` (which does not move
        the collective), at the best collective under ``"attitude-priority"`` (which does).
    combined : float
        The commanded moments over the largest multiple of them deliverable at once the same way
        (0 for no moment, ``inf`` for none deliverable).
    """
    if allocation not in ALLOCATIONS:
        raise FeasibilityError(f"allocation must be one of {sorted(ALLOCATIONS)}, got "
                               f"{allocation!r}")
    u = np.asarray(wrench, float)
    Ai = limits.A_inv
    b = Ai[:, 0]
    lo, hi = limits.w_min ** 2, limits.w_max ** 2
    T_lo, T_hi = float(np.max(lo / b)), float(np.min(hi / b))
    c = None if allocation == "attitude-priority" else float(min(max(u[0], T_lo), T_hi))
    auth = []
    for j in range(3):
        M = float(u[L.QU_M0 + j])
        direction = Ai[:, L.QU_M0 + j] * (1.0 if M >= 0.0 else -1.0)  # w² per N·m of |M_j|
        auth.append(_largest_scale(b, direction, lo, hi, c))
    t = _largest_scale(b, Ai[:, L.QU_MOMENT] @ u[L.QU_MOMENT], lo, hi, c)
    combined = 0.0 if not np.any(u[L.QU_MOMENT]) else (np.inf if t <= 0.0 else 1.0 / t)
    return (T_lo, T_hi), (auth[0], auth[1], auth[2]), float(combined)


def start_demand(mission, controller, x0=None, vehicle=None) -> StartDemand:
    """The law's command at the first control step and the rotors' authority then.

    Parameters
    ----------
    mission : Mission
        Its reference at ``t = 0``, its ``[engage]`` (if any) and its vehicle.
    controller : Controller
        A quadrotor wrench-level controller built for the mission.
    x0 : ndarray, shape (≥ QY_N,), optional
        The start state (default :meth:`Mission.x0`); taken as measured exactly.
    vehicle : QuadrotorConfig, optional
        The vehicle flown (rotor limits and allocation; default ``mission.vehicle``).
    """
    law = _Law(controller)
    veh = mission.vehicle if vehicle is None else vehicle
    x = mission.x0() if x0 is None else np.asarray(x0, float)
    if x.shape[0] < L.QY_N or not np.all(np.isfinite(x[:L.QY_N])):
        raise FeasibilityError(f"x0 must be a finite state of at least {L.QY_N} values, got "
                               f"shape {x.shape}")
    y = np.ascontiguousarray(x[:L.QY_N])
    r = np.asarray(mission.reference.evaluate(0.0), float)
    engage = getattr(mission, "engage", None)
    if engage is not None:
        r = engage.at_engage(y, r)
    u, _ = law(0.0, y, r)
    if not np.all(np.isfinite(u[:L.QU_N])):
        raise FeasibilityError(f"controller {controller.name!r}: its command at t = 0 is not "
                               f"finite ({u[:L.QU_N]}): the start is outside the law's domain")
    allocation = str(getattr(veh, "allocation", "clip"))
    rng, auth, comb = moment_authority(RotorLimits.of(veh), u[:L.QU_N], allocation)
    moments = (float(u[L.QU_M0]), float(u[L.QU_M0 + 1]), float(u[L.QU_M0 + 2]))
    return StartDemand(float(u[0]), rng, moments, auth, comb,
                       allocation, engage is not None)


# --- the check ----------------------------------------------------------------------------------
def check_feasibility(mission, controller, rate: float = 2.0, name: str | None = None,
                      x0=None, fractions: bool = True) -> FeasibilityReport:
    """The pre-flight feasibility of ``mission`` flown by ``controller`` (module docstring).

    Parameters
    ----------
    mission : Mission
        A loaded mission (:func:`blfquad.studies.load_mission`): its reference, bounds, payload
        phases, wind and vehicle (rotor limits).
    controller : Controller
        A quadrotor wrench-level controller built for the mission
        (:func:`blfquad.studies.build_controller`).
    rate : float
        Reference samples per second, Hz (> 0); the horizon is the mission's duration.
    name : str, optional
        The controller's name in the report (default ``controller.name``).
    x0 : ndarray, optional
        The start state of the start-transient check (default the mission's start).
    fractions : bool
        Scan the feasible fractions (the costly part; default True).  Without it the report's
        ``fractions`` is empty and the verdict does not depend on them (it never does).

    Raises
    ------
    FeasibilityError
        For a controller the check cannot evaluate, or a bad ``rate``.
    """
    if isinstance(rate, bool) or not isinstance(rate, (int, float, np.integer, np.floating)):
        raise TypeError(f"rate must be a number of Hz, got {rate!r} ({type(rate).__name__})")
    if not (np.isfinite(rate) and rate > 0):
        raise FeasibilityError(f"rate must be > 0 Hz, got {rate!r}")
    duration = float(mission.spec.duration)
    try:
        check_feasibility_size(duration, float(rate))  # before any work, as a flight's size
    except ValueError as err:
        raise FeasibilityError(str(err)) from None
    law = _Law(controller)
    limits = RotorLimits.of(mission.vehicle)
    ts = np.arange(0.0, duration + 1e-9, 1.0 / rate)
    refs = mission.reference.evaluate(ts)
    lo_b, hi_b = mission.bounds_for(controller)
    k = np.minimum(-np.asarray(lo_b, float), np.asarray(hi_b, float))[:L.QE_N]
    worst: dict[tuple[int, int], tuple[float, float, str]] = {}
    ref_mx, ref_mn, ref_t = np.inf, np.inf, 0.0
    law_thrust_at: list[tuple[np.ndarray, np.ndarray]] = []  # per sample: (fractions, thrusts)
    # vertical-error fractions of the operating-point curve (linear interpolation between them)
    op_fracs = np.r_[-0.999, -0.99, np.linspace(-0.95, 0.95, 39), 0.99, 0.999]
    for t, r in zip(ts, refs):
        pr = _Probe(law, float(t), r)
        p0, v0 = r[L.QR_POS].copy(), r[L.QR_VEL].copy()
        u0, _, Rd = pr.aligned(p0, v0)
        pr.R0 = Rd
        mx, mn = limits.margins(u0)
        if min(mx, mn) < min(ref_mx, ref_mn):
            ref_t = float(t)
        ref_mx, ref_mn = min(ref_mx, mx), min(ref_mn, mn)
        # the law's thrust against the vertical error, for the operating point
        if np.isfinite(k[2]):
            thr = []
            for f in op_fracs:
                p = p0.copy()
                p[2] += f * k[2]
                thr.append(pr.force(p, v0)[2])
            law_thrust_at.append((op_fracs * k[2], np.asarray(thr)))
        for i in range(L.QE_N if fractions else 0):
            if not np.isfinite(k[i]):
                continue
            for sign in (1, -1):
                s_max = k[i] if i < 3 else np.pi / 2
                frac, lim = _first_crossing(partial(pr.pushed, limits, i, sign), k[i],
                                            s_max)
                key = (i, sign)
                if key not in worst or frac < worst[key][0]:
                    worst[key] = (frac, float(t), lim)
    axis_fractions = [AxisFraction(L.QE_NAMES[i], s, f, tw, lim)
                 for (i, s), (f, tw, lim) in sorted(worst.items(), key=lambda kv: (kv[0][0],
                                                                                    -kv[0][1]))]
    phases = []
    for a, b, cfg in mission.payload_phases():
        sel = [j for j, t in enumerate(ts) if a <= t <= b]
        winds = stated_winds(mission, cfg)
        pmx, pmn, tw, tmax, op = np.inf, np.inf, a, 0.0, 0.0
        for j in sel:
            for wind, fext in winds:
                need, need_z = required_wrench(cfg, refs[j], wind, fext, vertical=True)
                mx, mn = limits.margins(need)
                if min(mx, mn) < min(pmx, pmn):
                    tw = float(ts[j])
                pmx, pmn, tmax = min(pmx, mx), min(pmn, mn), max(tmax, need[0])
                if law_thrust_at:
                    op = _operating(law_thrust_at[j], need_z, k[2], op)
        phases.append(PhaseDemand(float(a), float(b), float(cfg.total_mass()), float(tmax), tw,
                                  float(pmx), float(pmn),
                                  float(op) if law_thrust_at else float("nan")))
    notes = [f"rotor limits {limits.w_min:g}..{limits.w_max:g} rad/s, largest thrust "
             f"{limits.max_thrust():.2f} N; reference sampled at {rate:g} Hz over "
             f"{duration:g} s"]
    start = start_demand(mission, controller, x0)
    loop = loop_margin(mission, controller)
    steps = payload_step_responses(mission, controller)
    gains = getattr(controller, "gains", None)
    E_p = float(getattr(gains, "E_p", np.nan))
    m_bar = float(getattr(gains, "mass", np.nan)) if not np.isnan(E_p) else np.nan
    notes.append(f"start: {'under the mission engage' if start.engaged else 'no engage'}, "
                 f"allocation {start.allocation!r}; loop margin flagged below G*/G = "
                 f"{LOOP_MARGIN_FLAG:g}")
    return FeasibilityReport(mission.name, name or controller.name, limits, float(rate),
                             float(ref_mx), float(ref_mn), ref_t, phases, axis_fractions, notes,
                             start=start, loop=loop, E_p=E_p, nominal_mass=m_bar,
                             payload_steps=steps)


def payload_step_responses(mission, controller) -> list:
    """The z loop's predicted response (:func:`blfquad.controllers.design.payload_responses`,
    a model of the vertical loop alone: docs/design.md "Payload steps") to each payload step of
    ``mission`` (:func:`~blfquad.analysis.loop.mission_payload_transitions`) under the robust
    law ``controller``; ``[]`` for other controllers."""
    from ..controllers.design import payload_responses
    from ..controllers.robust import RobustLaw

    if not isinstance(controller, RobustLaw):
        return []
    fc = mission_timing(mission)[0]
    return [payload_responses(mission.vehicle, controller.gains, int(controller.mode), tr, fc,
                              robust=bool(controller.robust))[0]
            for tr in mission_payload_transitions(mission)]


def _operating(curve, thrust: float, kz: float, current: float) -> float:
    """The signed vertical-error fraction where the law's vertical force (curve over the vertical
    error) meets the required vertical force ``thrust`` (N); the larger in magnitude of it and
    ``current``."""
    dz, thr = curve
    # the thrust falls as the vehicle rises above the reference (dz > 0)
    if thrust > thr[0]:
        f = -np.inf
    elif thrust < thr[-1]:
        f = np.inf
    else:
        j = int(np.flatnonzero(thr >= thrust)[-1])
        j = min(j, len(dz) - 2)
        t0, t1 = thr[j], thr[j + 1]
        w = 0.0 if t0 == t1 else (t0 - thrust) / (t0 - t1)
        f = float((dz[j] + w * (dz[j + 1] - dz[j])) / kz)
    return f if abs(f) > abs(current) else current


def feasibility_text(report: FeasibilityReport, width: int | None = None) -> str:
    """The terminal text of a :class:`FeasibilityReport`: the verdict and two tables, no line
    longer than ``width`` columns (default: the terminal's, :func:`~.tables.terminal_width`;
    lines wrap, and columns that do not fit are left out and named: ``--json`` keeps them)."""
    from .tables import Column, render_table, terminal_width, wrap_text

    w = width or terminal_width()

    verdict = "ACHIEVABLE" if report.achievable else "NOT ACHIEVABLE"
    lines = [f"{report.mission} / {report.controller}: {verdict} "
             f"(physics {'ok' if report.physically_feasible else 'beyond the rotors'}; law on "
             f"the reference {'ok' if report.law_feasible_on_reference else 'beyond the rotors'})",
             *report.notes,
             f"law on the reference: margins w_max - w {report.reference_margin_max:.1f} rad/s, "
             f"w - w_min {report.reference_margin_min:.1f} rad/s (worst at t = "
             f"{report.reference_time_worst:g} s)"]
    st = report.start
    if st is not None:
        mr = st.moment_ratios
        lines.append(
            f"start transient ({'engaged' if st.engaged else 'no engage'}, {st.allocation}): "
            f"thrust {st.thrust:.2f} N of {st.thrust_range[0]:.2f}..{st.thrust_range[1]:.2f} N; "
            f"moment/authority x {mr[0]:.2f}, y {mr[1]:.2f}, z {mr[2]:.2f}, all at once "
            f"{st.combined:.2f} ({'ok' if st.ok else 'BEYOND THE ROTORS'})")
    if report.loop is not None:
        lm = report.loop
        lines.append(f"loop gain: G = {lm.G:.2f} 1/s, model boundary G* = {lm.G_star:.2f} 1/s at "
                     f"{lm.mass:.3f} kg: G*/G = {lm.margin:.2f} "
                     f"({'ok' if report.loop_ok else f'below {LOOP_MARGIN_FLAG:g}: FLAGGED'})")
    for r in report.payload_steps:
        lines.append(f"payload step {r.transition.label}: the z model reaches |z|/k_z "
                     f"{r.peak:.2f}, thrust {r.thrust_min:.2f}..{r.thrust_max:.2f} N, rotors "
                     f"{r.w_min:.0f}..{r.w_max:.0f} rad/s")
    flags, warns = report.flags(), report.warnings()
    lines += [f"flags: {'; '.join(flags) if flags else 'none'}"]
    lines += [f"not covered by the theorem (no failure predicted): {'; '.join(warns)}"] \
        if warns else []
    lines = [wrap_text(ln, w, indent=0, hang=2) for ln in lines]
    lines.append("")
    lines.append(render_table(report.phase_rows(), [
        Column("phase", "payload phase"), Column("mass", "true mass [kg]", ".3f"),
        Column("thrust", "max thrust needed [N]", ".2f"),
        Column("margin_max", "w_max - w [rad/s]", ".1f"),
        Column("margin_min", "w - w_min [rad/s]", ".1f"), Column("time", "worst at [s]", "g"),
        Column("operating", "law's z operating point [e/k]", "+.3f"),
        Column("thrust_weight", "T_max/(m g)", ".2f"), Column("mass_ratio", "|m̄/m-1|", ".3f"),
        Column("assumption2", "<= E_p"), Column("ok", "feasible")], w,
        title="what the vehicle needs (true mass, strongest stated wind)",
        priority=("phase", "ok", "margin_max", "margin_min", "thrust", "mass", "thrust_weight",
                  "mass_ratio", "assumption2", "time"), where="the --json report"))
    lines.append("")
    lines.append(render_table(report.fraction_rows(), [
        Column("axis", "axis"), Column("sign", "dir"),
        Column("fraction", "feasible fraction |e|/k", ".3f"), Column("time", "worst at [s]", "g"),
        Column("limit", "limit hit")], w,
        title="feasible fraction: share of each bound usable before the law's demand leaves the "
              "rotors (1 = none up to 0.999)", where="the --json report"))
    return "\n".join(lines)


# --- after the flight ---------------------------------------------------------------------------
def saturation_near_bounds(result, limits: RotorLimits, within: float = 0.1,
                           tol: float = 1e-9) -> float:
    """Time (s) a flight's rotor command was at or beyond a rotor limit while one of its six
    position/attitude errors was within ``within`` (a fraction) of its bound — where the BLF
    guarantee is most at stake and the rotors were not giving the law what it asked.

    From the recorded samples (``result.u`` held, ``result.e``; so at the record rate, not the
    engine's exact control-rate count of "rotor saturation"): a sample counts when ``w² = A⁻¹ u``
    of some rotor is outside ``[ω_min², ω_max²]`` or within ``tol`` (relative) of either end
    (a saturation-aware law delivers commands exactly at the limit), and some
    ``|e_i| ≥ (1 − within) k_i``.

    Parameters
    ----------
    result : SimResult
        A quadrotor flight (``u`` shape (N, 4), ``e`` shape (N, ≥ 6)).
    limits : RotorLimits
    within : float
        In (0, 1].
    """
    if not (0.0 < within <= 1.0):
        raise ValueError(f"within must be in (0, 1], got {within!r}")
    if result.n < 2:
        return 0.0
    w2 = result.u[:, :L.QU_N] @ limits.A_inv.T
    lo, hi = limits.w_min ** 2, limits.w_max ** 2
    scale = max(hi, 1.0)
    at_limit = np.any((w2 >= hi - tol * scale) | (w2 <= lo + tol * scale), axis=1)
    k = np.minimum(-np.asarray(result.error_lower, float), np.asarray(result.error_upper, float))
    n = min(L.QE_N, k.shape[0], result.e.shape[1])
    near = np.any(np.abs(result.e[:, :n]) >= (1.0 - within) * k[:n], axis=1)
    dt = 1.0 / float(result.rates["record"])
    return float(np.count_nonzero(at_limit & near) * dt)
