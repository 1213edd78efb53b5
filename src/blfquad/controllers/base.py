"""The controller interface shared by every controller in blfquad.

A controller is one compiled step function with the engine's signature::

    step(t, y, r, cp, mem, u, e)

reading time ``t`` (s), measurement ``y``, reference ``r`` and its parameter vector ``cp``,
updating its memory ``mem`` in place and writing the command ``u`` and the tracking error ``e``
that its bounds refer to.  The same function flies inside the compiled engine and behind
:meth:`Controller.update`, the Python door for onboard loops and adapters: one implementation of
each control law, two doors into it.

**Python-level controllers.**  :class:`PythonLevelController` is the base of controllers whose
step is Python code (e.g. a call to a QP solver: :mod:`~blfquad.controllers.cbf`,
:mod:`~blfquad.controllers.mpc`).  They fly in the one compiled engine through its hook
(:func:`blfquad.sim.engine.python_ctrl_step`, see :func:`blfquad.sim.simulate.simulate`): each
run gets a fresh ``step(t, y, r, u, e)`` from :meth:`~PythonLevelController.python_session`,
called from the engine at the control rate — slower than a compiled step (an object-mode call,
the Python code and the solver, with the GIL held), and compiled controllers' runs do not change
at all.
"""

from __future__ import annotations

import math
import warnings
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from ..sim import engine as E


class OutsideBoundsWarning(UserWarning):
    """:meth:`Controller.update` of a BLF law at an error on or beyond its bounds, where the law
    is undefined and the engine ends a flight: the command returned is the compiled law's."""


def three_numbers(value, name: str, zero_ok: bool = False) -> np.ndarray:
    """``value`` (one number, repeated on the three axes, or exactly 3 of them) as a float
    array of shape (3,), each finite and > 0 (``>= 0`` with ``zero_ok``); ``ValueError``
    naming ``name`` and the value otherwise (a sequence of 1 or 2 numbers is not broadcast: it
    is refused, as a mission file's 3-vectors are; ``TypeError`` for a string, a boolean, a
    complex or an object)."""
    if (type(value) is tuple and len(value) == 3
            and all(isinstance(v, float) and math.isfinite(v) and (v > 0 or zero_ok and v >= 0)
                    for v in value)):
        # a record's own 3 floats again (``dataclasses.replace`` re-checks every field: a
        # design builds thousands of gain records)
        return np.array(value, float)
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a number or 3 numbers, got {value!r}") from None
    if raw.dtype == object or not (np.issubdtype(raw.dtype, np.floating)
                                   or np.issubdtype(raw.dtype, np.integer)):
        raise TypeError(f"{name} must be a number or 3 numbers, got {value!r}")
    if raw.shape not in ((), (3,)):
        raise ValueError(f"{name} must be a number or 3 numbers (one per axis), got {value!r} "
                         f"(shape {raw.shape})")
    a = np.broadcast_to(raw.astype(float), (3,)).copy()
    if not np.all(np.isfinite(a)) or np.any(a < 0 if zero_ok else a <= 0):
        raise ValueError(f"{name} must be 3 numbers {'>= 0' if zero_ok else '> 0'}, "
                         f"got {value!r}")
    return a


@dataclass(frozen=True)
class Command:
    """A controller's output at one instant.

    Attributes
    ----------
    level : str
        ``"wrench"`` (collective thrust N, body moments N·m), ``"joint_torque"`` (N·m) or
        ``"rotor_speeds"`` (rad/s, four rotors: the Gymnasium env's rotor-speed action, held).
    values : ndarray
        The command in that level's layout (see :mod:`blfquad.layout`).
    error : ndarray
        The tracking error the controller computed (its bounds refer to this).
    """

    level: str
    values: np.ndarray
    error: np.ndarray


class MissionLike(Protocol):
    """What :meth:`Controller.for_mission` may read of a mission (the controllers sit below
    ``scenarios`` and ``studies``, so they know a mission only by this protocol;
    :class:`blfquad.studies.Mission` is one).

    Attributes
    ----------
    kind : str
        ``"waypoints"``, ``"tray"``, ... (the robust laws start from the chapter's gains).
    spec : object
        ``spec.bounds`` (``position``, ``attitude``, ``velocity``, ``attitude_rate``: 3 numbers
        each, m, rad, m/s, rad/s), ``spec.vehicle`` (the vehicle's name).
    nominal : object
        The flight software's model of the vehicle: ``mass`` (kg), ``inertia`` (3, kg m²).
    rate_bounds : object or None
        The velocity and rate bounds, None when the mission states none.
    vehicle : object
        The vehicle flown (its rotors and limits).
    source : str
        Where the mission came from (for messages).
    """

    kind: str
    spec: Any
    nominal: Any
    rate_bounds: Any
    vehicle: Any
    source: str

    def schedules(self) -> dict:
        """The mission's bound schedules as controller keywords (``position_schedule``, ...)."""
        ...


def nominal_values(mass, inertia) -> dict:
    """``{"mass": kg, "inertia": [3 kg m²]}``: what :meth:`Controller.nominal_model` reports."""
    return dict(mass=float(mass), inertia=list(inertia))


class Controller(ABC):
    """Base class of all controllers.

    Subclasses set the class attributes and implement :meth:`params` and, if they keep state,
    :meth:`initial_memory`.  A controller that a mission builds by name (the registry,
    :mod:`blfquad.controllers.registry`) may override :meth:`for_mission` (how it takes the
    mission's bounds and nominal model) and :meth:`nominal_model`; ``docs/controllers.md``
    walks through adding one.

    Attributes
    ----------
    name : str
        Short name for tables and figures (e.g. ``"rsb"``).
    plant_kind : str
        ``"quadrotor"`` or ``"euler_lagrange"``: which measurement/reference layouts it reads.
    command_level : str
        Level of the command it writes (see :class:`Command`).
    n_command : int
        Length of ``u``.
    n_error : int
        Length of ``e``.
    error_names : tuple of str
        Names of the ``n_error`` error components, for tables and messages.
    stop_on_violation : bool
        True for laws that are undefined outside their bounds (BLFs): the engine ends such a run
        at the first violation instead of flying on with a meaningless command.
    """

    name: str = "controller"
    plant_kind: str
    command_level: str
    n_command: int
    n_error: int
    error_names: tuple[str, ...]
    stop_on_violation: bool = False

    @property
    def attitude_error_form(self) -> str:
        """How the law writes its attitude error, for tables (``""``: not stated)."""
        return ""

    def __init__(self):
        self._mem = None

    @classmethod
    def for_mission(cls, mission: MissionLike, gains: Mapping[str, Any]) -> Controller:
        """This controller built for ``mission`` with ``gains`` (the mission's ``[gains.<name>]``
        merged with any overrides).

        The default ignores the mission: ``cls(**gains)``.  Model-based controllers override it
        to fly the mission's bounds and nominal model.  ``TypeError`` or ``ValueError`` name a
        bad gain (:func:`blfquad.studies.build_controller` wraps them in a ``ConfigError``).
        """
        return cls(**gains)

    def nominal_model(self) -> dict | None:
        """The nominal mass (kg) and inertia (kg m²) a model-based controller flies with
        (:func:`nominal_values`); None for a model-free one (the default)."""
        return None

    def adaptation(self, memory=None) -> dict | None:
        """What an adaptive law adapted, read from a flight's final memory; None (the default)
        for a controller that does not adapt."""
        return None

    @property
    @abstractmethod
    def step_fn(self):
        """The compiled step function."""

    #: The step's larger compiled helpers as ``(function, argument types)``, in the order the
    #: step first calls them, with the exact types it calls them with: a first flight compiles
    #: them in two processes at once before the step, which then finds them compiled
    #: (:func:`blfquad.sim.engine.compile_roles`).  Empty (the default): the step compiles its
    #: helpers inside its own compile.
    step_helpers: tuple = ()

    @abstractmethod
    def params(self) -> np.ndarray:
        """Parameter vector ``cp``, shape (P,), read by the step function."""

    def initial_memory(self) -> np.ndarray:
        """Fresh memory vector for one run (default: one slot, unused)."""
        return np.zeros(1)

    def error_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds ``(lo, hi)`` of the tracking error, each shape (n_error,).

        A run violates them when ``e <= lo`` or ``e >= hi``; controllers without bounds return
        infinities (the default), and analysis may impose the study's bounds instead.
        """
        return np.full(self.n_error, -np.inf), np.full(self.n_error, np.inf)

    #: True when :meth:`error_bounds_at` varies in time (the funnel laws): the engine then
    #: monitors a per-control-step table of them instead of the static :meth:`error_bounds`.
    time_varying_bounds: bool = False

    def error_bounds_at(self, t) -> tuple[np.ndarray, np.ndarray]:
        """Bounds ``(lo, hi)`` at the times ``t`` (s), each shape (len(t), n_error).

        The one interface for time-varying bounds (monitoring and analysis read it); the
        default repeats :meth:`error_bounds` at every time."""
        n = np.atleast_1d(np.asarray(t, float)).shape[0]
        lo, hi = self.error_bounds()
        return np.tile(lo, (n, 1)), np.tile(hi, (n, 1))

    # --- the Python door --------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the memory of previous :meth:`update` calls."""
        self._mem = None

    def input_lengths(self) -> tuple[int, int, str, str]:
        """Lengths and layouts of ``measurement`` and ``reference`` for :meth:`update`."""
        from .. import layout as L

        if self.plant_kind == "quadrotor":
            return (L.QY_N, L.QR_N, "(p[3], v[3], quat wxyz[4], omega[3])",
                    "(p_d[3], v_d[3], a_d[3], jerk_d[3], snap_d[3], yaw, yaw_rate, yaw_acc)")
        n = int(getattr(self, "n", self.n_command))
        return 2 * n, 3 * n, f"(q[{n}], qdot[{n}])", f"(q_d[{n}], qdot_d[{n}], qddot_d[{n}])"

    def _checked(self, name: str, value, n: int, layout: str) -> np.ndarray:
        """``value`` as a contiguous float64 vector of length ``n``, or a ``ValueError``."""
        expected = f"a 1-D array of {n} finite floats {layout}"
        try:
            a = np.asarray(value)
        except (TypeError, ValueError) as err:  # ragged sequences
            raise ValueError(f"{type(self).__name__}.update: {name} must be {expected}, got "
                             f"{type(value).__name__} ({err})") from None
        # real numbers only: a boolean mask, a complex or an object array is not a measurement
        if a.dtype == object or not (np.issubdtype(a.dtype, np.floating)
                                     or np.issubdtype(a.dtype, np.integer)):
            raise ValueError(f"{type(self).__name__}.update: {name} must be {expected}, got "
                             f"dtype {a.dtype}")
        if a.ndim != 1 or a.shape[0] != n:
            raise ValueError(f"{type(self).__name__}.update: {name} must be {expected}, got "
                             f"shape {a.shape}")
        a = np.ascontiguousarray(a, dtype=np.float64)
        if not np.all(np.isfinite(a)):
            bad = int(np.flatnonzero(~np.isfinite(a))[0])
            raise ValueError(f"{type(self).__name__}.update: {name}[{bad}] = {a[bad]}: every "
                             f"entry must be finite ({expected})")
        return a

    def update(self, t: float, measurement, reference, *,
               outside_bounds: str = "warn") -> Command:
        """Compute one command outside the engine (same compiled law as in simulation).

        Parameters
        ----------
        t : float
            Time, s.  Controllers with memory (integrators, filters) use successive ``t``.
        measurement : array_like
            Measurement in the plant kind's layout (e.g. quadrotor ``y``, 13 entries).
        reference : array_like
            Reference in the plant kind's layout.
        outside_bounds : {"warn", "raise", "compute"}
            For a law undefined outside its error bounds (:attr:`stop_on_violation`, the BLF
            laws), when the error is on or beyond them (where the engine ends such a flight):
            ``"warn"`` (default; the n-DoF :class:`~blfquad.controllers.blf.BLFController`
            raises) returns the command the compiled law computes there and issues one
            :class:`OutsideBoundsWarning` naming the component; ``"raise"`` refuses with a
            ``ValueError`` naming it; ``"compute"`` returns the command silently (an adapter
            that books the violation itself, as :mod:`blfquad.adapters.rotorpy` does).

        Raises
        ------
        ValueError
            Before any compiled code runs, naming the argument and the expected layout: an
            input that is not an array of real numbers (a boolean, complex or object array),
            of the wrong length or dimension, a NaN or infinite entry (a controller never
            returns a command computed from an invalid measurement), a non-finite ``t`` or a
            quadrotor quaternion of (near) zero norm.  After the law: an error outside the
            bounds of a BLF law (``outside_bounds="raise"``), or a command that is not finite
            (an input so large that the law overflows).  Integer and float32 inputs are cast to
            float64.
        """
        if outside_bounds not in ("warn", "raise", "compute"):
            raise ValueError(f"outside_bounds must be 'warn', 'raise' or 'compute', got "
                             f"{outside_bounds!r}")
        try:
            tf = float(t)
        except (TypeError, ValueError):
            raise ValueError(f"{type(self).__name__}.update: t must be a number of seconds, "
                             f"got {t!r}") from None
        if not np.isfinite(tf):
            raise ValueError(f"{type(self).__name__}.update: t must be finite, got {t!r}")
        ny, nr, ylay, rlay = self.input_lengths()
        y = self._checked("measurement", measurement, ny, ylay)
        r = self._checked("reference", reference, nr, rlay)
        if self.plant_kind == "quadrotor":
            from .. import layout as L

            if float(np.linalg.norm(y[L.QX_QUAT])) < 1e-9:
                raise ValueError(f"{type(self).__name__}.update: measurement[6:10] (the "
                                 f"attitude quaternion w, x, y, z) has zero norm")
        if self._mem is None:
            self._mem = self.initial_memory()
            self._cp = self.params()
        u = np.empty(self.n_command)
        e = np.empty(self.n_error)
        try:
            self.step_fn(tf, y, r, self._cp, self._mem, u, e)
        except ZeroDivisionError:  # compiled division by an overflowed (inf/inf) quantity
            u[:] = np.nan
        cmd = Command(self.command_level, u, e)
        finite = bool(np.all(np.isfinite(u)))
        big = int(np.argmax(np.abs(y))) if y.size else 0
        where = (f"at this measurement (its largest entry measurement[{big}] = {y[big]:.3g}) "
                 f"or reference")
        if np.all(np.isfinite(self.error_bounds()[1])):
            # a bounded law (BLF, saturation-aware, safety filter, MPC): beyond its bounds
            # (a BLF law's, stop_on_violation), or where one of its barriers or constraints is
            # undefined (the saturation-aware laws answer NaN there, which ends a flight), its
            # own answer is returned as computed, with a warning (or refused, or silently:
            # outside_bounds)
            outside = self.stop_on_violation and self._outside(tf, e, outside_bounds)
            if not outside and not finite and outside_bounds != "compute":
                msg = (f"{type(self).__name__}.update: the command is not finite {where}: the "
                       f"law is undefined there (a barrier beyond its bound) or overflows")
                if outside_bounds == "raise":
                    raise ValueError(msg)
                warnings.warn(msg, OutsideBoundsWarning, stacklevel=2)
        elif not finite:  # a law defined everywhere: the input made it overflow
            raise ValueError(f"{type(self).__name__}.update: the command is not finite {where} "
                             f"(the law overflows or has no solution there)")
        return cmd

    def _outside(self, t: float, e: np.ndarray, mode: str) -> bool:
        """Whether ``e`` is on or beyond the bounds at ``t``; then a ``ValueError`` (``mode``
        ``"raise"``) or an :class:`OutsideBoundsWarning` (``"warn"``) naming the component."""
        lo, hi = self.error_bounds_at([t]) if self.time_varying_bounds else self.error_bounds()
        lo, hi = np.ravel(lo), np.ravel(hi)
        with np.errstate(invalid="ignore"):
            bad = np.flatnonzero(~((e > lo) & (e < hi)))
        if bad.size == 0:
            return False
        if mode != "compute":
            i = int(bad[0])
            names = getattr(self, "error_names", ())
            what = names[i] if i < len(names) else f"e[{i}]"
            msg = (f"{type(self).__name__}.update: error {what} = {e[i]:.6g} is outside its "
                   f"bounds ({lo[i]:g}, {hi[i]:g}), where the BLF law is undefined")
            if mode == "raise":
                raise ValueError(msg)
            warnings.warn(msg + " (the command is what the compiled law computes there; a "
                          "flight ends here)", OutsideBoundsWarning, stacklevel=3)
        return True


class PythonLevelController(Controller):
    """Base of controllers whose step is Python code, flown through the engine's hook.

    Subclasses implement :meth:`python_session`.  The engine (and :meth:`update`) call the
    session's ``step(t, y, r, u, e)`` through the compiled trampoline
    :func:`blfquad.sim.engine.python_ctrl_step`; ``params()`` is the slot it reads.
    """

    python_level = True

    def __init__(self) -> None:
        super().__init__()
        self._door: int | None = None

    @abstractmethod
    def python_session(self) -> Callable:
        """A fresh ``step(t, y, r, u, e)`` for one run (its own solver state and memory)."""

    @property
    def step_fn(self):
        return E.python_ctrl_step

    def params(self) -> np.ndarray:
        """``[slot]`` of the Python door's session (-1 before :meth:`update`); a simulation
        registers each run's own session and passes its slot instead."""
        return np.array([float(-1 if self._door is None else self._door)])

    def reset(self) -> None:
        if self._door is not None:
            E.release_python_step(self._door)
            self._door = None
        super().reset()

    def update(self, t: float, measurement, reference, *,
               outside_bounds: str = "warn") -> Command:
        if self._mem is None:
            self.reset()
            self._door = E.register_python_step(self.python_session())
        cmd = super().update(t, measurement, reference, outside_bounds=outside_bounds)
        err = E.PYTHON_ERRORS.pop(self._door, None) if self._door is not None else None
        if err is not None:
            raise err
        return cmd


def step_times_us(controller: Controller, t, y, r) -> np.ndarray:
    """Wall time of each control step of ``controller`` on a sequence of inputs, µs.

    One timing rule for every kind of controller, so that their costs can be compared: a
    compiled controller's step function is called through its Numba dispatcher with fresh
    memory (≈0.3–1 µs of each number is the call from Python itself; inside the engine the step
    costs less), a Python-level one's fresh session ``step`` directly (inside the engine its
    object-mode trampoline adds a few µs).  The steps run in sequence, so memories, warm starts
    and disturbance estimates evolve as they do in flight when the inputs are consecutive
    control steps.  The first step is called once before timing (compilation, cache load, first
    solve) and the memory or session made fresh again.

    Parameters
    ----------
    controller : Controller
    t : array_like, shape (N,)
        Times, s.
    y : array_like, shape (N, n_y)
        Measurements in the plant kind's layout (quadrotor: ``(p, v, quat wxyz, omega)``).
    r : array_like, shape (N, n_r)
        References in the plant kind's layout.

    Returns
    -------
    ndarray, shape (M,)
        µs per step (``time.perf_counter_ns``), in input order; ``M = N`` unless a
        Python-level step stopped (:class:`~blfquad.sim.engine.ControllerStop`, e.g. an
        infeasible CBF-QP), which is the last step timed.
    """
    import time

    t = np.ascontiguousarray(t, dtype=np.float64)
    y = np.ascontiguousarray(y, dtype=np.float64)
    r = np.ascontiguousarray(r, dtype=np.float64)
    n = t.shape[0]
    if y.ndim != 2 or r.ndim != 2 or y.shape[0] != n or r.shape[0] != n:
        raise ValueError(f"step_times_us: t, y and r must hold the same number of steps (t "
                         f"{t.shape}, y {y.shape}, r {r.shape})")
    ns = np.empty(n)
    if n == 0:
        return ns
    u = np.zeros(controller.n_command)
    e = np.zeros(controller.n_error)
    if isinstance(controller, PythonLevelController):
        try:
            controller.python_session()(t[0], y[0], r[0], u, e)  # first solve, imports
        except E.ControllerStop:
            pass
        step = controller.python_session()
        for i in range(n):
            t0 = time.perf_counter_ns()
            try:
                step(t[i], y[i], r[i], u, e)
            except E.ControllerStop:  # the law refuses this state (as it ended its flight)
                ns[i] = time.perf_counter_ns() - t0
                return ns[:i + 1] / 1e3
            ns[i] = time.perf_counter_ns() - t0
    else:
        fn, cp = controller.step_fn, controller.params()
        fn(t[0], y[0], r[0], cp, controller.initial_memory(), u, e)  # compile / load
        mem = controller.initial_memory()
        for i in range(n):
            t0 = time.perf_counter_ns()
            fn(t[i], y[i], r[i], cp, mem, u, e)
            ns[i] = time.perf_counter_ns() - t0
    return ns / 1e3
