"""Quadrotor plant: Newton–Euler rigid body, four rotors with motor lag, rotor drag, payloads.

This is the *simulated vehicle*.  Controllers never see these equations; they use their own
nominal model (``m̄``, ``J̄``) and measurements.

Dynamics (state layout in :mod:`blfquad.layout`).  The state holds the body origin O (the
airframe's geometric centre).  With composite mass ``m``, COM offset ``c`` from O (body axes),
inertia ``I_c`` about the COM and rotation ``R`` (body -> world)::

    F = R Σ_i (f_i e3 + h_i) - m g e3 + F_ext                  (world)
    τ_c = Σ_i [(r_i - c) × (f_i e3 + h_i) - s_i k_m f_i e3 + ℓ_i] + τ_ext   (body, about COM)
    ω̇ = I_c⁻¹ (τ_c - ω × I_c ω)
    p̈_O = F / m - R (ω̇ × c + ω × (ω × c))
    q̇ = ½ q ⊗ (0, ω)
    ẇ_i = (clip(w_cmd,i) - w_i) / τ_i,   τ_i = τ_up if w_cmd,i > w_i else τ_down

with thrust ``f_i = η_i k_f w_i²`` (``η_i`` the rotor's thrust efficiency, 1 unless a fault
lowers it) at hub ``r_i``, spin direction ``s_i`` (+1 CCW seen from above, so
a CCW rotor's reaction torque is -z, as in RotorS), rotor drag (H-force)
``h_i = -|w_i| c_d v⊥,i`` and rolling moment ``ℓ_i = -|w_i| c_r v⊥,i`` where ``v⊥,i`` is the hub's
airspeed (ground velocity minus wind, body axes) without its rotor-axis component — the RotorS
``gazebo_motor_model`` aerodynamics, so wind reaches the vehicle through airspeed.  A COM offset
makes the thrusts' moment arms about the COM unequal: the gravity torque of an off-centre payload.

Options of identified models (drone-models' Crazyflies, ``vehicles/cf*.toml``), each off by
default (and then the equations above hold bit for bit):

- a thrust polynomial ``f_i = η_i (k_f w² + k_1 w + k_0)`` (``thrust_linear``, ``thrust_offset``);
- a reaction-torque polynomial ``η_i (c_0 + c_1 w + c_2 w²)`` in place of ``k_m f_i``
  (``reaction_torque``);
- speed-dependent motor lag ``ẇ_i = (c - w)(1 + κ (c + w - 2 w_ref)) / τ_i``, i.e.
  ``a (c - w) + b (c² - w²)`` (``speed_coupling`` κ up/down, ``reference_speed`` w_ref);
- linear body drag ``-D v_b`` on O's airspeed, applied at O (``linear_drag``, diagonal D);
- rotor inertia ``J_r`` (``rotor_inertia``): the spin-up reaction ``-s_i J_r ẇ_i e3`` and the
  gyroscopic moment ``-ω × (J_r Σ s_i w_i e3)`` about the COM.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numba import carray, njit
from pydantic import Field, field_validator, model_validator

from .. import layout as L
from .._cache import note_read
from ..config import ConfigError, StrictModel, load_toml
from ..constants import GRAVITY
from ..rotations import quat_to_rot_scalars
from ..sim.scratch import borrowed, lane, stack_f64
from .base import Plant
from .rotors import ALLOCATIONS
from .turbulence import turbulence_at

_VEHICLES = resources.files("blfquad.models") / "vehicles"


# ---------------------------------------------------------------------------------------------
# configuration
# ---------------------------------------------------------------------------------------------
class _BodyFile(StrictModel):
    mass: float = Field(gt=0)
    inertia: tuple[float, float, float]
    arm_length: float = Field(gt=0)
    rotor_offset_top: float = 0.0
    rotor_radius: float = Field(gt=0)
    height: float = Field(gt=0)
    #: N/(m/s), body axes: a force -d_k v_k on O's airspeed (drone-models' drag_matrix); off = 0
    linear_drag: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @field_validator("linear_drag")
    @classmethod
    def _nonnegative(cls, v):
        if min(v) < 0:
            raise ValueError(f"every linear drag coefficient must be >= 0 N/(m/s), got {list(v)}")
        return v

    @field_validator("inertia")
    @classmethod
    def _positive(cls, v):
        if min(v) <= 0:
            raise ValueError("every principal inertia must be > 0 kg m^2")
        return v


class _RotorFile(StrictModel):
    directions: tuple[int, int, int, int]
    motor_constant: float = Field(gt=0)
    #: thrust = motor_constant w² + thrust_linear w + thrust_offset (N; w in rad/s)
    thrust_linear: float = 0.0
    thrust_offset: float = 0.0
    moment_constant: float = Field(gt=0)
    #: reaction torque c0 + c1 w + c2 w² (N·m) in place of moment_constant × thrust; the
    #: allocator (what the flight software knows) still uses moment_constant
    reaction_torque: tuple[float, float, float] | None = None
    #: either a time constant (s) or rates [a, b]: w' = a (c - w) + b (c² - w²), per direction
    time_constant_up: float | None = Field(None, gt=0)
    time_constant_down: float | None = Field(None, gt=0)
    speed_rate_up: tuple[float, float] | None = None
    speed_rate_down: tuple[float, float] | None = None
    #: kg m², each rotor (propeller + motor bell) about its axis: gyroscopic and spin-up torques
    rotor_inertia: float = Field(0.0, ge=0)
    max_rot_velocity: float = Field(gt=0)
    min_rot_velocity: float = Field(ge=0)
    rotor_drag_coefficient: float = Field(ge=0)
    rolling_moment_coefficient: float = Field(ge=0)
    #: how the rotors' speed limits are met (blfquad.models.rotors): "clip" each rotor alone,
    #: or "attitude-priority" (roll/pitch, then collective, then yaw)
    allocation: Literal["clip", "attitude-priority"] = "clip"

    @field_validator("directions")
    @classmethod
    def _signs(cls, v):
        if any(d not in (-1, 1) for d in v) or sum(v) != 0:
            raise ValueError("directions must be +1/-1 with two of each")
        return v

    @model_validator(mode="after")
    def _range(self):
        if self.min_rot_velocity >= self.max_rot_velocity:
            raise ValueError(
                f"min_rot_velocity {self.min_rot_velocity} must be below "
                f"max_rot_velocity {self.max_rot_velocity}"
            )
        for way in ("up", "down"):
            tau, rate = getattr(self, f"time_constant_{way}"), getattr(self, f"speed_rate_{way}")
            if (tau is None) == (rate is None):
                raise ValueError(f"give either time_constant_{way} (s) or speed_rate_{way} "
                                 f"([a, b]), not {'both' if tau is not None else 'neither'}")
            if rate is not None and (min(rate) < 0 or max(rate) <= 0):
                raise ValueError(f"speed_rate_{way} must be [a, b] with a, b >= 0 and one > 0, "
                                 f"got {list(rate)}")
        return self


class _VehicleFile(StrictModel):
    name: str
    layout: Literal["plus", "x"]
    body: _BodyFile
    rotors: _RotorFile


@dataclass(frozen=True)
class Payload:
    """A rigid payload carried by the vehicle.

    Parameters
    ----------
    mass : float
        kg, > 0.
    com : tuple of 3 float
        Payload centre of mass relative to O in body axes, m (e.g. ``(0.02, 0, -0.1)`` for a
        box hanging 10 cm below with a 2 cm forward offset).
    inertia : tuple of 3 float
        Principal inertia about the payload's own COM, kg·m²; default a point mass.
    name : str
        Label for tables.
    """

    mass: float
    com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inertia: tuple[float, float, float] = (0.0, 0.0, 0.0)
    name: str = "payload"

    def __post_init__(self):
        if not np.isfinite(self.mass) or self.mass <= 0:
            raise ValueError(f"Payload.mass must be > 0 kg, got {self.mass}")
        if len(self.com) != 3 or not np.all(np.isfinite(self.com)):
            raise ValueError(f"Payload.com must be 3 finite numbers (m), got {self.com}")
        if len(self.inertia) != 3 or min(self.inertia) < 0:
            raise ValueError(f"Payload.inertia must be 3 numbers >= 0 (kg m^2), got {self.inertia}")


@dataclass(frozen=True)
class QuadrotorConfig:
    """Physical parameters of a quadrotor and its current payload and surroundings.

    All values SI; see ``vehicles/*.toml`` for sources.  ``payloads`` are attached rigidly;
    ``wind`` (world, m/s), ``force_ext`` (world, N, at the COM) and ``torque_ext`` (body, N·m)
    are the exogenous inputs that events switch (gusts, pushes).  ``allocation`` is how the
    actuator stage keeps the rotors inside ``[min_rot_velocity, max_rot_velocity]``: ``"clip"``
    each rotor alone or ``"attitude-priority"`` (see :mod:`blfquad.models.rotors`).
    """

    name: str
    layout: str
    mass: float
    inertia: tuple[float, float, float]
    arm_length: float
    rotor_offset_top: float
    rotor_radius: float
    height: float
    directions: tuple[int, int, int, int]
    motor_constant: float
    moment_constant: float
    time_constant_up: float
    time_constant_down: float
    max_rot_velocity: float
    min_rot_velocity: float
    rotor_drag_coefficient: float
    rolling_moment_coefficient: float
    gravity: float = GRAVITY
    payloads: tuple[Payload, ...] = ()
    wind: tuple[float, float, float] = (0.0, 0.0, 0.0)
    force_ext: tuple[float, float, float] = (0.0, 0.0, 0.0)
    torque_ext: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: thrust efficiency of each rotor (1 healthy, 0.8 a rotor that lost 20 % of its thrust,
    #: 0 a rotor gone): multiplies its thrust and hence its reaction torque
    rotor_efficiency: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    #: the speed (rad/s) each rotor is stuck at whatever its command (a stuck motor or ESC: its
    #: own dynamics still drive it there), -1 a free rotor
    rotor_stuck: tuple[float, float, float, float] = (-1.0, -1.0, -1.0, -1.0)
    #: the actuator stage's allocation: "clip" or "attitude-priority" (models.rotors.ALLOCATIONS)
    allocation: str = "clip"
    # --- options of identified models (drone-models' Crazyflies); the defaults are "off" and
    # leave the plant's equations as they were, bit for bit
    #: N/(rad/s) and N: thrust = motor_constant w² + thrust_linear w + thrust_offset
    thrust_linear: float = 0.0
    thrust_offset: float = 0.0
    #: (c0, c1, c2): reaction torque c0 + c1 w + c2 w² (N·m) instead of moment_constant × thrust
    reaction_torque: tuple[float, float, float] | None = None
    #: (κ_up, κ_down), 1/(rad/s): w' = (c - w)(1 + κ (c + w - 2 w_ref)) / τ, so τ is the time
    #: constant of small steps about ``w_ref`` (``reference_speed``, rad/s)
    speed_coupling: tuple[float, float] = (0.0, 0.0)
    reference_speed: float = 0.0
    #: N/(m/s), body axes: force -d_k v_k on O's airspeed, applied at O
    linear_drag: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: kg·m², each rotor about its spin axis (gyroscopic torque and spin-up reaction)
    rotor_inertia: float = 0.0

    def __post_init__(self):
        if self.allocation not in ALLOCATIONS:
            raise ValueError(f"QuadrotorConfig.allocation must be one of {list(ALLOCATIONS)}, "
                             f"got {self.allocation!r}")
        slope = 2.0 * self.motor_constant * self.min_rot_velocity + self.thrust_linear
        if self.has_thrust_polynomial() and (
                slope <= 0 or self.rotor_thrust(self.min_rot_velocity) < 0):
            raise ValueError(
                f"QuadrotorConfig: the thrust motor_constant w² + thrust_linear w + "
                f"thrust_offset = {self.motor_constant} w² + {self.thrust_linear} w + "
                f"{self.thrust_offset} must be >= 0 and rising from min_rot_velocity "
                f"{self.min_rot_velocity} rad/s (its slope there is {slope} N/(rad/s))")
        if min(self.speed_coupling) < 0 or min(self.linear_drag) < 0 or self.rotor_inertia < 0:
            raise ValueError(f"QuadrotorConfig: speed_coupling {self.speed_coupling}, linear_drag "
                             f"{self.linear_drag} and rotor_inertia {self.rotor_inertia} must be "
                             f">= 0")

    # --- derived quantities -------------------------------------------------------------
    def rotor_positions(self) -> np.ndarray:
        """Hub positions from O in body axes, shape (4, 3), m (rotor order of ``directions``)."""
        a, h = self.arm_length, self.rotor_offset_top
        if self.layout == "plus":  # front, left, back, right
            xy = [(a, 0.0), (0.0, a), (-a, 0.0), (0.0, -a)]
        else:  # X: front-left, back-left, back-right, front-right
            d = a / np.sqrt(2.0)
            xy = [(d, d), (-d, d), (-d, -d), (d, -d)]
        return np.array([[px, py, h] for px, py in xy])

    def total_mass(self) -> float:
        """Airframe plus payloads, kg."""
        return self.mass + sum(p.mass for p in self.payloads)

    def com(self) -> np.ndarray:
        """Composite centre of mass from O in body axes, shape (3,), m."""
        m = self.total_mass()
        return sum((p.mass * np.asarray(p.com) for p in self.payloads), np.zeros(3)) / m

    def inertia_about_com(self) -> np.ndarray:
        """Composite inertia about the composite COM, body axes, shape (3, 3), kg·m²."""
        c = self.com()

        def shifted(mass, inertia_diag, at):
            d = np.asarray(at, float) - c
            return np.diag(inertia_diag) + mass * (d @ d * np.eye(3) - np.outer(d, d))

        total = shifted(self.mass, self.inertia, np.zeros(3))
        for p in self.payloads:
            total = total + shifted(p.mass, p.inertia, p.com)
        return total

    def has_thrust_polynomial(self) -> bool:
        """Whether the thrust has a linear or constant term (else it is ``k_f w²``)."""
        return self.thrust_linear != 0.0 or self.thrust_offset != 0.0

    def rotor_thrust(self, w):
        """Thrust of one healthy rotor at speed ``w`` (rad/s, scalar or array), N."""
        w = np.asarray(w, float)
        return self.motor_constant * w * w + self.thrust_linear * w + self.thrust_offset

    def rotor_speed_for_thrust(self, f):
        """The rotor speed (rad/s) whose thrust is ``f`` (N, scalar or array): the larger root
        of the thrust polynomial, ``sqrt(f / k_f)`` for a plain ``k_f w²``."""
        f = np.asarray(f, float)
        kf, k1 = self.motor_constant, self.thrust_linear
        if not self.has_thrust_polynomial():
            return np.sqrt(f / kf)
        return (-k1 + np.sqrt(k1 * k1 + 4.0 * kf * (f - self.thrust_offset))) / (2.0 * kf)

    def hover_rotor_speed(self) -> float:
        """Rotor speed at which four rotors carry the total weight, rad/s."""
        if not self.has_thrust_polynomial():
            return float(np.sqrt(self.total_mass() * self.gravity / (4 * self.motor_constant)))
        return float(self.rotor_speed_for_thrust(self.total_mass() * self.gravity / 4.0))

    # --- modified copies (what events apply) ------------------------------------------------
    def with_payload(self, payload: Payload) -> QuadrotorConfig:
        """A copy with ``payload`` attached."""
        return dataclasses.replace(self, payloads=self.payloads + (payload,))

    def without_payload(self, name: str) -> QuadrotorConfig:
        """A copy with the payload called ``name`` released."""
        kept = tuple(p for p in self.payloads if p.name != name)
        if len(kept) == len(self.payloads):
            carried = [p.name for p in self.payloads]
            raise ValueError(f"no payload named {name!r} is attached (carried: {carried})")
        return dataclasses.replace(self, payloads=kept)

    def with_wind(self, wind) -> QuadrotorConfig:
        """A copy with wind velocity ``wind`` (world, m/s)."""
        return dataclasses.replace(self, wind=_vec3(wind, "wind"))

    def with_rotor_efficiency(self, index: int, efficiency: float) -> QuadrotorConfig:
        """A copy whose rotor ``index`` (0..3, order of ``directions``) produces ``efficiency``
        (0..1) of its nominal thrust (a rotor fault)."""
        if not np.isfinite(efficiency) or not 0.0 <= efficiency <= 1.0:
            raise ValueError(f"rotor efficiency must be within [0, 1], got {efficiency!r}")
        return self._with_rotor("rotor_efficiency", index, efficiency)

    def with_rotor_stuck(self, index: int, speed: float) -> QuadrotorConfig:
        """A copy whose rotor ``index`` (0..3) is stuck: driven to ``speed`` (rad/s, within the
        rotors' ``[min_rot_velocity, max_rot_velocity]``) whatever it is commanded (a stuck
        motor or ESC fault); ``speed = -1`` frees it again."""
        lo, hi = self.min_rot_velocity, self.max_rot_velocity
        if speed != -1.0 and not (np.isfinite(speed) and lo <= speed <= hi):
            raise ValueError(f"stuck rotor speed must be within [{lo:g}, {hi:g}] rad/s (or -1: "
                             f"free), got {speed!r}")
        return self._with_rotor("rotor_stuck", index, speed)

    def _with_rotor(self, name: str, index: int, value: float) -> QuadrotorConfig:
        """A copy with rotor ``index`` (0..3, checked) of the per-rotor field ``name`` set to
        ``value``."""
        if isinstance(index, bool) or int(index) != index or not 0 <= index <= 3:
            raise ValueError(f"rotor index must be 0, 1, 2 or 3, got {index!r}")
        values = list(getattr(self, name))
        values[int(index)] = float(value)
        changes: dict[str, Any] = {name: (values[0], values[1], values[2], values[3])}
        return dataclasses.replace(self, **changes)

    def with_external(self, force=(0.0, 0.0, 0.0), torque=(0.0, 0.0, 0.0)) -> QuadrotorConfig:
        """A copy with an external force (world, N) and torque (body, N·m)."""
        return dataclasses.replace(
            self, force_ext=_vec3(force, "force_ext"), torque_ext=_vec3(torque, "torque_ext")
        )


def _vec3(v, name) -> tuple[float, float, float]:
    a = np.asarray(v, float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be 3 finite numbers, got {v!r}")
    return (float(a[0]), float(a[1]), float(a[2]))


def load_vehicle(name_or_path: str | Path = "pelican") -> QuadrotorConfig:
    """Load a vehicle parameter file (a packaged name such as ``"pelican"`` or a TOML path)."""
    path = Path(name_or_path)
    if path.suffix != ".toml":
        candidate = _VEHICLES / f"{name_or_path}.toml"
        if not candidate.is_file():
            known = sorted(p.name.removesuffix(".toml") for p in _VEHICLES.iterdir()
                           if p.name.endswith(".toml"))
            raise ConfigError(f"vehicle {name_or_path!r} is not packaged (known: {known})")
        path = Path(str(candidate))
    # A vehicle file is read once per process (QuadrotorConfig is immutable, so the same object
    # serves every caller); a file changed on disk since is read again.
    try:
        st = path.stat()
        key: tuple | None = (str(path.resolve()), st.st_mtime_ns, st.st_size)
    except OSError:
        key = None  # load_toml reports the missing file
    if key is not None and key in _VEHICLE_CACHE:
        note_read(path)  # read before, in this process: a result kept now depends on it too
        return _VEHICLE_CACHE[key]
    cfg = _read_vehicle(path)
    if key is not None:
        _VEHICLE_CACHE[key] = cfg
    return cfg


_VEHICLE_CACHE: dict[tuple, QuadrotorConfig] = {}


def _read_vehicle(path: Path) -> QuadrotorConfig:
    f = load_toml(_VehicleFile, path)
    r = f.rotors
    # rates [a, b] (w' = a (c - w) + b (c² - w²)) become the time constant of small steps about
    # the bare vehicle's hover speed, τ = 1/(a + 2 b w_ref), and the coupling κ = b τ: the same
    # equation, with a τ that the design rule and [motors] time_constant_scale can use
    w_ref = 0.0
    if r.speed_rate_up is not None or r.speed_rate_down is not None:
        kf, k1 = r.motor_constant, r.thrust_linear
        weight = f.body.mass * GRAVITY / 4.0
        w_ref = (-k1 + float(np.sqrt(k1 * k1 + 4.0 * kf * (weight - r.thrust_offset)))) / (2 * kf)
    taus: list[float] = []
    kappas: list[float] = []
    for tau, rate in ((r.time_constant_up, r.speed_rate_up),
                      (r.time_constant_down, r.speed_rate_down)):
        if rate is None:
            assert tau is not None  # _RotorFile asks for one of the two
            taus.append(float(tau))
            kappas.append(0.0)
        else:
            t = 1.0 / (rate[0] + 2.0 * rate[1] * w_ref)
            taus.append(t)
            kappas.append(rate[1] * t)
    try:
        return _config_of_file(f, taus, kappas, w_ref)
    except ValueError as e:
        raise ConfigError(f"{path}: {e}") from None


def _config_of_file(f: _VehicleFile, taus, kappas, w_ref) -> QuadrotorConfig:
    return QuadrotorConfig(
        name=f.name, layout=f.layout, mass=f.body.mass, inertia=f.body.inertia,
        arm_length=f.body.arm_length, rotor_offset_top=f.body.rotor_offset_top,
        rotor_radius=f.body.rotor_radius, height=f.body.height,
        directions=f.rotors.directions, motor_constant=f.rotors.motor_constant,
        moment_constant=f.rotors.moment_constant,
        time_constant_up=taus[0], time_constant_down=taus[1],
        max_rot_velocity=f.rotors.max_rot_velocity, min_rot_velocity=f.rotors.min_rot_velocity,
        rotor_drag_coefficient=f.rotors.rotor_drag_coefficient,
        rolling_moment_coefficient=f.rotors.rolling_moment_coefficient,
        allocation=f.rotors.allocation,
        thrust_linear=f.rotors.thrust_linear, thrust_offset=f.rotors.thrust_offset,
        reaction_torque=f.rotors.reaction_torque,
        speed_coupling=(kappas[0], kappas[1]), reference_speed=w_ref,
        linear_drag=f.body.linear_drag, rotor_inertia=f.rotors.rotor_inertia,
    )


def pack_quadrotor(cfg: QuadrotorConfig) -> np.ndarray:
    """Parameter vector (layout ``QP_*``) of a configuration."""
    pp = np.zeros(L.QP_N)
    inertia = cfg.inertia_about_com()
    pp[L.QP_MASS] = cfg.total_mass()
    pp[L.QP_COM] = cfg.com()
    pp[L.QP_INERTIA] = inertia.ravel()
    pp[L.QP_INERTIA_INV] = np.linalg.inv(inertia).ravel()
    pp[L.QP_GRAVITY] = cfg.gravity
    pp[L.QP_KF] = cfg.motor_constant
    pp[L.QP_KM] = cfg.moment_constant
    pp[L.QP_TAU_UP] = cfg.time_constant_up
    pp[L.QP_TAU_DOWN] = cfg.time_constant_down
    pp[L.QP_W_MIN] = cfg.min_rot_velocity
    pp[L.QP_W_MAX] = cfg.max_rot_velocity
    pp[L.QP_ROTOR_DRAG] = cfg.rotor_drag_coefficient
    pp[L.QP_ROLL_MOMENT] = cfg.rolling_moment_coefficient
    pp[L.QP_ROTOR_POS] = cfg.rotor_positions().ravel()
    pp[L.QP_ROTOR_DIR] = cfg.directions
    pp[L.QP_WIND] = cfg.wind
    pp[L.QP_FORCE_EXT] = cfg.force_ext
    pp[L.QP_TORQUE_EXT] = cfg.torque_ext
    pp[L.QP_ROTOR_EFF] = cfg.rotor_efficiency
    pp[L.QP_ROTOR_STUCK] = cfg.rotor_stuck
    pp[L.QP_KF_LIN] = cfg.thrust_linear
    pp[L.QP_KF_0] = cfg.thrust_offset
    if cfg.reaction_torque is not None:
        pp[L.QP_TORQUE_POLY] = cfg.reaction_torque
        pp[L.QP_TORQUE_MODE] = 1.0
    pp[L.QP_SPEED_COUPLING] = cfg.speed_coupling
    pp[L.QP_W_REF] = cfg.reference_speed
    pp[L.QP_LINEAR_DRAG] = cfg.linear_drag
    pp[L.QP_ROTOR_INERTIA] = cfg.rotor_inertia
    return pp


# ---------------------------------------------------------------------------------------------
# compiled dynamics
# ---------------------------------------------------------------------------------------------
#: state offsets (layout.QUAD_STATE), short for the compiled dynamics
_P, _V, _Q, _W, _RO = L.QX_P0, L.QX_V0, L.QX_Q0, L.QX_W0, L.QX_ROTOR0


@njit(cache=True)
def quadrotor_deriv(t, x, w_cmd, pp, out):
    """State derivative of the quadrotor (engine ``deriv`` signature; docs in module header)."""
    quadrotor_deriv_body(t, borrowed(x), borrowed(w_cmd), borrowed(pp), borrowed(out))


@njit(cache=True)
def quadrotor_deriv_body(t, x, w_cmd, pp, out):
    """:func:`quadrotor_deriv`'s arithmetic: the plant's engine role ``deriv``, called on
    borrowed arrays (``sim.scratch``); :func:`quadrotor_deriv` hands it a caller's own."""
    wnx, wny, wnz = quadrotor_wind(t, pp)
    quadrotor_deriv_in_wind(x, w_cmd, pp, out, wnx, wny, wnz)


@njit(cache=True, inline="always")
def quadrotor_wind(t, pp):
    """The wind at ``t`` (s), world frame m/s: the mean wind plus the turbulence table's value
    at ``t`` when the parameter vector carries one (models.turbulence)."""
    wnx = pp[L.QP_WIND0]
    wny = pp[L.QP_WIND0 + 1]
    wnz = pp[L.QP_WIND0 + 2]
    if pp[L.QP_TURB_START] != 0.0:
        tbx, tby, tbz = turbulence_at(t, pp)
        wnx += tbx
        wny += tby
        wnz += tbz
    return wnx, wny, wnz


@njit(cache=True)
def quadrotor_deriv_in_wind(x, w_cmd, pp, out, wnx, wny, wnz):
    """The state derivative in the wind ``(wnx, wny, wnz)`` (world frame, m/s): everything of
    :func:`quadrotor_deriv_body` but the wind's lookup, apart so that a loop over a block's
    lanes (:func:`quadrotor_block_deriv`) has no table index that depends on ``t``."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = quat_to_rot_scalars(x[_Q], x[_Q + 1], x[_Q + 2],
                                                                      x[_Q + 3])
    wx, wy, wz = x[_W], x[_W + 1], x[_W + 2]
    m = pp[L.QP_MASS]
    cx, cy, cz = pp[L.QP_COM0], pp[L.QP_COM0 + 1], pp[L.QP_COM0 + 2]
    kf = pp[L.QP_KF]
    km = pp[L.QP_KM]
    cd = pp[L.QP_ROTOR_DRAG]
    cr = pp[L.QP_ROLL_MOMENT]
    # airspeed of O in body axes
    ax = x[_V] - wnx
    ay = x[_V + 1] - wny
    az = x[_V + 2] - wnz
    vbx = r00 * ax + r10 * ay + r20 * az
    vby = r01 * ax + r11 * ay + r21 * az
    # rotor speeds' derivatives first (the rotors' spin-up reaction needs them)
    w_lo = pp[L.QP_W_MIN]
    w_hi = pp[L.QP_W_MAX]
    w_ref = pp[L.QP_W_REF]
    for i in range(4):
        c = min(max(w_cmd[i], w_lo), w_hi)
        if pp[L.QP_STUCK0 + i] >= 0.0:  # a stuck rotor ignores its command
            c = pp[L.QP_STUCK0 + i]
        w = x[_RO + i]
        if c > w:
            tau = pp[L.QP_TAU_UP]
            kap = pp[L.QP_KAPPA0]
        else:
            tau = pp[L.QP_TAU_DOWN]
            kap = pp[L.QP_KAPPA0 + 1]
        if kap == 0.0:
            out[_RO + i] = (c - w) / tau
        else:  # = a (c - w) + b (c² - w²) with a = (1 - 2 κ w_ref)/τ, b = κ/τ
            out[_RO + i] = (c - w) * (1.0 + kap * (c + w - 2.0 * w_ref)) / tau
    kf1 = pp[L.QP_KF_LIN]
    kf0 = pp[L.QP_KF_0]
    poly = kf1 != 0.0 or kf0 != 0.0
    torque_poly = pp[L.QP_TORQUE_MODE] != 0.0
    fbx = 0.0
    fby = 0.0
    fbz = 0.0
    tx = pp[L.QP_T0]
    ty = pp[L.QP_T0 + 1]
    tz = pp[L.QP_T0 + 2]
    # linear body drag on O's airspeed, applied at O: force -d v_b, moment (0 - c) × force
    d0, d1, d2 = pp[L.QP_LD0], pp[L.QP_LD0 + 1], pp[L.QP_LD0 + 2]
    if d0 != 0.0 or d1 != 0.0 or d2 != 0.0:
        vbz = r02 * ax + r12 * ay + r22 * az
        ldx, ldy, ldz = -d0 * vbx, -d1 * vby, -d2 * vbz
        fbx += ldx
        fby += ldy
        fbz += ldz
        tx -= cy * ldz - cz * ldy
        ty -= cz * ldx - cx * ldz
        tz -= cx * ldy - cy * ldx
    # rotors' inertia: spin-up reaction -s J_r w' e3 and gyroscopic -ω × (J_r Σ s w e3)
    jr = pp[L.QP_ROTOR_INERTIA]
    if jr != 0.0:
        h = 0.0
        for i in range(4):
            s_i = pp[L.QP_RD0 + i]
            h += s_i * x[_RO + i]
            tz -= s_i * jr * out[_RO + i]
        h *= jr
        tx -= wy * h
        ty += wx * h
    for i in range(4):
        w = x[_RO + i]
        rx = pp[L.QP_RP0 + 3 * i]
        ry = pp[L.QP_RP0 + 3 * i + 1]
        rz = pp[L.QP_RP0 + 3 * i + 2]
        if poly:
            f = (kf * w * w + kf1 * w + kf0) * pp[L.QP_EFF0 + i]
        else:
            f = kf * w * w * pp[L.QP_EFF0 + i]  # a healthy rotor's efficiency is exactly 1
        # hub airspeed perpendicular to the rotor axis (body z): v_b + ω × r, x/y parts
        hx = vbx + (wy * rz - wz * ry)
        hy = vby + (wz * rx - wx * rz)
        aw = abs(w)
        dx = -aw * cd * hx
        dy = -aw * cd * hy
        fbx += dx
        fby += dy
        fbz += f
        # moment about the COM of the hub force (dx, dy, f) at r - c
        lx = rx - cx
        ly = ry - cy
        lz = rz - cz
        tx += ly * f - lz * dy - aw * cr * hx
        ty += lz * dx - lx * f - aw * cr * hy
        if torque_poly:
            q = pp[L.QP_TQ0] + pp[L.QP_TQ0 + 1] * w + pp[L.QP_TQ0 + 2] * w * w
            tz += lx * dy - ly * dx - pp[L.QP_RD0 + i] * q * pp[L.QP_EFF0 + i]
        else:
            tz += lx * dy - ly * dx - pp[L.QP_RD0 + i] * km * f
    # ω̇ = I⁻¹ (τ - ω × I ω)
    I0 = L.QP_I0
    iwx = pp[I0] * wx + pp[I0 + 1] * wy + pp[I0 + 2] * wz
    iwy = pp[I0 + 3] * wx + pp[I0 + 4] * wy + pp[I0 + 5] * wz
    iwz = pp[I0 + 6] * wx + pp[I0 + 7] * wy + pp[I0 + 8] * wz
    gx = tx - (wy * iwz - wz * iwy)
    gy = ty - (wz * iwx - wx * iwz)
    gz = tz - (wx * iwy - wy * iwx)
    J0 = L.QP_IINV0
    dwx = pp[J0] * gx + pp[J0 + 1] * gy + pp[J0 + 2] * gz
    dwy = pp[J0 + 3] * gx + pp[J0 + 4] * gy + pp[J0 + 5] * gz
    dwz = pp[J0 + 6] * gx + pp[J0 + 7] * gy + pp[J0 + 8] * gz
    # acceleration of the COM, then of O: a_O = a_c - R(ω̇ × c + ω × (ω × c))
    Fx = r00 * fbx + r01 * fby + r02 * fbz + pp[L.QP_F0]
    Fy = r10 * fbx + r11 * fby + r12 * fbz + pp[L.QP_F0 + 1]
    Fz = r20 * fbx + r21 * fby + r22 * fbz + pp[L.QP_F0 + 2] - m * pp[L.QP_GRAVITY]
    wcx = wy * cz - wz * cy
    wcy = wz * cx - wx * cz
    wcz = wx * cy - wy * cx
    ex = (dwy * cz - dwz * cy) + (wy * wcz - wz * wcy)
    ey = (dwz * cx - dwx * cz) + (wz * wcx - wx * wcz)
    ez = (dwx * cy - dwy * cx) + (wx * wcy - wy * wcx)
    out[_P] = x[_V]
    out[_P + 1] = x[_V + 1]
    out[_P + 2] = x[_V + 2]
    out[_V] = Fx / m - (r00 * ex + r01 * ey + r02 * ez)
    out[_V + 1] = Fy / m - (r10 * ex + r11 * ey + r12 * ez)
    out[_V + 2] = Fz / m - (r20 * ex + r21 * ey + r22 * ez)
    # quaternion kinematics with the unnormalised q (post_step renormalises)
    pw, px, py, pz = x[_Q], x[_Q + 1], x[_Q + 2], x[_Q + 3]
    out[_Q] = -0.5 * (px * wx + py * wy + pz * wz)
    out[_Q + 1] = 0.5 * (pw * wx + py * wz - pz * wy)
    out[_Q + 2] = 0.5 * (pw * wy + pz * wx - px * wz)
    out[_Q + 3] = 0.5 * (pw * wz + px * wy - py * wx)
    out[_W] = dwx
    out[_W + 1] = dwy
    out[_W + 2] = dwz


@njit(cache=True, inline="always")
def quadrotor_post_step(x, pp):
    """Renormalise the quaternion and keep it in the ``w >= 0`` hemisphere."""
    n = np.sqrt(x[_Q] * x[_Q] + x[_Q + 1] * x[_Q + 1] + x[_Q + 2] * x[_Q + 2]
                + x[_Q + 3] * x[_Q + 3])
    s = 1.0 / n if x[_Q] >= 0.0 else -1.0 / n
    for i in range(_Q, _Q + 4):
        x[i] *= s


# --- the same over a structure-of-arrays block (sim.engine.run_blocks) ------------------------
# quadrotor_deriv_in_wind's own code, inlined: the loop over lanes vectorises only with the body
# inside it.  The scalar role calls the function compiled on its own instead (inlined there,
# its 200 lines cost the role's first compile 0.2 s more: 1.24-1.30 against 1.02-1.16 s; the
# call costs the plant's step nothing measurable, bench/bare_loop.py)
_in_wind_inline = njit(inline="always")(quadrotor_deriv_in_wind.py_func)
_NB = L.SOA_BLOCK
_WIND_N = 3 * L.SOA_BLOCK


# error_model="numpy": Python's model tests every division for a zero divisor, and those early
# exits stop LLVM's vectoriser ("early exit loop"); the divisors (mass, time constants, the
# quaternion's norm) are nonzero in a valid plant, where the two models' results are the same.
@njit(cache=True, error_model="numpy")
def quadrotor_block_deriv(t, x, w_cmd, pp, out):
    """:func:`quadrotor_deriv_body` for every lane of a block (``layout.SOA_BLOCK`` lanes:
    ``x``, ``out`` (17 nb,), ``w_cmd`` (4 nb,), ``pp`` (P nb,)), bit for bit: the same
    equations, compiled over lanes.  The winds come first: the mean winds, and only in a block
    where a lane carries a turbulence table :func:`quadrotor_wind` lane by lane (its table
    index depends on ``t``, which stops LLVM's vectoriser: docs/batch.md); the loop over lanes
    then runs eight lanes per AVX-512 instruction."""
    nb = _NB
    npp = pp.shape[0] // nb
    wind = carray(stack_f64(_WIND_N), (3, nb))
    turbulent = 0.0
    for b in range(nb):
        wind[0, b] = pp[L.QP_WIND0 * nb + b]
        wind[1, b] = pp[(L.QP_WIND0 + 1) * nb + b]
        wind[2, b] = pp[(L.QP_WIND0 + 2) * nb + b]
        turbulent += abs(pp[L.QP_TURB_START * nb + b])
    if turbulent != 0.0:
        for b in range(nb):
            wind[0, b], wind[1, b], wind[2, b] = quadrotor_wind(t, lane(pp, b, nb, npp))
    for b in range(nb):
        _in_wind_inline(lane(x, b, nb, L.QX_N), lane(w_cmd, b, nb, 4), lane(pp, b, nb, npp),
                        lane(out, b, nb, L.QX_N), wind[0, b], wind[1, b], wind[2, b])


@njit(cache=True, error_model="numpy")
def quadrotor_block_post_step(x, pp):
    """:func:`quadrotor_post_step` for every lane of a block (as :func:`quadrotor_block_deriv`)."""
    nb = _NB
    npp = pp.shape[0] // nb
    for b in range(nb):
        quadrotor_post_step(lane(x, b, nb, L.QX_N), lane(pp, b, nb, npp))


class QuadrotorPlant(Plant):
    """The simulated quadrotor (see module docstring for the equations).

    Parameters
    ----------
    config : QuadrotorConfig or str, default "pelican"
        Vehicle configuration or the name of a packaged vehicle file.
    turbulence : Dryden, optional
        Atmospheric turbulence added to the configuration's wind
        (:class:`~blfquad.models.turbulence.Dryden`); each run draws its own table from its
        seed (:func:`blfquad.sim.simulate.prepare`).  Default none: the wind is the
        configuration's alone, bit for bit as without this option.

    Examples
    --------
    >>> plant = QuadrotorPlant("pelican")
    >>> x0 = plant.hover_state(position=(0, 0, 1))
    >>> bool(abs(plant.derivative(0.0, x0, x0[13:17])[5]) < 1e-9)
    True
    """

    kind = "quadrotor"
    nx = L.QX_N
    n_input = 4

    def __init__(self, config: QuadrotorConfig | str = "pelican", turbulence=None):
        if not isinstance(config, (str, QuadrotorConfig)):
            raise TypeError(f"QuadrotorPlant(config): config must be a QuadrotorConfig or the "
                            f"name of a packaged vehicle (str), got {config!r} "
                            f"({type(config).__name__})")
        self.config = load_vehicle(config) if isinstance(config, str) else config
        self.name = self.config.name
        self.turbulence = turbulence

    @property
    def deriv(self):
        """:func:`quadrotor_deriv_body`: the engine hands its roles borrowed arrays already, so
        the role is the body without :func:`quadrotor_deriv`'s wrapper (whose compile links and
        optimises the body's code once more, issue #29)."""
        return quadrotor_deriv_body

    @property
    def post_step(self):
        return quadrotor_post_step

    @property
    def block_deriv(self):
        return quadrotor_block_deriv

    @property
    def block_post_step(self):
        return quadrotor_block_post_step

    def pack(self, config: QuadrotorConfig) -> np.ndarray:
        return pack_quadrotor(config)

    def default_sensor(self):
        from ..sensors.state import QuadrotorSensor

        return QuadrotorSensor()

    def default_actuator(self):
        from .rotors import RotorAllocator

        return RotorAllocator(self.config)

    def hover_state(self, position=(0.0, 0.0, 0.0), yaw: float = 0.0) -> np.ndarray:
        """State at rest at ``position`` (m) with heading ``yaw`` (rad), rotors at hover speed.

        Exactly an equilibrium only when the COM lies under the rotor plane's centre.
        """
        x = np.zeros(L.QX_N)
        x[L.QX_POS] = position
        x[L.QX_QUAT] = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
        x[L.QX_ROTOR] = self.config.hover_rotor_speed()
        return x
