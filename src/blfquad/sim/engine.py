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
    measurement ``y`` from the true state; ``noise_row`` is a pre-drawn sample (past the
    pre-drawn rows: zeros, or, with ``SensorArgs.noise_ends_run``, the run stops with
    ``NOISE_EXHAUSTED`` so that the caller can draw the rest and fly it again).
``ref_fn(t, rp, r)``
    reference at time ``t``.
``ctrl_step(t, y, r, cp, mem, u, e)``
    controller: command ``u`` and the tracking error ``e`` its bounds refer to; ``mem`` is the
    controller's own mutable memory.
``actuate(u, ap, u_in, sat)``
    command -> plant input (e.g. wrench -> rotor speeds), accumulating saturation statistics.
``world_fn(t, x, wp, clearance) -> int``
    at the start and after every physics step: lowers ``clearance[j]`` to the current clearance
    (m) of obstacle ``j`` when smaller, and returns a code of flags: ``WORLD_CONTACT`` when the
    vehicle touches any obstacle, ``WORLD_OUTSIDE`` when it has left the world's box,
    ``WORLD_CRASH | (j << WORLD_CRASH_SHIFT)`` when it is inside obstacle ``j`` whose contact
    ends a flight (the ground); 0 (``WORLD_FREE``) otherwise.  A contact alone is recorded and the
    flight goes on (the plant models no contact forces); a crash or leaving the box ends it.
    (A world function returning a bool still serves: True is ``WORLD_CONTACT``.)
``engage(phase, t, y, r, ep, work, r_fly, e, lo, hi) -> int``
    the engage blend (:func:`blfquad.sim.engage.engage_step`, the only one), called only in a
    run with an engage: it is a hook rather than code inside the loop so that the loop's first
    compile does not compile the blend (about 1 s of the engine's 4 s; a run with an engage
    compiles it on its own, once).
``contact(k, x, code, over, clearance, info, x_contact, stop_on_collision) -> bool``
    the booking of a world check's code other than ``WORLD_FREE`` at physics step ``k`` (the
    envelope row ``over`` exceeded too, -1: none) into ``info``; True when the run ends there
    (:func:`book_contact`, the only one).  A hook for the same reason: a run without a world
    (:func:`no_world` never reports anything) passes :func:`no_contact`, never called, and the
    loop's first compile does not compile the booking (0.3-0.4 s of its 2.8-3 s).

The engine takes six records (:data:`RECORDS`: :class:`Timing`, :class:`PlantArgs`,
:class:`SensorArgs`, :class:`ControlArgs`, :class:`WorldArgs`, :class:`Buffers`), namedtuples whose
fields, Numba types and meanings are declared once, below; the compiled signature is derived from
those declarations and the Python side fills the records by field name.

Besides the world, the engine checks the state against an *envelope* after every physics step:
rows ``(start, stop)`` of ``WorldArgs.limit_slices`` with maxima ``WorldArgs.limit_max`` (e.g.
the speed and the body rate of a quadrotor); a state whose norm over ``x[start:stop]`` exceeds
its maximum ends the run as ``CRASHED`` too (it is no longer physical).

At every control step the tracking error is checked against its bounds: the static
``ControlArgs.lower``/``upper``, or, for bounds that vary in time (the funnel laws), row ``j`` of
``ControlArgs.lower_steps``/``upper_steps`` at control step ``j`` (a table the Python side
evaluates from ``Controller.error_bounds_at``; static runs pass none and pay one test per
control step).

Timing is in integer physics steps: the controller runs every ``ctrl_every`` steps and holds
its command in between (zero-order hold), the sensor samples every ``sens_every`` steps.
Events replace the plant parameter vector at exact times: a physics step that contains an event
time is split there, so the event takes effect at that instant, not at the next grid point.
"""

from __future__ import annotations

import atexit
import collections
import functools
import itertools
import multiprocessing
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
from numba import njit, objmode, prange, typeof, types
from numba.core.types import FunctionType
from numba.core.typing.typeof import typeof_impl

from .._cache import is_cached
from ..background import ENV, child_environment, fork_safe, idle_core
from ..layout import SOA_BLOCK
from .engage import ENGAGE_CAPTURE, ENGAGE_FLY, ENGAGE_JUDGE, ENGAGE_WORK_N
from .scratch import borrowed

# --- role signatures (every role function is compiled for exactly these) ---------------------
_V = types.float64[::1]
_M = types.float64[:, ::1]
_F = types.float64
_I = types.int64
_B = types.boolean
_IV = types.int64[::1]
_IM = types.int64[:, ::1]
DERIV_SIG = types.void(_F, _V, _V, _V, _V)  # (t, x, u_in, pp, out)
POST_STEP_SIG = types.void(_V, _V)  # (x, pp)
SENSE_SIG = types.void(_F, _V, _V, _V, _V)  # (t, x, sp, noise_row, y)
REF_SIG = types.void(_F, _V, _V)  # (t, rp, r)
CTRL_SIG = types.void(_F, _V, _V, _V, _V, _V, _V)  # (t, y, r, cp, mem, u, e)
ACTUATE_SIG = types.void(_V, _V, _V, _V)  # (u, ap, u_in, sat)
WORLD_SIG = types.int64(_F, _V, _V, _V)  # (t, x, wp, clearance) -> WORLD_* flags
# (phase, t, y, r, ep, work, r_fly, e, lo, hi) -> int: the engage blend (sim.engage.engage_step)
ENGAGE_SIG = types.int64(_I, _F, _V, _V, _V, _V, _V, _V, _V, _V)
# (k, x, code, over, clearance, info, x_contact, stop_on_collision) -> the run ends here: the
# booking of a world check's code (book_contact)
CONTACT_SIG = _B(_I, _V, _I, _I, _V, _IV, _V, _B)
ROLE_SIGNATURES = dict(deriv=DERIV_SIG, post_step=POST_STEP_SIG, sense=SENSE_SIG, ref=REF_SIG,
                                       ctrl=CTRL_SIG, actuate=ACTUATE_SIG, world=WORLD_SIG,
                       engage=ENGAGE_SIG, contact=CONTACT_SIG)

# Status codes; the Python side turns them into an :class:`~blfquad.sim.result.Outcome`.
COMPLETED = 0
BOUND_VIOLATED = 1
DIVERGED = 2
INFEASIBLE_START = 3
COMMAND_NOT_FINITE = 4
COLLIDED = 5
CRASHED = 6  # hit an obstacle that ends flights, left the world's box or the state envelope
#: Not an outcome: the run reached the end of a noise array that ``SensorArgs.noise_ends_run``
#: marks as only the first part of its noise; the Python side draws the rest and flies the run
#: again from the start (see :func:`blfquad.sim.simulate.simulate`).
NOISE_EXHAUSTED = 7

# Flags returned by the world function (see the role signatures).
WORLD_FREE = 0
WORLD_CONTACT = 1
WORLD_OUTSIDE = 2
WORLD_CRASH = 4
WORLD_CRASH_SHIFT = 3  # code >> WORLD_CRASH_SHIFT: the obstacle crashed into

# Causes of a crash (``info[INFO_CRASH_CAUSE]``).
CRASH_NONE = 0
CRASH_OBSTACLE = 1  # index: the obstacle
CRASH_OUTSIDE = 2  # left the world's box
CRASH_LIMIT = 3  # index: the envelope row exceeded

# Layout of the integer ``info`` vector returned by the engine.
INFO_STATUS = 0
INFO_STEP = 1  # physics step at which the run ended (or n_steps)
INFO_FIRST_VIOLATION_STEP = 2  # -1 if never
INFO_FIRST_VIOLATION_INDEX = 3  # error component, -1 if never
INFO_FIRST_COLLISION_STEP = 4  # -1 if never
INFO_FIRST_COLLISION_OBSTACLE = 5  # obstacle index of the first contact, -1 if never
INFO_CRASH_CAUSE = 6  # CRASH_*
INFO_CRASH_INDEX = 7  # obstacle or envelope row of the crash, -1 if none
INFO_N = 8


# --- the engine's arguments: six named records, declared once -----------------------------
# Each record is a namedtuple whose fields, Numba types and meanings are listed once below; the
# compiled signature (RUN_LOOP_SIG) and the typing of the values the Python side packs (by
# keyword, so a missing or unknown field raises) both derive from these tables.


def _record(name: str, doc: str, **fields):
    """A namedtuple class ``name`` with one field per ``fields`` item ``(numba type, meaning)``
    (or ``(numba type, meaning, default)``: fields with defaults come last).

    The class gets ``numba_type`` (the record's Numba type, as compiled) and a ``typeof`` rule:
    a function field is typed as its declared first-class function type (Numba does not convert
    a dispatcher inside a named tuple by itself) and a scalar as declared; an array keeps its
    own type, so one of the wrong dtype or layout finds no compiled signature and is refused
    instead of misread.
    """
    defaults = [f[2] for f in fields.values() if len(f) > 2]
    cls = collections.namedtuple(name, list(fields), module=__name__,  # type: ignore[misc]
                                 defaults=defaults or None)  # type: ignore[misc]
    cls.__doc__ = (f"{doc}\n\nFields\n------\n"
                   + "\n".join(f"{k} : {f[0]}\n    {f[1]}" for k, f in fields.items()))
    declared = tuple(f[0] for f in fields.values())
    setattr(cls, "numba_type", types.NamedTuple(declared, cls))  # noqa: B010 (a dynamic class)
    keep = tuple(isinstance(t, (FunctionType, types.Number, types.Boolean)) for t in declared)
    # a C-contiguous, aligned, writeable array of the declared dtype and rank is the declared
    # type: checked from its flags (Numba's own typeof costs about 15 us an array, a run packs 34)
    arrays = tuple((np.dtype(t.dtype.name), t.ndim)
                   if isinstance(t, types.Array) and t.layout == "C" and t.mutable and t.aligned
                   else None for t in declared)

    def _type(t, k, a, v, purpose):
        if k:
            return t
        if (a is not None and type(v) is np.ndarray and v.dtype == a[0] and v.ndim == a[1]
                and v.flags.c_contiguous and v.flags.writeable and v.flags.aligned):
            return t
        return typeof(v, purpose)

    @typeof_impl.register(cls)
    def _typeof(val, c):
        return types.NamedTuple(tuple(_type(t, k, a, v, c.purpose)
                                      for t, k, a, v in zip(declared, keep, arrays, val)), cls)

    return cls


@njit(cache=True)
def no_world(t, x, wp, clearance):
    """The empty world: nothing to hit."""
    return WORLD_FREE


@njit(cache=True)
def no_contact(k, x, code, over, clearance, info, x_contact, stop_on_collision):
    """The contact hook of a run without a world (never called: :func:`no_world` reports
    nothing to book)."""
    return False


@njit(cache=True)
def book_contact(k, x, code, over, clearance, info, x_contact, stop_on_collision):
    """The contact hook of a run with a world: :func:`_ends_at_contact`."""
    return _ends_at_contact(k, x, code, over, clearance, info, x_contact, stop_on_collision)


def contact_hook(world_fn):
    """The contact hook of a run whose world check is ``world_fn``."""
    return no_contact if world_fn is no_world else book_contact


@njit(cache=True)
def no_engage(phase, t, y, r, ep, work, r_fly, e, lo, hi):
    """The engage hook of a run without an engage (never called: the engine calls the hook
    only when ``ControlArgs.engage`` is not empty)."""
    return -1


Timing = _record(
    "Timing", "The clock: integer physics steps and the rate divisors.",
    t0=(_F, "start time, s"),
    dt=(_F, "physics step, s"),
    n_steps=(_I, "number of physics steps"),
    ctrl_every=(_I, "physics steps per control step"),
    sens_every=(_I, "physics steps per sensor sample"),
    rec_every=(_I, "physics steps per recorded row"),
)
PlantArgs = _record(
    "PlantArgs", "The simulated plant, its configuration events and its actuator stage.",
    x0=(_V, "initial state, shape (nx,)"),
    deriv=(FunctionType(DERIV_SIG), "state derivative (role ``deriv``)"),
    post_step=(FunctionType(POST_STEP_SIG), "projection after each step (role ``post_step``)"),
    params=(_V, "plant parameters at t0, shape (P,)"),
    event_times=(_V, "sorted event times, s, shape (E,)"),
    event_params=(_M, "row j replaces the plant parameters from event_times[j] on, (E, P)"),
    actuate=(FunctionType(ACTUATE_SIG), "command -> plant input (role ``actuate``)"),
    actuator_params=(_V, "actuator parameters"),
    n_input=(_I, "length of the plant input"),
)
SensorArgs = _record(
    "SensorArgs", "The measurement the controller sees.",
    sense=(FunctionType(SENSE_SIG), "measurement from the true state (role ``sense``)"),
    params=(_V, "sensor parameters"),
    ny=(_I, "length of the measurement"),
    noise=(_M, "pre-drawn noise, one row per sensor sample, (S, n_noise) (S = 0: none)"),
    noise_ends_run=(_B, "True: ``noise`` holds only the first samples of the run's noise and a "
                        "sample past them ends the run with status NOISE_EXHAUSTED; False (the "
                        "default): samples past it are noiseless", False),
)
ControlArgs = _record(
    "ControlArgs", "Reference, controller and the error bounds monitored.",
    ref=(FunctionType(REF_SIG), "reference (role ``ref``)"),
    ref_params=(_V, "reference parameters"),
    step=(FunctionType(CTRL_SIG), "controller step (role ``ctrl``)"),
    params=(_V, "controller parameters"),
    memory=(_V, "controller memory, mutated in place"),
    n_command=(_I, "length of the command"),
    n_error=(_I, "length of the tracking error"),
    lower=(_V, "lower error bounds, (ne,): violated when e <= lower"),
    upper=(_V, "upper error bounds, (ne,): violated when e >= upper"),
    stop_on_violation=(_B, "end the run at the first violation (laws undefined outside)"),
    lower_steps=(_M, "time-varying lower bounds: row j at control step j (the last row after "
                     "it), (M, ne); M = 0 (the default): the static ``lower``",
                 np.zeros((0, 0))),
    upper_steps=(_M, "time-varying upper bounds, as ``lower_steps``", np.zeros((0, 0))),
    engage=(_V, "the engage blend (``sim.engage.Engage.pack``, layout ``QG_*``): the reference "
                "flown starts at the measured state; (0,) (the default): none", np.zeros(0)),
    engage_step=(FunctionType(ENGAGE_SIG), "the blend's hook (``sim.engage.engage_step``), "
                 "called only when ``engage`` is not empty (the default, :func:`no_engage`, is "
                 "never called)", no_engage),
)
WorldArgs = _record(
    "WorldArgs", "What ends a flight, checked at the start and after every physics step: the "
    "world (obstacles, its box) and the state envelope (limits).",
    check=(FunctionType(WORLD_SIG), "the world check (role ``world``)"),
    params=(_V, "packed world read by ``check``"),
    stop_on_collision=(_B, ("end the run at the first contact (else record it and fly on: "
                                            "the plant models no contact forces)")),
    limit_slices=(_IM, "envelope rows (start, stop) into the state, (K, 2)"),
    limit_max=(_V, "largest norm of x[start:stop] of each row, (K,) (inf: unchecked)"),
    contact=(FunctionType(CONTACT_SIG), "the booking of what ``check`` reports (role "
             "``contact``): :func:`book_contact` (the default); :func:`no_contact` where "
             "``check`` is :func:`no_world` (:func:`contact_hook`)", book_contact),
)
Buffers = _record(
    "Buffers", "Preallocated outputs (recording rows: N = n_steps // rec_every + 1).",
    t=(_V, "recording times, s, (N,)"),
    x=(_M, "recorded states, (N, nx)"),
    r=(_M, ("recorded references, (N, nr), or (0, nr): not recorded (the default; the result "
            "evaluates them on demand, :func:`held_references`)")),
    u=(_M, "recorded commands, (N, nu)"),
    e=(_M, "recorded errors, (N, ne)"),
    viol_steps=(_IV, "control steps each error component spent outside its bounds, (ne,)"),
    peak_ratio=(_V, "largest e / upper (e >= 0) or e / lower (e < 0) seen, (ne,)"),
    sat=(_V, "actuator saturation statistics (layout.SAT_*), filled by ``actuate``"),
    clearance=(_V, "in/out: smallest clearance to each obstacle seen, m (start at +inf)"),
    event_states=(_M, "plant state at each event's exact time, (E, nx)"),
    x_end=(_V, "plant state at the end of the run (at info[INFO_STEP]), (nx,)"),
    x_contact=(_V, "plant state at the first contact (NaN if none), (nx,)"),
    info=(_IV, "status, end step, first violation and contact (INFO_*), (INFO_N,)"),
)
#: The records in the order :func:`run_loop` takes them.
RECORDS = (Timing, PlantArgs, SensorArgs, ControlArgs, WorldArgs, Buffers)


@njit(cache=True, inline="always")
def _all_finite(a):
    s = 0.0
    for i in range(a.shape[0]):
        s += a[i] * 0.0
    return s == 0.0  # x*0 is NaN for inf and NaN


@njit(cache=True, inline="always")
def _copy_into(dst, src):
    """``dst[:] = src`` as a loop: Numba's array assignment compiles a shape-mismatch error path
    with string formatting that alone cost about 2 s of the engine's cold compile."""
    for i in range(src.shape[0]):
        dst[i] = src[i]


@njit(inline="always")  # not cached: it takes a function argument (see the module docstring);
# run_loop's cache holds its compiled copy, inlined (no call with seven arrays per physics step)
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


@njit(inline="always")  # not cached: it takes function arguments (as rk4_step)
def split_step(deriv, post_step, t, t_end, x, u_in, pp, k1, k2, k3, k4, xt, event_times,
               event_params, event_states, next_event):
    """Integrate ``x`` from ``t`` to ``t_end`` (s) and project it, splitting the step at each
    event time inside it: there the state is projected and kept in ``event_states`` and the
    event's row of ``event_params`` replaces ``pp``, so the event takes effect at its instant.
    Returns the index of the first event still to come."""
    n_events = event_times.shape[0]
    tc = t
    while True:  # one call site of the inlined RK4 step (each copy costs compile time)
        at_event = next_event < n_events and event_times[next_event] <= t_end
        ts = event_times[next_event] if at_event else t_end
        if ts > tc:
            rk4_step(deriv, tc, ts - tc, x, u_in, pp, k1, k2, k3, k4, xt)
            tc = ts
            if at_event:
                post_step(x, pp)
        if not at_event:
            break
        _copy_into(event_states[next_event], x)
        _copy_into(pp, event_params[next_event])
        next_event += 1
    post_step(x, pp)
    return next_event


#: :func:`split_step` compiled on its own (0.55 s), for :func:`fly_block`'s rare split steps
#: (one call per event): inlined there, it grew fly_block's compile by 1.6-2.5 s, against
#: 1.0-1.5 s this way (noisy: docs/compile_time.md)
split_step_call = njit(cache=True)(split_step.py_func)


@njit(cache=True, inline="always")
def _start_info(info, n_steps):
    """``info`` of a run that has not ended yet (it completes at ``n_steps``)."""
    info[INFO_STATUS] = COMPLETED
    info[INFO_STEP] = n_steps
    info[INFO_FIRST_VIOLATION_STEP] = -1
    info[INFO_FIRST_VIOLATION_INDEX] = -1
    info[INFO_FIRST_COLLISION_STEP] = -1
    info[INFO_FIRST_COLLISION_OBSTACLE] = -1
    info[INFO_CRASH_CAUSE] = CRASH_NONE
    info[INFO_CRASH_INDEX] = -1


@njit(cache=True, inline="always")
def _envelope_row(x, lim_slices, lim_max2):
    """The first row of the state envelope that ``x`` exceeds (``|x[slice]|² > max²``), -1 if
    none."""
    for i in range(lim_max2.shape[0]):
        s2 = 0.0
        for j in range(lim_slices[i, 0], lim_slices[i, 1]):
            s2 += x[j] * x[j]
        if s2 > lim_max2[i]:
            return i
    return -1


@njit(cache=True, inline="always")
def _judge_errors(e, lo, hi, own, peak_ratio, viol_steps):
    """Book each error's ratio to its bound and the steps it spends outside; returns the first
    component outside its bounds (or NaN, or the engaged law's own error ``own``), -1 if none."""
    violated = -1
    for i in range(e.shape[0]):
        ei = e[i]
        if ei >= 0.0:
            ratio = ei / hi[i]
        else:
            ratio = ei / lo[i]
        if ratio > peak_ratio[i]:
            peak_ratio[i] = ratio
        if ei <= lo[i] or ei >= hi[i] or ei != ei or i == own:
            viol_steps[i] += 1
            if violated < 0:
                violated = i
    return violated


@njit(cache=True, inline="always")
def _book_violation(k, violated, e, info, E_rec, stop_on_violation):
    """Book error ``violated`` outside its bounds at step ``k``; True when the run ends there
    (an infeasible start, or a controller that stops on a violation)."""
    if k == 0:
        _copy_into(E_rec[0], e)
        info[INFO_STATUS] = INFEASIBLE_START
        info[INFO_STEP] = 0
        info[INFO_FIRST_VIOLATION_STEP] = 0
        info[INFO_FIRST_VIOLATION_INDEX] = violated
        return True
    if info[INFO_FIRST_VIOLATION_STEP] < 0:
        info[INFO_FIRST_VIOLATION_STEP] = k
        info[INFO_FIRST_VIOLATION_INDEX] = violated
        if info[INFO_STATUS] == COMPLETED:  # a collision stays the headline
            info[INFO_STATUS] = BOUND_VIOLATED
    if stop_on_violation:
        info[INFO_STEP] = k
        return True
    return False


@njit(cache=True, inline="always")
def _record_row(rec, t, x, r, u, e, T_rec, X_rec, R_rec, U_rec, E_rec, nr_rec):
    """Write row ``rec`` of the record.  Element loops: a row assignment (``X_rec[rec] = x``)
    goes through Numba's general broadcasting setitem, several times slower for rows this
    short."""
    T_rec[rec] = t
    for i in range(x.shape[0]):
        X_rec[rec, i] = x[i]
    for i in range(nr_rec):
        R_rec[rec, i] = r[i]
    for i in range(u.shape[0]):
        U_rec[rec, i] = u[i]
    for i in range(e.shape[0]):
        E_rec[rec, i] = e[i]


@njit(cache=True, inline="always")
def _apply_due_events(t0, event_times, event_params, pp):
    """Apply the events at or before ``t0`` (s) to the plant parameters ``pp`` before the first
    step; returns the index of the first event still to come."""
    next_event = 0
    while next_event < event_times.shape[0] and event_times[next_event] <= t0:
        _copy_into(pp, event_params[next_event])
        next_event += 1
    return next_event


@njit(cache=True, inline="always")
def _ends_at_contact(k, x, code, over, clearance, info, x_contact, stop_on_collision):
    """Book a world contact or an envelope row exceeded at step ``k`` (:func:`_book`); True when
    the run ends there: a crash, or a contact in a run that stops on contact (after the start)."""
    if not _book(k, x, code, over, clearance, info, x_contact):
        return True
    if stop_on_collision and code & WORLD_CONTACT and k > 0:
        info[INFO_STEP] = k
        return True
    return False


@njit(cache=True, inline="always")
def _funnel_bounds(n_ctrl, lo_steps, hi_steps, lo, hi):
    """A funnel's bounds at control step ``n_ctrl`` into ``lo``, ``hi`` (its last row after the
    table ends); nothing for constant bounds (an empty table)."""
    n_tab = lo_steps.shape[0]
    if n_tab > 0:
        row = min(n_ctrl, n_tab - 1)
        _copy_into(lo, lo_steps[row])
        _copy_into(hi, hi_steps[row])


def run_loop(timing, plant, sensor, control, world, out):
    """Fly one closed-loop run; fill the recording arrays and ``out.info``.

    Parameters
    ----------
    timing : Timing
    plant : PlantArgs
    sensor : SensorArgs
    control : ControlArgs
    world : WorldArgs
    out : Buffers
        The records declared below (fields, units and shapes are documented there).

    Returns
    -------
    int
        Number of recorded rows written (rows past it stay NaN; the Python side trims them).
    """
    # Every field is read once, here: reading an array field of a record inside the loop would
    # take a new reference (an atomic increment and decrement) at each use.  The roles get their
    # arrays `borrowed` (sim.scratch): a role whose body branches keeps Numba's reference counts
    # of its arguments (an atomic add each, in and out), about 15 % of a geometric flight's
    # step by `perf` before; on a borrowed array they are a null test.  Each call site borrows
    # from a variable that stays alive here, so no view outlives its owner.
    t0, dt, n_steps = timing.t0, timing.dt, timing.n_steps
    ctrl_every, sens_every, rec_every = timing.ctrl_every, timing.sens_every, timing.rec_every
    deriv, post_step, actuate = plant.deriv, plant.post_step, plant.actuate
    event_times, event_params, ap = plant.event_times, plant.event_params, plant.actuator_params
    sense, sp, noise = sensor.sense, sensor.params, sensor.noise
    noise_ends_run = sensor.noise_ends_run
    ref_fn, rp, ctrl_step = control.ref, control.ref_params, control.step
    cp, mem = control.params, control.memory
    lo, hi, stop_on_violation = control.lower, control.upper, control.stop_on_violation
    lo_steps, hi_steps = control.lower_steps, control.upper_steps
    n_tab = lo_steps.shape[0]
    if n_tab > 0:  # a funnel: the row of each control step is copied into lo, hi below
        lo = lo.copy()
        hi = hi.copy()
    n_ctrl = 0
    ep, engage_step = control.engage, control.engage_step
    engaged = ep.shape[0] > 0
    eng_work = np.zeros(ENGAGE_WORK_N)  # the hook's offsets and scratch
    r_fly = np.zeros(out.r.shape[1])  # the reference the controller flies when engaged
    world_fn, wp, stop_on_collision = world.check, world.params, world.stop_on_collision
    lim_slices, lim_max, contact = world.limit_slices, world.limit_max, world.contact
    T_rec, X_rec, R_rec, U_rec, E_rec = out.t, out.x, out.r, out.u, out.e
    viol_steps, peak_ratio, sat = out.viol_steps, out.peak_ratio, out.sat
    clearance, event_states, info = out.clearance, out.event_states, out.info
    x_end, x_contact = out.x_end, out.x_contact
    lim_max2 = lim_max * lim_max
    nx = plant.x0.shape[0]
    ne = control.n_error
    x = plant.x0.copy()
    pp = plant.params.copy()
    k1 = np.empty(nx)
    k2 = np.empty(nx)
    k3 = np.empty(nx)
    k4 = np.empty(nx)
    xt = np.empty(nx)
    y = np.zeros(sensor.ny)
    zero_noise = np.zeros(noise.shape[1])
    nr = R_rec.shape[1]
    nr_rec = nr if R_rec.shape[0] > 0 else 0
    nu = control.n_command
    r = np.zeros(nr)
    u = np.zeros(nu)
    e = np.zeros(ne)
    u_in = np.zeros(plant.n_input)
    next_event = _apply_due_events(t0, event_times, event_params, pp)

    _start_info(info, n_steps)
    for j in range(next_event):
        _copy_into(event_states[j], x)
    n_sense = 0
    rec = 0
    # steps to the next sensor sample, control step and recorded row (counting down is
    # cheaper than k % every: an integer division each per step)
    to_sense = to_ctrl = to_rec = 0
    for k in range(n_steps + 1):
        t = t0 + k * dt
        # The state at step k (the start included) against the world and the envelope: a
        # contact is booked, a crash ends the run before step k is recorded.
        code = world_fn(t, borrowed(x), borrowed(wp), borrowed(clearance))
        over = _envelope_row(x, lim_slices, lim_max2)
        if code != WORLD_FREE:
            if contact(k, borrowed(x), code, over, borrowed(clearance), borrowed(info),
                       borrowed(x_contact), stop_on_collision):
                break
        elif over >= 0:  # the envelope alone: _book's crash, without the world's part
            _crash_at(k, CRASH_LIMIT, over, info)
            break
        if to_sense == 0:
            to_sense = sens_every
            if n_sense < noise.shape[0]:
                sense(t, borrowed(x), borrowed(sp), borrowed(noise[n_sense]), borrowed(y))
            elif noise_ends_run:  # the caller drew only a first part: it flies the run again
                info[INFO_STATUS] = NOISE_EXHAUSTED
                info[INFO_STEP] = k
                break
            else:
                sense(t, borrowed(x), borrowed(sp), borrowed(zero_noise), borrowed(y))
            n_sense += 1
        to_sense -= 1
        if to_ctrl == 0:
            to_ctrl = ctrl_every
            ref_fn(t, borrowed(rp), borrowed(r))
            if engaged:  # the reference flown starts at the measured state (sim.engage); `r`
                # stays the mission's (recorded, and what the errors are judged against)
                engage_step(ENGAGE_CAPTURE if n_ctrl == 0 else ENGAGE_FLY, t, borrowed(y),
                            borrowed(r), borrowed(ep), borrowed(eng_work), borrowed(r_fly),
                            borrowed(e), borrowed(lo), borrowed(hi))
                ctrl_step(t, borrowed(y), borrowed(r_fly), borrowed(cp), borrowed(mem),
                          borrowed(u), borrowed(e))
            else:
                ctrl_step(t, borrowed(y), borrowed(r), borrowed(cp), borrowed(mem), borrowed(u),
                          borrowed(e))
            _funnel_bounds(n_ctrl, lo_steps, hi_steps, lo, hi)
            # engaged: e against the mission's reference; `own`, a position error of the law's
            # own (against the reference it flies) outside the bounds
            own = engage_step(ENGAGE_JUDGE, t, borrowed(y), borrowed(r), borrowed(ep),
                              borrowed(eng_work), borrowed(r_fly), borrowed(e), borrowed(lo),
                              borrowed(hi)) if engaged else -1
            n_ctrl += 1
            violated = _judge_errors(e, lo, hi, own, peak_ratio, viol_steps)
            if violated >= 0 and _book_violation(k, violated, e, info, E_rec, stop_on_violation):
                break
            if not _all_finite(u):
                info[INFO_STATUS] = COMMAND_NOT_FINITE
                info[INFO_STEP] = k
                break
            actuate(borrowed(u), borrowed(ap), borrowed(u_in), borrowed(sat))
        to_ctrl -= 1
        if to_rec == 0:
            to_rec = rec_every
            _record_row(rec, t, x, r, u, e, T_rec, X_rec, R_rec, U_rec, E_rec, nr_rec)
            rec += 1
        to_rec -= 1
        if k == n_steps:
            break
        next_event = split_step(deriv, post_step, t, t0 + (k + 1) * dt, borrowed(x),
                                borrowed(u_in), borrowed(pp), borrowed(k1), borrowed(k2),
                                borrowed(k3), borrowed(k4), borrowed(xt), event_times,
                                event_params, event_states, next_event)
        if not _all_finite(x):
            info[INFO_STATUS] = DIVERGED
            info[INFO_STEP] = k + 1
            break
    _copy_into(x_end, x)
    return rec


@njit(cache=True, inline="always")
def _first_smallest(a):
    """``np.argmin(a)`` (the first NaN if any, else the first smallest; -1 for an empty ``a``,
    where ``argmin`` raises), as a loop: Numba's ``argmin`` compiles two more functions (about
    0.1 s of the engine's first compile)."""
    if a.shape[0] == 0:
        return -1
    best = 0
    for i in range(a.shape[0]):
        if a[i] != a[i]:
            return i
        if a[i] < a[best]:
            best = i
    return best


@njit(cache=True, inline="always")
def _book(k, x, code, over, clearance, info, x_contact):
    """Book the world ``code`` and the envelope row ``over`` exceeded (-1: none) of the state
    ``x`` at step ``k`` in ``info``; False when the run crashed there."""
    if code & WORLD_CONTACT:
        if info[INFO_FIRST_COLLISION_STEP] < 0:
            info[INFO_FIRST_COLLISION_STEP] = k
            info[INFO_FIRST_COLLISION_OBSTACLE] = _first_smallest(clearance)
            _copy_into(x_contact, x)
        if info[INFO_STATUS] == COMPLETED or info[INFO_STATUS] == BOUND_VIOLATED:
            info[INFO_STATUS] = COLLIDED
    cause = CRASH_NONE
    index = -1
    if code & WORLD_CRASH:
        cause = CRASH_OBSTACLE
        index = code >> WORLD_CRASH_SHIFT
    elif code & WORLD_OUTSIDE:
        cause = CRASH_OUTSIDE
    elif over >= 0:
        cause = CRASH_LIMIT
        index = over
    if cause == CRASH_NONE:
        return True
    _crash_at(k, cause, index, info)
    return False


@njit(cache=True, inline="always")
def _crash_at(k, cause, index, info):
    """Book a crash at step ``k`` (``CRASH_*`` cause, obstacle or envelope row ``index``)."""
    info[INFO_STATUS] = CRASHED
    info[INFO_STEP] = k
    info[INFO_CRASH_CAUSE] = cause
    info[INFO_CRASH_INDEX] = index


# --- the Python-level controller hook -------------------------------------------------------
# A controller written in Python (one that calls a QP solver, say) flies through the same
# compiled engine: its step is :func:`python_ctrl_step`, a compiled function of the engine's
# controller signature that enters object mode and calls the Python callable registered under
# the slot number ``cp[0]``.  Nothing else in the engine changes, so compiled controllers fly
# exactly as before (and as fast); a Python-level one pays the object-mode transition (a few µs)
# plus its own Python code at every control step, the GIL held meanwhile.
#: slot -> ``step(t, y, r, u, e)`` of one run (or of one controller's Python door)
PYTHON_STEPS: dict[int, Callable] = {}
#: slot -> the exception a Python step raised (its run ends: the command is made NaN)
PYTHON_ERRORS: dict[int, BaseException] = {}
_SLOTS = itertools.count()
_SLOT_LOCK = threading.Lock()


class ControllerStop(Exception):
    """Raised by a Python-level controller's step to end its run with a readable message
    (e.g. a safety filter's QP is infeasible): the run's outcome is ``command not finite``
    with this message, at the control step where it was raised."""


def register_python_step(step: Callable) -> int:
    """Register ``step(t, y, r, u, e)`` for :func:`python_ctrl_step`; returns its slot."""
    with _SLOT_LOCK:
        slot = next(_SLOTS)
    PYTHON_STEPS[slot] = step
    return slot


def release_python_step(slot: int) -> BaseException | None:
    """Forget slot ``slot``; returns the exception its step raised, if any."""
    PYTHON_STEPS.pop(slot, None)
    return PYTHON_ERRORS.pop(slot, None)


def _call_python(t, y, r, cp, u, e):
    slot = int(cp[0])
    try:
        PYTHON_STEPS[slot](t, y, r, u, e)
    except BaseException as err:  # noqa: B036 (it is re-raised or reported after the run)
        PYTHON_ERRORS.setdefault(slot, err)
        u[:] = np.nan  # the engine ends the run (COMMAND_NOT_FINITE) at this step


@njit(cache=True)
def python_ctrl_step(t, y, r, cp, mem, u, e):
    """The engine's controller step of every Python-level controller: calls the Python
    step registered under slot ``cp[0]`` (see :func:`register_python_step`)."""
    with objmode():
        _call_python(t, y, r, cp, u, e)


RUN_LOOP_SIG = _I(*(rec.numba_type for rec in RECORDS))


def held_references(ref, rp, t0, dt, ctrl_every, rec_every, out):
    """The reference the controller held at each recorded row, into ``out`` (N, nr).

    The reference is a function of time, evaluated at control steps and held between them, so
    row ``i`` (physics step ``k = i * rec_every``) holds ``ref(t0 + kc * dt)`` at the last control
    step ``kc = k - k % ctrl_every``: the same compiled function at the same time as in the
    flight, hence the same bits, without storing 18 floats per row."""
    for i in range(out.shape[0]):
        k = i * rec_every
        ref(t0 + (k - k % ctrl_every) * dt, rp, out[i])


@functools.cache
def compiled_held_references():
    """The compiled :func:`held_references` (cached on disk)."""
    return njit(types.void(FunctionType(REF_SIG), _V, _F, _F, _I, _I, _M),
                cache=True)(held_references)


@functools.cache
def compiled_loop():
    """The compiled :func:`run_loop` (compiled on first use, then loaded from Numba's cache;
    when :func:`compile_in_background` started a compile, loaded once it has finished)."""
    global _LOADED
    _await_kernel("loop")
    _LOADED = True
    return njit(RUN_LOOP_SIG, cache=True, nogil=True)(run_loop)


# --- the first flight of an installation: the engine compiles beside the run's roles -------
_BACKGROUND: subprocess.Popen | _Forked | None = None
_CLAIMS: str | None = None  # the folder where the two processes claim the shared roles
_LOADED = False  # compiled_loop() has run in this process
_BATCH_LOADED = False  # and compiled_batch()
_FOUND_CACHED: set[str] = set()  # compile_in_background's kernels found in the cache
_BACKGROUND_SCRIPT = ("import sys\n"
                      "from blfquad.sim import engine as E\n"
                      "E._follow_queue(sys.argv[1])\n")
#: argument types of a law's step helpers (Controller.step_helpers) by letter, to hand them to
#: the child by name (``T<n>``: a tuple of n floats)
_ARG_CODES = {"V": _V, "M": _M, "f": _F, "i": _I, "b": _B}
#: the claims folder's queue of the names this process hands the child, at its start and after
#: (:func:`compile_in_background`), and the mark that no more will come (:func:`_await_background`)
_QUEUE, _CLOSED = "queue", "closed"
_KERNEL = "kernel:"  # a queued line that names a kernel (_compile_kernel), not a role
_KERNEL_MARK = "kernel-"  # the claims folder's entry of a kernel the child has compiled
_KERNELS_QUEUED: set[str] = set()  # the kernels this process has handed the child
#: seconds a child waits for more names before it leaves (this process is gone or never flew)
QUEUE_IDLE_S = 60.0


def _arg_code(t) -> str | None:
    """The token of argument type ``t`` in a helper's name (:data:`_ARG_CODES`), or None."""
    for code, known in _ARG_CODES.items():
        if t == known:
            return code
    if isinstance(t, types.UniTuple) and t.dtype == _F:
        return f"T{t.count}"
    return None


def _arg_type(code: str):
    """The argument type of token ``code`` (:func:`_arg_code`)."""
    return types.UniTuple(_F, int(code[1:])) if code[0] == "T" else _ARG_CODES[code]


def _role_name(fn, role: str) -> str | None:
    """``module:qualname:role`` of a compiled role function another process can import and
    whose compile lands in Numba's disk cache; None for any other (a closure, ``__main__``,
    an uncached function: this process compiles it)."""
    py = getattr(fn, "py_func", None)
    cache = getattr(fn, "_cache", None)
    if py is None or cache is None or type(cache).__name__ == "NullCache":
        return None
    mod, qual = py.__module__, py.__qualname__
    if mod == "__main__" or "<" in qual or getattr(sys.modules.get(mod), qual, None) is not fn:
        return None
    return f"{mod}:{qual}:{role}"


def _helper_name(fn, args) -> str | None:
    """``module:qualname:helper:codes`` of a step helper compiled for argument types ``args``
    (:data:`_ARG_CODES`), None when it cannot be handed to the child (as :func:`_role_name`)."""
    base = _role_name(fn, "helper")
    codes = [_arg_code(a) for a in args]
    if base is None or None in codes:
        return None
    return base + ":" + ",".join(codes)  # type: ignore[arg-type]


_MINE: set[str] = set()  # the names this process has claimed in the claims folder _CLAIMS


def _claim(name: str) -> bool:
    """Claim the compile of ``name`` (:func:`_role_name`) for this process: True once, in
    whichever of the two processes asks first (``mkdir`` is atomic)."""
    if _CLAIMS is None:
        return True
    try:
        os.mkdir(os.path.join(_CLAIMS, name))
    except FileExistsError:
        return False
    except OSError:  # the folder is gone: nothing is shared any more
        return True
    _MINE.add(name)
    return True


def _compile_claimed(claims: str, names: list[str]) -> None:
    """The child's part of the shared roles: after the engine, compile (into the cache) each
    of ``names`` in order that the parent has not claimed yet."""
    global _CLAIMS
    import importlib

    _CLAIMS = claims
    for name in names:
        mod, qual, role, *codes = name.split(":")
        if not _claim(name):
            continue
        fn = getattr(importlib.import_module(mod), qual)
        if role == "helper":
            fn.compile(tuple(_arg_type(c) for c in codes[0].split(",")))
        else:
            ensure_role(fn, role)
        _mark_done(name)  # the parent may wait for it


def _claimed_done(names: list[str]) -> bool:
    """Whether the child has compiled each of ``names`` (its ``done`` mark) or has ended."""
    if _CLAIMS is None or _BACKGROUND is None or _BACKGROUND.poll() is not None:
        return True
    return all(os.path.exists(os.path.join(_CLAIMS, n, "done")) for n in names)


def _await_claimed(names: list[str], timeout: float = 600.0) -> None:
    """Wait until the child has compiled each of ``names`` (its ``done`` mark), or has ended."""
    deadline = time.monotonic() + timeout
    while not _claimed_done(names) and time.monotonic() < deadline:
        time.sleep(0.01)


def compile_in_background(batch: bool = False, roles=(), helpers=(), blocks: bool = False) -> None:
    """If the engine or some of a run's roles are not in Numba's cache yet, compile them in a
    second process.

    The first flight of a fresh installation compiles the engine (about 3 s here, 6 s more with
    the batch kernel) and then the plant's, sensor's and controller's functions, one after the
    other in one process.  Called before a run's roles are compiled, this starts a child
    process (a fork of this one when no other thread runs, :func:`_fork_child`, else a fresh
    interpreter) that compiles the engine into the cache while this process compiles the roles;
    the engine is then loaded from the cache (:func:`compiled_loop` waits for the child).  When
    the engine is compiled or cached already but some of ``roles`` or ``helpers`` are not (a
    later law, mission or study of a first run), the child compiles only those, with this
    process.  It does nothing when all of that is compiled or cached, when no core is idle or
    the environment sets ``BLFQUAD_BACKGROUND=0`` (:func:`~blfquad.background.idle_core`), or
    in a worker process (a campaign's workers would each start one); a child still running
    (one started for an earlier run, or before the run was known, by a mission's check:
    :meth:`~blfquad.scenarios.world.World.compile_check`) is handed the run's ``helpers``,
    kernel and ``roles`` instead (:func:`_follow_queue`), and a call that hands it work ahead
    of the run that needs it lets it compile that while this process goes on.  If the child
    fails, the engine compiles here as before.

    After the engine the child also compiles those of ``roles`` that this process has not
    started yet (:func:`compile_roles`: both walk the list in its order, largest first, each
    taking the next one the other has not), so whichever process is done first takes on the
    other's work: with a slow law (the RSB's step, 6-7 s) the child compiles the plant's
    functions too.  Before the engine it compiles
    the law's larger helpers (``helpers``) from the end of their list while this process
    takes them from the start, so the law's step, the one compile this process waits for,
    finds them in the cache.

    Parameters
    ----------
    batch : bool
        Also compile the parallel batch kernel (:func:`compiled_batch`).
    blocks : bool
        Compile the block kernel (:func:`compiled_blocks`) instead of the engine: a batch
        that will fly as blocks (:func:`run_blocks`) needs :func:`run_loop` only for runs that
        outlive the first part of their noise.
    roles : sequence of (function, role)
        The run's role functions the child may compile (the plant's, the sensor's, ...):
        those of the law are best left out, this process compiles them first.
    helpers : sequence of (function, argument types)
        The law's step helpers (:attr:`~blfquad.controllers.base.Controller.step_helpers`).
    """
    global _BACKGROUND, _CLAIMS
    kernel = "blocks" if blocks else "batch" if batch else "loop"
    if _BACKGROUND is not None:
        if _CLAIMS is not None and _BACKGROUND.poll() is None:
            _queue(roles, helpers, None if _kernel_ready(kernel) else kernel)  # it takes them next
            return
        _await_background()  # it has left (its queue idle): a new one may start below
    if multiprocessing.parent_process() is not None:
        return
    ready = _kernel_ready(kernel)
    if (ready and not _uncached(roles, helpers)) or not idle_core():
        return
    _CLAIMS = tempfile.mkdtemp(prefix="blfquad-claims-")
    atexit.register(shutil.rmtree, _CLAIMS, True)  # also when no flight waits for the child
    _queue(roles, helpers, None if ready else kernel)
    _BACKGROUND = _fork_child(_CLAIMS) or _spawn_child(_CLAIMS)


def _kernel_ready(kernel: str) -> bool:
    """Whether ``kernel`` (:func:`compile_in_background`) needs no compile in the child: the
    engine loaded here already (a batch kernel then compiles where it is used), or ``kernel``
    in Numba's cache (or that cannot be told)."""
    return (_LOADED and kernel != "blocks") or _kernel_on_disk(kernel)


def _kernel_on_disk(kernel: str) -> bool:
    """Whether Numba's cache holds ``kernel`` (``loop``, ``batch``, ``blocks``), or that cannot
    be told."""
    if kernel in _FOUND_CACHED:
        return True
    # the index file Numba writes beside the compiled kernel; once found, not looked for again
    # (the look costs 0.5 ms, and a batch's runs each pass here: 37 ns of a 1000-run batch's
    # vehicle-step before)
    probe = fly_block if kernel == "blocks" else njit(cache=True, nogil=True)(
        run_batch if kernel == "batch" else run_loop)
    if is_cached(probe) is False:
        return False
    _FOUND_CACHED.add(kernel)
    return True


def batch_kernel_ready() -> bool:
    """Whether the parallel batch kernel (:func:`compiled_batch`) is compiled in this process
    or in Numba's cache: a call then loads it rather than compile it (7 s of CPU here)."""
    return _BATCH_LOADED or _kernel_on_disk("batch")


_ON_DISK: set = set()  # role and helper functions found in Numba's cache by _uncached


def _uncached(roles, helpers) -> bool:
    """Whether one of a run's ``roles`` or its law's ``helpers`` that the child could compile
    (:func:`_role_name`) is neither compiled in this process nor in Numba's cache: a run whose
    kernel is ready (a later law, mission or study of the first run of an installation) then
    still gains a second process for those."""
    # the remembered looks first: a warm run passes here at every prepare, and hashing a
    # helper's argument types for its overloads costs 70 µs a run of the RSB
    for fn, role in roles:
        if not _checked(fn, role) and not _on_disk(fn) and _role_name(fn, role) is not None:
            return True
    for fn, args in helpers:
        if (not _on_disk(fn) and tuple(args) not in fn.overloads
                and _helper_name(fn, args) is not None):
            return True
    return False


def _checked(fn, role: str) -> bool:
    """Whether ``fn`` is compiled for ``role`` in this process already (:func:`ensure_role`)."""
    try:
        return (fn, role) in _ROLE_CHECKED
    except TypeError:  # unhashable: checked every time
        return False


def _on_disk(fn) -> bool:
    """Whether Numba's cache holds ``fn`` (remembered once found)."""
    if fn in _ON_DISK:
        return True
    if is_cached(fn) is False:
        return False
    _ON_DISK.add(fn)
    return True


def _queue(roles, helpers, kernel: str | None) -> None:
    """Hand the child (:func:`_follow_queue`) ``helpers`` from the end of their list (this
    process takes them from the start), then ``kernel`` (as :func:`compile_in_background` takes
    it; None: none to compile), then ``roles`` (not those compiled here already)."""
    if _CLAIMS is None:
        return
    names = [n for n in (_role_name(fn, role) for fn, role in roles if not _checked(fn, role))
             if n is not None]
    first = [n for n in (_helper_name(fn, args) for fn, args in helpers
                         if tuple(args) not in fn.overloads) if n is not None]
    kernels = [] if kernel is None or kernel in _KERNELS_QUEUED else [kernel]
    if not (names or first or kernels):
        return
    _KERNELS_QUEUED.update(kernels + ["loop"] * ("batch" in kernels))  # batch: loop first
    try:  # one append of a few hundred bytes: the child reads whole lines only
        with open(os.path.join(_CLAIMS, _QUEUE), "a") as f:
            f.write("".join(n + "\n" for n in [*first[::-1], *(_KERNEL + k for k in kernels),
                                                 *names]))
    except OSError:  # the folder is gone: this process compiles them (compile_roles)
        pass


def _spawn_child(claims: str) -> subprocess.Popen:
    """The engine's compile in a fresh interpreter that imports this package (where
    :func:`_fork_child` does not fork)."""
    package_root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    path = os.pathsep.join([package_root] + [p for p in os.environ.get("PYTHONPATH", "").split(
        os.pathsep) if p])
    env = dict(child_environment(2), BLFQUAD_BACKGROUND="0", PYTHONPATH=path)
    return subprocess.Popen(
        [sys.executable, "-c", _BACKGROUND_SCRIPT, claims], env=env,
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


class _Forked:
    """The forked child of :func:`_fork_child`, with the part of ``subprocess.Popen`` the
    engine uses (``poll``, ``wait``, ``kill``, ``returncode``)."""

    def __init__(self, pid: int):
        self.pid = pid
        self.returncode: int | None = None

    def _reap(self, flags: int) -> int | None:
        if self.returncode is None:
            pid, status = os.waitpid(self.pid, flags)
            if pid != 0:
                self.returncode = os.waitstatus_to_exitcode(status)
        return self.returncode

    def poll(self) -> int | None:
        return self._reap(os.WNOHANG)

    def wait(self, timeout: float | None = None) -> int:
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.poll() is None:
            if deadline is not None and time.monotonic() > deadline:
                raise subprocess.TimeoutExpired(f"fork {self.pid}", timeout or 0.0)
            time.sleep(0.005)
        return self.returncode  # type: ignore[return-value]

    def kill(self) -> None:
        if self.returncode is None:
            os.kill(self.pid, signal.SIGKILL)


def _fork_child(claims: str) -> _Forked | None:
    """The engine's compile in a fork of this process, or None where forking is not safe
    (:func:`~blfquad.background.fork_safe`) and the caller starts a fresh interpreter instead.

    A fork starts with this process's imports and Numba's initialised compiler (0.7 s of CPU a
    fresh interpreter spends first, issue #29); this process initialises Numba before forking,
    which its own first compile would do anyway."""
    if not fork_safe():
        return None
    njit(lambda: 0).compile(())  # Numba's one-off initialisation, shared with the child
    sys.stdout.flush()
    sys.stderr.flush()
    pid = os.fork()
    if pid:
        return _Forked(pid)
    code = 1
    try:  # the child: its work, then leave without this process's exit handlers
        null = os.open(os.devnull, os.O_RDWR)
        for fd in (0, 1, 2):
            os.dup2(null, fd)
        # none of this process's other files, pipes or sockets stays open in the child (as
        # subprocess's close_fds): a campaign worker, say, still sees its parent's pipe close
        os.closerange(3, os.sysconf("SC_OPEN_MAX"))
        os.environ[ENV] = "0"
        _follow_queue(claims)
        code = 0
    finally:
        os._exit(code)


def _compile_kernel(kernel: str) -> None:
    """The child's compile of ``kernel`` (:func:`compile_in_background`) into the cache, each
    compiled kernel marked done for the parent (:func:`_await_kernel`)."""
    if kernel == "blocks":  # run_loop compiles where it is needed (a run's noise run out)
        compiled_blocks()
    else:
        compiled_loop()
        _mark_done(_KERNEL_MARK + "loop")
        if kernel == "batch":
            compiled_batch()
    _mark_done(_KERNEL_MARK + kernel)


def _mark_done(name: str) -> None:
    """(in the child) Mark ``name`` compiled, for the parent's :func:`_await_claimed`."""
    if _CLAIMS is not None:
        os.makedirs(os.path.join(_CLAIMS, name), exist_ok=True)
        with open(os.path.join(_CLAIMS, name, "done"), "w"):
            pass


def _await_kernel(kernel: str) -> None:
    """Wait until the child has compiled ``kernel`` into the cache, if it was handed it (or
    until it has left)."""
    if kernel in _KERNELS_QUEUED:
        _await_claimed([_KERNEL_MARK + kernel])
        if _BACKGROUND is not None and _BACKGROUND.poll() is not None:
            _await_background()  # it has left (or failed: the kernel then compiles here)


def _follow_queue(claims: str) -> None:
    """The second process's work: compile the names the parent queues (:func:`_queue`: the
    first run's at the start; a later run's when the child was started before it was known, by
    a mission's world check, :meth:`blfquad.scenarios.world.World.compile_check`), in their
    order, until the parent closes the queue, is gone, or has queued nothing for
    :data:`QUEUE_IDLE_S`."""
    global _CLAIMS
    _CLAIMS = claims  # where the done marks go (a fresh interpreter has none yet)
    _MINE.clear()
    _KERNELS_QUEUED.clear()
    parent, done, idle_since = os.getppid(), 0, time.monotonic()
    queue = os.path.join(claims, _QUEUE)
    while True:
        closed = os.path.exists(os.path.join(claims, _CLOSED))  # before the read: none missed
        try:
            with open(queue) as f:
                names = f.read().split("\n")[:-1]  # whole lines only
        except FileNotFoundError:
            names = []
        if len(names) > done:
            for name in names[done:]:
                if name.startswith(_KERNEL):
                    _compile_kernel(name[len(_KERNEL):])
                else:
                    _compile_claimed(claims, [name])
            done, idle_since = len(names), time.monotonic()
        elif (closed or not os.path.isdir(claims) or os.getppid() != parent
              or time.monotonic() - idle_since > QUEUE_IDLE_S):
            return
        else:
            time.sleep(0.005)


def compile_roles(own, shared, helpers=()) -> None:
    """Compile a run's role functions before its records are made, sharing the work with the
    child of :func:`compile_in_background` when one runs.

    ``own`` (the law's step: the slowest, left to the child only when handed ahead,
    :func:`~blfquad.sim.simulate.compile_ahead`) compiles here first,
    after the law's ``helpers`` from the start of their list up to the first the child (which
    starts from their end) has taken, and once the child has compiled those (until then this
    process takes the smallest shared roles rather than wait idle); then ``shared`` in its
    order (largest first), each one the child has not claimed yet, while the child works
    through the same list after the engine; if the child took some, this waits until it has
    compiled those (it stays for what is queued next) and then loads them from the cache.
    Roles compiled here by an earlier run are neither shared nor waited for.  Without a child,
    nothing is shared and the helpers compile inside the step: all as before.

    Parameters
    ----------
    own, shared : sequence of (function, role)
        As :func:`ensure_role` takes them; ``shared`` in the order given to
        :func:`compile_in_background`, the largest compiles first (each process takes the next
        one free: the one done first does not wait idle for a large one taken last).
    helpers : sequence of (function, argument types)
        As given to :func:`compile_in_background`.
    """
    if _BACKGROUND is None:
        for fn, role in own:
            ensure_role(fn, role)
        return
    # those compiled here already (by an earlier run) are neither shared nor waited for
    shared = [(fn, role) for fn, role in shared if not _checked(fn, role)]

    def take_shared(smallest: bool = False) -> bool:
        """Compile the next shared role nobody has claimed (from the end of the list, the
        smallest, while waiting for the child); False when none is left."""
        for fn, role in (shared[::-1] if smallest else shared):
            name = _role_name(fn, role)
            if name is not None and name not in _MINE and _claim(name):
                ensure_role(fn, role)
                return True
        return False

    def await_theirs(names: list[str]) -> None:
        """Until the child has compiled ``names``, take the smallest shared roles here rather
        than wait idle; then wait for the rest."""
        while not _claimed_done(names) and take_shared(smallest=True):
            pass
        _await_claimed(names)

    # not those compiled here already (by an earlier call: this process's claims leave no
    # "done" mark to wait for)
    named = [(fn, args, name) for fn, args in helpers
             if (name := _helper_name(fn, args)) is not None and tuple(args) not in fn.overloads]
    for i, (fn, args, name) in enumerate(named):
        if not _claim(name):  # the child has this one and all after it
            await_theirs([h[2] for h in named[i:]])
            break
        fn.compile(args)
    for fn, role in own:
        name = _role_name(fn, role)
        if not (name is None or _checked(fn, role) or name in _MINE or _claim(name)):
            await_theirs([name])  # the child took it (handed ahead of this run)
        ensure_role(fn, role)
    while take_shared():
        pass
    theirs = []
    for fn, role in shared:
        name = _role_name(fn, role)
        if name is None:  # not one another process can import: compiled here
            ensure_role(fn, role)
        elif name not in _MINE:
            theirs.append(name)
    if theirs:  # the child's (compiled, or it has left); it then stays for what comes next
        _await_claimed(theirs)


def compiled_beside() -> tuple[set[str], bool]:
    """What the second process has compiled so far for this one, as the functions' names
    (``module.qualname`` without ``blfquad.``: a role's or helper's function, a kernel's
    ``run_loop``, ``run_batch`` or ``fly_block``), and whether it is running: for a first
    run's progress lines (:class:`blfquad.progress.CompileWatch`)."""
    child, claims = _BACKGROUND, _CLAIMS
    if child is None or claims is None:
        return set(), False
    kernels = {"loop": "run_loop", "batch": "run_batch", "blocks": "fly_block"}
    names = set()
    try:
        entries = os.listdir(claims)
    except OSError:
        entries = []
    for entry in entries:
        if not os.path.exists(os.path.join(claims, entry, "done")):
            continue
        if entry.startswith(_KERNEL_MARK):
            names.add("sim.engine." + kernels.get(entry[len(_KERNEL_MARK):], "run_loop"))
        else:
            mod, qual = entry.split(":")[:2]
            names.add(f"{mod}.{qual}".removeprefix("blfquad."))
    return names, child.poll() is None


def finish_background() -> None:
    """Close the second process's queue (:func:`compile_in_background`) and wait until it has
    compiled what it took: a caller that hands it nothing more (the end of a warm-up) lets it
    leave now rather than after :data:`QUEUE_IDLE_S`."""
    _await_background()


def _await_background() -> None:
    global _BACKGROUND, _CLAIMS
    child, _BACKGROUND = _BACKGROUND, None
    claims, _CLAIMS = _CLAIMS, None
    _MINE.clear()
    _KERNELS_QUEUED.clear()
    if child is None:
        return
    if claims is not None and os.path.isdir(claims):
        with open(os.path.join(claims, _CLOSED), "w"):
            pass
    try:
        child.wait(timeout=600)
    except subprocess.TimeoutExpired:  # pragma: no cover - a hung compiler: compile here
        child.kill()
    if claims is not None:
        shutil.rmtree(claims, ignore_errors=True)


# --- the batch kernel: B runs of one set-up in one compiled call ------------------------------
def _stacked_type(rec):
    """The Numba type of ``rec`` holding B runs: every array field gains a leading axis B (the
    runs' arrays stacked, C order); functions and scalars are shared by the batch."""
    return types.NamedTuple(tuple(types.Array(t.dtype, t.ndim + 1, "C")
                                                  if isinstance(t, types.Array) else t
                                                  for t in rec.numba_type.types), rec)


#: The compiled signature of :func:`run_batch` (records stacked over runs, Timing shared, and
#: the rows each run wrote, (B,)).
RUN_BATCH_SIG = types.void(Timing.numba_type,
                                           *(_stacked_type(rec) for rec in RECORDS[1:]), _IV)
# the compiled run_loop (a Numba dispatcher: untyped), bound by compiled_batch() before it
# compiles run_batch
_LOOP: Any = None


def run_batch(timing, plant, sensor, control, world, out, written):
    """Fly B runs of one set-up, in parallel over runs (``prange``): run ``b`` is
    :func:`run_loop` on the ``b``-th slice of every stacked field, so its result is bit-identical
    to flying it alone.  ``written[b]`` receives its number of recorded rows."""
    for b in prange(written.shape[0]):
        plant_b = PlantArgs(plant.x0[b], plant.deriv, plant.post_step, plant.params[b],
                                plant.event_times[b], plant.event_params[b], plant.actuate,
                                plant.actuator_params[b], plant.n_input)
        sensor_b = SensorArgs(sensor.sense, sensor.params[b], sensor.ny, sensor.noise[b],
                              sensor.noise_ends_run)
        control_b = ControlArgs(control.ref, control.ref_params[b], control.step, control.params[b],
                                control.memory[b], control.n_command, control.n_error,
                                control.lower[b], control.upper[b], control.stop_on_violation,
                                control.lower_steps[b], control.upper_steps[b],
                                control.engage[b], control.engage_step)
        world_b = WorldArgs(world.check, world.params[b], world.stop_on_collision,
                            world.limit_slices[b], world.limit_max[b], world.contact)
        out_b = Buffers(out.t[b], out.x[b], out.r[b], out.u[b], out.e[b], out.viol_steps[b],
                        out.peak_ratio[b], out.sat[b], out.clearance[b], out.event_states[b],
                        out.x_end[b], out.x_contact[b], out.info[b])
        written[b] = _LOOP(timing, plant_b, sensor_b, control_b, world_b, out_b)


@functools.cache
def compiled_batch():
    """The compiled :func:`run_batch` (parallel, cached on disk like the engine)."""
    global _LOOP, _BATCH_LOADED
    _LOOP = compiled_loop()
    _await_kernel("batch")
    _BATCH_LOADED = True
    return njit(RUN_BATCH_SIG, cache=True, nogil=True, parallel=True)(run_batch)


# --- the block kernel: the same runs, their plant integrated across a block of vehicles ------
BlockRoles = _record(
    "BlockRoles", "The plant's roles over a structure-of-arrays block of ``layout.SOA_BLOCK`` "
    "vehicles (``Plant.block_deriv``, ``Plant.block_post_step``): the signatures of ``deriv`` "
    "and ``post_step`` on flat blocks, component ``i`` of vehicle ``b`` at ``i * SOA_BLOCK + b``.",
    deriv=(FunctionType(DERIV_SIG), "state derivative of every vehicle of a block"),
    post_step=(FunctionType(POST_STEP_SIG), "projection after each step, every vehicle"),
)
#: The compiled signature of :func:`fly_block`: the block's first run, then
#: :data:`RUN_BATCH_SIG`'s arguments and the block roles.
FLY_BLOCK_SIG = types.void(_I, *RUN_BATCH_SIG.args, BlockRoles.numba_type)
NB = SOA_BLOCK


def run_blocks(records: tuple, written: np.ndarray, roles, workers: int | None = None) -> None:
    """:func:`run_batch`'s runs (``records``: its six stacked records, in its order; ``roles`` a
    :class:`BlockRoles`) with their plant integrated ``layout.SOA_BLOCK`` vehicles at a time,
    each block one call of :func:`fly_block` (compiled, GIL released) on ``workers`` threads
    (default: the cores).  Bit-identical to :func:`run_batch` (``tests/test_blocks.py``),
    events included.

    A thread pool rather than ``prange``: Numba's parallel wrapper of one call per block cost
    5.8 s of compile on a first batch (``fly_block`` itself 4.7 s), and a block's flight is
    milliseconds long, so a call from Python per block costs nothing measurable."""
    fly = compiled_blocks()
    starts = range(0, written.shape[0], NB)
    threads = max(1, min(workers or os.cpu_count() or 1, len(starts)))
    if threads == 1:
        for first in starts:
            fly(first, *records, written, roles)
        return
    with ThreadPoolExecutor(max_workers=threads) as pool:
        list(pool.map(lambda first: fly(first, *records, written, roles), starts))


@njit(cache=True, nogil=True)
def fly_block(first, timing, plant, sensor, control, world, out, written,  # noqa: C901
              roles):  # run_loop's step lane by lane, its helpers in its order
    """Fly runs ``first`` to ``first + SOA_BLOCK - 1`` (those that exist) in lockstep.

    The plant's state and parameters are one structure-of-arrays block (component ``i`` of
    lane ``b`` at ``i * NB + b``) that ``block_deriv`` / ``block_post`` integrate for every lane
    at once, through :func:`rk4_step` as :func:`run_loop`'s.  Everything else is
    :func:`run_loop`'s, lane by lane, on a contiguous copy of each lane's state, with the
    same helpers in the same order: a lane that ends keeps being integrated (its results are no
    longer read).  Lanes past the batch's last run copy its start and are never read.  A step
    that holds a lane's event is flown for that lane again, from its state before the step, by
    :func:`split_step` with the plant's own roles, as :func:`run_loop` flies it; events are
    rare (a payload picked up or dropped), so the other steps stay whole blocks.
    """
    nb = NB
    t0, dt, n_steps = timing.t0, timing.dt, timing.n_steps
    ctrl_every, sens_every, rec_every = timing.ctrl_every, timing.sens_every, timing.rec_every
    nx, npp, nin = plant.x0.shape[1], plant.params.shape[1], plant.n_input
    actuate, sense, ref_fn, ctrl_step = plant.actuate, sensor.sense, control.ref, control.step
    noise_ends_run, stop_on_violation = sensor.noise_ends_run, control.stop_on_violation
    engage_step, world_fn, stop_on_collision = control.engage_step, world.check, \
        world.stop_on_collision
    block_deriv, block_post = roles.deriv, roles.post_step
    deriv, post_step = plant.deriv, plant.post_step
    engaged = control.engage.shape[1] > 0
    n_tab = control.lower_steps.shape[1]
    # the batch's arrays, read once (run_loop's reason); a row of a borrowed array is a view
    # without an owner, so indexing it per lane costs no reference count.  The lanes' own
    # arrays (xs, ys, ...) are borrowed where they are used, never into a variable of their
    # own: Numba frees an array after its variable's last use, and a view kept beyond it
    # would outlive its memory (sim.scratch's rule)
    x0s, pps, aps = borrowed(plant.x0), borrowed(plant.params), borrowed(plant.actuator_params)
    sps, noises = borrowed(sensor.params), borrowed(sensor.noise)
    rps, cps, mems = borrowed(control.ref_params), borrowed(control.params), \
        borrowed(control.memory)
    los, his = borrowed(control.lower), borrowed(control.upper)
    lo_tabs, hi_tabs, eps = borrowed(control.lower_steps), borrowed(control.upper_steps), \
        borrowed(control.engage)
    wps, lims, lmax = borrowed(world.params), borrowed(world.limit_slices), \
        borrowed(world.limit_max)
    T_recs, X_recs, R_recs, U_recs, E_recs = borrowed(out.t), borrowed(out.x), \
        borrowed(out.r), borrowed(out.u), borrowed(out.e)
    viols, peaks, sats = borrowed(out.viol_steps), borrowed(out.peak_ratio), borrowed(out.sat)
    clears, infos = borrowed(out.clearance), borrowed(out.info)
    x_ends, x_contacts = borrowed(out.x_end), borrowed(out.x_contact)
    ev_ts, ev_ps, ev_xs = borrowed(plant.event_times), borrowed(plant.event_params), \
        borrowed(out.event_states)
    n_events = ev_ts.shape[1]
    lanes = min(nb, written.shape[0] - first)
    nr = out.r.shape[2]
    nr_rec = nr if out.r.shape[1] > 0 else 0
    ne, nu, n_noise = control.n_error, control.n_command, sensor.noise.shape[1]
    # per lane: run_loop's locals, one row each
    xs = np.empty((nb, nx))
    ys = np.zeros((nb, sensor.ny))
    rs = np.zeros((nb, nr))
    us = np.zeros((nb, nu))
    es = np.zeros((nb, ne))
    u_ins = np.zeros((nb, nin))
    r_flys = np.zeros((nb, nr))
    works = np.zeros((nb, ENGAGE_WORK_N))
    lo_l = np.empty((nb, ne))
    hi_l = np.empty((nb, ne))
    lmax2 = np.empty((nb, lmax.shape[1]))
    rec = np.zeros(nb, np.int64)
    alive = np.zeros(nb, np.bool_)
    finite = np.zeros(nb)
    zero_noise = np.zeros(sensor.noise.shape[2])
    pls = np.empty((nb, npp))  # each lane's parameters, as its events leave them
    next_ev = np.zeros(nb, np.int64)
    x_k1, x_k2, x_k3, x_k4, x_t = (np.empty(nx), np.empty(nx), np.empty(nx), np.empty(nx),
                                   np.empty(nx))
    X = np.empty(nx * nb)
    P = np.empty(npp * nb)
    U = np.zeros(nin * nb)
    k1, k2, k3, k4, xt = (np.empty(nx * nb), np.empty(nx * nb), np.empty(nx * nb),
                          np.empty(nx * nb), np.empty(nx * nb))
    for b in range(nb):
        i = first + min(b, lanes - 1)
        alive[b] = b < lanes
        for j in range(nx):
            X[j * nb + b] = x0s[i, j]
            xs[b, j] = x0s[i, j]
        for j in range(npp):
            pls[b, j] = pps[i, j]
        next_ev[b] = _apply_due_events(t0, ev_ts[i], ev_ps[i], borrowed(pls)[b])
        for j in range(npp):
            P[j * nb + b] = pls[b, j]
        for j in range(ne):
            lo_l[b, j] = los[i, j]
            hi_l[b, j] = his[i, j]
        for j in range(lmax.shape[1]):
            lmax2[b, j] = lmax[i, j] * lmax[i, j]
        if b < lanes:
            _start_info(infos[i], n_steps)
            for j in range(next_ev[b]):
                _copy_into(ev_xs[i, j], borrowed(xs)[b])
    t_event = _next_event_time(ev_ts, next_ev, first, lanes, alive)
    n_ctrl = 0
    n_sense = 0
    to_sense = to_ctrl = to_rec = 0
    n_alive = lanes
    for k in range(n_steps + 1):
        t = t0 + k * dt
        for b in range(lanes):
            if alive[b]:
                i = first + b
                x = borrowed(xs)[b]
                code = world_fn(t, x, wps[i], clears[i])
                over = _envelope_row(x, lims[i], lmax2[b])
                if (code != WORLD_FREE or over >= 0) and _ends_at_contact(
                        k, x, code, over, clears[i], infos[i], x_contacts[i], stop_on_collision):
                    alive[b] = _lane_ends(x, x_ends[i], rec[b], written, i)
                    n_alive -= 1
        if to_sense == 0:
            to_sense = sens_every
            for b in range(lanes):
                if alive[b]:
                    i = first + b
                    x, y = borrowed(xs)[b], borrowed(ys)[b]
                    if n_sense < n_noise:
                        sense(t, x, sps[i], noises[i, n_sense], y)
                    elif noise_ends_run:
                        infos[i, INFO_STATUS] = NOISE_EXHAUSTED
                        infos[i, INFO_STEP] = k
                        alive[b] = _lane_ends(x, x_ends[i], rec[b], written, i)
                        n_alive -= 1
                    else:
                        sense(t, x, sps[i], borrowed(zero_noise), y)
            n_sense += 1
        to_sense -= 1
        if to_ctrl == 0:
            to_ctrl = ctrl_every
            for b in range(lanes):
                if not alive[b]:
                    continue
                i = first + b
                y, r, u, e = borrowed(ys)[b], borrowed(rs)[b], borrowed(us)[b], borrowed(es)[b]
                lo, hi, r_fly, work = borrowed(lo_l)[b], borrowed(hi_l)[b], \
                    borrowed(r_flys)[b], borrowed(works)[b]
                ref_fn(t, rps[i], r)
                if engaged:
                    engage_step(ENGAGE_CAPTURE if n_ctrl == 0 else ENGAGE_FLY, t, y, r, eps[i],
                                work, r_fly, e, lo, hi)
                    ctrl_step(t, y, r_fly, cps[i], mems[i], u, e)
                else:
                    ctrl_step(t, y, r, cps[i], mems[i], u, e)
                if n_tab > 0:
                    _funnel_bounds(n_ctrl, lo_tabs[i], hi_tabs[i], lo, hi)
                own = engage_step(ENGAGE_JUDGE, t, y, r, eps[i], work, r_fly, e, lo,
                                  hi) if engaged else -1
                violated = _judge_errors(e, lo, hi, own, peaks[i], viols[i])
                ends = violated >= 0 and _book_violation(k, violated, e, infos[i], E_recs[i],
                                                         stop_on_violation)
                if not ends and not _all_finite(u):
                    infos[i, INFO_STATUS] = COMMAND_NOT_FINITE
                    infos[i, INFO_STEP] = k
                    ends = True
                if ends:
                    alive[b] = _lane_ends(borrowed(xs)[b], x_ends[i], rec[b], written, i)
                    n_alive -= 1
                    continue
                actuate(u, aps[i], borrowed(u_ins)[b], sats[i])
                for j in range(nin):
                    U[j * nb + b] = u_ins[b, j]
            n_ctrl += 1
        to_ctrl -= 1
        if to_rec == 0:
            to_rec = rec_every
            for b in range(lanes):
                if alive[b]:
                    i = first + b
                    _record_row(rec[b], t, xs[b], rs[b], us[b], es[b], T_recs[i], X_recs[i],
                                R_recs[i], U_recs[i], E_recs[i], nr_rec)
                    rec[b] += 1
        to_rec -= 1
        if k == n_steps or n_alive == 0:
            break
        t_end = t0 + (k + 1) * dt  # run_loop's step: from t to t_end, h = t_end - t
        rk4_step(block_deriv, t, t_end - t, borrowed(X), borrowed(U), borrowed(P), borrowed(k1),
                 borrowed(k2), borrowed(k3), borrowed(k4), borrowed(xt))
        block_post(borrowed(X), borrowed(P))
        if t_event <= t_end:  # a lane's event in this step: that lane's step again, split
            for b in range(lanes):
                i = first + b
                if alive[b] and next_ev[b] < n_events and ev_ts[i, next_ev[b]] <= t_end:
                    next_ev[b] = split_step_call(
                        deriv, post_step, t, t_end, borrowed(xs)[b], borrowed(u_ins)[b],
                        borrowed(pls)[b], borrowed(x_k1), borrowed(x_k2), borrowed(x_k3),
                        borrowed(x_k4), borrowed(x_t), ev_ts[i], ev_ps[i], ev_xs[i], next_ev[b])
                    for j in range(nx):
                        X[j * nb + b] = xs[b, j]
                    for j in range(npp):
                        P[j * nb + b] = pls[b, j]
            t_event = _next_event_time(ev_ts, next_ev, first, lanes, alive)
        # _all_finite's sum of x * 0 (0 for a finite state, else NaN), lane by lane: one
        # accumulator per lane, a loop LLVM vectorises, where each lane's own sum is a chain
        for b in range(nb):
            finite[b] = 0.0
        for j in range(nx):
            for b in range(nb):
                finite[b] += X[j * nb + b] * 0.0
        for b in range(lanes):
            if alive[b]:
                for j in range(nx):
                    xs[b, j] = X[j * nb + b]
                if finite[b] != 0.0:
                    i = first + b
                    infos[i, INFO_STATUS] = DIVERGED
                    infos[i, INFO_STEP] = k + 1
                    alive[b] = _lane_ends(xs[b], x_ends[i], rec[b], written, i)
                    n_alive -= 1
    for b in range(lanes):
        if alive[b]:
            _lane_ends(xs[b], x_ends[first + b], rec[b], written, first + b)


@njit(cache=True, inline="always")
def _next_event_time(event_times, next_ev, first, lanes, alive):
    """The earliest event still to come of a block's live lanes (s; inf when none)."""
    t = np.inf
    for b in range(lanes):
        if alive[b] and next_ev[b] < event_times.shape[1]:
            t = min(t, event_times[first + b, next_ev[b]])
    return t


@njit(cache=True, inline="always")
def _lane_ends(x, x_end, rec, written, i):
    """Run ``i``'s end: its last state and its rows written, as :func:`run_loop` returns them;
    False (the lane is no longer alive)."""
    _copy_into(x_end, x)
    written[i] = rec
    return False


@functools.cache
def compiled_blocks():
    """The compiled :func:`fly_block` (cached on disk like the engine; when
    :func:`compile_in_background` started a compile of it, loaded once that has finished)."""
    _await_kernel("blocks")
    fly_block.compile(FLY_BLOCK_SIG.args)
    return fly_block


_ROLE_CHECKED: set = set()  # (function, role) pairs already compiled for their role
_ADDRESSES: dict = {}  # (function, role) -> what role_address() returned


class RoleAddress:
    """A compiled role function passed to the engine by its address (first-class function
    protocol ``__wrapper_address__``), looked up once: given the dispatcher itself, the
    engine's dispatcher looks up every role's address at every call (about 0.2 ms a run)."""

    def __init__(self, fn, role: str):
        self.fn = ensure_role(fn, role)  # keeps the compiled code alive
        cres = self.fn.get_compile_result(ROLE_SIGNATURES[role])
        self.address = cres.library.get_pointer_to_function(cres.fndesc.llvm_cfunc_wrapper_name)

    def __wrapper_address__(self) -> int:
        return self.address


def role_address(fn, role: str):
    """``fn`` checked for ``role`` (:func:`ensure_role`) as the engine's records take it: by
    its address (:class:`RoleAddress`, one per function and role in this process), or the
    compiled dispatcher itself where this Numba hides the address."""
    try:
        return _ADDRESSES[fn, role]
    except KeyError:
        pass
    except TypeError:  # unhashable: checked every time
        return ensure_role(fn, role)
    try:
        found = RoleAddress(fn, role)
    except (AttributeError, KeyError):  # another Numba's internals
        found = ensure_role(fn, role)
    _ADDRESSES[fn, role] = found
    return found


def ensure_role(fn, role: str):
    """Compile ``fn`` for the engine's signature of ``role``; raise a clear error if it can't.

    A function that passed once is not checked again in this process (``compile`` costs tens of
    microseconds even when the signature is already compiled)."""
    if _checked(fn, role):
        return fn
    sig = ROLE_SIGNATURES[role]
    name = getattr(fn, "__name__", fn)
    try:
        # the argument types alone: the key a call from Python compiles and caches under too
        # (with the return type the role's compile was a second cache entry, compiled again in
        # any process whose first use was the other one)
        fn.compile(sig.args)
        returns = types.unliteral(fn.overloads[sig.args].signature.return_type)
    except AttributeError:
        raise TypeError(f"the {role} function must be a numba.njit function, got {fn!r}") from None
    except Exception as err:  # numba's typing errors are long; say what was expected
        raise TypeError(f"{name!r} cannot serve as the engine's {role} function with signature "
                        f"{sig}: {type(err).__name__}") from err
    if returns != sig.return_type:
        raise TypeError(f"{name!r} cannot serve as the engine's {role} function with signature "
                        f"{sig}: it returns {returns}")
    try:
        _ROLE_CHECKED.add((fn, role))
    except TypeError:
        pass
    return fn
