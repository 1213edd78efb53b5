"""Piecewise-polynomial waypoint trajectories: minimum snap and rest-to-rest minimum jerk.

Formulation (Richter, Bry & Roy 2013, "Polynomial trajectory planning for aggressive quadrotor
flight in dense indoor environments", §3; the cost is Mellinger & Kumar 2011's)
-----------------------------------------------------------------------------------------
Each axis is a piecewise polynomial through the waypoints ``w_0 .. w_{K-1}`` at the times
``t_0 < .. < t_{K-1}``.  To minimise ``∫ (d^r p/dt^r)² dt`` (r = 4: snap, r = 3: jerk) each
segment has degree ``2r - 1`` (7, resp. 5), the degree of the Euler–Lagrange solution
``p^(2r) = 0``.  A segment is fixed by the derivatives of order ``0 .. r-1`` at its two ends
(Hermite interpolation), so the unknowns are those *knot derivatives*, shared by the two
segments meeting at a knot (continuity up to order ``r-1`` holds by construction):

* positions (order 0) are the waypoints;
* at the first and last waypoint and at every *stop* the derivatives ``1 .. r-1`` are zero
  (min-snap: velocity, acceleration, jerk; min-jerk: velocity, acceleration);
* at every other interior waypoint they are free and chosen by minimising the total cost, an
  unconstrained quadratic ``x_fᵀ H_ff x_f + 2 x_fᵀ H_fp x_p`` solved as ``H_ff x_f = -H_fp x_p``.

The optimality conditions of that problem are exactly continuity of the derivatives of order
``r .. 2r-2`` at the free knots, so a min-snap trajectory is C⁶ there, the same trajectory as the
equality-constrained QP with C⁶ continuity imposed (tests check both properties).  This form is
used instead of the KKT system over monomial coefficients because stops and end conditions are
just fixed entries of the knot-derivative vector, and the reduced system is small and symmetric
positive definite.  At a stop the two sides are independent: position .. jerk are continuous
(and zero), snap may jump, as it does at the first and last waypoint.

Each segment is stored in normalised time ``τ = (t - t_i) / T_i ∈ [0, 1]`` (``T_i`` its
duration), which keeps the coefficients O(waypoint spacing) whatever the mission's length; the
``k``-th time derivative is ``q^(k)(τ) / T_i^k``.

Packed parameter vector ``rp`` (read by :func:`piecewise_ref`)
    ``[M, n_p, n_y, t_0 .. t_M, C_pos (M, 3, n_p) row-major, C_yaw (M, n_y) row-major]`` with
    ``M`` segments, ``n_p`` position and ``n_y`` yaw coefficients per segment (ascending powers
    of τ); the counts are stored as floats.
"""

from __future__ import annotations

from functools import cache
from math import factorial

import numpy as np
from numba import njit

from .. import layout as L
from .base import Reference

#: packed parameter vector of :func:`piecewise_ref` (module docstring)
PIECEWISE_PARAMS = L.Layout("references.piecewise", "parameters of piecewise_ref", [
    L.Field("n_segments", (), "", "number of segments m"),
    L.Field("n_pos", (), "", "coefficients per position polynomial"),
    L.Field("n_yaw", (), "", "coefficients per yaw polynomial"),
    L.Field("data", L.REST, "s, m, rad", "the m + 1 knots, then the position and yaw coefficients"),
])
_RP_NSEG, _RP_NPOS = PIECEWISE_PARAMS.offsets("n_segments", "n_pos")
_RP_NYAW, _RP_HEADER = PIECEWISE_PARAMS.offsets("n_yaw", "data")

# first index of position derivative k (k = 0..4) in the quadrotor reference
_POS_DERIV0 = (L.QR_POS.start, L.QR_VEL.start, L.QR_ACC.start, L.QR_JERK.start,
               L.QR_SNAP.start)
_YAW_DERIV = (L.QR_YAW, L.QR_YAW_RATE, L.QR_YAW_ACC)

_SNAP_ORDER = 4  # minimum snap: cost on the 4th derivative, 7th-degree segments
_JERK_ORDER = 3  # minimum jerk: cost on the 3rd derivative, 5th-degree segments


# --- compiled evaluation ------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _poly_deriv(c, off, n, tau, k):
    """``k``-th τ-derivative of ``sum_j c[off + j] τ^j`` (j < n), by Horner's rule."""
    acc = 0.0
    for j in range(n - 1, k - 1, -1):
        fall = 1.0  # j! / (j - k)!
        for i in range(k):
            fall *= j - i
        acc = acc * tau + fall * c[off + j]
    return acc


@njit(cache=True)
def piecewise_ref(t, rp, r):
    """Quadrotor reference (layout ``QR_*``) of a packed piecewise polynomial at time ``t`` (s).

    Position and its first four derivatives and yaw with its first two derivatives are exact
    derivatives of the segment polynomial containing ``t`` (found by bisection on the knots).
    Before ``t_0`` the first waypoint is held, after ``t_M`` the last, with zero derivatives.
    Allocation-free.

    Parameters
    ----------
    t : float
        Time, s.
    rp : ndarray of float64
        Packed parameters (module docstring).
    r : ndarray of float64, shape (QR_N,)
        Output.
    """
    m = int(rp[_RP_NSEG])
    n_p = int(rp[_RP_NPOS])
    n_y = int(rp[_RP_NYAW])
    k0 = _RP_HEADER
    pos0 = k0 + m + 1
    yaw0 = pos0 + 3 * m * n_p
    inv_T = 0.0  # outside the knots every derivative is zero
    if t < rp[k0]:
        seg, tau = 0, 0.0
    elif t > rp[k0 + m]:
        seg, tau = m - 1, 1.0
    else:
        lo, hi = 0, m - 1  # last segment whose start time is <= t
        while lo < hi:
            mid = (lo + hi + 1) // 2
            if rp[k0 + mid] <= t:
                lo = mid
            else:
                hi = mid - 1
        seg = lo
        T = rp[k0 + seg + 1] - rp[k0 + seg]
        tau = (t - rp[k0 + seg]) / T
        inv_T = 1.0 / T
    for a in range(3):
        off = pos0 + (seg * 3 + a) * n_p
        scale = 1.0
        for k in range(5):
            r[_POS_DERIV0[k] + a] = scale * _poly_deriv(rp, off, n_p, tau, k)
            scale *= inv_T
    off = yaw0 + seg * n_y
    scale = 1.0
    for k in range(3):
        r[_YAW_DERIV[k]] = scale * _poly_deriv(rp, off, n_y, tau, k)
        scale *= inv_T


@njit(cache=True)
def _sample(ts, rp, out):
    """``out[i] = piecewise_ref(ts[i])``: many samples in one compiled call.

    The reference is called by name, not passed in: Numba's cache cannot keep functions that
    take other compiled functions as arguments across processes (see ``sim/engine.py``).
    """
    for i in range(ts.shape[0]):
        piecewise_ref(ts[i], rp, out[i])


# --- construction (Python, once per trajectory) ------------------------------------------------
def _falling(j: int, k: int) -> float:
    """``j! / (j - k)!`` (0 when k > j): the factor of the k-th derivative of τ^j."""
    return float(factorial(j) // factorial(j - k)) if k <= j else 0.0


@cache
def _cost_matrix(r: int, n: int) -> np.ndarray:
    """``Q`` with ``cᵀ Q c = ∫₀¹ (d^r q/dτ^r)² dτ`` for ``q = sum_{j<n} c_j τ^j``, shape (n, n)."""
    Q = np.zeros((n, n))
    for i in range(r, n):
        for j in range(r, n):
            Q[i, j] = _falling(i, r) * _falling(j, r) / (i + j - 2 * r + 1)
    Q.flags.writeable = False
    return Q


@cache
def _hermite(r: int) -> tuple[np.ndarray, np.ndarray]:
    """Hermite basis of degree ``2r - 1`` on τ ∈ [0, 1].

    Returns
    -------
    A_inv : ndarray, shape (2r, 2r)
        Coefficients (ascending powers of τ) from the end derivatives
        ``(q(0), .., q^(r-1)(0), q(1), .., q^(r-1)(1))``.
    H0 : ndarray, shape (2r, 2r)
        The cost ``∫₀¹ (q^(r))² dτ`` as a quadratic form in those end derivatives.
    """
    n = 2 * r
    at0 = [[float(factorial(k)) if j == k else 0.0 for j in range(n)] for k in range(r)]
    at1 = [[_falling(j, k) for j in range(n)] for k in range(r)]
    A = np.array(at0 + at1)
    A_inv = np.linalg.inv(A)
    H0 = A_inv.T @ _cost_matrix(r, n) @ A_inv
    for a in (A_inv, H0):
        a.flags.writeable = False
    return A_inv, H0


def _min_derivative_spline(times: np.ndarray, values: np.ndarray, stops: np.ndarray,
                           r: int) -> np.ndarray:
    """Piecewise polynomial of degree ``2r - 1`` minimising ``∫ ||d^r p/dt^r||² dt``.

    Parameters
    ----------
    times : ndarray, shape (K,)
        Strictly increasing knot times, s.
    values : ndarray, shape (K, D)
        Values at the knots (D independent axes).
    stops : ndarray of bool, shape (K,)
        Knots where derivatives ``1 .. r-1`` are zero; must include the first and last.
    r : int
        Order of the penalised derivative.

    Returns
    -------
    ndarray, shape (K - 1, D, 2r)
        Per segment and axis, coefficients in normalised time τ (ascending powers).
    """
    K, D = values.shape
    A_inv, H0 = _hermite(r)
    T = np.diff(times)
    # Unknowns x[knot, k] = T̄^k · d^k p/dt^k (T̄ the mean duration) so that every entry of H
    # is O(1) whatever the time unit; a segment's end derivatives in τ are (T_i / T̄)^k x[., k].
    rho = T / T.mean()
    H = np.zeros((K * r, K * r))
    for i, rh in enumerate(rho):
        s = np.tile(rh ** np.arange(r), 2)
        blk = slice(i * r, (i + 2) * r)  # knots i and i+1 are adjacent in x
        H[blk, blk] += rh ** (1 - 2 * r) * (s[:, None] * H0 * s[None, :])
    x: np.ndarray = np.zeros((K, r, D))  # reshaped to (K * r, D) below
    x[:, 0, :] = values
    x = x.reshape(K * r, D)
    free: np.ndarray = np.zeros((K, r), bool)  # raveled to (K * r,) below
    free[:, 1:] = ~stops[:, None]
    free = free.ravel()
    if free.any():
        fixed = ~free
        x[free] = np.linalg.solve(H[np.ix_(free, free)], -H[np.ix_(free, fixed)] @ x[fixed])
    coeffs = np.empty((K - 1, D, 2 * r))
    for i, rh in enumerate(rho):
        s = np.tile(rh ** np.arange(r), 2)
        coeffs[i] = (A_inv @ (s[:, None] * x[i * r:(i + 2) * r])).T
    return coeffs


class _PiecewisePolynomialReference(Reference):
    """Shared validation, packing, evaluation and helpers of the waypoint trajectories."""

    plant_kind = "quadrotor"
    size = L.QR_N

    def _validate(self, waypoints, times, yaw, stops) -> None:
        name = type(self).__name__
        wp = np.asarray(waypoints, float)
        if wp.ndim != 2 or wp.shape[1] != 3 or wp.shape[0] < 2:
            raise ValueError(f"{name}.waypoints must have shape (K, 3) with K >= 2, "
                             f"got shape {wp.shape}")
        K = wp.shape[0]
        if not np.all(np.isfinite(wp)):
            bad = np.argwhere(~np.isfinite(wp))[0]
            raise ValueError(f"{name}.waypoints must be finite, got {wp[tuple(bad)]} at "
                             f"[{bad[0]}, {bad[1]}]")
        ts = np.asarray(times, float)
        if ts.shape != (K,):
            raise ValueError(f"{name}.times must have shape ({K},) like the waypoints, "
                             f"got shape {ts.shape}")
        if not np.all(np.isfinite(ts)):
            raise ValueError(f"{name}.times must be finite, got {ts.tolist()}")
        dt = np.diff(ts)
        if np.any(dt <= 0):
            i = int(np.argmax(dt <= 0))
            raise ValueError(f"{name}.times must be strictly increasing, got "
                             f"times[{i}] = {ts[i]} s and times[{i + 1}] = {ts[i + 1]} s")
        if yaw is None:
            yaw_arr = np.zeros(K)
        else:
            y = np.asarray(yaw, float)
            if y.ndim == 0:
                yaw_arr = np.full(K, float(y))
            elif y.shape == (K,):
                yaw_arr = y.copy()
            else:
                raise ValueError(f"{name}.yaw must be None, a number or shape ({K},), "
                                 f"got shape {y.shape}")
            if not np.all(np.isfinite(yaw_arr)):
                raise ValueError(f"{name}.yaw must be finite, got {np.asarray(yaw).tolist()}")
        self.waypoints = wp.copy()
        self.times = ts.copy()
        self.yaw = yaw_arr
        self.stops = self._stop_mask(stops, K)
        self._constant_yaw = bool(np.all(yaw_arr == yaw_arr[0]))
        for a in (self.waypoints, self.times, self.yaw, self.stops):
            a.flags.writeable = False

    def _stop_mask(self, stops, K: int) -> np.ndarray:
        name = type(self).__name__
        mask = np.zeros(K, bool)
        if stops is not None:
            s = np.asarray(stops)
            if s.dtype == bool:
                if s.shape != (K,):
                    raise ValueError(f"{name}.stops as a mask must have shape ({K},), "
                                     f"got shape {s.shape}")
                mask |= s
            else:
                if s.ndim > 1 or (s.size and not np.issubdtype(s.dtype, np.integer)):
                    raise ValueError(f"{name}.stops must be waypoint indices (int) or a "
                                     f"boolean mask of shape ({K},), got {stops!r}")
                idx = s.ravel().astype(int)
                if np.any((idx < -K) | (idx >= K)):
                    raise ValueError(f"{name}.stops indices must lie in [-{K}, {K - 1}], "
                                     f"got {idx.tolist()}")
                mask[idx] = True
        mask[0] = mask[-1] = True  # the trajectory starts and ends at rest
        return mask

    def _pack(self, pos_coeffs: np.ndarray, yaw_coeffs: np.ndarray) -> None:
        self.coefficients = pos_coeffs
        self.yaw_coefficients = yaw_coeffs
        for a in (self.coefficients, self.yaw_coefficients):
            a.flags.writeable = False
        m, _, n_p = pos_coeffs.shape
        self._rp = np.concatenate([[m, n_p, yaw_coeffs.shape[1]], self.times,
                                   pos_coeffs.ravel(), yaw_coeffs.ravel()]).astype(np.float64)

    def _yaw_coefficients(self, stops: np.ndarray) -> np.ndarray:
        """Minimum-jerk yaw through ``self.yaw``, one constant coefficient if yaw is constant."""
        if self._constant_yaw:
            return np.full((self.n_segments, 1), self.yaw[0])
        return _min_derivative_spline(self.times, self.yaw[:, None], stops, _JERK_ORDER)[:, 0]

    # --- Reference interface -------------------------------------------------------------
    @property
    def fn(self):
        return piecewise_ref

    def params(self) -> np.ndarray:
        return self._rp.copy()

    def evaluate(self, t) -> np.ndarray:
        """Reference at time(s) ``t`` (s): shape (QR_N,) for a scalar, (N, QR_N) for an array."""
        ts = np.atleast_1d(np.asarray(t, float)).ravel()
        out = np.empty((ts.size, self.size))
        _sample(ts, self._rp, out)
        return out[0] if np.ndim(t) == 0 else out

    # --- helpers ---------------------------------------------------------------------------
    @property
    def n_segments(self) -> int:
        """Number of polynomial segments, ``K - 1``."""
        return self.times.size - 1

    @property
    def t_start(self) -> float:
        """Time of the first waypoint, s."""
        return float(self.times[0])

    @property
    def t_end(self) -> float:
        """Time of the last waypoint, s."""
        return float(self.times[-1])

    @property
    def duration(self) -> float:
        """``t_end - t_start``, s."""
        return self.t_end - self.t_start

    def sample_times(self, samples_per_segment: int = 100) -> np.ndarray:
        """Uniform grid of ``samples_per_segment`` intervals in every segment, knots included.

        Returns
        -------
        ndarray, shape (n_segments · samples_per_segment + 1,)
            Times, s.
        """
        n = int(samples_per_segment)
        if n < 1:
            raise ValueError(f"samples_per_segment must be >= 1, got {samples_per_segment}")
        tau = np.arange(n) / n
        inner = self.times[:-1, None] + np.diff(self.times)[:, None] * tau[None, :]
        return np.append(inner.ravel(), self.times[-1])

    def _max_norm(self, sl: slice, samples_per_segment: int) -> float:
        r = self.evaluate(self.sample_times(samples_per_segment))
        return float(np.max(np.linalg.norm(r[:, sl], axis=1)))

    def max_speed(self, samples_per_segment: int = 100) -> float:
        """Largest speed ``||v||`` (m/s) on the sample grid of :meth:`sample_times`.

        Sampled, so it may underestimate the true maximum by O((T_i / n)² · max||jerk||).
        """
        return self._max_norm(L.QR_VEL, samples_per_segment)

    def max_acceleration(self, samples_per_segment: int = 100) -> float:
        """Largest kinematic acceleration ``||a||`` (m/s², gravity excluded), sampled."""
        return self._max_norm(L.QR_ACC, samples_per_segment)

    def snap_cost(self) -> float:
        """``∫ ||d⁴p/dt⁴||² dt`` over ``[t_start, t_end]``, m²/s⁷ (exact, from the coefficients)."""
        n = self.coefficients.shape[2]
        Q = _cost_matrix(_SNAP_ORDER, n)
        T = np.diff(self.times)
        per_seg = np.einsum("mai,ij,maj->m", self.coefficients, Q, self.coefficients)
        return float(np.sum(per_seg * T ** (1 - 2 * _SNAP_ORDER)))

    def __repr__(self) -> str:
        stops = np.flatnonzero(self.stops).tolist()
        return (f"{type(self).__name__}({self.times.size} waypoints, "
                f"t = {self.t_start:g}..{self.t_end:g} s, stops at {stops})")


class MinimumSnapTrajectory(_PiecewisePolynomialReference):
    """Minimum-snap piecewise 7th-degree trajectory through waypoints (Mellinger & Kumar 2011).

    Minimises ``∫ ||d⁴p/dt⁴||² dt`` with the waypoints fixed at the given times, the vehicle at
    rest (zero velocity, acceleration and jerk) at the first and last waypoint and at every
    stop, and the derivatives at the other waypoints free; the result is continuous up to the
    6th derivative at those and up to jerk at stops (see the module docstring).

    Parameters
    ----------
    waypoints : array_like, shape (K, 3)
        Positions, world frame ENU, m; K >= 2.
    times : array_like, shape (K,)
        Strictly increasing times at which each waypoint is reached, s.
    yaw : None, float or array_like of shape (K,), optional
        Heading, rad.  ``None`` is 0; a number is held constant; an array is interpolated by a
        minimum-jerk piecewise quintic through the values at ``times`` (zero yaw rate and yaw
        acceleration at the ends and at stops).  The values are taken literally (not wrapped):
        pass ``np.unwrap(yaw)`` for the shortest turns.
    stops : sequence of int or array_like of bool, shape (K,), optional
        Waypoints (indices or mask) where the vehicle must be at rest, e.g. to pick up or drop
        a payload; the first and last are always stops.  To hover at a waypoint for a while,
        list it twice with the arrival and departure times and mark both as stops.

    Attributes
    ----------
    waypoints, times, yaw : ndarray
        The validated inputs, shapes (K, 3), (K,), (K,).
    stops : ndarray of bool, shape (K,)
        Rest waypoints, ends included.
    coefficients : ndarray, shape (K - 1, 3, 8)
        Per segment and axis, coefficients in ascending powers of ``τ = (t - t_i)/(t_{i+1} - t_i)``.
    yaw_coefficients : ndarray, shape (K - 1, 6) or (K - 1, 1) for constant yaw
        Same for yaw.

    Examples
    --------
    Take off, stop at a pick-up point, fly through a pipe entrance, land:

    >>> import numpy as np
    >>> traj = MinimumSnapTrajectory(
    ...     waypoints=[[0, 0, 0], [0, 0, 1], [2, 0, 1], [4, 1, 1], [4, 1, 0]],
    ...     times=[0, 2, 5, 8, 10], stops=[2])
    >>> traj.duration
    10.0
    >>> r = traj.evaluate(5.0)  # at the pick-up stop
    >>> bool(np.allclose(r[:3], [2, 0, 1])), bool(np.allclose(r[3:12], 0, atol=1e-12))
    (True, True)
    """

    def __init__(self, waypoints, times, yaw=None, stops=None):
        self._validate(waypoints, times, yaw, stops)
        pos = _min_derivative_spline(self.times, self.waypoints, self.stops, _SNAP_ORDER)
        self._pack(pos, self._yaw_coefficients(self.stops))


class MinimumJerkSegments(_PiecewisePolynomialReference):
    """Rest-to-rest legs: each segment the minimum-jerk quintic with zero velocity and
    acceleration at both ends, ``p = w_i + (w_{i+1} - w_i)(10τ³ - 15τ⁴ + 6τ⁵)``.

    The vehicle stops at every waypoint; position, velocity and acceleration are continuous,
    jerk and snap jump at the waypoints.  Yaw (an array) moves rest-to-rest the same way.

    Parameters
    ----------
    waypoints : array_like, shape (K, 3)
        Positions, world frame ENU, m; K >= 2.
    times : array_like, shape (K,)
        Strictly increasing arrival times, s.
    yaw : None, float or array_like of shape (K,), optional
        Heading, rad (``None``: 0; a number: constant; an array: rest-to-rest quintics).

    Attributes
    ----------
    coefficients : ndarray, shape (K - 1, 3, 6)
        Per segment and axis, coefficients in ascending powers of normalised time τ.

    Examples
    --------
    >>> legs = MinimumJerkSegments([[0, 0, 1], [1, 0, 1]], [0.0, 2.0])
    >>> round(legs.max_speed(1000), 12)  # 15/8 · distance / duration, at mid-leg
    0.9375
    """

    def __init__(self, waypoints, times, yaw=None):
        self._validate(waypoints, times, yaw, stops=None)
        every = np.ones(self.times.size, bool)
        self.stops = every
        self.stops.flags.writeable = False
        # all knots fixed: the solver reduces to the closed-form rest-to-rest quintic per leg
        pos = _min_derivative_spline(self.times, self.waypoints, every, _JERK_ORDER)
        self._pack(pos, self._yaw_coefficients(every))
