"""The chapter-4 experiment as a simulated mission: follow a ground robot, drop into its tray.

:class:`TrayFile` is the schema of ``scenarios/data/tray.toml`` (or a user's file of the same kind,
loaded by :func:`blfquad.studies.load_mission`); :class:`TrayMission` offers what
:class:`blfquad.studies.Mission` asks (plant, reference, events, world, bounds, sensor, drop
targets, ...):

* the reference is the robot's motion-capture position (:class:`MocapTrackedReference`);
* the vehicle is measured as the mission's ``architecture`` says (:data:`ARCHITECTURES`):
  ``"mocap"`` — :class:`~blfquad.sensors.state.MotionCaptureSensor`, the whole law at
  ``rates.control`` (60 Hz) on the held mocap pose, finite-difference velocity and the gyro;
  ``"onboard"`` — :class:`~blfquad.estimation.OnboardEstimator`, an IMU at ``onboard.imu_rate``
  with a Mahony attitude filter and a position/velocity Kalman filter on the delayed mocap
  position, the law at ``onboard.control_rate`` (attitude/rate loop) with position/velocity
  published at ``onboard.output_rate`` (position loop, default the mocap rate);
* the payload carried from the start is released at ``drop_time`` and must land in a tray that
  moves with the robot (:class:`~blfquad.scenarios.payload_drop.MovingDropTarget`);
* ``[disturbance]``: the mean ``wind``, force ``pushes`` and wind ``gusts`` (the waypoint
  missions' :class:`~blfquad.scenarios.mission.Gust` tables, added to the mean wind), and
  ``[disturbance.turbulence]``: Dryden turbulence on top (``intensity`` or ``w20``, optional
  ``altitude`` and ``airspeed``: a waypoint mission's ``[wind]`` turbulence fields,
  :class:`~blfquad.scenarios.mission.Turbulence`);
* ``[start]`` (default: at rest on the set-point): ``offset`` (m) from the robot's set-point at
  ``t = 0`` and the Euler angles ``roll``, ``pitch``, ``yaw`` (rad), where a campaign's
  ``start.d*`` errors go (:func:`blfquad.campaigns.parameters.run_overrides`).
"""

from __future__ import annotations

from functools import cached_property
from typing import Literal

import numpy as np
from pydantic import Field, StrictBool, model_validator

from .. import layout as L
from ..config import ConfigError, StrictModel, check_flight_size
from ..estimation import OnboardEstimator
from ..models.quadrotor import Payload, QuadrotorPlant
from ..models.turbulence import Dryden
from ..references.tracking import MocapTrackedReference, RobotCircle
from ..sensors.imu import ImuModel
from ..sensors.state import MotionCaptureSensor
from ..sim.simulate import Event
from . import world as W
from .mission import (
    BoundsSchedule,
    EngageTable,
    Fault,
    Gust,
    MissionData,
    NominalModel,
    PayloadPlan,
    Rates,
    Turbulence,
    check_controller_names,
    check_fault_times,
    dryden_of,
    fault_events,
    gust_tuples,
    mission_events,
    sensor_faults,
    start_state,
    vehicle_of,
)

Vec3 = tuple[float, float, float]


class _TrayRates(Rates):
    physics: int = Field(1200, gt=0)  # a multiple of the 60 Hz capture rate
    control: int = Field(60, gt=0)
    record: int = Field(60, gt=0)


class _Bounds(StrictModel):
    position: Vec3
    attitude: Vec3
    velocity: Vec3
    attitude_rate: Vec3
    schedule: BoundsSchedule | None = None  # funnel laws only (scenarios.mission, docs/funnel.md)

    @model_validator(mode="after")
    def _pos(self):
        for name in ("position", "attitude", "velocity", "attitude_rate"):
            if min(getattr(self, name)) <= 0:
                raise ValueError(f"bounds.{name} must be > 0, got {list(getattr(self, name))}")
        return self


class _Robot(StrictModel):
    center: tuple[float, float] = (0.0, 0.0)
    radius: float = Field(1.0, gt=0)
    period: float = Field(35.0, gt=0)
    rounds: float = Field(2.0, gt=0)
    start: float = Field(2.0, ge=0)
    ramp: float = Field(3.0, gt=0)


class _Mocap(StrictModel):
    rate: int = Field(60, gt=0)
    latency_samples: int = Field(1, ge=0)
    std_position: float = Field(5e-4, ge=0)
    std_attitude: float = Field(2e-3, ge=0)
    velocity_cutoff: float = Field(8.0, gt=0)
    rate_cutoff: float = Field(15.0, gt=0)
    gyro: StrictBool = True
    std_gyro: float = Field(3e-3, ge=0)
    reference_window: int = Field(9, ge=3)
    # the robot set-point's derivatives: "lsq" window fit, "kf" constant-acceleration Kalman
    # filter (predicted over the latency), "auto": lsq for architecture "mocap", kf for "onboard"
    reference_filter: Literal["auto", "lsq", "kf"] = "auto"
    reference_jerk: float = Field(0.05, gt=0)  # m²/s⁵, the KF's white-jerk density


#: The named vehicle-measurement architectures of the tray mission (see module docstring).
ARCHITECTURES = {
    "mocap": "single rate: the whole law at rates.control on the held mocap pose, "
             "finite-difference velocity, gyro rates",
    "onboard": "two rate: IMU + Mahony attitude and rate loop at onboard.control_rate, "
               "position/velocity Kalman filter (latency re-propagated) published to the "
               "position loop at onboard.output_rate",
}


class _Onboard(StrictModel):
    imu_rate: int = Field(600, gt=0)        # Hz, the IMU and the estimators
    control_rate: int = Field(600, gt=0)    # Hz, the attitude/rate loop (the law's call rate)
    output_rate: int | None = Field(None, gt=0)  # Hz, position/velocity to the position loop
    k_p: float = Field(1.0, ge=0)           # Mahony gains, rad/s and rad/s²
    k_i: float = Field(0.05, ge=0)
    use_heading: StrictBool = True          # yaw from the delivered mocap heading
    kf_std_accel: float | None = Field(None, gt=0)  # m/s² per IMU step
    gyro_bias: Vec3 | None = None           # rad/s; None: drawn within the datasheet tolerance
    accel_bias: Vec3 | None = None          # m/s²; None: drawn within the datasheet tolerance


class _Payload(StrictModel):
    name: str = "payload"
    mass: float = Field(gt=0)
    com: Vec3 = (0.0, 0.0, 0.0)
    inertia: Vec3 = (0.0, 0.0, 0.0)
    drop_time: float = Field(gt=0)
    com_above_base: float = Field(0.0, ge=0)


class _Tray(StrictModel):
    height: float = Field(ge=0)
    half_size: tuple[float, float]


class _Push(StrictModel):
    start: float = Field(ge=0)
    duration: float = Field(gt=0)
    force: Vec3


class _Disturbance(StrictModel):
    wind: Vec3 = (0.0, 0.0, 0.0)    # m/s, world: the mean wind
    pushes: list[_Push] = []
    gusts: list[Gust] = []          # wind steps on top of the mean (as a waypoint mission's)
    turbulence: Turbulence | None = None  # Dryden turbulence on top (a waypoint [wind]'s fields)


class _Start(StrictModel):
    """The initial state: hovering at the robot's set-point at ``t = 0`` plus ``offset`` (m,
    world), with the Euler angles ``roll``, ``pitch``, ``yaw`` (rad; the set-point's yaw is 0)."""

    offset: Vec3 = (0.0, 0.0, 0.0)
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0

    @model_validator(mode="after")
    def _finite(self):
        for name in ("offset", "roll", "pitch", "yaw"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise ValueError(f"start.{name} must be finite, got {getattr(self, name)}")
        return self


class TrayFile(StrictModel):
    """Schema of a tray scenario file (see ``scenarios/data/tray.toml``)."""

    name: str
    description: str = ""
    duration: float = Field(gt=0)
    vehicle: str = "x450"
    controllers: list[str] = ["fsblf", "smc"]
    altitude: float = Field(1.2, gt=0)
    rates: _TrayRates = _TrayRates()
    bounds: _Bounds
    robot: _Robot = _Robot()
    mocap: _Mocap = _Mocap()
    architecture: Literal["mocap", "onboard"] = "mocap"
    onboard: _Onboard = _Onboard()
    payload: _Payload
    tray: _Tray
    disturbance: _Disturbance = _Disturbance()
    start: _Start = _Start()
    nominal: NominalModel = NominalModel(mass=1.5, inertia=(0.02, 0.02, 0.04))
    gains: dict[str, dict] = {}
    seed: int = Field(0, ge=0)
    faults: list[Fault] = []
    engage: EngageTable = EngageTable(time=0.0)
    #: how the rotors desaturate (models.rotors): default the vehicle file's [rotors] allocation
    allocation: Literal["clip", "attitude-priority"] | None = None

    @model_validator(mode="before")
    @classmethod
    def _name_the_architecture(cls, data):
        # the description printed by ``blfquad run`` says which architecture flies
        if not isinstance(data, dict) or not isinstance(data.get("description", ""), str):
            return data
        desc = data.get("description", "")
        if "[architecture: " in desc:  # already named (a re-validated spec)
            return data
        arch = data.get("architecture", cls.model_fields["architecture"].default)
        loops = ""
        try:
            if arch == "onboard":
                o = data.get("onboard", {})
                o = o if isinstance(o, dict) else o.model_dump()
                m = data.get("mocap", {})
                m = m if isinstance(m, dict) else m.model_dump()
                imu = o.get("imu_rate", _Onboard.model_fields["imu_rate"].default)
                inner = o.get("control_rate", _Onboard.model_fields["control_rate"].default)
                outer = o.get("output_rate") or m.get("rate", _Mocap.model_fields["rate"].default)
                loops = f"; IMU {imu} Hz, attitude loop {inner} Hz, position loop {outer} Hz"
            elif arch == "mocap":
                r = data.get("rates", {})
                r = r if isinstance(r, dict) else r.model_dump()
                control = r.get("control", _TrayRates.model_fields["control"].default)
                loops = f"; whole law {control} Hz"
        except (AttributeError, TypeError):  # malformed tables: the field validators say why
            loops = ""
        return {**data, "description": f"{desc} [architecture: {arch}{loops}]".strip()}

    @model_validator(mode="after")
    def _consistent(self):
        check_controller_names(list(self.controllers) + list(self.gains))
        if not self.controllers:
            raise ValueError("controllers = []: name at least one controller to fly")
        if len(set(self.controllers)) != len(self.controllers):
            raise ValueError(f"controllers must be unique, got {self.controllers}")
        check_flight_size(self.duration, self.rates.physics, self.rates.record,
                          whole_steps=True)
        check_fault_times(self.faults, self.duration)
        if self.architecture != "onboard" and any(f.kind == "imu_bias" for f in self.faults):
            raise ValueError("faults: an 'imu_bias' fault needs an IMU: architecture = "
                             "\"onboard\"")
        if self.architecture == "onboard":
            o, ph = self.onboard, self.rates.physics
            for name, v in (("imu_rate", o.imu_rate), ("control_rate", o.control_rate)):
                if ph % v:
                    raise ValueError(f"onboard.{name} = {v} Hz does not divide rates.physics = "
                                     f"{ph} Hz")
            for name, v in (("mocap.rate", self.mocap.rate),
                            ("onboard.output_rate", o.output_rate or self.mocap.rate)):
                if o.imu_rate % v:
                    raise ValueError(f"{name} = {v} Hz must divide onboard.imu_rate = "
                                     f"{o.imu_rate} Hz")
        if self.rates.control % self.mocap.rate:  # the "mocap" architecture's rate, always checked
            raise ValueError(f"rates.control = {self.rates.control} Hz must be a multiple of "
                             f"mocap.rate = {self.mocap.rate} Hz (the gyro is read at every "
                             f"control step, the cameras every few)")
        return self


class TrayMission(MissionData):
    """The chapter-4 experiment as data (see module docstring); :mod:`blfquad.studies` flies it."""

    kind = "tray"
    proposed = "fsblf"  # the thesis's proposed controller for this mission
    thesis_key = "experiment"  # its table in ``thesis_results.toml``

    spec: TrayFile

    @cached_property
    def robot(self) -> RobotCircle:
        r = self.spec.robot
        return RobotCircle(tuple(r.center), r.radius, r.period, r.rounds, r.start, r.ramp)

    @cached_property
    def payload(self) -> Payload:
        p = self.spec.payload
        return Payload(p.mass, com=p.com, inertia=p.inertia, name=p.name)

    @cached_property
    def vehicle(self):
        """The airframe at the start: wind set, payload attached."""
        return vehicle_of(self.spec).with_wind(self.spec.disturbance.wind) \
            .with_payload(self.payload)

    @cached_property
    def turbulence(self) -> Dryden | None:
        """The ``[disturbance.turbulence]`` Dryden turbulence, or None."""
        return dryden_of(self.spec.disturbance.turbulence, self.wind_mean, self.reference,
                         self.spec.duration, "disturbance.turbulence")

    @cached_property
    def plant(self) -> QuadrotorPlant:
        return QuadrotorPlant(self.vehicle, turbulence=self.turbulence)

    @cached_property
    def reference(self) -> MocapTrackedReference:
        m = self.spec.mocap
        return MocapTrackedReference(self.robot, self.spec.altitude, self.spec.duration + 1.0,
                                     m.rate, m.latency_samples, m.std_position,
                                     m.reference_window, seed=self.spec.seed,
                                     estimator=self.reference_filter,
                                     jerk_density=m.reference_jerk)

    @property
    def architecture(self) -> str:
        """The vehicle-measurement architecture flown (a key of :data:`ARCHITECTURES`)."""
        return self.spec.architecture

    @property
    def reference_filter(self) -> str:
        """``"lsq"`` or ``"kf"``: how the robot set-point's derivatives are estimated."""
        f = self.spec.mocap.reference_filter
        if f == "auto":
            return "kf" if self.spec.architecture == "onboard" else "lsq"
        return f

    def architecture_text(self) -> str:
        """One line: the architecture, its loops' rates and the set-point filter."""
        if self.spec.architecture == "onboard":
            o = self.spec.onboard
            rates = (f"IMU {o.imu_rate} Hz, attitude loop {o.control_rate} Hz, position loop "
                     f"{o.output_rate or self.spec.mocap.rate} Hz")
        else:
            rates = f"whole law {self.spec.rates.control} Hz"
        return (f"architecture {self.spec.architecture!r} ({rates}, mocap "
                f"{self.spec.mocap.rate} Hz + {self.spec.mocap.latency_samples} sample(s) "
                f"latency, set-point filter {self.reference_filter})")

    def sensor(self) -> MotionCaptureSensor | OnboardEstimator:
        m = self.spec.mocap
        drops, jumps = sensor_faults(self.spec.faults, self.spec.architecture)
        if self.spec.architecture == "onboard":
            o = self.spec.onboard
            imu = ImuModel(o.imu_rate, gyro_bias=o.gyro_bias, accel_bias=o.accel_bias,
                           bias_jumps=jumps)
            return OnboardEstimator(imu, m.rate, m.latency_samples, m.std_position,
                                    m.std_attitude, output_rate=o.output_rate, k_p=o.k_p,
                                    k_i=o.k_i, use_heading=o.use_heading,
                                    kf_std_accel=o.kf_std_accel, dropouts=drops)
        return MotionCaptureSensor(m.rate, m.latency_samples, m.std_position, m.std_attitude,
                                   m.velocity_cutoff, m.rate_cutoff, m.gyro, m.std_gyro,
                                   call_rate=self.spec.rates.control, dropouts=drops)

    @cached_property
    def payloads(self) -> list[PayloadPlan]:
        p = self.spec.payload
        return [PayloadPlan(self.payload, 0.0, p.drop_time, None, None, 0.0)]

    def drop_target(self, plan: PayloadPlan):
        """The tray, moving with the robot (floor at ``tray.height``)."""
        from .payload_drop import MovingDropTarget

        h = self.spec.tray.height

        def surface(t):
            return (np.r_[self.robot.position(t), h], np.r_[self.robot.velocity(t), 0.0])

        hx, hy = self.spec.tray.half_size
        return MovingDropTarget(plan.payload.name, surface, half_size=(float(hx), float(hy)))

    @property
    def com_above_base(self) -> float:
        return self.spec.payload.com_above_base

    @cached_property
    def events(self) -> list[Event]:
        def release(name):  # one closure per event: config -> config
            return lambda c: c.without_payload(name)

        def push_on(force):
            return lambda c: c.with_external(force=force)

        def push_off(c):
            return c.with_external()

        name = self.payload.name
        evs = [Event(self.spec.payload.drop_time, release(name), f"drop {name}",
                     kind="drop", payload=name)]
        for push in self.spec.disturbance.pushes:
            evs.append(Event(push.start, push_on(push.force), "push on", kind="push"))
            evs.append(Event(push.start + push.duration, push_off, "push off", kind="push"))
        evs += mission_events([], self.wind_mean, self.gusts)  # the gusts, as a waypoint mission's
        return sorted(evs + fault_events(self.spec.faults, self.vehicle), key=lambda e: e.time)

    @property
    def wind_mean(self) -> tuple[float, float, float]:
        """Mean wind, world frame, m/s (``[disturbance] wind``)."""
        return tuple(float(w) for w in self.spec.disturbance.wind)  # type: ignore[return-value]

    @property
    def gusts(self) -> list[tuple[float, float, tuple]]:
        """``(start s, duration s, velocity (3,) m/s)`` of each ``[disturbance] gusts`` entry."""
        return gust_tuples(self.spec.disturbance.gusts)

    @cached_property
    def world(self) -> W.World:
        return W.World((W.Ground(0.0),))

    @property
    def bounds(self):
        """(lower, upper), shape (6,): position m, attitude rad."""
        b = self.spec.bounds
        k = np.r_[b.position, b.attitude]
        return -k, k

    @property
    def rate_bounds(self) -> np.ndarray:
        """The thesis's velocity (m/s) and Euler-rate (rad/s) bounds ``k̇``, shape (6,)."""
        b = self.spec.bounds
        return np.r_[b.velocity, b.attitude_rate]

    def bounds_for(self, controller):
        """Position/attitude bounds, plus the full-state law's own ``z_2`` bounds for it (a
        funnel law: its own time-varying ``k(t)``, ``Controller.error_bounds_at``)."""
        if getattr(controller, "time_varying_bounds", False):
            return controller.error_bounds_at
        if controller.n_error == 12:
            return controller.error_bounds()
        lo, hi = self.bounds
        return lo[: controller.n_error], hi[: controller.n_error]

    def start_pose(self) -> tuple[np.ndarray, float, float, float]:
        """``(position (3,) m, yaw, roll, pitch rad)`` of the start: the set-point at ``t = 0``
        plus ``[start] offset``, the ``[start]`` angles."""
        st = self.spec.start
        pos = self.reference.evaluate(0.0)[L.QR_POS] + np.asarray(st.offset, float)
        return pos, float(st.yaw), float(st.roll), float(st.pitch)

    def x0(self) -> np.ndarray:
        """Hovering at :meth:`start_pose`, at rest."""
        return start_state(self.plant, *self.start_pose())

    def rates(self) -> dict:
        r = self.spec.rates
        control = r.control if self.spec.architecture == "mocap" else self.spec.onboard.control_rate
        return dict(physics_rate=r.physics, control_rate=control, record_rate=r.record)

    def check(self) -> None:
        """Validate what the schema alone cannot (see :meth:`check_start`)."""
        self.check_start()

    def check_start(self) -> None:
        """Refuse a start whose velocity or Euler-rate error is outside ``k̇`` (the engine checks
        the position and attitude errors and the full-state law's ``z_2``), naming the state."""
        from ..controllers.attitude import euler_rates
        from ..rotations import quat_to_euler_np

        x0, r0 = self.x0(), self.reference.evaluate(0.0)
        eul = quat_to_euler_np(x0[L.QX_QUAT])
        qdot = np.empty(3)
        euler_rates(eul[0], eul[1], np.ascontiguousarray(x0[L.QX_OMEGA]), qdot)
        qdot[2] -= r0[L.QR_YAW_RATE]  # the desired roll/pitch rates start at zero (filter at rest)
        err = np.r_[x0[L.QX_VEL] - r0[L.QR_VEL], qdot]
        names = ("vx", "vy", "vz", "phi_rate", "theta_rate", "psi_rate")
        for name, e, k in zip(names, err, self.rate_bounds):
            if abs(e) >= k:
                raise ConfigError(f"{self.source}: the initial {name} error {e:+.3g} is outside "
                                  f"its bound ±{k:g}: the constrained problem is infeasible "
                                  f"from this start")

    def payload_phases(self):
        """``(t_start, t_end, config)`` with and without the payload."""
        t = self.spec.payload.drop_time
        return [(0.0, t, self.vehicle), (t, self.spec.duration,
                                         self.vehicle.without_payload(self.payload.name))]
