"""Python entry points of the simulator: :func:`simulate` (one run) and :func:`simulate_batch`."""

from __future__ import annotations

import math
import numbers
import os
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, fields, replace
from typing import Any, NamedTuple

import numpy as np

from .. import layout as L
from ..config import check_flight_size
from . import engine as E
from .engage import engage_of, engage_step
from .result import (
    BatchResult,
    EventRecord,
    HeldReference,
    Outcome,
    OutcomeKind,
    Saturation,
    SimResult,
)

#: What an :class:`Event` does, for code that selects events (``"custom"``: anything else).
EVENT_KINDS = ("pick", "drop", "gust", "push", "fault", "custom")


@dataclass(frozen=True)
class Event:
    """A change of the plant's configuration at an exact time.

    Parameters
    ----------
    time : float
        s.  Events at or before the start time apply from the start.
    apply : callable
        ``config -> config``: builds the new (immutable) plant configuration from the one in
        force just before, e.g. ``lambda c: c.with_payload(box)``.
    label : str
        For tables, figures and logs (free text: select events by ``kind`` and ``payload``).
    kind : str, default "custom"
        One of :data:`EVENT_KINDS`: ``"pick"`` / ``"drop"`` (a payload attached / released),
        ``"gust"`` (wind change), ``"push"`` (external force or torque), ``"fault"``
        (actuator or sensor fault), ``"custom"``.
    payload : str, optional
        Name of the payload a pick or drop concerns.

    Examples
    --------
    >>> ev = Event(37.0, lambda c: c.without_payload("box"), "drop box", kind="drop",
    ...            payload="box")
    """

    time: float
    apply: Callable[[Any], Any]
    label: str = "event"
    kind: str = "custom"
    payload: str | None = None

    def __post_init__(self):
        if self.kind not in EVENT_KINDS:
            raise ValueError(f"Event.kind must be one of {EVENT_KINDS}, got {self.kind!r} "
                             f"(event {self.label!r})")
        if self.payload is not None and not isinstance(self.payload, str):
            raise ValueError(f"Event.payload must be a payload name (str) or None, got "
                             f"{self.payload!r} (event {self.label!r})")


@dataclass(frozen=True)
class Limits:
    """The physical envelope of a quadrotor flight: a state beyond it ends the run as crashed.

    Checked after every physics step.  Beyond these numbers the closed loop has already failed
    (a multirotor's airframe, motors and estimator do not survive them), so what the
    simulator would compute further is no flight.  Pass ``simulate(..., limits=Limits(...))``
    to change them; ``math.inf`` switches one off (:meth:`unlimited`: all).

    Parameters
    ----------
    speed : float, default 50.0
        Largest speed ``|v|`` of the body origin O, m/s (world frame).
    body_rate : float, default 35.0
        Largest body angular rate ``|ω|``, rad/s (35 rad/s ≈ 2005 °/s, beyond the ±2000 °/s
        full scale of common flight-controller gyroscopes).
    """

    speed: float = 50.0
    body_rate: float = 35.0

    def __post_init__(self):
        for name in ("speed", "body_rate"):
            v = getattr(self, name)
            try:
                ok = float(v) > 0.0  # NaN is not
            except (TypeError, ValueError):
                ok = False
            if not ok:
                raise ValueError(f"Limits.{name} must be a number > 0 (inf: unchecked), got {v!r}")
            object.__setattr__(self, name, float(v))

    @classmethod
    def unlimited(cls) -> Limits:
        """No envelope check at all."""
        return cls(math.inf, math.inf)

    @classmethod
    def of(cls, limits) -> Limits:
        """``None`` (the defaults), a ``Limits`` or a mapping of its fields."""
        if limits is None:
            return cls()
        if isinstance(limits, cls):
            return limits
        if isinstance(limits, Mapping):
            unknown = set(limits) - {"speed", "body_rate"}
            if unknown:
                raise TypeError(f"unknown limits {sorted(unknown)}: known are speed, body_rate")
            return cls(**limits)
        raise TypeError(f"limits must be a Limits, a mapping or None, got {type(limits).__name__}")

    def rows(self) -> list[tuple[str, slice, float]]:
        """``(name, state slice, maximum)`` of each checked quantity (quadrotor layout)."""
        out = [("speed", L.QX_VEL, self.speed), ("body rate", L.QX_OMEGA, self.body_rate)]
        return [r for r in out if math.isfinite(r[2])]


#: Hz, the default recording rate of :func:`simulate` (``record_rate="full"``: every physics step).
DEFAULT_RECORD_RATE = 100


def default_record_rate(physics_rate: int) -> int:
    """The largest divisor of ``physics_rate`` (Hz) not above :data:`DEFAULT_RECORD_RATE`."""
    return max(d for d in range(1, min(physics_rate, DEFAULT_RECORD_RATE) + 1)
               if physics_rate % d == 0)


def _real(name: str, value, optional: bool = False) -> None:
    """``TypeError`` naming ``name`` unless ``value`` is a real number (not a bool or a string;
    ``None`` too when ``optional``)."""
    if optional and value is None:
        return
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer,
                                                                     np.floating)):
        raise TypeError(f"{name} must be a number, got {value!r} ({type(value).__name__})")


def _divisor(physics_rate: int, rate: int | None, what: str) -> int:
    if rate is None:
        return 1
    if int(rate) != rate or rate <= 0:
        raise ValueError(f"{what} must be a positive integer number of Hz, got {rate}")
    if physics_rate % int(rate):
        raise ValueError(
            f"{what} {rate} Hz does not divide the physics rate {physics_rate} Hz "
            f"({physics_rate} / {rate} = {physics_rate / rate:g} is not an integer)"
        )
    return physics_rate // int(rate)


def _check_match(plant, controller, reference, actuator) -> None:
    if controller.plant_kind != plant.kind:
        raise ValueError(
            f"controller {controller.name!r} is for {controller.plant_kind} plants, "
            f"not the {plant.kind} plant {plant.name!r}"
        )
    if reference.plant_kind != plant.kind:
        raise ValueError(f"reference is for {reference.plant_kind} plants, not {plant.kind}")
    if controller.command_level != actuator.command_level:
        raise ValueError(
            f"controller {controller.name!r} commands {controller.command_level!r} but the "
            f"actuator takes {actuator.command_level!r}"
        )


#: where the controller's record (its parameters and memory) sits in a run's engine arguments
_CONTROL = E.RECORDS.index(E.ControlArgs)


def _seed_of(seed) -> int | None:
    if isinstance(seed, np.random.Generator):
        raise TypeError("pass an integer seed (it is recorded with the result), not a Generator")
    if seed is not None and (int(seed) != seed or seed < 0):
        raise ValueError(f"seed must be a non-negative integer, got {seed}")
    return None if seed is None else int(seed)


@dataclass(frozen=True, eq=False)
class RunSpec:
    """What one run flies: the inputs of :func:`simulate`, checked once, when it is made.

    The fields are :func:`simulate`'s parameters (see there for their meaning and units), as
    given, except that ``physics_rate`` and ``seed`` become ``int``, ``x0`` a read-only float
    array, ``events`` a tuple in time order and ``engage`` an
    :class:`~blfquad.sim.engage.Engage` (or None).  A bad value raises ``ValueError`` (or
    ``TypeError``) naming the field and the value; the bounds are checked by :func:`prepare`,
    which evaluates them.  :func:`simulate_many` and :func:`simulate_batch` take a list of
    these (or of dicts of :func:`simulate`'s keywords, :meth:`of`).

    The derived fields below are computed from the others (``dataclasses.replace`` computes them
    anew).

    Attributes
    ----------
    n_steps : int
        Physics steps of the run (``duration * physics_rate``).
    ctrl_every : int
        Physics steps per control step.
    sens_every : int
        Physics steps per sensor sample.
    rec_every : int
        Physics steps per recorded row.
    flown_sensor : Sensor
        ``sensor``, or the plant's default when it is None.
    flown_actuator : object
        ``actuator``, or the plant's default when it is None.
    """

    plant: Any
    controller: Any
    reference: Any
    x0: np.ndarray
    duration: float
    physics_rate: int = 1000
    control_rate: int | None = None
    sensor: Any = None
    actuator: Any = None
    events: Sequence[Event] = ()
    record_rate: int | str | None = None
    bounds: Any = None
    world: Any = None
    stop_on_collision: bool = False
    limits: Any = None
    engage: Any = None
    seed: int | None = None
    t0: float = 0.0
    # derived (not arguments): the clock in physics steps, the sensor and actuator flown
    n_steps: int = field(init=False, repr=False)
    ctrl_every: int = field(init=False, repr=False)
    sens_every: int = field(init=False, repr=False)
    rec_every: int = field(init=False, repr=False)
    flown_sensor: Any = field(init=False, repr=False)
    flown_actuator: Any = field(init=False, repr=False)

    def __post_init__(self):
        put = object.__setattr__  # frozen: the normalised values are set once, here
        for name in ("duration", "physics_rate", "control_rate"):
            _real(name, getattr(self, name), optional=name == "control_rate")
        physics_rate = self.physics_rate
        if int(physics_rate) != physics_rate or physics_rate <= 0:
            raise ValueError(f"physics_rate must be a positive integer number of Hz, got "
                             f"{physics_rate}")
        physics_rate = int(physics_rate)
        plant, control_rate = self.plant, self.control_rate
        sensor = self.sensor if self.sensor is not None else plant.default_sensor()
        actuator = self.actuator if self.actuator is not None else plant.default_actuator()
        _check_match(plant, self.controller, self.reference, actuator)
        ctrl_every = _divisor(physics_rate, control_rate, "control_rate")
        # a sensor without its own rate is read when the controller runs: no sample goes unused
        sens_every = _divisor(physics_rate, sensor.rate if sensor.rate is not None
                              else control_rate, "sensor rate")
        record_rate = self.record_rate
        if record_rate is None:  # decimated by default: what a figure needs, not every step
            record_rate = default_record_rate(physics_rate)
        elif isinstance(record_rate, str):
            if record_rate != "full":
                raise ValueError(f"record_rate must be a positive integer number of Hz or "
                                 f"'full', got {record_rate!r}")
            record_rate = physics_rate
        rec_every = _divisor(physics_rate, record_rate, "record_rate")
        duration = self.duration
        if not np.isfinite(duration) or duration <= 0:
            raise ValueError(f"duration must be > 0 s, got {duration}")
        # the one size check of a flight (as a mission file's): before any array is made
        check_flight_size(float(duration), physics_rate, physics_rate // rec_every)
        n_steps = int(round(duration * physics_rate))
        if abs(n_steps - duration * physics_rate) > 1e-6 * max(1.0, n_steps):
            raise ValueError(f"duration {duration} s is not a whole number of physics steps at "
                             f"{physics_rate} Hz")
        x0 = np.array(self.x0, dtype=float)
        if x0.shape != (plant.nx,):
            raise ValueError(f"x0 must have shape ({plant.nx},) for plant {plant.name!r}, got "
                             f"{x0.shape}")
        if not np.all(np.isfinite(x0)):
            raise ValueError(f"x0 must be finite, got {x0}")
        if plant.kind == "quadrotor" and float(np.linalg.norm(x0[L.QX_QUAT])) < 1e-9:
            raise ValueError("x0[6:10] (the attitude quaternion w, x, y, z) has zero norm: "
                             "give a unit quaternion, e.g. (1, 0, 0, 0) for level")
        x0.flags.writeable = False  # prepare() hands the engine a copy
        events = tuple(sorted(self.events, key=lambda ev: ev.time))
        for ev in events:
            if not np.isfinite(ev.time):
                raise ValueError(f"event {ev.label!r} has a non-finite time {ev.time}")
        quadrotor = plant.kind == "quadrotor"
        if self.limits is not None and not quadrotor:
            raise ValueError(f"limits apply to quadrotor plants, not the {plant.kind} plant "
                             f"{plant.name!r}")
        if quadrotor:
            Limits.of(self.limits)  # its own checks, naming the field
        engage = engage_of(self.engage)
        if engage is not None and not quadrotor:
            raise ValueError(f"engage applies to quadrotor plants, not the {plant.kind} plant "
                             f"{plant.name!r}")
        for name, value in (("physics_rate", physics_rate), ("x0", x0), ("events", events),
                            ("engage", engage), ("seed", _seed_of(self.seed)),
                            ("n_steps", n_steps), ("ctrl_every", ctrl_every),
                            ("sens_every", sens_every), ("rec_every", rec_every),
                            ("flown_sensor", sensor), ("flown_actuator", actuator)):
            put(self, name, value)

    @classmethod
    def of(cls, run) -> RunSpec:
        """``run`` itself, or the spec of a mapping of :func:`simulate`'s keywords."""
        if isinstance(run, cls):
            return run
        if isinstance(run, Mapping):
            unknown = set(run) - _SPEC_FIELDS
            if unknown:
                raise TypeError(f"unknown simulate() options: {sorted(unknown)}")
            return cls(**run)
        raise TypeError(f"a run is a RunSpec or a mapping of simulate() keywords, got "
                        f"{type(run).__name__}")

    @property
    def rates(self) -> dict[str, int]:
        """Hz of the physics, the controller, the sensor and the recording (a new dict)."""
        p = self.physics_rate
        return dict(physics=p, control=p // self.ctrl_every, sensor=p // self.sens_every,
                    record=p // self.rec_every)


#: the keywords of :func:`simulate` (the fields a :class:`RunSpec` is made from)
_SPEC_FIELDS = frozenset(f.name for f in fields(RunSpec) if f.init)


class NoiseRest(NamedTuple):
    """What is left to draw of a run's noise when :func:`prepare` drew only its first part."""

    sensor: Any
    rng: np.random.Generator
    n: int  # samples still to draw


class PythonStep:
    """A Python-level controller's step registered in the engine's hook for one run.

    The one mutable part of a :class:`Run`: :meth:`release` forgets the registration once the
    run is flown (a second call does nothing) and hands back the exception the step raised.
    """

    __slots__ = ("slot",)

    def __init__(self, slot: int):
        self.slot: int | None = slot

    def release(self) -> BaseException | None:
        if self.slot is None:
            return None
        err = E.release_python_step(self.slot)
        self.slot = None
        return err


@dataclass(frozen=True, eq=False)
class Run:
    """One run packed for the engine: what :func:`prepare` computes from a :class:`RunSpec`.

    The six engine records (:data:`~blfquad.sim.engine.RECORDS`, in :attr:`args`' order) and
    what the Python side needs to read the run's outcome.  The record is frozen; the arrays in
    it are not: the engine writes into ``buffers`` and the controller's ``control.memory``,
    and a caller that steps the engine itself (:class:`blfquad.envs.MissionEnv`) writes its
    state and command into ``plant.x0`` and ``control.params``.  A batch that stacks runs
    makes new ``Run`` objects (``dataclasses.replace``) holding views of its arrays.

    Attributes
    ----------
    spec : RunSpec
    timing, plant, sensor, control, world, buffers : engine records
        :class:`~blfquad.sim.engine.Timing`, ``PlantArgs``, ``SensorArgs``, ``ControlArgs``,
        ``WorldArgs`` and ``Buffers``.
    bounds_fn : callable or None
        ``t -> (lower, upper)`` of time-varying bounds (None: static, ``control.lower/upper``).
    events : tuple of EventRecord
        The events in time order, as the result records them.
    obstacle_names : tuple of str
        The world's obstacles, in the order of ``buffers.clearance``.
    limit_rows : tuple
        ``(name, state slice, maximum)`` of each envelope row (``world.limit_slices``).
    python_step : PythonStep or None
        The registered step of a Python-level controller (released by the run's result).
    noise_rest : NoiseRest or None
        Set when only the first part of the noise was drawn (``SensorArgs.noise_ends_run``).
    """

    spec: RunSpec
    timing: Any
    plant: Any
    sensor: Any
    control: Any
    world: Any
    buffers: Any
    bounds_fn: Callable | None
    events: tuple[EventRecord, ...]
    obstacle_names: tuple[str, ...]
    limit_rows: tuple[tuple[str, slice, float], ...]
    python_step: PythonStep | None
    noise_rest: NoiseRest | None

    @property
    def args(self) -> tuple:
        """The engine's arguments: the six records in :data:`~blfquad.sim.engine.RECORDS` order."""
        return (self.timing, self.plant, self.sensor, self.control, self.world, self.buffers)

    @property
    def dt(self) -> float:
        return self.timing.dt

    @property
    def ne(self) -> int:
        return self.control.n_error


#: Sensor samples :func:`simulate` draws before the first flight of a run whose sensor's noise
#: can be drawn in parts (``draw_noise.prefix_consistent``).  Many runs of a campaign end within
#: the first second (a bound left, a crash) yet drawing a 64 s mission's noise up front costs
#: about 6 ms (32 001 samples of 12 channels), more than such a run's flight; a run that outlives
#: this first part is flown again from the start with the whole noise (same results: the rows
#: are those of one draw), which costs it the flight of these samples again (about 0.3 ms at
#: 1 kHz physics and a 500 Hz sensor) and one more set-up (about 0.5 ms).
FIRST_NOISE_SAMPLES = 256

_REC_FIELDS = ("t", "x", "r", "u", "e")


def prepare(spec: RunSpec, *, rec_rows: Mapping[str, np.ndarray] | None = None,
            noise: np.ndarray | None = None, first_noise: int | None = None,
            plant_params: np.ndarray | None = None) -> Run:
    """Pack the engine's records of one run (see :func:`simulate`).

    Parameters
    ----------
    spec : RunSpec
    rec_rows : mapping, optional
        The recording arrays ``t, x, r, u, e`` to write into (a batch's own (N, ...) slices of
        its (B, N, ...) arrays); default new ones (``r`` with no rows: the reference is not
        recorded, the result evaluates it on demand, ``HeldReference``).
    noise : (S, n_noise) array, optional
        The run's noise already drawn; default drawn from ``spec.seed``'s generator.
    first_noise : int, optional
        Draw at most this many samples when the sensor's draw can be continued later
        (``draw_noise.prefix_consistent``) and the controller is compiled: the engine then
        stops with ``NOISE_EXHAUSTED`` at the first sample past them, and ``Run.noise_rest``
        says what is left to draw (:func:`_full_noise`).
    plant_params : (P,) array, optional
        The plant's parameter vector already made for this run (its turbulence table drawn: a
        run flown again keeps it, even without a seed); default made here.

    Returns
    -------
    Run
    """
    own, shared, helpers = _role_functions(spec)
    # a fresh installation: the engine compiles beside the roles (and, with a slow law, some of
    # them and of its helpers too)
    E.compile_in_background(roles=shared, helpers=helpers)
    E.compile_roles(own, shared, helpers)
    plant, controller, reference = spec.plant, spec.controller, spec.reference
    sensor, actuator, world, t0 = spec.flown_sensor, spec.flown_actuator, spec.world, spec.t0
    n_steps, ctrl_every, physics_rate = spec.n_steps, spec.ctrl_every, spec.physics_rate
    # Events: fold the configuration changes in time order into parameter vectors.
    events = spec.events
    cfg = plant.config
    vectors = []
    for ev in events:
        new = ev.apply(cfg)
        if not isinstance(new, type(cfg)):  # e.g. an action that forgot to return the config
            raise TypeError(f"event {ev.label!r} at t = {ev.time:g} s: its apply(config) "
                            f"returned {type(new).__name__}, not the new "
                            f"{type(cfg).__name__}")
        cfg = new
        vectors.append(plant.pack(cfg))
    pp0 = plant.params()
    n_fixed = pp0.shape[0]
    event_times = np.array([float(ev.time) for ev in events], float)
    event_params = np.array(vectors, float).reshape(len(vectors), n_fixed)
    # A plant with turbulence (``plant.turbulence``, models.turbulence.Dryden) carries this run's
    # table as a tail of its parameters, drawn from the run's seed on its own stream; events
    # replace the fixed part only (the engine copies an event row's length), keeping the tail.
    turbulence = getattr(plant, "turbulence", None)
    if plant_params is not None:
        pp0 = plant_params
    elif turbulence is not None:
        pp0 = turbulence.attach(pp0, spec.seed, t0, n_steps / physics_rate)
    if turbulence is not None and pp0.shape[0] > n_fixed:
        event_params = turbulence.carry(event_params, pp0)

    ne = controller.n_error
    # time-varying bounds: a callable t -> (lo, hi) of shape (len(t), ne), evaluated at every
    # control step into the engine's table (the static path builds no table)
    bounds = spec.bounds
    bounds_fn = None
    if bounds is None and getattr(controller, "time_varying_bounds", False):
        bounds_fn = controller.error_bounds_at
    elif callable(bounds):
        bounds_fn = bounds
    if bounds_fn is not None:
        t_ctrl = t0 + np.arange(n_steps // ctrl_every + 1) * ctrl_every * (1.0 / physics_rate)
        lo_steps, hi_steps = _bound_table(bounds_fn, t_ctrl, ne)
        lo, hi = lo_steps[0].copy(), hi_steps[0].copy()
    else:
        lo_steps = hi_steps = np.zeros((0, 0))
        if bounds is None:
            lo, hi = controller.error_bounds()
        else:
            lo, hi = (np.broadcast_to(np.asarray(b, float), (ne,)).copy() for b in bounds)
        lo = np.asarray(lo, float)
        hi = np.asarray(hi, float)
        if not (np.all(lo < 0) and np.all(hi > 0)):  # NaN fails both: no silent "inside"
            raise ValueError(f"bounds must satisfy lower < 0 < upper (±inf: unmonitored), got "
                             f"lower={lo}, upper={hi}")

    if world is None:
        world_fn, wp, obstacle_names = E.no_world, np.zeros(1), ()
    else:
        world_fn, wp = world.fn, world.params(plant)
        obstacle_names = tuple(world.obstacle_names())
    n_obst = len(obstacle_names)
    limit_rows = tuple(Limits.of(spec.limits).rows()) if plant.kind == "quadrotor" else ()
    engage_params = spec.engage.pack() if spec.engage is not None else np.zeros(0)
    limit_slices = np.array([(sl.start, sl.stop) for _, sl, _ in limit_rows],
                            np.int64).reshape(len(limit_rows), 2)

    n_sense = n_steps // spec.sens_every + 1
    noise, noise_rest = _draw_noise(sensor, controller, spec.seed, n_sense, first_noise, noise)
    noise = np.ascontiguousarray(noise, float)
    n_rec = n_steps // spec.rec_every + 1
    nx, nr, nu = plant.nx, reference.size, controller.n_command
    # The recording is stored once: the engine writes rows 0..n-1 and :func:`_finish` hands
    # those rows to the result without copying (rows past n are never read).
    if rec_rows is None:
        rec_rows = dict(t=np.empty(n_rec), x=np.empty((n_rec, nx)), r=np.empty((0, nr)),
                        u=np.empty((n_rec, nu)), e=np.empty((n_rec, ne)))
    bufs = E.Buffers(
        **rec_rows,
        viol_steps=np.zeros(ne, np.int64), peak_ratio=np.zeros(ne), sat=np.zeros(L.SAT_N),
        clearance=np.full(n_obst, np.inf), event_states=np.full((len(events), nx), np.nan),
        x_end=np.full(nx, np.nan), x_contact=np.full(nx, np.nan),
        info=np.zeros(E.INFO_N, np.int64),
    )
    f64 = lambda a: np.ascontiguousarray(a, dtype=float)  # noqa: E731
    # a Python-level controller (``python_session()``: a fresh ``step(t, y, r, u, e)`` per run)
    # flies through the engine's hook: the compiled trampoline calls its registered step
    python_step = None
    session = getattr(controller, "python_session", None)
    if callable(session):
        slot = E.register_python_step(session())
        python_step = PythonStep(slot)
        ctrl_fn, ctrl_params, ctrl_mem = E.python_ctrl_step, np.array([float(slot)]), np.zeros(1)
    else:
        ctrl_fn = controller.step_fn
        ctrl_params, ctrl_mem = controller.params(), controller.initial_memory()
    return Run(
        spec=spec,
        timing=E.Timing(t0=float(t0), dt=1.0 / physics_rate, n_steps=n_steps,
                        ctrl_every=ctrl_every, sens_every=spec.sens_every,
                        rec_every=spec.rec_every),
        plant=E.PlantArgs(x0=np.array(spec.x0), deriv=E.role_address(plant.deriv, "deriv"),
                          post_step=E.role_address(plant.post_step, "post_step"),
                          params=f64(pp0), event_times=f64(event_times),
                          event_params=f64(event_params),
                          actuate=E.role_address(actuator.fn, "actuate"),
                          actuator_params=f64(actuator.params()), n_input=actuator.n_input),
        sensor=E.SensorArgs(sense=E.role_address(sensor.fn, "sense"), params=f64(sensor.params()),
                            ny=sensor.ny, noise=noise, noise_ends_run=noise_rest is not None),
        control=E.ControlArgs(ref=E.role_address(reference.fn, "ref"),
                              ref_params=f64(reference.params()),
                              step=E.role_address(ctrl_fn, "ctrl"),
                              params=f64(ctrl_params), memory=f64(ctrl_mem),
                              n_command=nu, n_error=ne, lower=lo, upper=hi,
                              stop_on_violation=bool(controller.stop_on_violation),
                              lower_steps=lo_steps, upper_steps=hi_steps,
                              engage=engage_params,
                              engage_step=E.role_address(
                                  engage_step if spec.engage is not None else E.no_engage,
                                  "engage")),
        world=E.WorldArgs(check=E.role_address(world_fn, "world"), params=f64(wp),
                          stop_on_collision=bool(spec.stop_on_collision),
                          limit_slices=limit_slices,
                          limit_max=f64([m for _, _, m in limit_rows]),
                          contact=E.role_address(E.contact_hook(world_fn), "contact")),
        buffers=bufs,
        bounds_fn=bounds_fn,
        events=tuple(EventRecord(ev.time, ev.label, ev.kind, ev.payload) for ev in events),
        obstacle_names=obstacle_names,
        limit_rows=limit_rows,
        python_step=python_step,
        noise_rest=noise_rest,
    )


def _bound_table(fn, t: np.ndarray, ne: int) -> tuple[np.ndarray, np.ndarray]:
    """``fn(t)`` checked: two C-contiguous (len(t), ne) arrays with lower < 0 < upper."""
    lo, hi = (np.ascontiguousarray(np.asarray(b, float)) for b in fn(t))
    want = (t.shape[0], ne)
    if lo.shape != want or hi.shape != want:
        raise ValueError(f"time-varying bounds must have shape {want} (times, errors), got "
                         f"lower {lo.shape}, upper {hi.shape}")
    ok = (lo < 0) & (hi > 0)  # NaN fails both
    if not np.all(ok):
        j, i = np.argwhere(~ok)[0]
        raise ValueError(f"time-varying bounds must satisfy lower < 0 < upper, got lower = "
                         f"{float(lo[j, i])!r}, upper = {float(hi[j, i])!r} for error {i} at "
                         f"t = {t[j]:g} s")
    return lo, hi



def _bounds_at_step(run: Run, step: int) -> tuple[np.ndarray, np.ndarray]:
    """The bounds monitored at physics step ``step`` (its control step's row of a funnel)."""
    control = run.control
    lo_s, hi_s = control.lower_steps, control.upper_steps
    if lo_s.shape[0] == 0:
        return control.lower, control.upper
    row = min(step // run.timing.ctrl_every, lo_s.shape[0] - 1)
    return lo_s[row], hi_s[row]


def _where(run: Run, x) -> tuple[tuple[float, float, float] | None, float | None]:
    """Position (m) and speed (m/s) of a quadrotor state, or (None, None) for other plants."""
    if run.spec.plant.kind != "quadrotor" or not np.all(np.isfinite(x)):
        return None, None
    p = x[L.QX_POS]
    return (float(p[0]), float(p[1]), float(p[2])), float(np.linalg.norm(x[L.QX_VEL]))


def _at(position, speed) -> str:
    if position is None:
        return ""
    return f" at ({position[0]:.2f}, {position[1]:.2f}, {position[2]:.2f}) m, {speed:.3g} m/s"



def _crash(info, run: Run, t0: float, viol: str, first: int) -> Outcome:
    b = run.buffers
    step = int(info[E.INFO_STEP])
    t = t0 + step * run.dt
    cause, index = int(info[E.INFO_CRASH_CAUSE]), int(info[E.INFO_CRASH_INDEX])
    x = b.x_end
    pos, speed = _where(run, x)
    where = _at(pos, speed)
    if cause == E.CRASH_OBSTACLE:
        name = run.obstacle_names[index]
        what = (f"the vehicle hit {name} at t = {t:.3f} s{where}; the flight ends there (the "
                f"plant models no contact forces)")
    elif cause == E.CRASH_OUTSIDE:
        name = "bounds"
        lo, hi = run.spec.world.bounds
        box = ", ".join(f"{c} in [{lo[i]:g}, {hi[i]:g}]" for i, c in enumerate("xyz"))
        what = f"the vehicle left the world's bounds ({box} m) at t = {t:.3f} s{where}"
    else:
        name, sl, top = run.limit_rows[index]
        value = float(np.linalg.norm(x[sl]))
        if name == "body rate":
            what = (f"the body rate reached {value:.5g} rad/s ({np.degrees(value):.1f} °/s), "
                    f"beyond its limit {top:g} rad/s ({np.degrees(top):.1f} °/s), at t = "
                    f"{t:.3f} s{where}")
        else:
            what = (f"the {name} reached {value:.5g} m/s, beyond its limit {top:g} m/s, at "
                    f"t = {t:.3f} s{where}")
    extra = f"; earlier, {viol}" if viol and first <= step else ""
    return Outcome(OutcomeKind.CRASHED, what + extra, t, pos, speed, name)


def _outcome(info, run: Run) -> Outcome:
    t0 = run.spec.t0
    status = int(info[E.INFO_STATUS])
    step = int(info[E.INFO_STEP])
    t_end = t0 + step * run.dt
    names = (getattr(run.spec.controller, "error_names", None)
             or [f"e[{i}]" for i in range(run.ne)])
    first = int(info[E.INFO_FIRST_VIOLATION_STEP])
    idx = int(info[E.INFO_FIRST_VIOLATION_INDEX])
    viol = ""
    if first >= 0:
        lo_f, hi_f = _bounds_at_step(run, first)
        viol = (f"{names[idx]} left its bounds ({lo_f[idx]:g}, {hi_f[idx]:g}) "
                f"first at t = {t0 + first * run.dt:.3f} s")
    if status == E.COMPLETED:
        return Outcome(OutcomeKind.COMPLETED, f"flew to t = {t_end:.3f} s inside every bound")
    if status == E.BOUND_VIOLATED:
        return Outcome(OutcomeKind.BOUND_VIOLATED, viol, t0 + first * run.dt)
    if status == E.INFEASIBLE_START:
        e0 = run.buffers.e[0, idx]
        return Outcome(
            OutcomeKind.INFEASIBLE_START,
            f"initial {names[idx]} error {e0:.6g} is outside its bounds "
            f"({run.control.lower[idx]:g}, {run.control.upper[idx]:g}): the constrained problem "
            f"is infeasible from this start",
            t0,
        )
    if status == E.COLLIDED:
        hit = int(info[E.INFO_FIRST_COLLISION_STEP])
        clr = run.buffers.clearance
        names_o = run.obstacle_names
        j_o = int(info[E.INFO_FIRST_COLLISION_OBSTACLE])  # -1: a world without obstacles
        first_o = names_o[j_o] if 0 <= j_o < len(names_o) else "an obstacle"
        others = [names_o[j] for j in range(len(names_o))
                  if clr[j] <= 0.0 and names_o[j] != first_o]
        also = f" (later also {', '.join(others)})" if others else ""
        extra = (f"; earlier, {viol}" if viol and first < hit else
                 f"; then {viol}" if viol else "")
        pos, speed = _where(run, run.buffers.x_contact)
        return Outcome(OutcomeKind.COLLIDED,
                       f"the vehicle touched {first_o} at t = {t0 + hit * run.dt:.3f} s{also}"
                       f"{extra}", t0 + hit * run.dt, pos, speed, first_o)
    if status == E.CRASHED:
        return _crash(info, run, t0, viol, first)
    if status == E.DIVERGED:
        extra = f"; earlier, {viol}" if viol else ""
        return Outcome(OutcomeKind.DIVERGED,
                       f"the state became non-finite at t = {t_end:.3f} s{extra}", t_end)
    extra = f"; earlier, {viol}" if viol else ""
    return Outcome(OutcomeKind.COMMAND_NOT_FINITE,
                   f"the controller produced a non-finite command at t = {t_end:.3f} s{extra}",
                   t_end)


def _finish(run: Run, n_written: int, keep_views: bool = False) -> SimResult:
    b = run.buffers
    info = b.info
    outcome = _outcome(info, run)
    spec = run.spec
    t0 = spec.t0
    if run.python_step is not None:
        err = run.python_step.release()
        if isinstance(err, E.ControllerStop):
            t_stop = t0 + int(info[E.INFO_STEP]) * run.dt
            outcome = Outcome(OutcomeKind.COMMAND_NOT_FINITE,
                              f"controller {spec.controller.name!r} stopped the run at "
                              f"t = {t_stop:.3f} s: {err}", t_stop)
        elif err is not None:
            raise RuntimeError(f"controller {spec.controller.name!r} raised "
                               f"{type(err).__name__} in its Python step: {err}") from err
    if outcome.kind is OutcomeKind.INFEASIBLE_START:
        n_written = 0
    cdt = run.dt * run.timing.ctrl_every
    # the rows written, without a copy when the run flew to its end (a run that ended early
    # keeps a copy of what it wrote, so that it does not hold its whole unused buffer)
    if n_written == b.t.shape[0] or keep_views:
        rows = [a[:n_written] for a in (b.t, b.x, b.u, b.e)]
    else:
        rows = [a[:n_written].copy() for a in (b.t, b.x, b.u, b.e)]
    timing, control = run.timing, run.control
    held = HeldReference(spec.reference.fn, control.ref_params, timing.t0, timing.dt,
                         timing.ctrl_every, timing.rec_every, n_written, b.r.shape[1])
    bounds_t = None
    if run.bounds_fn is not None:
        lo_t, hi_t = run.bounds_fn(rows[0]) if n_written else (
            np.empty((0, run.ne)), np.empty((0, run.ne)))
        bounds_t = (np.asarray(lo_t, float), np.asarray(hi_t, float))
    return SimResult(
        t=rows[0], x=rows[1], held_reference=held, u=rows[2], e=rows[3], outcome=outcome,
        error_lower=control.lower, error_upper=control.upper, bounds_t=bounds_t,
        time_outside=b.viol_steps.astype(float) * cdt, peak_ratio=b.peak_ratio.copy(),
        saturation=Saturation.from_stats(b.sat), controller=spec.controller.name,
        plant=spec.plant.name, rates=spec.rates, seed=spec.seed,
        events=list(run.events), event_states=b.event_states.copy(),
        clearance=dict(zip(run.obstacle_names, b.clearance.tolist())),
        controller_memory=np.array(control.memory, copy=True),
        horizon=t0 + timing.n_steps * run.dt, stopped_at=(  # the engine's fact: it stopped early
            t0 + int(info[E.INFO_STEP]) * run.dt if int(info[E.INFO_STEP]) < timing.n_steps
            else None),
    )


def simulate(plant, controller, reference, x0, duration: float, *, physics_rate: int = 1000,
             control_rate: int | None = None, sensor=None, actuator=None,
             events: Sequence[Event] = (), record_rate: int | str | None = None, bounds=None,
             world=None, stop_on_collision: bool = False, limits=None,
             engage=None, seed: int | None = None, t0: float = 0.0) -> SimResult:
    """Fly one closed-loop run in the compiled engine.

    Parameters
    ----------
    plant : Plant
        The simulated system.
    controller : Controller
        A compiled controller (its ``step_fn``), or a *Python-level* one: an object with a
        ``python_session()`` method returning a fresh ``step(t, y, r, u, e)`` for the run
        (e.g. :class:`~blfquad.controllers.cbf.CBFController`, which calls a QP solver).  Both
        fly in the same compiled engine; a Python-level step is called from it through
        :func:`~blfquad.sim.engine.python_ctrl_step` at the control rate, which is slower (the
        object-mode call plus the Python code, GIL held) and leaves compiled controllers'
        runs untouched.  Such a step may raise :class:`~blfquad.sim.engine.ControllerStop` to
        end its run with a message (outcome ``command not finite``); any other exception it
        raises ends its run and is re-raised as ``RuntimeError`` after the run.
    reference : Reference
    x0 : array_like, shape (nx,)
        Initial plant state (layout of the plant kind).
    duration : float
        s; a whole number of physics steps.
    physics_rate : int, default 1000
        RK4 steps per second, Hz.
    control_rate : int, optional
        Hz, an integer divisor of ``physics_rate``; default every physics step.
    record_rate : int or "full", optional
        Hz, an integer divisor of ``physics_rate``; default the largest divisor not above
        :data:`DEFAULT_RECORD_RATE` (100 Hz: a 60 s flight is 6 000 rows), ``"full"`` every
        physics step.  Peak ratios, time outside the bounds and saturation are counted at
        every control step and clearances at every physics step, whatever the recording rate.
    sensor, actuator : optional
        Default: the plant's perfect sensor and its own actuator stage.  A sensor without a rate
        of its own is sampled at the control rate.
    events : sequence of Event
        Configuration changes at exact times (payload attach/detach, gusts).
    bounds : (lower, upper) or callable, optional
        Error bounds to monitor (default: the controller's own — for a controller with
        ``time_varying_bounds``, its ``error_bounds_at``).  A callable ``t -> (lower, upper)``
        (arrays of shape (len(t), ne)) gives time-varying bounds, evaluated at every control
        step.  Monitoring never changes the control law; a controller whose law is undefined
        outside its bounds still stops there.
    world : World, optional
        Obstacles checked against the vehicle's footprint at the start and after every physics
        step.  Sinking into the ground (a ``Ground`` with ``ends_flight``, the default) and
        leaving the world's ``bounds`` end the run as ``crashed``.
    stop_on_collision : bool, default False
        End the run at the first contact; by default a contact with any other obstacle (a
        pipe, ring or box brushed) is recorded (outcome ``collided``, per-obstacle clearance,
        ``Outcome.position``) and the flight goes on, since the plant models no contact forces.
    limits : Limits or mapping, optional
        The physical envelope of a quadrotor flight (default ``Limits()``: speed 50 m/s, body
        rate 35 rad/s); exceeding it ends the run as ``crashed``.  Quadrotor plants only.
    engage : Engage or mapping, optional
        How the controller takes over (:class:`~blfquad.sim.engage.Engage`: blend time and
        shape): the reference it flies starts at the state measured at the first control step
        and blends into ``reference``; the errors monitored and recorded are still those
        against ``reference`` (position; attitude errors are the law's own).  Default: none,
        the controller flies ``reference`` from the start.  Quadrotor plants only.
    seed : int, optional
        Seed of the run's random generator (sensor noise; a plant's turbulence draws from its
        own stream under it, ``models.turbulence.turbulence_rng``); recorded in the result.  A
        long run's noise may be drawn in two parts (:data:`FIRST_NOISE_SAMPLES`, then the rest if
        the run outlives them, flown again from the start): the same noise and the same result
        as one draw, without drawing a whole mission's noise for a run that ends in its first
        second.
    t0 : float
        Start time, s.

    Returns
    -------
    SimResult
        With ``outcome`` saying how the run ended (a crashed run is recorded up to its last
        recording time before the crash; ``outcome.position`` and ``outcome.speed`` say where
        and how fast it crashed).  Errors in the set-up (rates that do not
        divide, wrong shapes) raise ``ValueError`` before anything runs.
    """
    # one run of the many-run path: the same preparation, noise in two parts and re-flight
    (result,) = simulate_many([RunSpec(
        plant, controller, reference, x0, duration, physics_rate=physics_rate,
        control_rate=control_rate, sensor=sensor, actuator=actuator, events=events,
        record_rate=record_rate, bounds=bounds, world=world, stop_on_collision=stop_on_collision,
        limits=limits, engage=engage, seed=seed, t0=t0)], workers=1)
    return result


def _draw_noise(sensor, controller, seed: int | None, n_sense: int, first_noise: int | None,
                given=None) -> tuple[np.ndarray, NoiseRest | None]:
    """The noise of ``n_sense`` samples (``given``, if not None), or only its first
    ``first_noise`` when the sensor's draw can be continued and the controller is compiled (a
    Python-level one would run its session twice); returns ``(noise, rest)``."""
    if given is not None:
        return given, None
    rng = np.random.default_rng(seed)
    if (first_noise is None or n_sense <= first_noise
            or not getattr(type(sensor).draw_noise, "prefix_consistent", False)
            or callable(getattr(controller, "python_session", None))):
        return sensor.draw_noise(rng, n_sense), None
    noise = sensor.draw_noise(rng, int(first_noise))
    if noise.shape[0] == 0:  # noiseless: nothing more to draw
        return noise, None
    return noise, NoiseRest(sensor, rng, n_sense - int(first_noise))


def _full_noise(run: Run) -> np.ndarray:
    """The whole noise of a run prepared with ``first_noise``: its first part, then the rest
    drawn from the same generator (the rows one draw of all of them gives)."""
    assert run.noise_rest is not None, "a run whose noise was drawn whole"
    sensor, rng, n_rest = run.noise_rest
    return np.concatenate([run.sensor.noise, sensor.draw_noise(rng, n_rest)])


def _role_functions(spec: RunSpec) -> tuple[list, list, tuple]:
    """The compiled functions a run of ``spec`` passes to the engine, as ``(function, role)``:
    the law's step (``own``), and the rest (``shared``: the world's and its contact hook, the
    engage hook, the plant's, actuator's, sensor's and reference's), which a first flight may
    leave to the engine's compile in a second process
    (:func:`~blfquad.sim.engine.compile_roles`); and the law's ``step_helpers``."""
    controller = spec.controller
    ctrl_fn = (E.python_ctrl_step if callable(getattr(controller, "python_session", None))
               else controller.step_fn)
    plant = spec.plant
    world_fn = E.no_world if spec.world is None else spec.world.fn
    # the largest compiles first (each process takes the next one free): a world's check and
    # its contact hook (about 3 s and 0.4 s; the empty world's, a few ms), the engage blend
    # (about 1.2 s, or the empty hook) and the plant's derivative (about 0.9 s) lead
    shared = [(world_fn, "world"), (E.contact_hook(world_fn), "contact"),
              (engage_step if spec.engage is not None else E.no_engage, "engage"),
              (plant.deriv, "deriv"), (spec.flown_actuator.fn, "actuate"),
              (spec.flown_sensor.fn, "sense"), (plant.post_step, "post_step"),
              (spec.reference.fn, "ref")]
    return [(ctrl_fn, "ctrl")], shared, tuple(getattr(controller, "step_helpers", ()))


def compile_ahead(runs: Sequence[RunSpec | Mapping[str, Any]]) -> None:
    """Hand the compiled functions ``runs`` will fly (each law's step and helpers, every other
    role) to the engine's second process now, so that on a first run of an installation it
    compiles them while this process goes on with other work (a warm-up's other flights and
    reports); their runs later load what it has compiled, or wait for what it is compiling,
    and compile the rest themselves (:func:`~blfquad.sim.engine.compile_roles`).  Nothing
    happens when they are all compiled or cached, or no core is idle
    (:func:`~blfquad.sim.engine.compile_in_background`); the flights are the same either way."""
    for run in runs:
        own, shared, helpers = _role_functions(RunSpec.of(run))
        E.compile_in_background(roles=[*own, *shared], helpers=helpers)


def _prepare_all(specs: Sequence[RunSpec]) -> list[Run]:
    """:func:`prepare` of each run with its noise's first part only (as :func:`simulate`
    draws it); :func:`_fly_rest` flies again those that outlive it."""
    return [prepare(s, first_noise=FIRST_NOISE_SAMPLES) for s in specs]


#: Runs flown again through one batch-kernel call at most (:func:`_fly_rest`): the call
#: records them anew before they are copied into their rows, so this bounds that extra memory.
REST_GROUP = 8 * L.SOA_BLOCK


def _fly_rest(runs: list[Run], written: list[int], workers: int | None,
              blocks: bool | None) -> None:
    """Fly again, with their whole noise and into the same recording rows, the runs that
    outlived the first part of it (``NOISE_EXHAUSTED``): ``runs`` and ``written`` are
    updated in place.  The same noise as one draw, hence the same runs as :func:`simulate`.

    ``blocks`` as :func:`simulate_many`'s: the runs flown again go to a batch kernel by its
    rule (:func:`_kernel_takes`; they are some of the runs that flew in one), at most
    :data:`REST_GROUP` to a call; else one engine call each."""
    again = [i for i, r in enumerate(runs) if r.buffers.info[E.INFO_STATUS] == E.NOISE_EXHAUSTED]
    for i in again:
        bufs = runs[i].buffers
        runs[i] = prepare(runs[i].spec, rec_rows={k: getattr(bufs, k) for k in _REC_FIELDS},
                          noise=_full_noise(runs[i]), plant_params=runs[i].plant.params)
    for g in range(0, len(again), REST_GROUP):
        idx = again[g:g + REST_GROUP]
        group = [runs[i] for i in idx]
        flown = _fly_kernel(group, workers, blocks)
        if flown is None:
            for i, n in zip(idx, _fly(group, workers)):
                written[i] = n
            continue
        for i, run, n in zip(idx, *flown):  # the kernel recorded into its own stack: copy
            rows = {k: getattr(runs[i].buffers, k) for k in _REC_FIELDS}
            for k, a in rows.items():
                a[...] = getattr(run.buffers, k)
            runs[i] = replace(run, buffers=run.buffers._replace(**rows))
            written[i] = n


def _fly(runs: list[Run], workers: int | None) -> list[int]:
    """Run the compiled engine on each prepared run, on ``workers`` threads."""
    workers = workers or os.cpu_count() or 1
    loop = E.compiled_loop()
    with _watched(runs):
        if workers == 1 or len(runs) == 1:
            return [loop(*r.args) for r in runs]
        with ThreadPoolExecutor(max_workers=min(workers, len(runs))) as pool:
            return list(pool.map(lambda r: loop(*r.args), runs))


# --- progress of long flights: a thread reads how far the recording has got ------------------
# The engine is one compiled call per run (or batch) and releases the GIL: while it flies, a
# Python thread reads its recorded times (``buffers.t``, written row by row; the rows not yet
# written are NaN, filled before the flight), so progress costs the flight nothing and changes
# none of its numbers (the engine overwrites every row it writes; rows past the end are never
# read).
_WATCHERS: list[tuple[Callable[[float, float, float], None], float]] = []


class watch_flights:  # noqa: N801 (used as a context manager, like open)
    """While active, every engine call in this process (:func:`simulate`,
    :func:`simulate_many`, :func:`simulate_batch`) reports its progress to ``callback``.

    Parameters
    ----------
    callback : callable
        ``callback(done_s, total_s, wall_s)`` every ``every`` seconds of wall time during an
        engine call and once at its end (``done_s == total_s``), from a helper thread: the
        simulated seconds flown so far and in all, summed over the call's runs, and the wall
        time since the call started (s).  A run that ends early (a crash) counts whole at the
        end.
    every : float
        Seconds of wall time between two reports (> 0).

    Examples
    --------
    >>> from blfquad.sim.simulate import watch_flights
    >>> with watch_flights(lambda done, total, wall: print(f"{done:.0f}/{total:.0f} s")):
    ...     pass  # fly here
    """

    def __init__(self, callback: Callable[[float, float, float], None], every: float = 0.5):
        if not (every > 0):
            raise ValueError(f"watch_flights: every must be > 0 s, got {every!r}")
        self.entry = (callback, float(every))

    def __enter__(self):
        _WATCHERS.append(self.entry)
        return self

    def __exit__(self, *exc) -> None:
        _WATCHERS.remove(self.entry)


def _flown_s(t: np.ndarray, t0: float) -> float:
    """Simulated seconds recorded in ``t`` (its written rows, then NaN), by bisection."""
    lo, hi = 0, t.shape[0]  # rows [0, lo) written, [hi, n) not
    while lo < hi:
        mid = (lo + hi) // 2
        if t[mid] == t[mid]:
            lo = mid + 1
        else:
            hi = mid
    return float(t[lo - 1]) - t0 if lo > 0 else 0.0


class _watched:  # noqa: N801
    """Around one engine call of ``runs``: a reporting thread when :func:`watch_flights` is on."""

    def __init__(self, runs: list[Run]):
        self.runs = runs if _WATCHERS else []
        self.stop = threading.Event()
        self.thread: threading.Thread | None = None

    def _report(self, end: bool = False) -> None:
        total = sum(r.timing.n_steps * r.timing.dt for r in self.runs)
        done = total if end else sum(min(_flown_s(r.buffers.t, r.timing.t0),
                                         r.timing.n_steps * r.timing.dt) for r in self.runs)
        wall = time.perf_counter() - self.started
        for callback, _ in list(_WATCHERS):
            callback(min(done, total), total, wall)

    def _loop(self) -> None:
        every = min(e for _, e in _WATCHERS) if _WATCHERS else 0.5
        while not self.stop.wait(every):
            self._report()

    def __enter__(self):
        self.started = time.perf_counter()
        if self.runs:
            for r in self.runs:
                r.buffers.t[:] = np.nan
            self.thread = threading.Thread(target=self._loop, name="flight-progress",
                                           daemon=True)
            self.thread.start()
        return self

    def __exit__(self, *exc) -> None:
        if self.thread is not None:
            self.stop.set()
            self.thread.join()
            self._report(end=True)


def _stack_for_kernel(runs: list[Run]) -> tuple[tuple, list[Run]] | None:
    """The runs' records stacked for :func:`~blfquad.sim.engine.run_batch`, and the runs
    reading their buffers and controller memory from views of the stacked ones (so results are
    read as usual); None when they cannot share one kernel call (different functions, scalars
    or array shapes)."""
    all_args = [r.args for r in runs]
    first = all_args[0]
    if any(a[0] != first[0] for a in all_args):  # Timing: the same clock for all
        return None
    stacked = []
    for k in range(1, len(first)):
        rec = first[k]
        fields_ = {}
        for i, (name, v) in enumerate(zip(rec._fields, rec)):
            vals = [a[k][i] for a in all_args]
            if isinstance(v, np.ndarray):
                if any(a.shape != v.shape or a.dtype != v.dtype for a in vals):
                    return None
                fields_[name] = vals
            elif any(a is not v and a != v for a in vals):
                return None
            else:
                fields_[name] = v
        stacked.append((type(rec), fields_))
    out = []
    for cls, fields_ in stacked:
        # the recording is written by the engine before it is read: no copy of the runs' own
        # (untouched) buffers; everything else starts from the runs' values
        out.append(cls(**{n: (np.empty((len(v),) + v[0].shape) if cls is E.Buffers
                              and n in _REC_FIELDS else np.stack(v)) if isinstance(v, list)
                          else v for n, v in fields_.items()}))
    bufs, memory = out[-1], out[_CONTROL - 1].memory
    # the controller memory the kernel mutates is the stacked one: the run reads it there
    mine = [replace(r, buffers=r.buffers._replace(**{n: getattr(bufs, n)[i] for n in bufs._fields}),
                    control=r.control._replace(memory=memory[i])) for i, r in enumerate(runs)]
    return (first[0], *out), mine


def _fly_kernel(runs: list[Run], workers: int | None,
                blocks: bool | None = None) -> tuple[list[Run], list[int]] | None:
    """Fly the runs in one call of a parallel batch kernel (:func:`_block_roles` says which):
    the runs as flown (reading the stacked arrays) and the rows each wrote; None if the
    kernel does not take them (:func:`_kernel_takes`) or they cannot share one."""
    if not _kernel_takes(runs, blocks, workers):
        return None
    stacked = _stack_for_kernel(runs)
    if stacked is None:
        if blocks:
            raise ValueError("blocks=True: these runs cannot share one batch kernel (their "
                             "functions, scalars or array shapes differ)")
        return None
    args, flown = stacked
    roles = _block_roles(runs, blocks, workers)
    import numba

    written = np.zeros(len(runs), np.int64)
    with _KERNEL_LOCK, _watched(flown):  # one batch kernel at a time: it uses every core, and
        # Numba's workqueue allows no concurrent one
        _run_kernel(numba, args, written, workers, roles)
    return flown, written.tolist()


_KERNEL_LOCK = threading.Lock()


#: The fewest runs the default flies as a block (of ``layout.SOA_BLOCK`` lanes, the rest
#: padding) on one thread: pipe-campaign runs (RSB, events, mocap noise; ``bench/bench_campaign.py
#: --chunks``) flew 0.83x as fast as one by one in a block of 4 runs, 1.09x of 8, 1.2-1.5x
#: from 12 on.  A speed setting read off those timings; it changes no result (bit-identical).
#: On more threads, see :func:`block_min_runs`.
BLOCK_MIN_RUNS = 8


def block_min_runs(workers: int | None = None) -> int:
    """The fewest runs the default flies as structure-of-arrays blocks on ``workers`` threads
    (default: the machine's cores): :data:`BLOCK_MIN_RUNS` on one, one whole block of
    ``layout.SOA_BLOCK`` lanes per thread on more.

    A block integrates all its lanes whatever its runs, and each block is one thread's work;
    a full block flies its lanes at most about twice as fast as one vehicle at a time
    (geometric circle 2.0x, RSB pipe runs 1.3x, two threads, ``docs/batch.md``).  With fewer
    runs than one block per thread, blocks leave threads idle or fly mostly padding: 8 runs on
    two threads flew 0.5-0.6x as fast as one vehicle per thread, 32 runs 0.8-1.1x.  A speed
    setting stated from those two facts (the results are the same bit for bit)."""
    threads = workers or os.cpu_count() or 1
    return BLOCK_MIN_RUNS if threads == 1 else max(BLOCK_MIN_RUNS, L.SOA_BLOCK * threads)


def _why_not_blocks(plant, n_runs: int, blocks: bool | None,
                    workers: int | None) -> str | None:
    """Why runs of ``plant`` do not fly as structure-of-arrays blocks
    (:func:`~blfquad.sim.engine.run_blocks`) on ``workers`` threads, None when they do.

    ``blocks`` None: blocks when the runs can (a plant with block roles) and are at least
    :func:`block_min_runs`; True: whenever they can; False: never."""
    if blocks is False:
        return "blocks=False"
    if plant.block_deriv is None:
        return "its plant has no block roles (Plant.block_deriv)"
    least = block_min_runs(workers)
    if blocks is None and n_runs < least:
        return f"fewer than {least} runs"
    return None


def _block_roles(runs: list[Run], blocks: bool | None, workers: int | None) -> tuple | None:
    """The plant's block roles when the runs fly as blocks (:func:`_why_not_blocks`), None
    when one vehicle at a time (:func:`~blfquad.sim.engine.run_batch`; the results are the
    same bit for bit); ``blocks=True`` for runs that cannot: a ValueError that says why."""
    plant = runs[0].spec.plant
    why = _why_not_blocks(plant, len(runs), blocks, workers)
    if why is not None:
        if blocks:
            raise ValueError(f"blocks=True: these runs cannot fly as blocks: {why}")
        return None
    return E.BlockRoles(deriv=E.role_address(plant.block_deriv, "deriv"),
                        post_step=E.role_address(plant.block_post_step, "post_step"))


def _may_fly_blocks(specs: Sequence[RunSpec], blocks: bool | None,
                    workers: int | None) -> bool:
    """Whether :func:`_block_roles` will choose blocks for these runs, told before they are
    prepared (so that a first batch compiles the block kernel in the background)."""
    return (_why_not_blocks(specs[0].plant, len(specs), blocks, workers) is None
            and not callable(getattr(specs[0].controller, "python_session", None)))


def flies_blocks(run: RunSpec | Mapping[str, Any]) -> bool:
    """Whether runs of ``run``'s set-up can fly as structure-of-arrays blocks (``blocks=True``
    of :func:`simulate_many`; the default takes them from :func:`block_min_runs` runs)."""
    return _may_fly_blocks([RunSpec.of(run)], True, None)


def _run_kernel(numba, args, written, workers, block_roles=None) -> None:
    if block_roles is not None:  # its own thread pool: Numba's threads are not used
        E.run_blocks(args, written, block_roles, workers)
        return
    before = numba.get_num_threads()
    most = int(getattr(numba.config, "NUMBA_NUM_THREADS"))  # noqa: B009 (set at run time)
    numba.set_num_threads(max(1, min(workers or most, most)))
    try:
        E.compiled_batch()(*args, written)
    finally:
        numba.set_num_threads(before)


def _kernel_takes(runs: list[Run], blocks: bool | None, workers: int | None) -> bool:
    """Whether the runs go to a batch kernel: more than one (or ``blocks=True``), no
    Python-level controller (:func:`_any_python`; ``blocks=True`` with one is a ValueError),
    on one worker only as blocks (the one-vehicle kernel on one thread is
    :func:`~blfquad.sim.engine.run_loop` run by run, and a first batch would compile it), and
    fewer than :data:`KERNEL_MIN_RUNS` one vehicle at a time only once that kernel is compiled
    or cached."""
    if _any_python(runs):
        if blocks:
            raise ValueError("blocks=True: a Python-level controller cannot fly in a block")
        return False
    if (workers == 1 and not blocks
            and _why_not_blocks(runs[0].spec.plant, len(runs), blocks, workers) is not None):
        return False
    if not blocks and len(runs) < KERNEL_MIN_RUNS and not E.batch_kernel_ready():
        return False  # a few runs (not blocks): the thread pool, not a compile of the kernel
    return len(runs) > 1 or bool(blocks)


#: The fewest runs of one set-up that compile the parallel batch kernel (about 7 s of CPU on a
#: first run here) when it is neither compiled nor in Numba's cache; fewer fly one engine call
#: each on the thread pool, the same runs bit for bit.  Warm, the kernel was 2-5 % faster for 2-7
#: 20 s pipe runs on two workers (medians of 15 calls, 4.7 against 4.9 ms for two, 15.3 against
#: 16.6 ms for seven; the kernel's spinning threads slow a thread pool that runs right after
#: them, so the two were timed apart).  A speed setting read off those timings.
KERNEL_MIN_RUNS = 8


def _any_python(runs: list[Run]) -> bool:
    """Whether a run flies a Python-level controller (they fly on the thread pool, one engine
    call each: the parallel batch kernel would serialise on their GIL-held steps anyway)."""
    return any(r.python_step is not None for r in runs)


def _fly_all(runs: list[Run], workers: int | None,
             blocks: bool | None = None) -> tuple[list[Run], list[int]]:
    """Runs of one set-up (same functions, scalars and shapes) in one call of the parallel
    batch kernel, others one engine call each on a thread pool; then the runs that outlived
    the first part of their noise again.  Returns the runs as flown and the rows each wrote."""
    flown = _fly_kernel(runs, workers, blocks)
    if flown is not None:
        runs, written = flown
    else:
        written = _fly(runs, workers)
    _fly_rest(runs, written, workers, blocks)
    return runs, written


def simulate_many(runs: Sequence[RunSpec | Mapping[str, Any]], *,
                  workers: int | None = None, blocks: bool | None = None) -> list[SimResult]:
    """Fly many runs through the same compiled engine on several threads.

    Parameters
    ----------
    runs : sequence of RunSpec or dict
        Each run's :class:`RunSpec`, or a dict of :func:`simulate`'s keywords (``plant``,
        ``controller``, ``reference``, ``x0``, ``duration`` and any options).  Runs may differ
        in anything, including their controllers' error layouts.
    workers : int, optional
        Threads (the engine releases the GIL), a whole number >= 1; default: the machine's
        cores.
    blocks : bool, optional
        Whether runs of one set-up integrate their plant as structure-of-arrays blocks of
        ``layout.SOA_BLOCK`` vehicles (:func:`~blfquad.sim.engine.run_blocks`: SIMD across
        vehicles; the results are the same bit for bit).  Default: when they can (a plant with
        block roles) and are at least :func:`block_min_runs` (8 on one thread, 32 per thread on
        more); True: whenever they can, else a ValueError that says why not; False: one
        vehicle at a time.

    Returns
    -------
    list of SimResult
        In the order of ``runs``; identical to running each through :func:`simulate`.  Runs of
        one set-up fly in one call of a batch kernel (:func:`~blfquad.sim.engine.run_batch`,
        ``prange`` over runs, or ``run_blocks``, over blocks); their recordings are views of one
        stacked array per field.
    """
    _check_workers(workers)
    specs = [RunSpec.of(r) for r in runs]
    if specs:
        _compile_beside(specs, workers, blocks)
    flown, written = _fly_all(_prepare_all(specs), workers, blocks)
    return [_finish(r, n) for r, n in zip(flown, written)]


def _compile_beside(specs: Sequence[RunSpec], workers: int | None,
                    blocks: bool | None) -> None:
    """Start compiling in the background what a batch of ``specs`` of one set-up flies (its
    kernel: the parallel one, blocks or neither, and the first run's roles and helpers), as
    :func:`~blfquad.sim.engine.compile_in_background` decides."""
    _, shared, helpers = _role_functions(specs[0])
    E.compile_in_background(batch=len(specs) >= KERNEL_MIN_RUNS and workers != 1, roles=shared,
                            helpers=helpers, blocks=_may_fly_blocks(specs, blocks, workers))


def _check_workers(workers) -> None:
    """``ValueError`` naming ``workers`` unless it is None or a whole number of threads >= 1
    (the thread pool would refuse a negative one in its own words, and take 2.5 or 0)."""
    if workers is None:
        return
    if isinstance(workers, bool) or not isinstance(workers, numbers.Integral) or workers < 1:
        raise ValueError(f"workers must be a whole number of threads >= 1 (or None: the "
                         f"machine's cores), got {workers!r}")


def simulate_batch(runs: Sequence[RunSpec | Mapping[str, Any]], *,
                   workers: int | None = None, blocks: bool | None = None) -> BatchResult:
    """Fly many runs of the same set-up (same array layouts) and stack them.

    Like :func:`simulate_many` (``runs``, ``workers`` and ``blocks`` as there), but returns a
    :class:`BatchResult` with arrays shaped ``(B, N, ...)`` (even for B = 1).  The recording is
    stored once: the engine writes into the batch's arrays and each run's :class:`SimResult`
    (``BatchResult.runs``) holds views of its rows; rows after a run's end are NaN.
    """
    _check_workers(workers)
    specs = [RunSpec.of(r) for r in runs]
    if not specs:
        raise ValueError("a batch needs at least one run")
    _compile_beside(specs, workers, blocks)
    prepared = _prepare_all(specs)
    shapes = {tuple(getattr(r.buffers, k).shape for k in _REC_FIELDS) for r in prepared}
    if len(shapes) > 1:  # runs of different lengths or layouts: fly them apart and pad (copies)
        if blocks:
            raise ValueError("blocks=True: these runs cannot fly as blocks: their lengths or "
                             "layouts differ")
        written = _fly(prepared, workers)
        _fly_rest(prepared, written, workers, blocks)
        return BatchResult.stack([_finish(r, n) for r, n in zip(prepared, written)])
    flown = _fly_kernel(prepared, workers, blocks)
    if flown is not None:
        prepared, written = flown
    else:  # one engine call per run, writing into stacked arrays
        B = len(prepared)
        # (their own buffers were np.empty and never touched: no memory was committed for them)
        shape = shapes.pop()
        big = {k: np.empty((B,) + sh) for k, sh in zip(_REC_FIELDS, shape)}
        prepared = [replace(r, buffers=r.buffers._replace(**{k: a[i] for k, a in big.items()}))
                    for i, r in enumerate(prepared)]
        written = _fly(prepared, workers)
    _fly_rest(prepared, written, workers, blocks)
    # every run's recording is now a view of one (B, N, ...) array per field
    stacked = {k: getattr(prepared[0].buffers, k).base for k in _REC_FIELDS if k != "r"}
    results = []
    for i, (r, n) in enumerate(zip(prepared, written)):
        res = _finish(r, n, keep_views=True)
        for a in stacked.values():
            a[i, res.n:] = np.nan
        results.append(res)
    longest = int(np.argmax([r.n for r in results]))
    n = results[longest].n  # as BatchResult.stack: padded to the longest run
    return BatchResult(
        t=stacked["t"][longest, :n], x=stacked["x"][:, :n],
        u=stacked["u"][:, :n], e=stacked["e"][:, :n],
        outcomes=[r.outcome for r in results],
        time_outside=np.stack([r.time_outside for r in results]),
        peak_ratio=np.stack([r.peak_ratio for r in results]),
        runs=results,
    )
