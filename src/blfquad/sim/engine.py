"""The compiled fixed-step, multi-rate closed-loop engine.

One function, :func:`run_loop`, flies every plant with every controller.  It receives the
plant derivative, the sensor, the reference, the controller step, the actuator and the world
check as Numba *first-class functions* of the fixed signatures below, so the whole loop is
machine code (no Python call per step), it is compiled exactly once for every combination of
roles, and that one compilation is cached on disk between processes.  (Numba can also specialise
a function on each dispatcher passed to it, but it cannot reuse such specialisations from its
cache in a new process and its cache index breaks on functions that no longer exist; calling
through function pointers measured no slower here.)  A batch runs the same compiled function on
several threads (it releases the GIL).

Role signatures (all write into preallocated ``out`` arrays, return nothing):

``deriv(t, x, u_in, pp, out)``
    plant state derivative at time ``t`` (s) for plant input ``u_in`` and parameters ``pp``.
``post_step(x, pp)``
    projection after each step (e.g. renormalise a quaternion), in place.
``sense(t, x, sp, noise_row, y)``
    measurement ``y`` from the true state; ``noise_row`` is a pre-drawn sample.
``ref_fn(t, rp, r)``
    reference at time ``t``.
``ctrl_step(t, y, r, cp, mem, u, e)``
    controller: command ``u`` and the tracking error ``e`` its bounds refer to; ``mem`` is the
    controller's own mutable memory.
``actuate(u, ap, u_in, sat)``
    command -> plant input (e.g. wrench -> rotor speeds), accumulating saturation statistics.
``world_fn(t, x, wp, clearance) -> bool``
    after every physics step: lowers ``clearance[j]`` to the current clearance (m) of obstacle
    ``j`` when smaller, and returns True when the vehicle touches any obstacle.

Timing is in integer physics steps: the controller runs every ``ctrl_every`` steps and holds
its command in between (zero-order hold), the sensor samples every ``sens_every`` steps.
Events replace the plant parameter vector at exact times: a physics step that contains an event
time is split there, so the event takes effect at that instant, not at the next grid point.
"""

from __future__ import annotations

import functools

import numpy as np
from numba import njit, types
from numba.core.types import FunctionType

# --- role signatures (every role function is compiled for exactly these) ---------------------
_V = types.float64[::1]
_M = types.float64[:, ::1]
_F = types.float64
_I = types.int64
DERIV_SIG = types.void(_F, _V, _V, _V, _V)  # (t, x, u_in, pp, out)
POST_STEP_SIG = types.void(_V, _V)  # (x, pp)
SENSE_SIG = types.void(_F, _V, _V, _V, _V)  # (t, x, sp, noise_row, y)
REF_SIG = types.void(_F, _V, _V)  # (t, rp, r)
CTRL_SIG = types.void(_F, _V, _V, _V, _V, _V, _V)  # (t, y, r, cp, mem, u, e)
ACTUATE_SIG = types.void(_V, _V, _V, _V)  # (u, ap, u_in, sat)
WORLD_SIG = types.boolean(_F, _V, _V, _V)  # (t, x, wp, clearance)
ROLE_SIGNATURES = dict(deriv=DERIV_SIG, post_step=POST_STEP_SIG, sense=SENSE_SIG, ref=REF_SIG,
                       ctrl=CTRL_SIG, actuate=ACTUATE_SIG, world=WORLD_SIG)

# Status codes; the Python side turns them into an :class:`~blfquad.sim.result.Outcome`.
COMPLETED = 0
BOUND_VIOLATED = 1
DIVERGED = 2
INFEASIBLE_START = 3
COMMAND_NOT_FINITE = 4
COLLIDED = 5

# Layout of the integer ``info`` vector returned by the engine.
INFO_STATUS = 0
INFO_STEP = 1  # physics step at which the run ended (or n_steps)
INFO_FIRST_VIOLATION_STEP = 2  # -1 if never
INFO_FIRST_VIOLATION_INDEX = 3  # error component, -1 if never
INFO_FIRST_COLLISION_STEP = 4  # -1 if never
INFO_FIRST_COLLISION_OBSTACLE = 5  # obstacle index of the first contact, -1 if never
INFO_N = 6


@njit(cache=True, inline="always")
def _all_finite(a):
    s = 0.0
    for i in range(a.shape[0]):
        s += a[i] * 0.0
    return s == 0.0  # x*0 is NaN for inf and NaN


@njit(cache=True)
def no_world(t, x, wp, clearance):
    """The empty world: nothing to hit."""
    return False


@njit  # not cached: it takes a function argument (see the module docstring); run_loop's cache
# holds its compiled copy
def rk4_step(deriv, t, h, x, u_in, pp, k1, k2, k3, k4, xt):
    """One classical Runge–Kutta step of size ``h`` (s), in place on ``x``."""
    n = x.shape[0]
    deriv(t, x, u_in, pp, k1)
    for i in range(n):
        xt[i] = x[i] + 0.5 * h * k1[i]
    deriv(t + 0.5 * h, xt, u_in, pp, k2)
    for i in range(n):
        xt[i] = x[i] + 0.5 * h * k2[i]
    deriv(t + 0.5 * h, xt, u_in, pp, k3)
    for i in range(n):
        xt[i] = x[i] + h * k3[i]
    deriv(t + h, xt, u_in, pp, k4)
    for i in range(n):
        x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


def run_loop(
    x0, t0, dt, n_steps, ctrl_every, sens_every, rec_every,
    deriv, post_step, pp0, event_times, event_params,
    sense, sp, ny, noise,
    ref_fn, rp,
    ctrl_step, cp, mem, nu, ne,
    actuate, ap, n_in,
    lo, hi, stop_on_violation,
    world_fn, wp, stop_on_collision,
    T_rec, X_rec, R_rec, U_rec, E_rec, viol_steps, peak_ratio, sat, clearance, event_states,
    info,
):
    """Fly one closed-loop run; fill the recording arrays and ``info``.

    Parameters
    ----------
    x0 : ndarray, shape (nx,)
        Initial plant state.
    t0, dt : float
        Start time and physics step, s.
    n_steps, ctrl_every, sens_every, rec_every : int
        Number of physics steps and the integer divisors of the control, sensor and
        recording rates.
    pp0 : ndarray, shape (P,)
        Plant parameters at ``t0``.
    event_times : ndarray, shape (E,)
        Sorted event times, s; ``event_params[j]`` (shape (P,)) replaces the plant parameters
        from ``event_times[j]`` on.
    ny : int
        Length of the measurement vector.
    noise : ndarray, shape (S, n_noise)
        Pre-drawn sensor noise, one row per sensor sample (S = 0: none).
    lo, hi : ndarray, shape (ne,)
        Bounds on the tracking error: violated when ``e <= lo`` or ``e >= hi``.
    stop_on_violation : bool
        End the run at the first violation (for laws undefined outside their bounds).
    wp : ndarray
        World (obstacle) parameters read by ``world_fn``.
    stop_on_collision : bool
        End the run at the first contact with an obstacle (else record it and fly on: the
        plant models no contact forces).
    T_rec, X_rec, R_rec, U_rec, E_rec : ndarray
        Recording buffers of N = n_steps // rec_every + 1 rows.
    viol_steps : ndarray, shape (ne,)
        Out: number of control steps each error component spent outside its bounds.
    peak_ratio : ndarray, shape (ne,)
        Out: largest ``e / hi`` (for e >= 0) or ``e / lo`` (for e < 0) seen.
    sat : ndarray
        Actuator saturation statistics (see ``layout.SAT_*``), filled by ``actuate``.
    clearance : ndarray, shape (n_obstacles,)
        In/out: smallest clearance to each obstacle seen, m (start at +inf).
    event_states : ndarray, shape (E, nx)
        Out: the plant state at each event's exact time (e.g. a payload's release state).
    info : ndarray of int64, shape (INFO_N,)
        Out: status, end step, first violation step and component.
    """
    nx = x0.shape[0]
    x = x0.copy()
    pp = pp0.copy()
    k1 = np.empty(nx)
    k2 = np.empty(nx)
    k3 = np.empty(nx)
    k4 = np.empty(nx)
    xt = np.empty(nx)
    y = np.zeros(ny)
    zero_noise = np.zeros(noise.shape[1])
    r = np.zeros(R_rec.shape[1])
    u = np.zeros(nu)
    e = np.zeros(ne)
    u_in = np.zeros(n_in)
    n_events = event_times.shape[0]
    next_event = 0
    # Events at or before t0 apply before the first step.
    while next_event < n_events and event_times[next_event] <= t0:
        pp[:] = event_params[next_event]
        next_event += 1

    info[INFO_STATUS] = COMPLETED
    info[INFO_STEP] = n_steps
    info[INFO_FIRST_VIOLATION_STEP] = -1
    info[INFO_FIRST_VIOLATION_INDEX] = -1
    info[INFO_FIRST_COLLISION_STEP] = -1
    info[INFO_FIRST_COLLISION_OBSTACLE] = -1
    for j in range(next_event):
        event_states[j] = x
    if world_fn(t0, x, wp, clearance):  # a start already in contact is reported at t0
        info[INFO_FIRST_COLLISION_STEP] = 0
        info[INFO_FIRST_COLLISION_OBSTACLE] = np.argmin(clearance)
        info[INFO_STATUS] = COLLIDED
    n_sense = 0
    rec = 0
    for k in range(n_steps + 1):
        t = t0 + k * dt
        if k % sens_every == 0:
            if n_sense < noise.shape[0]:
                sense(t, x, sp, noise[n_sense], y)
            else:
                sense(t, x, sp, zero_noise, y)
            n_sense += 1
        if k % ctrl_every == 0:
            ref_fn(t, rp, r)
            ctrl_step(t, y, r, cp, mem, u, e)
            violated = -1
            for i in range(ne):
                ei = e[i]
                if ei >= 0.0:
                    ratio = ei / hi[i]
                else:
                    ratio = ei / lo[i]
                if ratio > peak_ratio[i]:
                    peak_ratio[i] = ratio
                if ei <= lo[i] or ei >= hi[i] or ei != ei:
                    viol_steps[i] += 1
                    if violated < 0:
                        violated = i
            if violated >= 0:
                if k == 0:
                    E_rec[0] = e
                    info[INFO_STATUS] = INFEASIBLE_START
                    info[INFO_STEP] = 0
                    info[INFO_FIRST_VIOLATION_STEP] = 0
                    info[INFO_FIRST_VIOLATION_INDEX] = violated
                    break
                if info[INFO_FIRST_VIOLATION_STEP] < 0:
                    info[INFO_FIRST_VIOLATION_STEP] = k
                    info[INFO_FIRST_VIOLATION_INDEX] = violated
                    if info[INFO_STATUS] == COMPLETED:  # a collision stays the headline
                        info[INFO_STATUS] = BOUND_VIOLATED
                if stop_on_violation:
                    info[INFO_STEP] = k
                    break
            if not _all_finite(u):
                info[INFO_STATUS] = COMMAND_NOT_FINITE
                info[INFO_STEP] = k
                break
            actuate(u, ap, u_in, sat)
        if k % rec_every == 0:
            T_rec[rec] = t
            X_rec[rec] = x
            R_rec[rec] = r
            U_rec[rec] = u
            E_rec[rec] = e
            rec += 1
        if k == n_steps:
            break
        # Integrate from t to t + dt, splitting at event times inside the step.
        t_end = t0 + (k + 1) * dt
        tc = t
        while next_event < n_events and event_times[next_event] <= t_end:
            te = event_times[next_event]
            if te > tc:
                rk4_step(deriv, tc, te - tc, x, u_in, pp, k1, k2, k3, k4, xt)
                post_step(x, pp)
                tc = te
            event_states[next_event] = x
            pp[:] = event_params[next_event]
            next_event += 1
        if t_end > tc:
            rk4_step(deriv, tc, t_end - tc, x, u_in, pp, k1, k2, k3, k4, xt)
        post_step(x, pp)
        if not _all_finite(x):
            info[INFO_STATUS] = DIVERGED
            info[INFO_STEP] = k + 1
            break
        if world_fn(t_end, x, wp, clearance):
            if info[INFO_FIRST_COLLISION_STEP] < 0:
                info[INFO_FIRST_COLLISION_STEP] = k + 1
                info[INFO_FIRST_COLLISION_OBSTACLE] = np.argmin(clearance)
            if info[INFO_STATUS] == COMPLETED or info[INFO_STATUS] == BOUND_VIOLATED:
                info[INFO_STATUS] = COLLIDED
            if stop_on_collision:
                info[INFO_STEP] = k + 1
                break
    # rows past `rec` stay NaN (the Python side trims them)
    return rec


_B = types.boolean
RUN_LOOP_SIG = _I(
    _V, _F, _F, _I, _I, _I, _I,
    FunctionType(DERIV_SIG), FunctionType(POST_STEP_SIG), _V, _V, _M,
    FunctionType(SENSE_SIG), _V, _I, _M,
    FunctionType(REF_SIG), _V,
    FunctionType(CTRL_SIG), _V, _V, _I, _I,
    FunctionType(ACTUATE_SIG), _V, _I,
    _V, _V, _B,
    FunctionType(WORLD_SIG), _V, _B,
    _V, _M, _M, _M, _M, types.int64[::1], _V, _V, _V, _M,
    types.int64[::1],
)


@functools.cache
def compiled_loop():
    """The compiled :func:`run_loop` (compiled on first use, then loaded from Numba's cache)."""
    return njit(RUN_LOOP_SIG, cache=True, nogil=True)(run_loop)


def ensure_role(fn, role: str):
    """Compile ``fn`` for the engine's signature of ``role``; raise a clear error if it can't."""
    sig = ROLE_SIGNATURES[role]
    try:
        fn.compile(sig)
    except AttributeError:
        raise TypeError(f"the {role} function must be a numba.njit function, got {fn!r}") from None
    except Exception as err:  # numba's typing errors are long; say what was expected
        raise TypeError(f"{getattr(fn, '__name__', fn)!r} cannot serve as the engine's {role} "
                        f"function with signature {sig}: {type(err).__name__}") from err
    return fn
