"""Saturation-aware robust BLF laws: ``rsb-aw`` and ``fsblf-aw`` (issue #16).

The robust laws of :mod:`blfquad.controllers.robust` demand unbounded thrust as a position error
nears its bound; the rotors clip the demand and the law, unaware, keeps asking.  These variants
wrap the same compiled law (:func:`~blfquad.controllers.robust.static_robust_step`: nothing of
it is re-implemented) with an **auxiliary system driven by the saturation excess**, in the manner of
Chen, Ge & Ren (2011), "Robust attitude control of helicopters with actuator dynamics using neural
networks", and of the command-filtered BLF designs that followed (an auxiliary state ``χ`` fed by
``Δu = sat(u) − u`` that modifies the error the law sees):

1. After each step the law's wrench ``u`` is mapped through the vehicle's allocation
   (:func:`blfquad.models.rotors.allocation_matrix`, the same map the actuator stage uses),
   clipped to ``[ω_min², ω_max²]`` per rotor (or allocated attitude first, when the vehicle's
   ``allocation`` is ``"attitude-priority"``) and mapped back: ``T_sat`` is the thrust the rotors
   will deliver.  The thrust excess, as an acceleration along the current body z axis, is::

       Δ = (T_sat − T) R e3 / m̄                     (world frame, m/s²)

2. A second-order auxiliary system per world axis, held over each control interval::

       χ̇2 = −c χ2 + Δ,      χ̇1 = −c χ1 + χ2,      |χ1,i| ≤ κ k_p,i

3. The law tracks the *modified* reference ``p_d + χ1`` (velocity ``v_d + χ̇1``, acceleration
   ``a_d + χ̈1``, all exact derivatives of the filter), i.e. its barrier acts on
   ``z̃ = z_p − χ1``.  When the rotors cannot deliver, ``χ1`` moves the reference the way the
   vehicle is being pushed, so the barrier stops demanding what is not there; when ``Δ = 0``,
   ``χ`` decays as ``e^{−ct}`` and the law is the plain robust law again.

The tracking error ``e`` reported (and monitored against the bounds) is the error to the **true**
reference, ``z_p = p − p_d``; the attitude error is the law's own (to its desired attitude).
Where ``z̃`` itself, or one of the law's own barriered errors (``z_q``; for the full-state law
also ``z_2p``, ``z_2q``), reaches its bound the law is undefined and the command is NaN: the
engine ends the flight there ("command not finite").

4. **Attitude first** (``aw_priority``, off by default): the wrench delivered is the
   deliverable one nearest the law's (:func:`prioritize`): roll and pitch moments kept, the yaw
   moment cut only as far as needed, the collective thrust moved into the band of thrusts that
   keeps every rotor in range; ``Δ`` is then this thrust change.  Per-rotor clipping in the
   actuator stage (what :class:`~blfquad.models.rotors.RotorAllocator` does to the plain laws)
   sacrifices the moments at full thrust — the RSB loses its attitude within 0.5 s of picking
   up a heavy payload that way.  Attitude first keeps the attitude through such a pick-up (and
   sinks instead), but on the thrust-limit campaign it left a bound in 39 of 40 runs against 30
   for the auxiliary system alone, mostly the attitude right after the heavy payload's drop
   (``docs/actuator_limits.md``), so it is an option, not the default.

What it guarantees, and what it does not.  Without saturation (``Δ ≡ 0`` from the start) it *is*
the robust law, with its theorem.  Under saturation the law keeps ``|z̃_i| < k_p,i`` as long as
the robust law's assumptions hold for the modified reference (its derivatives are bounded:
``|χ1| ≤ κ k_p`` by the clamp, ``χ2`` by ``sup|Δ|/c``); the true error then obeys only
``|z_p,i| < k_p,i + |χ1,i| ≤ (1 + κ) k_p,i`` — *the original bound is not guaranteed while the
rotors saturate*, and no law can guarantee it when the rotors cannot produce the needed wrench.
What the auxiliary system buys is that the demand is bounded by the rotors' reach rather than by
``1/(k² − z²)``: it trades bound-keeping for staying controllable.  The moments' saturation is
not fed back (only the thrust's), and the clamp ``κ`` keeps the modified error inside the law's
domain only approximately (``|z̃| ≤ |z_p| + κ k_p``).  ``docs/actuator_limits.md`` measures it.
"""

from __future__ import annotations

import numpy as np
from numba import carray, njit

from .. import layout as L
from ..models.quadrotor import load_vehicle
from ..models.rotors import allocate_attitude_priority, pack_allocation
from ..rotations import quat_to_rot
from ..sim.scratch import stack_f64
from .base import MissionLike
from .robust import FullStateBLFController, RobustGains, RSBController, static_robust_step

#: the auxiliary block, appended after the robust law's own parameters; its offset is cp[-1]
AW_PARAMS = L.Layout("saturation.params", "auxiliary block of aw_robust_step (after the law's)", [
    L.Field("n_memory", (), "", "length of the robust law's memory (its memory comes first)"),
    L.Field("c", (), "1/s", "auxiliary-system rate c"),
    L.Field("kappa", (), "", "clamp of χ1 as a fraction of the position bound"),
    L.Field("mass", (), "kg", "nominal mass"),
    L.Field("k_p", 3, "m", "position bounds"),
    L.Field("priority", (), "flag", "1: deliver the attitude-first wrench, 0: the law's own"),
    L.Field("k_e", 12, "m, rad, m/s, rad/s", "the law's own error bounds (k_p, k_q[, k_2p, k_2q])"),
    L.Field("n_guard", (), "", "how many of them end the flight (NaN command) when reached"),
    L.Field("allocation", L.QA_N, "", "allocation parameters (layout rotors.allocation)"),
    L.Field("start", (), "", "where the block starts in cp (read as cp[-1])"),
])
_A_NR, _A_C = AW_PARAMS.offsets("n_memory", "c")
_A_KAPPA, _A_MBAR = AW_PARAMS.offsets("kappa", "mass")
_A_K, _A_PRIORITY = AW_PARAMS.offsets("k_p", "priority")
_A_KE, _A_NGUARD = AW_PARAMS.offsets("k_e", "n_guard")
_A_AP = AW_PARAMS.offset("allocation")
_A_N = _A_START = AW_PARAMS.offset("start")
#: the auxiliary memory, after the robust law's
AW_MEMORY = L.Layout("saturation.memory", "auxiliary memory of aw_robust_step (after the law's)", [
    L.Field("init", (), "flag", "1 once the first step has run"),
    L.Field("t", (), "s", "time of the last step"),
    L.Field("chi1", 3, "m", "auxiliary state χ1"),
    L.Field("chi2", 3, "m/s", "auxiliary state χ2"),
    L.Field("delta", 3, "m/s^2", "Δ held over the next interval"),
])
_M_INIT, _M_T = AW_MEMORY.offsets("init", "t")
_M_CHI1, _M_CHI2, _M_DELTA = AW_MEMORY.offsets("chi1", "chi2", "delta")
_M_N = AW_MEMORY.n


@njit(cache=True)
def thrust_excess(u, ap):
    """``T_sat − T`` (N): the thrust the rotors deliver for wrench ``u`` (4,) through the
    allocation ``ap`` (layout ``QA_*``), minus the thrust commanded: clipped per rotor, or
    through :func:`~blfquad.models.rotors.allocate_attitude_priority` when ``ap[QA_MODE]`` says
    so (the vehicle's ``allocation``)."""
    if ap[L.QA_MODE] == L.QA_MODE_ATTITUDE_PRIORITY:
        w = carray(stack_f64(4), (4,))
        sat = carray(stack_f64(4), (4,))  # L.SAT_N; the statistics are the engine's, not ours
        for j in range(4):
            sat[j] = 0.0
        allocate_attitude_priority(u, ap, w, sat)
        d = -u[0]
        for i in range(4):
            d += ap[L.QA_A0 + i] * w[i] * w[i]
        return d
    lo = ap[L.QA_W_MIN] ** 2
    hi = ap[L.QA_W_MAX] ** 2
    d = 0.0
    for i in range(4):
        w2 = 0.0
        for j in range(4):
            w2 += ap[L.QA_AINV0 + 4 * i + j] * u[j]
        # row 0 of A: the thrust of each rotor's w²; only the clipped part counts (exactly 0
        # when nothing is clipped, so the law is then bit for bit the robust law)
        if w2 > hi:
            d += ap[L.QA_A0 + i] * (hi - w2)
        elif w2 < lo:
            d += ap[L.QA_A0 + i] * (lo - w2)
    return d


@njit(cache=True)
def _thrust_band(u0, mx, my, mz, ap):
    """The collective thrusts ``[T_lo, T_hi]`` (N) with which moments ``(mx, my, mz)`` keep every
    rotor's ``w²`` inside ``[ω_min², ω_max²]`` (``T_lo > T_hi``: none does)."""
    lo = ap[L.QA_W_MIN] ** 2
    hi = ap[L.QA_W_MAX] ** 2
    t_lo, t_hi = -1e300, 1e300
    for i in range(4):
        a = ap[L.QA_AINV0 + 4 * i]  # w² per newton of thrust (> 0 for a quadrotor)
        m = (ap[L.QA_AINV0 + 4 * i + 1] * mx + ap[L.QA_AINV0 + 4 * i + 2] * my
             + ap[L.QA_AINV0 + 4 * i + 3] * mz)
        t_lo = max(t_lo, (lo - m) / a)
        t_hi = min(t_hi, (hi - m) / a)
    return t_lo, t_hi


@njit(cache=True)
def prioritize(u, ap, out):
    """The wrench ``out`` (4,) nearest ``u`` that the rotors can deliver, attitude first.

    Roll and pitch moments are kept, the yaw moment is scaled down only as far as needed, and
    the collective thrust takes what is left: it is moved into the band of thrusts with which
    every rotor stays inside ``[ω_min, ω_max]`` (:func:`_thrust_band`).  Only when roll and
    pitch alone do not fit are they scaled down too (yaw then 0).  ``out = u`` whenever ``u``
    is deliverable.  The allocation ``ap`` has the layout ``QA_*``.
    """
    mx, my, mz = u[L.QU_M0], u[L.QU_M0 + 1], u[L.QU_M0 + 2]
    t_lo, t_hi = _thrust_band(u[0], mx, my, mz, ap)
    if t_lo > t_hi:
        lo_s, hi_s = 0.0, 1.0  # the largest share of the yaw moment that fits
        b_lo, b_hi = _thrust_band(u[0], mx, my, 0.0, ap)
        if b_lo <= b_hi:
            for _ in range(30):
                mid = 0.5 * (lo_s + hi_s)
                a, b = _thrust_band(u[0], mx, my, mid * mz, ap)
                if a <= b:
                    lo_s = mid
                else:
                    hi_s = mid
            mz *= lo_s
        else:  # roll and pitch alone do not fit: scale them, no yaw
            mz = 0.0
            for _ in range(30):
                mid = 0.5 * (lo_s + hi_s)
                a, b = _thrust_band(u[0], mid * mx, mid * my, 0.0, ap)
                if a <= b:
                    lo_s = mid
                else:
                    hi_s = mid
            mx *= lo_s
            my *= lo_s
        t_lo, t_hi = _thrust_band(u[0], mx, my, mz, ap)
    out[0] = min(max(u[0], t_lo), t_hi)
    out[1], out[2], out[3] = mx, my, mz


@njit(cache=True)
def aux_advance(c, dt, chi1, chi2, delta, bound):
    """Advance ``χ̇2 = −c χ2 + Δ``, ``χ̇1 = −c χ1 + χ2`` exactly over ``dt`` with ``Δ`` held
    (zero-order hold), per axis, then clamp ``|χ1,i| ≤ bound[i]``."""
    a = np.exp(-c * dt)
    for i in range(3):
        x1, x2, d = chi1[i], chi2[i], delta[i]
        s = d / c                     # χ2's equilibrium
        chi2[i] = s + (x2 - s) * a
        # χ1 of the cascade: χ1(t) = s/c + (x1 − s/c) a + (x2 − s) dt a
        chi1[i] = s / c + (x1 - s / c) * a + (x2 - s) * dt * a
        if chi1[i] > bound[i]:
            chi1[i] = bound[i]
        elif chi1[i] < -bound[i]:
            chi1[i] = -bound[i]


@njit(cache=True)
def aw_robust_step(t, y, r, cp, mem, u, e):
    """Saturation-aware robust step (engine controller signature; module docstring)."""
    off = int(cp[cp.shape[0] - 1])
    nr = int(cp[off + _A_NR])
    c = cp[off + _A_C]
    mbar = cp[off + _A_MBAR]
    ap = cp[off + _A_AP: off + _A_AP + L.QA_N]
    bound = carray(stack_f64(3), (3,))
    for i in range(3):
        bound[i] = cp[off + _A_KAPPA] * cp[off + _A_K + i]
    m = mem[nr:]
    chi1 = m[_M_CHI1:_M_CHI1 + 3]
    chi2 = m[_M_CHI2:_M_CHI2 + 3]
    delta = m[_M_DELTA:_M_DELTA + 3]
    if m[_M_INIT] == 0.0:
        m[_M_INIT] = 1.0
        m[_M_T] = t
        for i in range(3):
            chi1[i] = chi2[i] = delta[i] = 0.0
    dt = t - m[_M_T]
    m[_M_T] = t
    if dt > 0.0:
        aux_advance(c, dt, chi1, chi2, delta, bound)
    rm = carray(stack_f64(18), (18,))  # a literal: the stack slots are sized at compile time
    for j in range(L.QR_N):
        rm[j] = r[j]
    for i in range(3):
        d1 = -c * chi1[i] + chi2[i]           # χ̇1
        d2 = -c * chi2[i] + delta[i]          # χ̇2
        rm[i] += chi1[i]
        if abs(chi1[i]) >= bound[i] and d1 * chi1[i] > 0.0:
            continue                          # held at the clamp: no outward rate
        rm[L.QR_V0 + i] += d1
        rm[L.QR_A0 + i] += -c * d1 + d2             # χ̈1
    static_robust_step(t, y, rm, cp, mem[:nr], u, e)  # the anti-windup laws are static
    outside = False
    # the barriers' domain: z̃ = z_p − χ1, then (rsb-aw) the law's own z_q
    for i in range(min(e.shape[0], int(cp[off + _A_NGUARD]))):
        if abs(e[i]) >= cp[off + _A_KE + i]:
            outside = True
    for i in range(3):                        # the error to the TRUE reference
        e[i] = y[i] - r[i]
    if outside:  # a barrier's own domain |z̃| < k is left: the law is undefined there
        for j in range(4):
            u[j] = np.nan
        return
    # attitude first: the deliverable wrench nearest the law's, and its thrust change, fed to
    # the auxiliary system over the next interval
    R = carray(stack_f64(9), (3, 3))
    quat_to_rot(y[L.QX_Q0:L.QX_Q0 + 4], R)
    if cp[off + _A_PRIORITY] != 0.0:
        w = carray(stack_f64(4), (4,))
        prioritize(u, ap, w)
        dT = w[L.QU_THRUST] - u[L.QU_THRUST]
        for j in range(4):
            u[j] = w[j]
    else:
        dT = thrust_excess(u, ap)
    for i in range(3):
        delta[i] = dT * R[i, 2] / mbar


class _SaturationAware:
    """The auxiliary-system wrapper shared by the saturation-aware laws (module docstring).

    Parameters
    ----------
    gains : RobustGains, optional
        The robust law's gains, bounds and nominal model.
    vehicle : RotorGeometry or str, optional
        The vehicle whose allocation and rotor limits the law anticipates (default the Pelican);
        a vehicle name loads its file.
    aw_rate : float
        ``c`` of the auxiliary system, 1/s (> 0).
    aw_limit : float
        ``κ``: ``|χ1,i| ≤ κ k_p,i`` (≥ 0; 0 turns the auxiliary system off).
    aw_priority : bool
        Deliver the attitude-first wrench of :func:`prioritize` instead of leaving the clipping
        to the actuator stage (default ``False``: on the thrust-limit campaign it left a bound
        more often, ``docs/actuator_limits.md``).
    **overrides
        Any :class:`RobustGains` field.
    """

    #: keywords this wrapper takes besides the RobustGains fields (:meth:`_mission_options`)
    own_options = ("aw_rate", "aw_limit", "aw_priority")
    #: leading errors whose bound, once reached, ends the flight with a NaN command
    guarded_errors = 3

    def __init__(self, gains: RobustGains | None = None, *, vehicle=None, aw_rate: float = 4.0,
                 aw_limit: float = 0.5, aw_priority: bool = False, **overrides):
        super().__init__(gains, **overrides)  # type: ignore[call-arg]
        if not (np.isfinite(aw_rate) and aw_rate > 0):
            raise ValueError(f"{type(self).__name__}.aw_rate must be > 0 1/s, got {aw_rate!r}")
        if not (np.isfinite(aw_limit) and aw_limit >= 0):
            raise ValueError(f"{type(self).__name__}.aw_limit must be >= 0, got {aw_limit!r}")
        self.vehicle = load_vehicle(vehicle or "pelican") if vehicle is None or \
            isinstance(vehicle, str) else vehicle
        if not isinstance(aw_priority, (bool, np.bool_)):
            raise ValueError(f"{type(self).__name__}.aw_priority must be true or false, got "
                             f"{aw_priority!r}")
        self.aw_rate, self.aw_limit = float(aw_rate), float(aw_limit)
        self.aw_priority = bool(aw_priority)

    @classmethod
    def _mission_options(cls, mission: MissionLike, gains: dict) -> dict:
        """Its own options out of ``gains``, and the mission's vehicle (whose rotors it
        anticipates)."""
        own = super()._mission_options(mission, gains)  # type: ignore[misc]
        own.update({n: gains.pop(n) for n in cls.own_options if n in gains})
        own["vehicle"] = mission.vehicle
        return own

    @property
    def step_fn(self):
        return aw_robust_step

    def params(self) -> np.ndarray:
        base = super().params()  # type: ignore[misc]
        g = self.gains  # type: ignore[attr-defined]
        block = np.zeros(AW_PARAMS.n)
        block[_A_NR] = len(super().initial_memory())  # type: ignore[misc]
        block[_A_C] = self.aw_rate
        block[_A_KAPPA] = self.aw_limit
        block[_A_PRIORITY] = 1.0 if self.aw_priority else 0.0
        k = self.error_bounds()[1]  # type: ignore[attr-defined]
        block[_A_KE:_A_KE + k.shape[0]] = k
        block[_A_NGUARD] = self.guarded_errors
        block[_A_MBAR] = g.mass
        block[_A_K:_A_K + 3] = g.position_bound
        block[_A_AP:_A_AP + L.QA_N] = pack_allocation(self.vehicle)
        block[_A_START] = base.shape[0]  # where the block starts
        return np.ascontiguousarray(np.r_[base, block])

    def initial_memory(self) -> np.ndarray:
        return np.r_[super().initial_memory(), np.zeros(_M_N)]  # type: ignore[misc]

    def auxiliary_state(self) -> np.ndarray:
        """``(χ1, χ2)`` (m, m/s), shape (6,), after the last :meth:`update`."""
        mem = self._mem  # type: ignore[attr-defined]
        if mem is None:
            raise RuntimeError("no update() yet: the auxiliary system starts at the first command")
        nr = len(super().initial_memory())  # type: ignore[misc]
        return mem[nr + _M_CHI1: nr + _M_CHI2 + AW_MEMORY.size("chi2")].copy()


class RSBAWController(_SaturationAware, RSBController):
    """The chapter-3 robust BLF (RSB) with the thrust-saturation auxiliary system (``rsb-aw``).

    See the module docstring for the formulation and what it guarantees.  Unlike the RSB it
    flies on after its true error leaves the mission's bound (it is monitored and counted as a
    violation all the same): its barrier acts on ``z̃ = z_p − χ1``, and a flight ends (a
    non-finite command) only when ``z̃`` leaves ``|z̃| < k_p`` or ``z_q`` leaves ``|z_q| < k_q``,
    where the law is undefined.
    """

    name = "rsb-aw"
    stop_on_violation = False
    guarded_errors = 6  # z̃ and z_q


class FullStateBLFAWController(_SaturationAware, FullStateBLFController):
    """The chapter-4 full-state BLF with the thrust-saturation auxiliary system (``fsblf-aw``).

    The twelve reported errors: ``z_p`` to the true reference, ``z_q``, and the law's own
    ``z_2p``, ``z_2q`` (to the modified reference).  Like the full-state law it stops at the
    first violation of any of them (its barriers on ``z_q``, ``z_2`` are undefined beyond), and
    at ``|z̃| ≥ k_p``.  Not yet flown on a mission it keeps (the tray's printed gains end both
    laws within a second).
    """

    name = "fsblf-aw"
    stop_on_violation = True
