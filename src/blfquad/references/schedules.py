"""Time-varying error-bound schedules ("funnels") for the barrier laws (issue #16).

A schedule is a dimensionless factor ``σ(t) > 0`` on a bound: the law keeps ``|z_i| < k_i σ(t)``
where ``k_i`` is the steady bound of the mission (``[bounds]``).  Two shapes:

* :class:`ExponentialSchedule` — ``σ(t) = (σ0 − 1) e^{−λ t} + 1``, i.e. the funnel
  ``k(t) = (k0 − k∞) e^{−λ t} + k∞`` with ``k0 = σ0 k∞``; ``σ̇``, ``σ̈`` analytic.
* :class:`SegmentSchedule` — levels ``σ_0, σ_1, …, σ_n`` held between switch times
  ``τ_1 < … < τ_n``; at ``τ_j`` the factor moves from ``σ_{j−1}`` to ``σ_j`` over the
  transition time ``T`` along the C² quintic smoothstep ``s(x) = 10x³ − 15x⁴ + 6x⁵``
  (``x = (t − τ_j)/T``; ``s'(0) = s'(1) = s''(0) = s''(1) = 0``), so ``k``, ``k̇`` and ``k̈``
  are continuous and bounded: ``|σ̇| ≤ 1.875 |Δσ| / T``, ``|σ̈| ≤ 5.774 |Δσ| / T²``.

What the barrier proof needs of ``k(t)`` (``docs/funnel.md``): ``k``, ``k̇``, ``k̈`` bounded and
``k ≥ k_min > 0``.  Both shapes satisfy it by construction once validated (levels and ``σ0``
> 0, ``λ ≥ 0``, ``T > 0``, switches at least ``T`` apart); the validation also refuses a
relative rate ``max |σ̇/σ|`` above ``max_relative_rate`` (default
:data:`MAX_RELATIVE_RATE`), which would make the extra gain ``κ̄ = √((k̇/k)² + β)`` stiff.

The compiled evaluation :func:`schedule_eval` reads a schedule packed (:meth:`pack`) into a
fixed-length block of :data:`SCHEDULE_SIZE` floats, so a controller can carry it inside its
parameter vector.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .. import layout as L

SCHED_CONST, SCHED_EXP, SCHED_SEGMENTS = 0, 1, 2
#: most levels a segment schedule may have (switch times: one fewer)
MAX_LEVELS = 33
#: one packed schedule (a block of a law's parameters, e.g. robust.params' schedule_p)
SCHEDULE = L.Layout("schedules.schedule", "a packed bound schedule σ(t)", [
    L.Field("kind", (), "code", "SCHED_CONST, SCHED_EXP or SCHED_SEGMENTS"),
    L.Field("sigma0", (), "", "initial value σ0 (exponential)"),
    L.Field("rate", (), "1/s", "decay rate λ (exponential)"),
    L.Field("transition", (), "s", "smooth transition time T (segments)"),
    L.Field("n_levels", (), "", "number of levels (segments)"),
    L.Field("levels", MAX_LEVELS, "", "the levels (segments)"),
    L.Field("times", MAX_LEVELS - 1, "s", "the switch times (segments)"),
])
_S_KIND, _S_S0, _S_LAM = SCHEDULE.offsets("kind", "sigma0", "rate")
_S_T, _S_N, _S_LEV = SCHEDULE.offsets("transition", "n_levels", "levels")
_S_TIM = SCHEDULE.offset("times")
#: length of one packed schedule
SCHEDULE_SIZE = SCHEDULE.n
#: default largest relative rate ``|σ̇/σ|`` a schedule may have, 1/s
MAX_RELATIVE_RATE = 20.0
_SMOOTH_D1 = 1.875                 # max s'(x) = 30 x²(1 − x)² at x = ½
_SMOOTH_D2 = 10.0 / np.sqrt(3.0)   # max |s''(x)| = 60 x(1 − x)(1 − 2x) at x = ½ ± √3/6


@njit(cache=True, inline="always")
def _smoothstep(x):
    """``(s, s', s'')`` of the quintic smoothstep at ``x`` in [0, 1]."""
    x2 = x * x
    return (x2 * x * (10.0 - 15.0 * x + 6.0 * x2), 30.0 * x2 * (1.0 - x) * (1.0 - x),
            60.0 * x * (1.0 - x) * (1.0 - 2.0 * x))


@njit(cache=True)
def schedule_eval(sp, off, t, out):
    """``out[0:3] = (σ, σ̇, σ̈)`` (1, 1/s, 1/s²) at time ``t`` (s) of the schedule packed in
    ``sp[off:off + SCHEDULE_SIZE]``."""
    kind = int(sp[off + _S_KIND])
    if kind == SCHED_EXP:
        s0, lam = sp[off + _S_S0], sp[off + _S_LAM]
        ex = (s0 - 1.0) * np.exp(-lam * t)
        out[0] = ex + 1.0
        out[1] = -lam * ex
        out[2] = lam * lam * ex
        return
    if kind == SCHED_SEGMENTS:
        T = sp[off + _S_T]
        n = int(sp[off + _S_N])
        sig = sp[off + _S_LEV]
        d1 = 0.0
        d2 = 0.0
        for j in range(1, n):
            tj = sp[off + _S_TIM + j - 1]
            if t <= tj:
                break
            dl = sp[off + _S_LEV + j] - sp[off + _S_LEV + j - 1]
            if t >= tj + T:
                sig += dl
                continue
            s, s1, s2 = _smoothstep((t - tj) / T)
            sig += dl * s
            d1 = dl * s1 / T
            d2 = dl * s2 / (T * T)
            break  # switches are at least T apart: no later one has started
        out[0] = sig
        out[1] = d1
        out[2] = d2
        return
    out[0] = 1.0
    out[1] = 0.0
    out[2] = 0.0


@njit(cache=True)
def schedule_eval_many(sp, t, out):
    """:func:`schedule_eval` at every time of ``t`` (N,) into the rows of ``out`` (N, 3)."""
    for i in range(t.shape[0]):
        schedule_eval(sp, 0, t[i], out[i])


def _positive(value, field: str) -> float:
    v = float(value)
    if not np.isfinite(v) or v <= 0:
        raise ValueError(f"{field} must be > 0, got {value!r}")
    return v


class BoundSchedule:
    """Base of the schedules: :meth:`evaluate` (σ, σ̇, σ̈) at times and :meth:`pack`."""

    def pack(self) -> np.ndarray:  # pragma: no cover - overridden
        raise NotImplementedError

    def evaluate(self, t) -> np.ndarray:
        """``(σ, σ̇, σ̈)`` at the times ``t`` (s), shape (len(t), 3), by :func:`schedule_eval`."""
        ts = np.ascontiguousarray(np.atleast_1d(np.asarray(t, float)))
        out = np.empty((ts.shape[0], 3))
        schedule_eval_many(self.pack(), ts, out)
        return out

    def factor(self, t) -> np.ndarray:
        """``σ(t)``, shape (len(t),)."""
        return self.evaluate(t)[:, 0]

    @property
    def is_constant(self) -> bool:
        """Whether ``σ̇ ≡ 0`` (the funnel terms vanish; ``σ`` may still differ from 1)."""
        return False


@dataclass(frozen=True)
class ConstantSchedule(BoundSchedule):
    """``σ ≡ 1``: the static bounds."""

    def pack(self) -> np.ndarray:
        sp = np.zeros(SCHEDULE_SIZE)
        sp[_S_KIND] = SCHED_CONST
        return sp

    @property
    def is_constant(self) -> bool:
        return True


@dataclass(frozen=True)
class ExponentialSchedule(BoundSchedule):
    """``σ(t) = (initial − 1) e^{−rate t} + 1``: starts at ``initial`` times the steady bound
    and converges to it with time constant ``1/rate``.

    Parameters
    ----------
    initial : float
        ``σ0 = k0/k∞`` (> 0; > 1 widens the start, the thesis's "window of feasibility").
    rate : float
        ``λ``, 1/s (≥ 0).
    max_relative_rate : float
        Largest ``|σ̇/σ|`` allowed, 1/s; the schedule's is ``λ |σ0 − 1| / min(σ0, 1)`` (at
        ``t = 0`` for a widened start, ``t → ∞`` for a narrowed one), checked.
    """

    initial: float
    rate: float
    max_relative_rate: float = MAX_RELATIVE_RATE

    def __post_init__(self):
        _positive(self.initial, "schedule.initial")
        lam = float(self.rate)
        if not np.isfinite(lam) or lam < 0:
            raise ValueError(f"schedule.rate must be >= 0 (1/s), got {self.rate!r}")
        rel = lam * abs(self.initial - 1.0) / min(self.initial, 1.0)
        if rel > _positive(self.max_relative_rate, "schedule.max_relative_rate"):
            raise ValueError(f"schedule.rate = {self.rate!r} 1/s with initial = {self.initial!r} "
                             f"gives |k̇/k| up to {rel:.3g} 1/s, above max_relative_rate = "
                             f"{self.max_relative_rate:g} 1/s")

    def pack(self) -> np.ndarray:
        sp = np.zeros(SCHEDULE_SIZE)
        sp[_S_KIND] = SCHED_EXP
        sp[_S_S0] = self.initial
        sp[_S_LAM] = self.rate
        return sp

    @property
    def is_constant(self) -> bool:
        return self.initial == 1.0 or self.rate == 0.0


@dataclass(frozen=True)
class SegmentSchedule(BoundSchedule):
    """Levels between switch times, joined by quintic smoothsteps of ``transition`` s.

    Parameters
    ----------
    levels : sequence of float
        ``σ_0 … σ_n`` (> 0), ``σ_0`` from ``t = −∞``; at most :data:`MAX_LEVELS`.
    times : sequence of float
        ``τ_1 … τ_n`` (s, ``τ_1 ≥ 0``: a flight starts at 0), the start of each transition;
        ``τ_{j+1} ≥ τ_j + transition``.
    transition : float
        ``T`` (s, > 0): each transition ends at ``τ_j + T``.
    max_relative_rate : float
        Largest ``|σ̇/σ|`` allowed, 1/s (bounded by ``1.875 |Δσ| / (T min σ)``, checked).
    """

    levels: tuple
    times: tuple
    transition: float
    max_relative_rate: float = MAX_RELATIVE_RATE

    def __post_init__(self):
        lev = tuple(float(v) for v in np.atleast_1d(np.asarray(self.levels, float)))
        tim = tuple(float(v) for v in np.atleast_1d(np.asarray(self.times, float)))
        object.__setattr__(self, "levels", lev)
        object.__setattr__(self, "times", tim)
        if not 1 <= len(lev) <= MAX_LEVELS:
            raise ValueError(f"schedule.levels must have 1 to {MAX_LEVELS} entries, got {len(lev)}")
        for j, v in enumerate(lev):
            _positive(v, f"schedule.levels[{j}]")
        if len(tim) != len(lev) - 1:
            raise ValueError(f"schedule.times must have one entry fewer than schedule.levels "
                             f"({len(lev) - 1}), got {len(tim)}: {list(tim)}")
        if not all(np.isfinite(tim)):
            raise ValueError(f"schedule.times must be finite, got {list(tim)}")
        if tim and tim[0] < 0.0:  # a flight starts at t = 0: levels[0] holds from there
            raise ValueError(f"schedule.times[0] = {tim[0]:g} s is before the flight starts "
                             f"(t = 0 s): switch times must be >= 0 (levels[0] holds from the "
                             f"start)")
        T = _positive(self.transition, "schedule.transition")
        for j in range(1, len(tim)):
            if tim[j] < tim[j - 1] + T:
                raise ValueError(f"schedule.times[{j}] = {tim[j]:g} s starts before the previous "
                                 f"transition (times[{j - 1}] = {tim[j - 1]:g} s + transition "
                                 f"{T:g} s) has ended")
        top = _positive(self.max_relative_rate, "schedule.max_relative_rate")
        for j in range(1, len(lev)):
            rel = _SMOOTH_D1 * abs(lev[j] - lev[j - 1]) / (T * min(lev[j], lev[j - 1]))
            if rel > top:
                raise ValueError(f"schedule.transition = {T:g} s from level {lev[j - 1]:g} to "
                                 f"{lev[j]:g} (at times[{j - 1}] = {tim[j - 1]:g} s) gives |k̇/k| "
                                 f"up to {rel:.3g} 1/s, above max_relative_rate = {top:g} 1/s")

    def pack(self) -> np.ndarray:
        sp = np.zeros(SCHEDULE_SIZE)
        sp[_S_KIND] = SCHED_SEGMENTS
        sp[_S_T] = self.transition
        sp[_S_N] = len(self.levels)
        sp[_S_LEV:_S_LEV + len(self.levels)] = self.levels
        sp[_S_TIM:_S_TIM + len(self.times)] = self.times
        return sp

    @property
    def is_constant(self) -> bool:
        return len(set(self.levels)) == 1

    @classmethod
    def from_intervals(cls, intervals, tight: float, loose: float, transition: float,
                       max_relative_rate: float = MAX_RELATIVE_RATE) -> SegmentSchedule:
        """Tight (factor ``tight``) over each interval ``(t_in, t_out)``, loose elsewhere.

        Each tightening transition *ends* at ``t_in`` (it starts at ``t_in − transition``) and
        each loosening one starts at ``t_out``, so the whole interval is flown at ``tight``.
        Intervals closer than ``transition`` to each other are merged.
        """
        T = _positive(transition, "schedule.transition")
        spans = sorted((float(a), float(b)) for a, b in intervals)
        merged: list[list[float]] = []
        for a, b in spans:
            if b < a:
                raise ValueError(f"schedule interval ({a:g}, {b:g}) s ends before it starts")
            if merged and a - T < merged[-1][1] + T:
                merged[-1][1] = max(merged[-1][1], b)
            else:
                merged.append([a, b])
        levels, times = [float(loose)], []
        for a, b in merged:
            times += [a - T, b]
            levels += [float(tight), float(loose)]
        return cls(tuple(levels), tuple(times), T, max_relative_rate)


@njit(cache=True, inline="always")
def kappa_bar(sigma, sigma_dot, sigma_ddot, beta):
    """``(κ̄, κ̄̇)`` (1/s, 1/s²) of the funnel law from one schedule sample ``(σ, σ̇, σ̈)``.

    ``a = k̇/k = σ̇/σ`` (the steady bound cancels), ``κ̄ = √(a² + β)``, and
    ``κ̄̇ = a ȧ / κ̄`` with ``ȧ = σ̈/σ − a²``; ``κ̄̇ = 0`` where ``κ̄ = 0`` (``β = 0`` and
    ``k̇ = 0``: the schedules here have ``ȧ = 0`` there too, so ``κ̄`` is C¹ through it).
    """
    a = sigma_dot / sigma
    kb = np.sqrt(a * a + beta)
    if kb > 0.0:
        return kb, a * (sigma_ddot / sigma - a * a) / kb
    return 0.0, 0.0


@njit(cache=True)
def kappa_bar_many(samples, beta, out):
    """:func:`kappa_bar` of every row ``(σ, σ̇, σ̈)`` of ``samples`` (N, 3) into ``out`` (N, 2)."""
    for i in range(samples.shape[0]):
        out[i, 0], out[i, 1] = kappa_bar(samples[i, 0], samples[i, 1], samples[i, 2], beta)
