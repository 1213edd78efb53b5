"""Quadrotor references: waypoints and stops, derivative consistency, minimum-snap optimality,
the circle's derivatives, input validation, allocation-free compiled evaluation.

Finite-difference tolerances are derived, not tuned: the central difference of a function f with
step h errs by at most h²/6 · sup|f'''| (Taylor) plus the rounding of the two evaluations,
≲ 2 · (2n ε) · sup|f| / (2h) for Horner's rule on n coefficients.  The sup-bounds of the
polynomials come from their coefficients (``sum_j |c_j| j!/(j-m)! / T^m``), the circle's are
``radius · |ω|^m``.
"""

from math import factorial

import numpy as np
import pytest
from numba import njit
from numba.core.runtime import _nrt_python, rtsys
from numpy.polynomial import Polynomial
from numpy.testing import assert_allclose

from blfquad import layout as L
from blfquad.references.base import Reference
from blfquad.references.polynomial import MinimumJerkSegments, MinimumSnapTrajectory
from blfquad.references.quadrotor import CircleReference

EPS = np.finfo(float).eps
H_FD = 1e-3  # s; truncation ~ h² · 1e-1 · bound, rounding ~ 1e-12 · bound: both far below O(1)

# position derivative k -> slice of the reference vector
POS_D = (L.QR_POS, L.QR_VEL, L.QR_ACC, L.QR_JERK, L.QR_SNAP)
YAW_D = (L.QR_YAW, L.QR_YAW_RATE, L.QR_YAW_ACC)


# --- fixtures -----------------------------------------------------------------------------
def _mission():
    """A pipe/ring-like mission: take off, pass two gates, stop for a payload, land.

    Durations from 0.7 s to 6 s exercise the time normalisation; waypoint 3 is a stop.
    """
    waypoints = [[0.0, 0.0, 0.0], [0.0, 0.0, 1.2], [2.0, 0.5, 1.5], [4.0, 0.0, 1.0],
                 [4.5, 2.0, 1.4], [3.0, 4.0, 2.0], [0.0, 4.0, 0.3]]
    times = [0.0, 2.0, 4.5, 5.2, 8.0, 14.0, 16.5]
    yaw = [0.0, 0.0, 0.6, 0.6, 1.5, 3.0, 3.0]
    return MinimumSnapTrajectory(waypoints, times, yaw=yaw, stops=[3])


@pytest.fixture(scope="module")
def mission():
    return _mission()


@pytest.fixture(scope="module")
def legs():
    return MinimumJerkSegments([[0, 0, 1], [1, 0, 1], [1, 2, 2], [-1, 2, 1]],
                               [1.0, 3.0, 4.0, 7.5], yaw=[0.0, 0.5, 0.5, -1.0])


def _falling(j, k):
    return factorial(j) // factorial(j - k) if k <= j else 0


def _sup_bound(coeffs, times, m):
    """Upper bound of |d^m/dt^m| of a piecewise polynomial, coeffs (M, D, n) in τ."""
    n = coeffs.shape[-1]
    fall = np.array([_falling(j, m) for j in range(n)], float)
    per_seg = np.abs(coeffs) @ fall / np.diff(times)[:, None] ** m
    return float(per_seg.max())


def _fd_tolerance(coeffs, times, k, h=H_FD):
    """Bound on |central difference of derivative k - derivative k+1| (see module docstring)."""
    n = coeffs.shape[-1]
    return (h * h / 6.0 * _sup_bound(coeffs, times, k + 3)
            + 4.0 * n * EPS * _sup_bound(coeffs, times, k) / h)


def _central(ref, ts, sl, h=H_FD):
    return (ref.evaluate(ts + h)[:, sl] - ref.evaluate(ts - h)[:, sl]) / (2 * h)


def _check_fd(ref, ts, orders, yaw_orders=(0, 1)):
    for k in orders:
        tol = _fd_tolerance(ref.coefficients, ref.times, k)
        err = np.abs(_central(ref, ts, POS_D[k]) - ref.evaluate(ts)[:, POS_D[k + 1]])
        assert err.max() <= tol, f"d/dt of position derivative {k}: {err.max():.3g} > {tol:.3g}"
    yc = ref.yaw_coefficients[:, None, :]
    for k in yaw_orders:
        tol = _fd_tolerance(yc, ref.times, k)
        err = np.abs(_central(ref, ts, YAW_D[k]) - ref.evaluate(ts)[:, YAW_D[k + 1]])
        assert err.max() <= tol, f"d/dt of yaw derivative {k}: {err.max():.3g} > {tol:.3g}"


def _interior_times(ref, rng, n, keep_away):
    """Random times inside the segments, at least ``keep_away`` s from the given knots."""
    ts = rng.uniform(ref.t_start + keep_away[1], ref.t_end - keep_away[1], n)
    far = np.all(np.abs(ts[:, None] - keep_away[0][None, :]) > keep_away[1], axis=1)
    return ts[far]


# --- waypoints, stops, holding --------------------------------------------------------------
@pytest.mark.parametrize("name", ["mission", "legs"])
def test_passes_through_every_waypoint_at_its_time(name, request):
    ref = request.getfixturevalue(name)
    r = ref.evaluate(ref.times)
    scale = 1.0 + np.abs(ref.waypoints).max()
    assert_allclose(r[:, L.QR_POS], ref.waypoints, rtol=0, atol=1e-12 * scale)
    assert_allclose(r[:, L.QR_YAW], ref.yaw, rtol=0, atol=1e-12 * (1 + np.abs(ref.yaw).max()))


def test_rest_at_ends_and_stops(mission, legs):
    assert mission.stops.tolist() == [True, False, False, True, False, False, True]
    r = mission.evaluate(mission.times[mission.stops])
    for sl in (L.QR_VEL, L.QR_ACC, L.QR_JERK):
        assert_allclose(r[:, sl], 0.0, atol=1e-10)
    assert_allclose(r[:, [L.QR_YAW_RATE, L.QR_YAW_ACC]], 0.0, atol=1e-10)
    # free interior waypoints are flown through, not stopped at
    moving = mission.evaluate(mission.times[~mission.stops])[:, L.QR_VEL]
    assert np.all(np.linalg.norm(moving, axis=1) > 0.1)
    # rest-to-rest legs stop everywhere: zero velocity and acceleration at every waypoint
    assert legs.stops.all()
    r = legs.evaluate(legs.times)
    assert_allclose(r[:, L.QR_VEL], 0.0, atol=1e-10)
    assert_allclose(r[:, L.QR_ACC], 0.0, atol=1e-10)
    assert_allclose(r[:, [L.QR_YAW_RATE, L.QR_YAW_ACC]], 0.0, atol=1e-10)


@pytest.mark.parametrize("name", ["mission", "legs"])
def test_holds_first_and_last_waypoint_outside_the_time_range(name, request):
    ref = request.getfixturevalue(name)
    before, after = ref.evaluate(np.array([ref.t_start - 5.0, ref.t_end + 5.0]))
    for r, i in ((before, 0), (after, -1)):
        assert_allclose(r[L.QR_POS], ref.waypoints[i], atol=1e-12 * 10)
        assert_allclose(r[L.QR_YAW], ref.yaw[i], atol=1e-12 * 10)
        assert np.all(r[L.QR_VEL.start:L.QR_SNAP.stop] == 0.0)
        assert r[L.QR_YAW_RATE] == 0.0 and r[L.QR_YAW_ACC] == 0.0


# --- derivative consistency -------------------------------------------------------------------
def test_min_snap_derivatives_match_finite_differences(mission, rng):
    stop_t = mission.times[mission.stops]
    ts = _interior_times(mission, rng, 400, (stop_t, 2 * H_FD))
    _check_fd(mission, ts, orders=(0, 1, 2, 3))
    # across free waypoints the trajectory is C⁶, so every difference straddling them is valid
    _check_fd(mission, mission.times[~mission.stops], orders=(0, 1, 2, 3))
    # across a stop snap (and yaw jerk) may jump: only the orders whose difference needs no
    # more than continuity up to jerk (yaw: up to yaw acceleration) straddle it
    _check_fd(mission, mission.times[mission.stops][1:-1], orders=(0, 1), yaw_orders=(0,))


def test_min_jerk_derivatives_match_finite_differences(legs, rng):
    ts = _interior_times(legs, rng, 400, (legs.times, 2 * H_FD))
    _check_fd(legs, ts, orders=(0, 1, 2, 3))
    _check_fd(legs, legs.times[1:-1], orders=(0,), yaw_orders=(0,))  # C² across waypoints


@pytest.mark.parametrize("name, orders", [("mission", 5), ("legs", 3)])
def test_continuity_across_segment_boundaries(name, orders, request):
    """Position .. jerk (min snap, snap too at free knots) or .. acceleration (legs)."""
    ref = request.getfixturevalue(name)
    d = 1e-9  # s; |r(t+d) - r(t-d)| <= 2 d · sup|next derivative| when continuous
    for knot in range(1, ref.times.size - 1):
        t = ref.times[knot]
        left, right = ref.evaluate(np.array([t - d, t + d]))
        n_cont = orders if not ref.stops[knot] or name == "legs" else 4
        for k in range(n_cont):
            tol = 2 * d * _sup_bound(ref.coefficients, ref.times, k + 1) + 1e-12
            assert_allclose(left[POS_D[k]], right[POS_D[k]], rtol=0, atol=tol,
                            err_msg=f"derivative {k} jumps at waypoint {knot}")


def test_min_snap_is_c6_at_free_waypoints(mission):
    """The optimality conditions: derivatives 4..6 continuous where the waypoint is free."""
    c, T = mission.coefficients, np.diff(mission.times)
    for knot in np.flatnonzero(~mission.stops):
        for k in range(7):
            left = np.array([Polynomial(c[knot - 1, a]).deriv(k)(1.0) for a in range(3)])
            right = np.array([Polynomial(c[knot, a]).deriv(k)(0.0) for a in range(3)])
            left, right = left / T[knot - 1] ** k, right / T[knot] ** k
            scale = 1e-10 * (1 + np.abs(left).max())
            assert_allclose(left, right, rtol=0, atol=scale, err_msg=f"order {k}, knot {knot}")


# --- minimum-snap optimality --------------------------------------------------------------------
def _hermite_cost(times, knot_derivs):
    """∫ ||p''''||² of the 7th-degree Hermite segments with the given knot derivatives.

    Built independently of the library: monomials in physical local time, exact integration.
    ``knot_derivs`` has shape (K, 4, 3) (position .. jerk at each knot).
    """
    cost = 0.0
    for i, T in enumerate(np.diff(times)):
        A = np.zeros((8, 8))
        for k in range(4):
            A[k, k] = factorial(k)
            for j in range(k, 8):
                A[4 + k, j] = _falling(j, k) * T ** (j - k)
        for a in range(3):
            c = np.linalg.solve(A, np.concatenate([knot_derivs[i, :, a], knot_derivs[i + 1, :, a]]))
            s4 = Polynomial(c).deriv(4)
            cost += (s4 * s4).integ()(T)
    return cost


def test_min_snap_cost_is_stationary_and_minimal(mission, rng):
    r = mission.evaluate(mission.times)
    d = np.stack([r[:, POS_D[k]] for k in range(4)], axis=1)  # (K, 4, 3)
    J0 = _hermite_cost(mission.times, d)
    assert_allclose(J0, mission.snap_cost(), rtol=1e-9)
    free = np.zeros(d.shape, bool)
    free[~mission.stops, 1:, :] = True  # velocity, acceleration, jerk at free waypoints
    for _ in range(10):
        delta = np.where(free, rng.standard_normal(d.shape), 0.0)
        for eps in (1e-1, 1e-3):
            Jp = _hermite_cost(mission.times, d + eps * delta)
            Jm = _hermite_cost(mission.times, d - eps * delta)
            curvature = Jp + Jm - 2 * J0  # = 2 eps² δᵀHδ > 0
            assert Jp > J0 and Jm > J0 and curvature > 0
            # zero gradient: the odd part is rounding only (relative to J0)
            assert abs(Jp - Jm) <= 1e-6 * curvature + 1e-9 * J0


def test_stops_cost_snap():
    wp = [[0, 0, 0], [1, 1, 0], [2, 0, 1], [3, 1, 1]]
    ts = [0, 1, 2.5, 4]
    free = MinimumSnapTrajectory(wp, ts)
    stopping = MinimumSnapTrajectory(wp, ts, stops=[1])
    assert stopping.snap_cost() > free.snap_cost()


def test_reproduces_a_single_rest_to_rest_polynomial():
    """Waypoints sampled from one 7th-degree rest-to-rest polynomial on [t0, tK] at uneven
    times: that polynomial satisfies every optimality condition, so it is the unique optimum."""
    t0, t1 = 0.5, 6.5
    p0, p1 = np.array([1.0, -2.0, 0.5]), np.array([3.0, 1.0, 2.5])
    s = Polynomial([0, 0, 0, 0, 35, -84, 70, -20])  # rest-to-rest, s(0) = 0, s(1) = 1

    def exact(t, k):
        return (p1 - p0)[None, :] * s.deriv(k)((t - t0) / (t1 - t0))[:, None] / (t1 - t0) ** k \
            + (p0[None, :] if k == 0 else 0.0)

    times = np.array([t0, 1.3, 2.0, 4.4, t1])
    traj = MinimumSnapTrajectory(exact(times, 0), times)
    ts = np.linspace(t0, t1, 97)
    r = traj.evaluate(ts)
    for k in range(5):
        assert_allclose(r[:, POS_D[k]], exact(ts, k), rtol=0, atol=1e-9, err_msg=f"order {k}")
    one = MinimumSnapTrajectory([p0, p1], [t0, t1])
    assert_allclose(one.coefficients[0], np.outer(p1 - p0, s.coef) + np.outer(p0, np.eye(8)[0]),
                    atol=1e-12)


def test_min_jerk_legs_are_the_closed_form_quintic(legs):
    s = np.array([0, 0, 0, 10, -15, 6.0])
    for i in range(legs.n_segments):
        dw = legs.waypoints[i + 1] - legs.waypoints[i]
        expected = np.outer(dw, s) + np.outer(legs.waypoints[i], np.eye(6)[0])
        assert_allclose(legs.coefficients[i], expected, atol=1e-12)


def test_long_mission_with_mixed_durations_is_well_conditioned(rng):
    K = 60
    wp = np.cumsum(rng.uniform(-3, 3, (K, 3)), axis=0)
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.1, 10.0, K - 1))])
    traj = MinimumSnapTrajectory(wp, times, stops=rng.choice(K, 6, replace=False))
    assert_allclose(traj.evaluate(times)[:, L.QR_POS], wp, rtol=0, atol=1e-9 * np.abs(wp).max())
    assert np.all(np.isfinite(traj.coefficients))


# --- yaw ----------------------------------------------------------------------------------------
def test_yaw_constant_scalar_and_none():
    wp, ts = [[0, 0, 1], [1, 0, 1], [2, 1, 1]], [0, 1, 2]
    for yaw, value in ((None, 0.0), (0.7, 0.7), ([0.7, 0.7, 0.7], 0.7)):
        r = MinimumSnapTrajectory(wp, ts, yaw=yaw).evaluate(np.linspace(-1, 3, 41))
        assert np.all(r[:, L.QR_YAW] == value)
        assert np.all(r[:, [L.QR_YAW_RATE, L.QR_YAW_ACC]] == 0.0)


def test_yaw_is_minimum_jerk_c4_through_free_values(mission):
    yc, T = mission.yaw_coefficients, np.diff(mission.times)
    assert yc.shape == (mission.n_segments, 6)
    for knot in np.flatnonzero(~mission.stops):
        for k in range(5):
            left = Polynomial(yc[knot - 1]).deriv(k)(1.0) / T[knot - 1] ** k
            right = Polynomial(yc[knot]).deriv(k)(0.0) / T[knot] ** k
            assert abs(left - right) <= 1e-10 * (1 + abs(left)), (knot, k)


# --- helpers ------------------------------------------------------------------------------------
def test_duration_and_sampled_maxima():
    legs = MinimumJerkSegments([[0, 0, 1], [3, 4, 1]], [2.0, 7.0])  # 5 m in 5 s
    assert legs.duration == 5.0 and legs.t_start == 2.0 and legs.t_end == 7.0
    assert_allclose(legs.max_speed(1000), 15 / 8 * 5 / 5, rtol=1e-12)  # at mid-leg, on the grid
    # peak acceleration of the quintic: s'' max at τ = (3 - √3)/6, value 10/√3 · Δ/T²
    assert_allclose(legs.max_acceleration(1000), 10 / np.sqrt(3) * 5 / 25, rtol=1e-5)
    assert legs.max_acceleration(1000) <= 10 / np.sqrt(3) * 5 / 25 * (1 + 1e-12)
    ts = legs.sample_times(4)
    assert_allclose(ts, [2.0, 3.25, 4.5, 5.75, 7.0])


def test_python_door_is_the_compiled_function(mission):
    ts = np.linspace(-1, 18, 50)
    assert_allclose(mission.evaluate(ts), Reference.evaluate(mission, ts), rtol=0, atol=0)
    assert mission.evaluate(3.0).shape == (L.QR_N,)
    rp = mission.params()
    rp[:] = 0.0  # the caller's copy; the trajectory is unchanged
    assert_allclose(mission.evaluate(3.0), Reference.evaluate(mission, 3.0), rtol=0, atol=0)


@njit(cache=True)
def _fly_reference(ref_fn, rp, r, t0, dt, n):
    acc = 0.0
    for i in range(n):
        ref_fn(t0 + i * dt, rp, r)
        acc += r[0]
    return acc


def test_compiled_evaluation_does_not_allocate(mission):
    was_on = _nrt_python.memsys_stats_enabled()
    _nrt_python.memsys_enable_stats()  # NRT counters are off unless NUMBA_NRT_STATS is set
    try:
        rp, r = mission.params(), np.empty(L.QR_N)
        counts = []
        for n in (10, 20_000):  # 1 kHz for 20 s, including outside the time range
            _fly_reference(mission.fn, rp, r, -1.0, 1e-3, 10)  # compile / warm
            before = rtsys.get_allocation_stats()
            _fly_reference(mission.fn, rp, r, -1.0, 1e-3, n)
            after = rtsys.get_allocation_stats()
            counts.append(after.alloc - before.alloc)
        assert counts[0] == counts[1], f"allocations grow with the number of calls: {counts}"
    finally:
        if not was_on:
            _nrt_python.memsys_disable_stats()


# --- the circle reference ---------------------------------------------------------------------
def test_circle_derivatives_match_finite_differences(rng):
    rad, w = 1.7, -0.9
    ref = CircleReference(center=(0.5, -1.0, 2.0), radius=rad, angular_rate=w, phase=0.4, yaw=0.3)
    ts = rng.uniform(-10.0, 10.0, 200)
    for k in range(4):
        magnitude = rad * abs(w) ** k + (2.5 if k == 0 else 0.0)
        tol = H_FD ** 2 / 6 * rad * abs(w) ** (k + 3) + 4 * EPS * magnitude / H_FD
        err = np.abs(_central(ref, ts, POS_D[k]) - ref.evaluate(ts)[:, POS_D[k + 1]])
        assert err.max() <= tol, f"circle derivative {k}: {err.max():.3g} > {tol:.3g}"
    r = ref.evaluate(ts)
    assert_allclose(np.linalg.norm(r[:, L.QR_POS][:, :2] - [0.5, -1.0], axis=1), rad, rtol=1e-12)
    assert_allclose(r[:, L.QR_POS][:, 2], 2.0)
    assert np.all(r[:, L.QR_YAW] == 0.3) and np.all(r[:, [L.QR_YAW_RATE, L.QR_YAW_ACC]] == 0)


# --- validation ---------------------------------------------------------------------------------
_WP = [[0, 0, 0], [1, 0, 0], [1, 1, 0]]
_T = [0, 1, 2]


@pytest.mark.parametrize("kwargs, match", [
    (dict(waypoints=[[0, 0], [1, 1]], times=[0, 1]), r"waypoints must have shape \(K, 3\)"),
    (dict(waypoints=[[0, 0, 0]], times=[0]), r"waypoints .* K >= 2"),
    (dict(waypoints=[[0, 0, 0], [1, np.nan, 0]], times=[0, 1]),
     r"waypoints must be finite.*\[1, 1\]"),
    (dict(waypoints=_WP, times=[0, 1]), r"times must have shape \(3,\)"),
    (dict(waypoints=_WP, times=[0, 1, 1]), r"times must be strictly increasing.*times\[1\] = 1.0"),
    (dict(waypoints=_WP, times=[0, 2, 1]), r"times must be strictly increasing"),
    (dict(waypoints=_WP, times=[0, 1, np.inf]), r"times must be finite"),
    (dict(waypoints=_WP, times=_T, yaw=[0, 1]), r"yaw must be None, a number or shape \(3,\)"),
    (dict(waypoints=_WP, times=_T, yaw=[0, np.nan, 1]), r"yaw must be finite"),
    (dict(waypoints=_WP, times=_T, stops=[5]), r"stops indices must lie in \[-3, 2\]"),
    (dict(waypoints=_WP, times=_T, stops=[0.5]), r"stops must be waypoint indices"),
    (dict(waypoints=_WP, times=_T, stops=[True, False]), r"stops as a mask must have shape \(3,\)"),
])
def test_bad_inputs_raise_naming_the_field(kwargs, match):
    with pytest.raises(ValueError, match=r"MinimumSnapTrajectory\." + match):
        MinimumSnapTrajectory(**kwargs)


def test_bad_inputs_of_min_jerk_segments_and_helpers():
    with pytest.raises(ValueError, match=r"MinimumJerkSegments\.times must be strictly"):
        MinimumJerkSegments(_WP, [0, 0, 1])
    with pytest.raises(TypeError):
        MinimumJerkSegments(_WP, _T, stops=[1])  # every waypoint is a stop already
    with pytest.raises(TypeError):
        MinimumSnapTrajectory(_WP, _T, yaw_rate=1.0)  # unknown keywords are not ignored
    with pytest.raises(ValueError, match="samples_per_segment must be >= 1, got 0"):
        MinimumSnapTrajectory(_WP, _T).max_speed(0)


def test_stops_accept_indices_and_masks():
    a = MinimumSnapTrajectory(_WP, _T, stops=[1])
    b = MinimumSnapTrajectory(_WP, _T, stops=[False, True, False])
    c = MinimumSnapTrajectory(_WP, _T, stops=[-2])
    assert a.stops.tolist() == b.stops.tolist() == c.stops.tolist() == [True, True, True]
    assert_allclose(a.coefficients, b.coefficients, atol=0)
