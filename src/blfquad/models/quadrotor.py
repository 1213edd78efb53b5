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
Rotor gyroscopic and inertial effects are not modelled.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Literal

import numpy as np
from numba import njit
from pydantic import Field, field_validator, model_validator

from .. import layout as L
from ..config import ConfigError, StrictModel, load_toml
from ..constants import GRAVITY
from ..rotations import quat_to_rot_scalars
from .base import Plant
from .rotors import ALLOCATIONS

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

    @field_validator("inertia")
    @classmethod
    def _positive(cls, v):
        if min(v) <= 0:
            raise ValueError("every principal inertia must be > 0 kg m^2")
        return v


class _RotorFile(StrictModel):
    directions: tuple[int, int, int, int]
    motor_constant: float = Field(gt=0)
    moment_constant: float = Field(gt=0)
    time_constant_up: float = Field(gt=0)
    time_constant_down: float = Field(gt=0)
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
    #: the actuator stage's allocation: "clip" or "attitude-priority" (models.rotors.ALLOCATIONS)
    allocation: str = "clip"

    def __post_init__(self):
        if self.allocation not in ALLOCATIONS:
            raise ValueError(f"QuadrotorConfig.allocation must be one of {list(ALLOCATIONS)}, "
                             f"got {self.allocation!r}")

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

    def hover_rotor_speed(self) -> float:
        """Rotor speed at which four rotors carry the total weight, rad/s."""
        return float(np.sqrt(self.total_mass() * self.gravity / (4 * self.motor_constant)))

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
        if isinstance(index, bool) or int(index) != index or not 0 <= index <= 3:
            raise ValueError(f"rotor index must be 0, 1, 2 or 3, got {index!r}")
        if not np.isfinite(efficiency) or not 0.0 <= efficiency <= 1.0:
            raise ValueError(f"rotor efficiency must be within [0, 1], got {efficiency!r}")
        eff = list(self.rotor_efficiency)
        eff[int(index)] = float(efficiency)
        return dataclasses.replace(self, rotor_efficiency=(eff[0], eff[1], eff[2], eff[3]))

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
        return _VEHICLE_CACHE[key]
    cfg = _read_vehicle(path)
    if key is not None:
        _VEHICLE_CACHE[key] = cfg
    return cfg


_VEHICLE_CACHE: dict[tuple, QuadrotorConfig] = {}


def _read_vehicle(path: Path) -> QuadrotorConfig:
    f = load_toml(_VehicleFile, path)
    return QuadrotorConfig(
        name=f.name, layout=f.layout, mass=f.body.mass, inertia=f.body.inertia,
        arm_length=f.body.arm_length, rotor_offset_top=f.body.rotor_offset_top,
        rotor_radius=f.body.rotor_radius, height=f.body.height,
        directions=f.rotors.directions, motor_constant=f.rotors.motor_constant,
        moment_constant=f.rotors.moment_constant,
        time_constant_up=f.rotors.time_constant_up,
        time_constant_down=f.rotors.time_constant_down,
        max_rot_velocity=f.rotors.max_rot_velocity, min_rot_velocity=f.rotors.min_rot_velocity,
        rotor_drag_coefficient=f.rotors.rotor_drag_coefficient,
        rolling_moment_coefficient=f.rotors.rolling_moment_coefficient,
        allocation=f.rotors.allocation,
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
    return pp


# ---------------------------------------------------------------------------------------------
# compiled dynamics
# ---------------------------------------------------------------------------------------------
#: state offsets (layout.QUAD_STATE), short for the compiled dynamics
_P, _V, _Q, _W, _RO = L.QX_P0, L.QX_V0, L.QX_Q0, L.QX_W0, L.QX_ROTOR0


@njit(cache=True)
def quadrotor_deriv(t, x, w_cmd, pp, out):
    """State derivative of the quadrotor (engine ``deriv`` signature; docs in module header)."""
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
    ax = x[_V] - pp[L.QP_WIND0]
    ay = x[_V + 1] - pp[L.QP_WIND0 + 1]
    az = x[_V + 2] - pp[L.QP_WIND0 + 2]
    vbx = r00 * ax + r10 * ay + r20 * az
    vby = r01 * ax + r11 * ay + r21 * az
    fbx = 0.0
    fby = 0.0
    fbz = 0.0
    tx = pp[L.QP_T0]
    ty = pp[L.QP_T0 + 1]
    tz = pp[L.QP_T0 + 2]
    for i in range(4):
        w = x[_RO + i]
        rx = pp[L.QP_RP0 + 3 * i]
        ry = pp[L.QP_RP0 + 3 * i + 1]
        rz = pp[L.QP_RP0 + 3 * i + 2]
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
    w_lo = pp[L.QP_W_MIN]
    w_hi = pp[L.QP_W_MAX]
    for i in range(4):
        c = min(max(w_cmd[i], w_lo), w_hi)
        w = x[_RO + i]
        tau = pp[L.QP_TAU_UP] if c > w else pp[L.QP_TAU_DOWN]
        out[_RO + i] = (c - w) / tau


@njit(cache=True)
def quadrotor_post_step(x, pp):
    """Renormalise the quaternion and keep it in the ``w >= 0`` hemisphere."""
    n = np.sqrt(x[_Q] * x[_Q] + x[_Q + 1] * x[_Q + 1] + x[_Q + 2] * x[_Q + 2]
                + x[_Q + 3] * x[_Q + 3])
    s = 1.0 / n if x[_Q] >= 0.0 else -1.0 / n
    for i in range(_Q, _Q + 4):
        x[i] *= s


class QuadrotorPlant(Plant):
    """The simulated quadrotor (see module docstring for the equations).

    Parameters
    ----------
    config : QuadrotorConfig or str, default "pelican"
        Vehicle configuration or the name of a packaged vehicle file.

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

    def __init__(self, config: QuadrotorConfig | str = "pelican"):
        self.config = load_vehicle(config) if isinstance(config, str) else config
        self.name = self.config.name

    @property
    def deriv(self):
        return quadrotor_deriv

    @property
    def post_step(self):
        return quadrotor_post_step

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
