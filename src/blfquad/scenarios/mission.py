"""Quadrotor missions as data: scenario files (TOML) validated on load, built into runnable parts.

A scenario file names the vehicle, the rates, the error bounds, the start, the wind (mean, gusts
and, with ``kind = "dryden"``, Dryden turbulence), the obstacles, the payloads (mass, centre of
mass, when they are picked up and dropped, where they should land) and the waypoints of a
minimum-snap reference, plus per-controller gain overrides; optionally the sensor's noise
(``[sensor]``), a factor on the motor time constants (``[motors]``), the rotor allocation and
faults.  These are the keys a campaign's parameters set
(:func:`blfquad.campaigns.parameters.run_overrides`).  :class:`ScenarioFile` validates it
(errors name the field and the value) and :class:`WaypointMission` turns it into a plant, a
reference, events and a world; :func:`blfquad.studies.load_mission` loads it and
:mod:`blfquad.studies` flies it.
The packaged thesis scenarios are ``pipe`` and ``ring``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import ConfigDict, Field, StrictBool, field_validator, model_validator

from .. import layout as L
from ..config import ConfigError, StrictModel, check_flight_size
from ..models.quadrotor import Payload, QuadrotorConfig, QuadrotorPlant, load_vehicle
from ..models.slung import Cable, SlungQuadrotorPlant
from ..models.turbulence import (
    INTENSITIES,
    MAX_ALTITUDE,
    Dryden,
    advection_speed,
    heading_of,
)
from ..references.polynomial import MinimumSnapTrajectory
from ..references.schedules import (
    MAX_RELATIVE_RATE,
    BoundSchedule,
    ExponentialSchedule,
    SegmentSchedule,
)
from ..rotations import euler_to_quat_np
from ..sim.engage import Engage
from ..sim.simulate import Event
from . import world as W

_DATA = resources.files("blfquad.scenarios") / "data"

Vec3 = tuple[float, float, float]


def _positive3(v, name):
    if any(not np.isfinite(x) or x <= 0 for x in v):
        raise ValueError(f"every entry of {name} must be > 0, got {list(v)}")
    return v


def check_controller_names(names) -> None:
    """Raise ``ValueError`` for a controller name the registry does not know."""
    from ..controllers import registry

    for name in names:
        if name not in registry.QUADROTOR_CONTROLLERS:
            raise ValueError(f"unknown controller {name!r} (known: "
                             f"{sorted(registry.QUADROTOR_CONTROLLERS)})")


#: highest rate (Hz) a mission may ask for
MAX_RATE = 10_000_000

#: farthest a waypoint may be from the origin, m (a reference beyond it is a typo)
MAX_DISTANCE = 1e5


class Rates(StrictModel):
    """Integer rates (Hz) of a mission: physics (RK4), control, recording and, optionally, the
    sensor.  RotorS, where the thesis flew chapter 3, steps its world at 100 Hz and runs the
    controller on 100 Hz odometry: ``--set rates.control=100 --set rates.sensor=100`` flies that
    timing on our 1 kHz RK4 physics."""

    physics: int = Field(1000, gt=0, le=MAX_RATE)
    control: int = Field(500, gt=0)
    record: int = Field(50, gt=0)
    sensor: int | None = Field(None, gt=0)

    @model_validator(mode="after")
    def _divide(self):
        for name in ("control", "record", "sensor"):
            v = getattr(self, name)
            if v is not None and self.physics % v:
                raise ValueError(f"rates.{name} = {v} Hz does not divide rates.physics = "
                                 f"{self.physics} Hz")
        return self


#: the fields each kind of ``[bounds.schedule]`` needs (besides the optional ``applies_to``,
#: ``max_relative_rate``)
def _kind_fields(table, what: str, need, optional) -> None:
    """A table whose ``kind`` decides its fields (a fault, a bound schedule): every field of
    ``need`` given and no other of ``optional``; ``ValueError`` naming the field otherwise."""
    for name in optional:
        given = getattr(table, name) is not None
        if name in need and not given:
            raise ValueError(f"a {table.kind!r} {what} needs {name} (fields: {list(need)})")
        if name not in need and given:
            raise ValueError(f"a {table.kind!r} {what} has no field {name} (fields: "
                             f"{list(need)})")


SCHEDULE_FIELDS = {
    "exponential": ("initial", "rate"),                     # σ0, λ (1/s)
    "segments": ("levels", "times", "transition"),          # σ_j, τ_j (s), T (s)
    "passages": ("tight", "loose", "transition"),           # σ in / out of pipes and rings, T
}


class BoundsSchedule(StrictModel):
    """``[bounds.schedule]``: a factor ``σ(t)`` on the bounds of ``applies_to`` (issue #16,
    ``docs/funnel.md``), flown by the funnel laws (``rsb-funnel``, ``fsblf-funnel``), which are
    monitored against ``k σ(t)``; the other controllers keep the static ``[bounds]``.

    ``kind = "exponential"``: ``σ = (initial − 1) e^{−rate t} + 1``.  ``"segments"``: ``levels``
    between switch ``times`` (s) joined by C² quintic steps of ``transition`` s.  ``"passages"``:
    segments derived from the mission — ``tight`` while the reference is inside a pipe or ring
    (within ``margin`` m of its ends), ``loose`` elsewhere, each tightening finished at entry."""

    kind: Literal["exponential", "segments", "passages"]
    applies_to: list[Literal["position", "attitude"]] = ["position"]
    initial: float | None = None
    rate: float | None = None
    levels: list[float] | None = None
    times: list[float] | None = None
    transition: float | None = None
    tight: float | None = None
    loose: float | None = None
    margin: float = Field(0.0, ge=0)
    max_relative_rate: float = Field(MAX_RELATIVE_RATE, gt=0)

    @model_validator(mode="after")
    def _fields(self):
        _kind_fields(self, "schedule", SCHEDULE_FIELDS[self.kind],
                     sorted({f for fs in SCHEDULE_FIELDS.values() for f in fs}))
        if not self.applies_to or len(set(self.applies_to)) != len(self.applies_to):
            raise ValueError(f"applies_to must name position and/or attitude once each, got "
                             f"{self.applies_to}")
        if self.kind != "passages":
            schedule_of(self)  # built as a flight builds it, and so checked
        else:  # the intervals come from the mission; check the levels and the rate now
            v = self.model_dump()  # _kind_fields above: the fields of this kind are given
            SegmentSchedule((v["loose"], v["tight"]), (0.0,), v["transition"],
                            v["max_relative_rate"])
        return self


class _Bounds(StrictModel):
    position: Vec3
    attitude: Vec3
    #: the full-state laws' velocity (m/s) and Euler-rate (rad/s) error bounds; both or neither
    velocity: Vec3 | None = None
    attitude_rate: Vec3 | None = None
    schedule: BoundsSchedule | None = None

    @field_validator("position", "attitude", "velocity", "attitude_rate")
    @classmethod
    def _pos(cls, v, info):
        return None if v is None else _positive3(v, f"bounds.{info.field_name}")

    @model_validator(mode="after")
    def _rates_together(self):
        if (self.velocity is None) != (self.attitude_rate is None):
            given = "velocity" if self.velocity is not None else "attitude_rate"
            raise ValueError(f"bounds.{given} is given without "
                             f"bounds.{'attitude_rate' if given == 'velocity' else 'velocity'}: "
                             f"the full-state laws bound both")
        return self


class EngageTable(StrictModel):
    """``[engage]``: how every controller takes over from the measured start
    (:class:`~blfquad.sim.engage.Engage`): the reference it flies blends from the state measured
    at the first control step into the mission's over ``time`` s, with a ``shape`` of
    ``"quintic"`` (C²) or ``"septic"`` (C³); ``time = 0`` takes the mission's reference at once.
    Bounds and claims are judged against the mission's reference all the same."""

    time: float = Field(2.0, ge=0)
    shape: Literal["quintic", "septic"] = "quintic"

    def build(self) -> Engage | None:
        """The :class:`~blfquad.sim.engage.Engage` flown, or ``None`` for ``time = 0``."""
        return Engage(self.time, self.shape) if self.time > 0 else None


class _Start(StrictModel):
    """``[start]``: hovering at ``position`` (m) with the Euler angles ``roll``, ``pitch``,
    ``yaw`` (rad, ZYX) and the world ``velocity`` (m/s); a campaign's sampled start errors are
    written here (:func:`blfquad.campaigns.parameters.run_overrides`)."""

    position: Vec3
    yaw: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0
    velocity: Vec3 = (0.0, 0.0, 0.0)


class Gust(StrictModel):
    """One gust: the wind ``velocity`` (m/s, world) added to the mean wind from ``start`` (s)
    for ``duration`` (s); the same table in a waypoint mission's ``[wind]`` and a tray mission's
    ``[disturbance]``."""

    start: float = Field(ge=0)
    duration: float = Field(gt=0)
    velocity: Vec3


#: the faults a ``[[faults]]`` table may declare, and the fields each one needs
FAULT_FIELDS = {
    "rotor": ("time", "index", "efficiency"),        # rotor `index` keeps `efficiency` of thrust
    "stuck_rotor": ("time", "index", "speed"),       # rotor `index` driven to `speed` rad/s
    "gust": ("time", "duration", "vector"),          # wind step, m/s (world), added for `duration`
    "force": ("time", "duration", "vector"),         # external force step, N (world)
    "mocap_dropout": ("time", "duration"),           # no new pose for `duration`
    "imu_bias": ("time", "vector"),                  # IMU bias jump (gyro rad/s or accel m/s²)
}


class Fault(StrictModel):
    """One ``[[faults]]`` entry: ``kind`` and the fields :data:`FAULT_FIELDS` names for it."""

    kind: Literal["rotor", "stuck_rotor", "gust", "force", "mocap_dropout", "imu_bias"]
    time: float = Field(ge=0)
    duration: float | None = Field(None, gt=0)
    index: int | None = Field(None, ge=0, le=3)
    efficiency: float | None = Field(None, ge=0, le=1)
    speed: float | None = Field(None, ge=0)  # stuck_rotor only, rad/s (the plant checks its range)
    vector: Vec3 | None = None
    sensor: Literal["gyro", "accel"] | None = None  # imu_bias only; default "gyro"

    @model_validator(mode="after")
    def _fields(self):
        _kind_fields(self, "fault", FAULT_FIELDS[self.kind],
                     ("duration", "index", "efficiency", "speed", "vector"))
        if self.sensor is not None and self.kind != "imu_bias":
            raise ValueError(f"sensor applies to an 'imu_bias' fault, not {self.kind!r}")
        if self.vector is not None and not all(np.isfinite(self.vector)):
            raise ValueError(f"vector must be 3 finite numbers, got {list(self.vector)}")
        return self


def check_fault_times(faults, duration: float) -> None:
    """``ValueError`` naming the first fault of ``faults`` that starts at or after the mission's
    end (``duration``, s): such a fault would silently never happen."""
    for i, f in enumerate(faults):
        if f.time >= duration:
            raise ValueError(f"faults[{i}].time = {f.time:g} s is not before the mission's end "
                             f"(duration = {duration:g} s): the {f.kind} fault would never "
                             f"happen")


def fault_events(faults, vehicle: QuadrotorConfig | None = None) -> list[Event]:
    """The plant events of ``faults`` (rotor, stuck-rotor, gust and force faults; sensor faults
    are the sensor's): a rotor's efficiency or stuck speed set at its time, a gust or force added
    for its duration (on top of whatever wind or force is in force then, so they compose with
    other events)."""
    def rotor(i, eff):
        return lambda c: c.with_rotor_efficiency(i, eff)

    def stuck(i, speed):
        return lambda c: c.with_rotor_stuck(i, speed)

    def wind(v):
        return lambda c: c.with_wind(np.add(c.wind, v))

    def push(v):
        return lambda c: c.with_external(np.add(c.force_ext, v), c.torque_ext)

    evs = []
    for i, f in enumerate(faults):
        if f.kind == "stuck_rotor" and vehicle is not None:
            try:  # the vehicle's speed range, checked before flying
                vehicle.with_rotor_stuck(f.index, f.speed)
            except ValueError as err:
                raise ConfigError(f"faults[{i}].speed: {err}") from None
        if f.kind == "rotor":
            evs.append(Event(f.time, rotor(f.index, f.efficiency),
                             f"rotor {f.index} at {f.efficiency:.0%}", kind="fault"))
        elif f.kind == "stuck_rotor":
            evs.append(Event(f.time, stuck(f.index, f.speed),
                             f"rotor {f.index} stuck at {f.speed:g} rad/s", kind="fault"))
        elif f.kind in ("gust", "force"):
            make = wind if f.kind == "gust" else push
            v = np.asarray(f.vector, float)
            evs.append(Event(f.time, make(v), f"{f.kind} fault on", kind="fault"))
            evs.append(Event(f.time + f.duration, make(-v), f"{f.kind} fault off",
                             kind="fault"))
    return sorted(evs, key=lambda e: e.time)


def sensor_faults(faults, architecture: str | None) -> tuple[list, list]:
    """``(dropouts, bias_jumps)`` of ``faults``: mocap dropouts ``(start, end)`` s and IMU bias
    jumps ``(time, sensor, vector)``; an IMU fault on a mission without an IMU is refused."""
    drops = [(f.time, f.time + f.duration) for f in faults if f.kind == "mocap_dropout"]
    jumps = [(f.time, f.sensor or "gyro", tuple(f.vector)) for f in faults
             if f.kind == "imu_bias"]
    if jumps and architecture != "onboard":
        raise ConfigError("faults: an 'imu_bias' fault needs an IMU: architecture = "
                          "\"onboard\" (a tray mission)")
    return drops, jumps


class SensorNoise(StrictModel):
    """``[sensor]``: white measurement noise of the mission's sensor, standard deviations of the
    position (m), velocity (m/s), attitude (rad, per axis) and body rate (rad/s)
    (:class:`~blfquad.sensors.state.QuadrotorSensor`)."""

    std_position: float = Field(0.0, ge=0)
    std_velocity: float = Field(0.0, ge=0)
    std_attitude: float = Field(0.0, ge=0)
    std_rate: float = Field(0.0, ge=0)


class Motors(StrictModel):
    """``[motors]``: ``time_constant_scale`` multiplies the vehicle file's motor time constants
    (up and down)."""

    time_constant_scale: float = Field(1.0, gt=0)


class Turbulence(StrictModel):
    """Dryden turbulence (MIL-F-8785C, :mod:`blfquad.models.turbulence`): the fields of a
    waypoint mission's ``[wind]`` with ``kind = "dryden"`` and of a tray mission's
    ``[disturbance.turbulence]``.  Give ``intensity`` or ``w20``; ``altitude`` defaults to the
    mission's mean flight height and ``airspeed`` to the mean wind speed plus the reference's
    mean ground speed (:func:`dryden_of`)."""

    intensity: Literal["light", "moderate", "severe"] | None = None
    #: wind speed at 20 ft (6.1 m), m/s; 0: no turbulence (the flight is the one without)
    w20: float | None = Field(None, ge=0, allow_inf_nan=False)
    #: m above ground (z = 0), at most 304.8 m (1000 ft, the low-altitude model)
    altitude: float | None = Field(None, gt=0, le=MAX_ALTITUDE, allow_inf_nan=False)
    #: m/s, the speed that carries the frozen field past the vehicle (at least 1 m/s is used)
    airspeed: float | None = Field(None, ge=0, allow_inf_nan=False)

    def _level(self, what: str):
        if (self.intensity is None) == (self.w20 is None):
            raise ValueError(f"{what}give one of intensity (light, moderate, severe) or w20 "
                             f"(m/s), got intensity = {self.intensity!r}, w20 = {self.w20!r}")
        return self

    @model_validator(mode="after")
    def _one_level(self):
        return self._level("") if type(self) is Turbulence else self


class _Wind(Turbulence):
    """``[wind]``: the mean wind, its gusts and (``kind = "dryden"``) turbulence."""

    kind: Literal["mean", "dryden"] = "mean"
    mean: Vec3 = (0.0, 0.0, 0.0)
    gusts: list[Gust] = []

    @model_validator(mode="after")
    def _kind(self):
        if self.kind == "dryden":
            return self._level('kind = "dryden": ')
        given = [k for k in ("intensity", "w20", "altitude", "airspeed")
                 if getattr(self, k) is not None]
        if given:
            raise ValueError(f"{given[0]} = {getattr(self, given[0])!r} is a turbulence "
                             f"field: set kind = \"dryden\" (kind \"mean\" is the mean wind "
                             f"and gusts alone)")
        return self

    def turbulence(self) -> Turbulence | None:
        """The turbulence table, or None for ``kind = "mean"``."""
        if self.kind != "dryden":
            return None
        return Turbulence(intensity=self.intensity, w20=self.w20, altitude=self.altitude,
                          airspeed=self.airspeed)


class _Payload(StrictModel):
    name: str
    mass: float = Field(gt=0)
    com: Vec3 = (0.0, 0.0, 0.0)
    inertia: Vec3 = (0.0, 0.0, 0.0)
    pick_time: float = Field(ge=0)
    drop_time: float | None = None
    target: Vec3 | None = None
    target_radius: float = Field(0.2, gt=0)

    @model_validator(mode="after")
    def _order(self):
        if self.drop_time is not None and self.drop_time <= self.pick_time:
            raise ValueError(f"payload {self.name}: drop_time {self.drop_time} s must come after "
                             f"pick_time {self.pick_time} s")
        return self


class CablePayloadTable(StrictModel):
    """``[[cable_payloads]]``: a point-mass payload on a cable (:mod:`blfquad.models.slung`).

    It rests on the ground at ``position`` (m, world; its z is the ground's height there), is
    hooked on at ``pick_time`` (s: the vehicle must then be within ``length`` of it) and released
    at ``release_time`` (s, optional); ``target`` (m, world centre) and ``target_radius`` (m) are
    where it should come to rest.  ``mass`` (kg), ``length`` (m), ``attach`` (the attach point
    from O, body axes, m) and ``drag`` (N/(m/s)², the payload's quadratic drag, default 0).  The
    controllers are not told about it: it is a disturbance they meet."""

    name: str
    mass: float = Field(gt=0)
    length: float = Field(gt=0)
    attach: Vec3 = (0.0, 0.0, 0.0)
    position: Vec3
    pick_time: float = Field(ge=0)
    release_time: float | None = None
    target: Vec3 | None = None
    target_radius: float = Field(0.2, gt=0)
    drag: float = Field(0.0, ge=0)

    @model_validator(mode="after")
    def _order(self):
        if self.release_time is not None and self.release_time <= self.pick_time:
            raise ValueError(f"cable payload {self.name}: release_time {self.release_time} s "
                             f"must come after pick_time {self.pick_time} s")
        for name in ("attach", "position") + (("target",) if self.target is not None else ()):
            v = getattr(self, name)
            if not all(np.isfinite(v)) or max(abs(x) for x in v) > MAX_DISTANCE:
                raise ValueError(f"cable payload {self.name}: {name} must be 3 finite numbers "
                                 f"within {MAX_DISTANCE:g} m, got {list(v)}")
        return self


class _Waypoint(StrictModel):
    t: float
    position: Vec3
    yaw: float = 0.0
    stop: StrictBool = False  # true or false, not "yes"

    @field_validator("position")
    @classmethod
    def _near(cls, v):
        if max(abs(x) for x in v) > MAX_DISTANCE:
            raise ValueError(f"every coordinate must be within {MAX_DISTANCE:g} m of the origin, "
                             f"got {list(v)}")
        return v


class NominalModel(StrictModel):
    """The flight software's nominal model (``m̄`` kg, ``J̄`` kg·m², diagonal): shared by every
    model-based controller of a mission unless a controller's own gains override it, so a
    comparison flies "the same nominal values" (thesis ch. 3, "for parity")."""

    mass: float = Field(gt=0)
    inertia: Vec3

    @field_validator("inertia")
    @classmethod
    def _pos(cls, v):
        return _positive3(v, "nominal.inertia")


class _Obstacle(StrictModel):
    model_config = ConfigDict(extra="allow", frozen=True)
    type: Literal["pipe", "ring", "box", "ground"]
    name: str


class ScenarioFile(StrictModel):
    """Schema of a scenario file (see ``scenarios/data/pipe.toml`` for a commented example)."""

    name: str
    description: str = ""
    duration: float = Field(gt=0)
    vehicle: str = "pelican"
    controllers: list[str] = ["rsb", "smc"]
    rates: Rates = Rates()
    bounds: _Bounds
    start: _Start
    wind: _Wind = _Wind()
    obstacles: list[_Obstacle] = []
    payloads: list[_Payload] = []
    #: a payload on a cable (models.slung); absent: the plant is the plain quadrotor
    cable_payloads: list[CablePayloadTable] = []
    waypoints: list[_Waypoint] = Field(min_length=2)
    nominal: NominalModel = NominalModel(mass=2.0, inertia=(0.02, 0.02, 0.04))
    gains: dict[str, dict] = {}
    seed: int = Field(0, ge=0)
    faults: list[Fault] = []
    engage: EngageTable = EngageTable(time=0.0)
    #: how the rotors desaturate (models.rotors): default the vehicle file's [rotors] allocation
    allocation: Literal["clip", "attitude-priority"] | None = None
    #: the sensor's noise; absent: the mission's sensor is perfect (and only sampled at
    #: rates.sensor if that is given)
    sensor: SensorNoise | None = None
    motors: Motors = Motors()

    @model_validator(mode="after")
    def _consistent(self):
        check_controller_names(list(self.controllers) + list(self.gains))
        if any(f.kind == "imu_bias" for f in self.faults):
            raise ValueError("faults: an 'imu_bias' fault needs an IMU (a tray mission with "
                             "architecture = \"onboard\"); this mission has none")
        if not self.controllers:
            raise ValueError("controllers = []: name at least one controller to fly")
        if len(set(self.controllers)) != len(self.controllers):
            raise ValueError(f"controllers must be unique, got {self.controllers}")
        check_flight_size(self.duration, self.rates.physics, self.rates.record,
                          len(self.waypoints), whole_steps=True)
        check_fault_times(self.faults, self.duration)
        ts = [w.t for w in self.waypoints]
        if any(b <= a for a, b in zip(ts, ts[1:])):
            raise ValueError(f"waypoints.t must increase strictly, got {ts}")
        names = [p.name for p in self.payloads] + [p.name for p in self.cable_payloads]
        if len(set(names)) != len(names):
            raise ValueError(f"payload names must be unique, got {names}")
        if len(self.cable_payloads) > 1:
            raise ValueError(f"cable_payloads: the plant carries one cable payload, got "
                             f"{len(self.cable_payloads)} ({names[len(self.payloads):]})")
        return self


def schedule_of(sc: BoundsSchedule, mission=None) -> BoundSchedule:
    """The :class:`~blfquad.references.schedules.BoundSchedule` a ``[bounds.schedule]`` declares
    (``"passages"`` needs the ``mission``: its reference and its pipes and rings)."""
    v = sc.model_dump()  # validated: the fields of its kind are given
    if sc.kind == "exponential":
        return ExponentialSchedule(v["initial"], v["rate"], v["max_relative_rate"])
    if sc.kind == "segments":
        return SegmentSchedule(tuple(v["levels"]), tuple(v["times"]), v["transition"],
                               v["max_relative_rate"])
    if mission is None:
        raise ConfigError("a 'passages' bounds schedule needs its mission")
    spans = mission.passage_intervals(sc.margin)
    if not spans:
        raise ConfigError(f"{mission.source}: bounds.schedule: kind = \"passages\" but the "
                          f"reference passes through no pipe or ring")
    return SegmentSchedule.from_intervals(spans, v["tight"], v["loose"], v["transition"],
                                          v["max_relative_rate"])


def scenario_path(name_or_path: str | Path) -> Path:
    """Path of a packaged scenario (``"pipe"``, ``"ring"``) or of a user's TOML file."""
    path = Path(name_or_path)
    if path.suffix == ".toml":
        return path
    candidate = _DATA / f"{name_or_path}.toml"
    if not candidate.is_file():
        raise ConfigError(f"scenario {name_or_path!r} is not packaged (known: "
                          f"{packaged_scenarios()}) and is not a .toml path")
    return Path(str(candidate))


def packaged_scenarios() -> list[str]:
    """Names of the scenarios shipped with blfquad."""
    return sorted(p.name.removesuffix(".toml") for p in _DATA.iterdir() if p.name.endswith(".toml"))


def dryden_of(table: Turbulence | None, mean_wind, reference, duration: float,
              where: str) -> Dryden | None:
    """The :class:`~blfquad.models.turbulence.Dryden` turbulence a mission's table declares, or
    None (no table, or ``w20 = 0``: no turbulence at all).

    Parameters
    ----------
    table : Turbulence or None
    mean_wind : 3 floats
        The mission's mean wind, world, m/s: its direction is the ``u`` axis'.
    reference : Reference
        The mission's reference, sampled at 10 Hz over ``duration`` for the defaults: the
        altitude is its mean height ``z`` (the ground is ``z = 0``), the advection speed
        :func:`~blfquad.models.turbulence.advection_speed` of the mean wind and the reference's
        mean ground speed (its path length over ``duration``).
    duration : float
        s.
    where : str
        The table's name in messages (``"wind"``, ``"disturbance.turbulence"``).

    Raises
    ------
    ConfigError
        When the default altitude is outside the low-altitude model's (0, 304.8] m.
    """
    if table is None:
        return None
    w20 = INTENSITIES[table.intensity] if table.intensity is not None else float(table.w20 or 0)
    if w20 == 0.0:
        return None
    altitude, airspeed = table.altitude, table.airspeed
    if altitude is None or airspeed is None:
        ts = np.linspace(0.0, float(duration), max(2, int(10 * duration) + 1))
        pos = np.asarray(reference.evaluate(ts))[:, L.QR_POS]
        if altitude is None:
            altitude = float(np.mean(pos[:, 2]))
            if not 0.0 < altitude <= MAX_ALTITUDE:
                raise ConfigError(f"{where}.altitude: the mission's mean flight height is "
                                  f"{altitude:.4g} m, outside the low-altitude Dryden model's "
                                  f"(0, {MAX_ALTITUDE:g}] m; give {where}.altitude")
        if airspeed is None:
            path = float(np.sum(np.linalg.norm(np.diff(pos, axis=0), axis=1)))
            airspeed = advection_speed(mean_wind, path / float(duration))
    return Dryden(w20, altitude, airspeed, heading_of(mean_wind))


def mission_events(loads, wind_mean, gusts) -> list[Event]:
    """A mission's events in time order: each payload picked up and dropped, each gust on and off.

    Parameters
    ----------
    loads : sequence of (pick_time s, drop_time s or None, Payload)
    wind_mean : 3 floats
        Mean wind, world frame, m/s.
    gusts : sequence of (start s, duration s, velocity (3,) m/s added to the mean)
    """
    def pick_up(pl):  # one closure per event: config -> config
        return lambda c: c.with_payload(pl)

    def release(name):
        return lambda c: c.without_payload(name)

    def blow(w):
        return lambda c: c.with_wind(w)

    evs = []
    for pick, drop, pl in loads:
        evs.append(Event(pick, pick_up(pl), f"pick {pl.name}", kind="pick", payload=pl.name))
        if drop is not None:
            evs.append(Event(drop, release(pl.name), f"drop {pl.name}", kind="drop",
                             payload=pl.name))
    mean = np.asarray(wind_mean, float)
    for start, duration, velocity in gusts:
        evs.append(Event(start, blow(tuple(mean + np.asarray(velocity, float))), "gust on",
                         kind="gust"))
        evs.append(Event(start + duration, blow(tuple(mean)), "gust off", kind="gust"))
    return sorted(evs, key=lambda e: e.time)


def gust_tuples(gusts) -> list[tuple[float, float, tuple]]:
    """``(start s, duration s, velocity (3,) m/s)`` of :class:`Gust` tables (what
    :func:`mission_events` takes)."""
    return [(float(g.start), float(g.duration), tuple(float(v) for v in g.velocity))
            for g in gusts]


def start_state(plant: QuadrotorPlant, position, yaw: float, roll: float = 0.0,
                pitch: float = 0.0, velocity=(0.0, 0.0, 0.0)) -> np.ndarray:
    """A mission's initial state: at ``position`` (m, shape (3,)) with the Euler angles
    ``roll``, ``pitch``, ``yaw`` (rad, ZYX), the world ``velocity`` (m/s, shape (3,)), zero body
    rates and the rotors at the airframe's hover speed (the one rule of every mission kind and
    of a campaign's sampled start errors)."""
    x = plant.hover_state(position, yaw)
    if roll or pitch:
        x[L.QX_QUAT] = euler_to_quat_np(roll, pitch, yaw)
    x[L.QX_VEL] = velocity
    return x


@dataclass(frozen=True)
class PayloadPlan:
    """A payload of the mission: what it is, when it is carried, where it should land."""

    payload: Payload
    pick_time: float
    drop_time: float | None
    target: W.Box | None
    target_center: np.ndarray | None
    target_radius: float


@dataclass(frozen=True)
class CablePlan:
    """A cable payload of the mission (``[[cable_payloads]]``): the cable (detached at the
    start), where it rests, when it is hooked on and released, where it should come to rest."""

    name: str
    cable: Cable
    position: np.ndarray
    pick_time: float
    release_time: float | None
    target_center: np.ndarray | None
    target_radius: float


def cable_events(plans) -> list[Event]:
    """Each cable payload hooked on at its ``pick_time`` (kind ``"pick"``) and released at its
    ``release_time`` (kind ``"drop"``): the plant's ``cable_attached`` set and cleared."""
    def hook(on):
        return lambda c: c.with_cable_attached(on)

    evs = []
    for p in plans:
        evs.append(Event(p.pick_time, hook(True), f"pick {p.name}", kind="pick", payload=p.name))
        if p.release_time is not None:
            evs.append(Event(p.release_time, hook(False), f"release {p.name}", kind="drop",
                             payload=p.name))
    return evs


def vehicle_of(spec) -> QuadrotorConfig:
    """The vehicle a mission file names, with the file's ``allocation`` where it sets one and
    its motor time constants scaled by ``[motors] time_constant_scale`` (a file with that
    table)."""
    cfg = load_vehicle(spec.vehicle)
    if spec.allocation is not None:
        cfg = replace(cfg, allocation=spec.allocation)
    motors = getattr(spec, "motors", None)
    if motors is not None and motors.time_constant_scale != 1.0:
        tau = motors.time_constant_scale
        cfg = replace(cfg, time_constant_up=cfg.time_constant_up * tau,
                      time_constant_down=cfg.time_constant_down * tau)
    return cfg


class MissionData:
    """What every mission kind holds: its validated file (``spec``, with ``name``, ``seed`` and
    ``nominal``) and where it came from."""

    def __init__(self, spec, source: str = "<memory>"):
        self.spec = spec
        self.source = source
        self.name = spec.name

    @property
    def seed(self) -> int:
        """Seed of the mission's own random draws (sensor and capture noise)."""
        return self.spec.seed

    @property
    def nominal(self) -> NominalModel:
        """The flight software's nominal model (``[nominal]``)."""
        return self.spec.nominal

    @property
    def engage(self) -> Engage | None:
        """How every controller takes over (``[engage]``), or ``None``: at once."""
        return self.spec.engage.build()

    # --- time-varying bounds (issue #16): both mission kinds declare [bounds.schedule] ---------
    @cached_property
    def bound_schedule(self) -> BoundSchedule | None:
        """The ``[bounds.schedule]`` factor ``σ(t)`` (None: static bounds)."""
        sc = self.spec.bounds.schedule
        return None if sc is None else schedule_of(sc, self)

    def schedules(self) -> dict[str, BoundSchedule | None]:
        """``position_schedule`` and ``attitude_schedule`` of the funnel laws (None: static)."""
        sc = self.spec.bounds.schedule
        on = () if sc is None else sc.applies_to
        return {f"{k}_schedule": (self.bound_schedule if k in on else None)
                for k in ("position", "attitude")}

    def passage_intervals(self, margin: float = 0.0,
                          rate: float = 50.0) -> list[tuple[float, float]]:
        """``(t_in, t_out)`` (s) of each stretch of the reference inside a pipe or ring.

        A reference point is inside when its projection on the passage's axis lies between the
        entry and the exit (each moved ``margin`` m outward) and it is within the free radius of
        the axis; the reference is sampled at ``rate`` Hz."""
        kind: Any = self  # every mission kind has a reference and a world
        ts = np.arange(0.0, self.spec.duration + 1e-9, 1.0 / rate)
        p = kind.reference.evaluate(ts)[:, L.QR_POS]
        inside = np.zeros(ts.shape[0], bool)
        for pas in kind.world.passages(margin).values():
            d = p - pas.entry
            s = d @ pas.direction
            radial = np.linalg.norm(d - np.outer(s, pas.direction), axis=1)
            inside |= (s >= 0.0) & (s <= pas.length) & (radial < pas.radius)
        out = []
        edges = np.flatnonzero(np.diff(np.r_[False, inside, False].astype(int)))
        for a, b in zip(edges[::2], edges[1::2]):
            out.append((float(ts[a]), float(ts[b - 1])))
        return out


class WaypointMission(MissionData):
    """A validated chapter-3-style scenario (see :func:`blfquad.studies.load_mission`): what the
    mission is; :mod:`blfquad.studies` flies it."""

    kind = "waypoints"
    spec: ScenarioFile

    @property
    def rate_bounds(self) -> np.ndarray | None:
        """Velocity (m/s) and Euler-rate (rad/s) bounds ``k̇``, shape (6,), where ``[bounds]``
        states them (``velocity``, ``attitude_rate``: the full-state laws fly then), else None."""
        b = self.spec.bounds
        return None if b.velocity is None else np.r_[b.velocity, b.attitude_rate]

    # --- the parts ----------------------------------------------------------------------
    @cached_property
    def vehicle(self) -> QuadrotorConfig:
        return vehicle_of(self.spec).with_wind(self.spec.wind.mean)

    @cached_property
    def turbulence(self) -> Dryden | None:
        """The ``[wind]`` turbulence (``kind = "dryden"``), or None."""
        return dryden_of(self.spec.wind.turbulence(), self.wind_mean, self.reference,
                         self.spec.duration, "wind")

    @cached_property
    def plant(self) -> QuadrotorPlant:
        if not self.cable_payloads:
            return QuadrotorPlant(self.vehicle, turbulence=self.turbulence)
        return SlungQuadrotorPlant(self.vehicle, self.cable_payloads[0].cable,
                                   turbulence=self.turbulence)

    @cached_property
    def cable_payloads(self) -> list[CablePlan]:
        """The ``[[cable_payloads]]`` (at most one), detached at the start."""
        return [CablePlan(name=c.name, cable=Cable(c.length, c.mass, attach=c.attach,
                                                   attached=False, ground_height=c.position[2],
                                                   drag=c.drag, name=c.name),
                          position=np.array(c.position, float), pick_time=c.pick_time,
                          release_time=c.release_time,
                          target_center=None if c.target is None else np.array(c.target, float),
                          target_radius=c.target_radius)
                for c in self.spec.cable_payloads]

    @cached_property
    def reference(self) -> MinimumSnapTrajectory:
        wps = self.spec.waypoints
        return MinimumSnapTrajectory(
            waypoints=np.array([w.position for w in wps]), times=np.array([w.t for w in wps]),
            yaw=np.array([w.yaw for w in wps]), stops=np.array([w.stop for w in wps]),
        )

    @cached_property
    def payloads(self) -> list[PayloadPlan]:
        plans = []
        for p in self.spec.payloads:
            plans.append(PayloadPlan(
                payload=Payload(p.mass, com=p.com, inertia=p.inertia, name=p.name),
                pick_time=p.pick_time, drop_time=p.drop_time, target=None,
                target_center=None if p.target is None else np.array(p.target),
                target_radius=p.target_radius,
            ))
        return plans

    @cached_property
    def events(self) -> list[Event]:
        evs = mission_events([(p.pick_time, p.drop_time, p.payload) for p in self.payloads],
                             self.wind_mean, self.gusts)
        evs += cable_events(self.cable_payloads)
        return sorted(evs + fault_events(self.spec.faults, self.vehicle), key=lambda e: e.time)

    @cached_property
    def world(self) -> W.World:
        obstacles = []
        kinds = {"pipe": W.Pipe, "ring": W.Ring, "box": W.Box, "ground": W.Ground}
        for i, ob in enumerate(self.spec.obstacles):
            fields_ = {k: v for k, v in ob.model_dump().items() if k != "type"}
            if ob.type == "ground":
                fields_.pop("name", None)
            try:
                obstacles.append(kinds[ob.type](**fields_))
            except (TypeError, ValueError) as err:
                raise ConfigError(f"{self.source}: obstacles[{i}] ({ob.type} {ob.name!r}): "
                                  f"{err}") from None
        return W.World(tuple(obstacles))

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Error bounds (lower, upper), shape (6,): position m, attitude rad."""
        k = np.r_[self.spec.bounds.position, self.spec.bounds.attitude]
        return -k, k

    def bounds_for(self, controller) -> tuple[np.ndarray, np.ndarray] | Callable:
        """The bounds a controller is monitored against (its first ``n_error`` components);
        a funnel law (time-varying bounds) is monitored against its own ``k(t)``: the engine
        then reads its :meth:`~blfquad.controllers.base.Controller.error_bounds_at`."""
        if getattr(controller, "time_varying_bounds", False):
            return controller.error_bounds_at
        lo, hi = self.bounds
        if controller.n_error > lo.shape[0]:
            if self.rate_bounds is not None and controller.n_error == 12:
                return controller.error_bounds()  # the full-state law's own z_2 bounds
            raise ConfigError(f"{self.source}: controller {controller.name!r} reports "
                              f"{controller.n_error} errors but the scenario bounds only "
                              f"position and attitude (give [bounds] velocity and "
                              f"attitude_rate for the full-state laws)")
        return lo[: controller.n_error], hi[: controller.n_error]

    def sensor(self):
        """The mission's sensor: perfect state feedback, at ``rates.sensor`` if given, holding
        its last sample through each ``mocap_dropout`` fault."""
        drops, _ = sensor_faults(self.spec.faults, None)
        noise = self.spec.sensor
        if self.spec.rates.sensor is None and not drops and noise is None:
            return None
        from ..sensors.state import QuadrotorSensor

        return QuadrotorSensor(rate=self.spec.rates.sensor, dropouts=drops,
                               **(noise.model_dump() if noise is not None else {}))

    def drop_target(self, plan: PayloadPlan | CablePlan):
        """The fixed disc a payload (rigid or on the cable) should land on."""
        from .payload_drop import DropTarget

        if plan.target_center is None:
            return None
        c = plan.target_center
        center = (float(c[0]), float(c[1]), float(c[2]))
        name = plan.name if isinstance(plan, CablePlan) else plan.payload.name
        return DropTarget(name, center, radius=plan.target_radius)

    com_above_base = 0.0  # payload COM height above its bottom, m (targets are the ground here)

    @property
    def thesis_key(self) -> str:
        """Key of the thesis's published table for this mission (``thesis_results.toml``)."""
        return self.name

    proposed = "rsb"  # the thesis's proposed controller for this mission

    @property
    def wind_mean(self) -> tuple[float, float, float]:
        """Mean wind, world frame, m/s (``[wind] mean``)."""
        return tuple(float(w) for w in self.spec.wind.mean)  # type: ignore[return-value]

    @property
    def gusts(self) -> list[tuple[float, float, tuple]]:
        """``(start s, duration s, velocity (3,) m/s)`` of each ``[wind] gusts`` entry."""
        return gust_tuples(self.spec.wind.gusts)

    def start_pose(self) -> tuple[np.ndarray, float, float, float]:
        """``(position (3,) m, yaw, roll, pitch rad)`` of the start (``[start]``)."""
        st = self.spec.start
        return np.array(st.position, float), float(st.yaw), float(st.roll), float(st.pitch)

    def x0(self) -> np.ndarray:
        """Initial state: at the start with its velocity (rotors at the airframe's hover
        speed); a cable payload rests where its table puts it, the cable slack."""
        x = start_state(self.plant, *self.start_pose(), self.spec.start.velocity)
        if not self.cable_payloads:
            return x
        assert isinstance(self.plant, SlungQuadrotorPlant)
        return self.plant.load_state(x[:L.QX_N], self.cable_payloads[0].position)

    def rates(self) -> dict:
        r = self.spec.rates
        return dict(physics_rate=r.physics, control_rate=r.control, record_rate=r.record)

    def share_parts(self, other) -> bool:
        """Take ``other``'s solved reference and built world if this mission's waypoints,
        obstacles and vehicle file are ``other``'s (a campaign run's mission and its campaign's:
        :func:`blfquad.studies.missions.derive_mission`); whether it did."""
        if not isinstance(other, WaypointMission):
            return False
        a, b = self.spec, other.spec
        if (a.waypoints, a.obstacles, a.vehicle) != (b.waypoints, b.obstacles, b.vehicle):
            return False
        self.__dict__.update(reference=other.reference, world=other.world)
        return True

    # --- checks before flight -------------------------------------------------------------
    def check(self, clearance: bool = True) -> None:
        """Validate what the schema alone cannot: obstacles, the initial error and (unless
        ``clearance`` is false: a mission sharing a checked one's reference and world,
        :meth:`share_parts`) the reference's clearance (the controllers' gains are checked where
        they are built, :func:`blfquad.studies.build_controllers`)."""
        # first, so that a first run compiles the engine beside it (and the reference, which
        # the check below evaluates, in either process)
        self.world.compile_check(shared=[(self.reference.fn, "ref")])
        r0 = self.reference.evaluate(0.0)
        e0 = np.asarray(self.spec.start.position) - r0[L.QR_POS]
        k = np.asarray(self.spec.bounds.position)
        widened = ""
        sch = self.schedules()["position_schedule"]
        if sch is not None:  # the funnel laws start inside k σ(0); the static ones are refused
            k = k * float(sch.factor(0.0)[0])  # by the engine (outcome "infeasible start")
            widened = " at t = 0 of bounds.schedule"
        bad = np.abs(e0) >= k
        if np.any(bad):
            i = int(np.argmax(bad))
            raise ConfigError(
                f"{self.source}: start.position = {list(self.spec.start.position)}: initial "
                f"{'xyz'[i]} error {e0[i]:+.3g} m is outside the bound ±{k[i]:g} m{widened} "
                f"(the reference starts at {r0[L.QR_POS].round(3).tolist()}); the constrained "
                f"problem is infeasible from this start")
        for i, plan in enumerate(self.cable_payloads):
            self._check_cable(i, plan)
        if clearance:
            self.reference_clearance(raise_on_contact=True)

    def _check_cable(self, i: int, plan: CablePlan) -> None:
        """The vehicle, on its reference at ``pick_time``, must be within the cable's length
        of the resting payload (it is hooked on there)."""
        r = self.reference.evaluate(plan.pick_time)
        yaw = float(r[L.QR_YAW])
        rot = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0],
                        [0.0, 0.0, 1.0]])
        anchor = r[L.QR_POS] + rot @ np.asarray(plan.cable.attach)
        dist = float(np.linalg.norm(anchor - plan.position))
        if dist > plan.cable.length:
            raise ConfigError(
                f"{self.source}: cable_payloads[{i}] ({plan.name!r}): at pick_time = "
                f"{plan.pick_time:g} s the reference puts the attach point {dist:.3f} m from "
                f"the payload at {plan.position.round(3).tolist()}, beyond the cable length "
                f"{plan.cable.length:g} m; move the payload, the waypoints or pick_time")
        if plan.position[2] >= anchor[2]:
            raise ConfigError(
                f"{self.source}: cable_payloads[{i}] ({plan.name!r}): position z = "
                f"{plan.position[2]:g} m is not below the attach point (z = {anchor[2]:.3f} m "
                f"at pick_time = {plan.pick_time:g} s)")

    def reference_clearance(self, rate: float = 20.0, raise_on_contact: bool = False) -> dict:
        """Smallest clearance (m) of a level vehicle flying the reference exactly, per obstacle.

        A reference that itself touches an obstacle is a scenario error, not a controller's
        failure: with ``raise_on_contact`` it raises :class:`ConfigError` naming the obstacle and
        the time.
        """
        ts = np.arange(0.0, self.spec.duration + 1e-9, 1.0 / rate)
        refs = self.reference.evaluate(ts)
        x = self.x0()[:L.QX_N]
        worst = {name: (np.inf, 0.0) for name in self.world.obstacle_names()}
        for t, r in zip(ts, refs):
            x[L.QX_POS] = r[L.QR_POS]
            x[L.QX_QUAT] = (np.cos(r[L.QR_YAW] / 2), 0.0, 0.0, np.sin(r[L.QR_YAW] / 2))
            for name, c in self.world.clearances(x, self.vehicle).items():
                if c < worst[name][0]:
                    worst[name] = (c, t)
        if raise_on_contact:
            for name, (c, t) in worst.items():
                if c <= 0.0:
                    raise ConfigError(f"{self.source}: waypoints: the reference itself touches "
                                      f"{name} at t = {t:.2f} s (clearance {c:.3f} m for a level "
                                      f"vehicle); move or add waypoints")
        return {name: c for name, (c, _) in worst.items()}

    def payload_phases(self) -> list[tuple[float, float, QuadrotorConfig]]:
        """``(t_start, t_end, config)`` for each interval with a fixed carried load."""
        loads = [e for e in self.events if e.kind in ("pick", "drop")]
        cuts = sorted({0.0, self.spec.duration, *[e.time for e in loads]})
        phases = []
        for a, b in zip(cuts, cuts[1:]):
            cfg = self.plant.config  # the vehicle (with its cable payload, if any)
            for ev in loads:
                if ev.time <= a:
                    cfg = ev.apply(cfg)
            phases.append((a, b, cfg))
        return phases
