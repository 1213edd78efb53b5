"""Campaign files: what a Monte Carlo campaign varies, validated before any run starts.

A campaign file (TOML) names a scenario, the number of runs, the controllers, one campaign seed
and the distributions of the varied parameters::

    name = "pipe-robustness"
    scenario = "pipe"             # packaged scenario, or a scenario .toml (relative to this file)
    runs = 2000                   # sampled conditions; each is flown by every controller
    seed = 20261214               # campaign seed: run i's seed comes from SeedSequence(seed, (i,))
    controllers = ["rsb", "smc", "geometric"]
    chunk_size = 25               # runs per task and per Parquet chunk
    record_rate = 10              # Hz, recorded trajectory (metrics are at control rate anyway)

    [overrides]                   # merged over the scenario, validated like it
    gains = { rsb = { mass = 1.33 } }

    [vary]                        # parameter = distribution
    payload.mass_scale = { dist = "uniform", low = 0.5, high = 1.5 }
    wind.speed = { dist = "uniform", low = 0.0, high = 3.0 }
    start.dx = { dist = "normal", mean = 0.0, std = 0.03, low = -0.1, high = 0.1 }

The varied parameters are listed in :data:`PARAMETERS` (plus ``payload.<NAME>.<field>`` for one
named payload and ``gains.<controller>.<keyword>`` for a controller's constructor).
Distributions are ``fixed``, ``uniform``, ``loguniform``, ``normal`` (optionally truncated to
``[low, high]``) and ``choice``.  :func:`load_campaign` checks everything that can be checked
without flying: unknown fields and parameters, impossible distributions (``low > high``, a
negative ``std``, a truncation window with no probability mass), supports that leave a
parameter's physical domain (a payload mass that can be ``<= 0``) and initial errors that can
start outside the mission's bounds (attitude ones in the robust laws' own error coordinates,
``|2c sin Δ| < k``: :func:`attitude_start_limits`; a tray mission's at ``t = 0`` against every
controller's bounds, :meth:`Campaign._check_tray_start`).  Every failure is a
:class:`~blfquad.config.ConfigError` naming the field.

Randomness: run ``i`` has the seed ``run_seed(seed, i)`` (63 bits, from
``SeedSequence(seed, spawn_key=(i,))``).  Each parameter is drawn from its own generator
``default_rng(SeedSequence(run_seed, spawn_key=(1, crc32(name))))``, so a parameter's value does
not change when other parameters are added to the campaign, and the sensor noise of the run is
drawn by :func:`blfquad.sim.simulate` from ``default_rng(run_seed)``.  A run is therefore
reproducible from the campaign file and its own seed alone (``blfquad replay``).
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import zlib
from dataclasses import dataclass, field
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import ConfigDict, Field, model_validator

from ..config import (
    MAX_CAMPAIGN_STEPS,
    MAX_RUNS,
    ConfigError,
    StrictModel,
    loads_toml,
    merge,
    read_text,
    validate,
)
from ..controllers.robust import SATURATION_FORMS

#: Version of the row format and of the sampling rules; part of every campaign's fingerprint.
FORMAT_VERSION = 1

_DATA = resources.files("blfquad.campaigns") / "data"


# ---------------------------------------------------------------------------------------------
# distributions
# ---------------------------------------------------------------------------------------------
class Fixed(StrictModel):
    """Always ``value``."""

    dist: Literal["fixed"]
    value: float

    def support(self) -> tuple[float, float]:
        return self.value, self.value

    def sample(self, rng: np.random.Generator) -> float:
        return float(self.value)


class Uniform(StrictModel):
    """Uniform on ``[low, high]``."""

    dist: Literal["uniform"]
    low: float
    high: float

    @model_validator(mode="after")
    def _order(self):
        if not self.low <= self.high:
            raise ValueError(f"uniform needs low <= high, got low = {self.low}, high = {self.high}")
        return self

    def support(self):
        return self.low, self.high

    def sample(self, rng):
        return float(rng.uniform(self.low, self.high))


class LogUniform(StrictModel):
    """Log-uniform on ``[low, high]``, ``0 < low <= high`` (for scales spanning decades)."""

    dist: Literal["loguniform"]
    low: float = Field(gt=0)
    high: float = Field(gt=0)

    @model_validator(mode="after")
    def _order(self):
        if not self.low <= self.high:
            raise ValueError(f"loguniform needs low <= high, got low = {self.low}, "
                             f"high = {self.high}")
        return self

    def support(self):
        return self.low, self.high

    def sample(self, rng):
        return float(np.exp(rng.uniform(np.log(self.low), np.log(self.high))))


#: batches of 64 draws a truncated normal tries before giving up (never reached in practice)
MAX_BATCHES = 1000

#: smallest probability of a truncated normal's window: below it the distribution is refused
#: as (practically) impossible rather than sampled by endless rejection.
MIN_TRUNCATED_MASS = 1e-3


def _phi(z: float) -> float:
    return 0.5 * (1.0 + math.erf(z / math.sqrt(2.0)))


class Normal(StrictModel):
    """Normal ``(mean, std)``, truncated to ``[low, high]`` (default unbounded) by rejection."""

    # low/high may be infinite (the untruncated default); mean and std must be finite
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=True)

    dist: Literal["normal"]
    mean: float
    std: float = Field(ge=0)
    low: float = -math.inf
    high: float = math.inf

    @model_validator(mode="after")
    def _window(self):
        for key in ("mean", "std"):
            if not math.isfinite(getattr(self, key)):
                raise ValueError(f"normal needs a finite {key}, got {getattr(self, key)}")
        for key in ("low", "high"):
            if math.isnan(getattr(self, key)):
                raise ValueError(f"normal needs a number (or +-inf) as {key}, got nan")
        if not self.low <= self.high:
            raise ValueError(f"normal needs low <= high, got low = {self.low}, high = {self.high}")
        if self.std == 0:
            if not self.low <= self.mean <= self.high:
                raise ValueError(f"normal with std = 0 has all its mass at mean = {self.mean}, "
                                 f"outside [low, high] = [{self.low}, {self.high}]")
            return self
        mass = self.window_mass()
        if mass < MIN_TRUNCATED_MASS:
            raise ValueError(f"normal(mean = {self.mean}, std = {self.std}) has probability "
                             f"{mass:.2g} in [low, high] = [{self.low}, {self.high}] "
                             f"(< {MIN_TRUNCATED_MASS:g}): move the window or the mean")
        return self

    def window_mass(self) -> float:
        """Probability of ``[low, high]`` under the untruncated normal."""
        if self.std == 0:
            return 1.0 if self.low <= self.mean <= self.high else 0.0
        return _phi((self.high - self.mean) / self.std) - _phi((self.low - self.mean) / self.std)

    def support(self):
        if self.std == 0:
            return self.mean, self.mean
        return self.low, self.high

    def sample(self, rng):
        if self.std == 0:
            return float(self.mean)
        # acceptance >= MIN_TRUNCATED_MASS: a batch of 64 fails with probability <= 0.94, so
        # MAX_BATCHES in a row fail with probability < 1e-25; bounded all the same
        for _ in range(MAX_BATCHES):
            draws = rng.normal(self.mean, self.std, 64)
            ok = draws[(draws >= self.low) & (draws <= self.high)]
            if ok.size:
                return float(ok[0])
        raise ValueError(f"normal(mean = {self.mean}, std = {self.std}) truncated to "
                         f"[{self.low}, {self.high}]: no draw inside after "
                         f"{MAX_BATCHES * 64} tries")


class Choice(StrictModel):
    """One of ``values`` (with optional ``weights``, normalised)."""

    dist: Literal["choice"]
    values: list[float] = Field(min_length=1, max_length=100_000)
    weights: list[float] | None = None

    @model_validator(mode="after")
    def _weights(self):
        if self.weights is not None:
            if len(self.weights) != len(self.values):
                raise ValueError(f"choice has {len(self.values)} values but "
                                 f"{len(self.weights)} weights")
            if any(not math.isfinite(w) or w < 0 for w in self.weights) or sum(self.weights) <= 0:
                raise ValueError(f"choice weights must be >= 0 with a positive sum, got "
                                 f"{self.weights}")
        return self

    def support(self):
        return min(self.values), max(self.values)

    def sample(self, rng):
        p = None
        if self.weights is not None:
            p = np.asarray(self.weights, float) / sum(self.weights)
        return float(self.values[int(rng.choice(len(self.values), p=p))])


Distribution = Annotated[Fixed | Uniform | LogUniform | Normal | Choice,
                         Field(discriminator="dist")]


def parse_distribution_text(text: str) -> dict:
    """The short form of ``--vary NAME=TEXT`` as a distribution table.

    ``0.5`` (fixed), ``uniform:LOW,HIGH``, ``loguniform:LOW,HIGH``,
    ``normal:MEAN,STD[,LOW,HIGH]``, ``choice:A,B,...`` or ``fixed:VALUE``.

    Raises
    ------
    ValueError
        Naming what was expected.
    """
    text = text.strip()
    kind, sep, rest = text.partition(":")
    if not sep:
        try:
            return {"dist": "fixed", "value": float(text)}
        except ValueError:
            raise ValueError(f"expected a number or KIND:ARGS (uniform:0.3,1.0, "
                             f"normal:0,0.05[,low,high], loguniform:a,b, choice:a,b,..., "
                             f"fixed:v), got {text!r}") from None
    try:
        args = [float(a) for a in rest.split(",") if a.strip()]
    except ValueError:
        raise ValueError(f"{kind}: arguments must be numbers, got {rest!r}") from None
    kind = kind.strip().lower()
    shapes = {"uniform": ("low", "high"), "loguniform": ("low", "high"), "fixed": ("value",)}
    if kind in shapes:
        if len(args) != len(shapes[kind]):
            raise ValueError(f"{kind} takes {', '.join(shapes[kind])}, got {rest!r}")
        return {"dist": kind, **dict(zip(shapes[kind], args))}
    if kind == "normal":
        if len(args) not in (2, 4):
            raise ValueError(f"normal takes mean,std or mean,std,low,high, got {rest!r}")
        return {"dist": "normal", **dict(zip(("mean", "std", "low", "high"), args))}
    if kind == "choice":
        return {"dist": "choice", "values": args}
    raise ValueError(f"unknown distribution {kind!r} (known: fixed, uniform, loguniform, normal, "
                     f"choice)")


# ---------------------------------------------------------------------------------------------
# the parameters a campaign can vary
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Parameter:
    """A parameter a campaign can vary.

    Attributes
    ----------
    unit : str
        Of the sampled value.
    low, high : float
        Physical domain; ``low_open``/``high_open`` exclude the end itself.
    help : str
        One line for ``--help`` and the docs.
    labels : tuple of str
        A *categorical* parameter's categories: its value is the level index ``0 ..
        len(labels) - 1`` (a float in the rows, like every input), ``labels[i]`` the category
        flown; empty for a number.
    missions : tuple of str
        The mission kinds (``"waypoints"``, ``"tray"``) the parameter applies to.
    """

    unit: str
    help: str
    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    high_open: bool = False
    labels: tuple = ()
    missions: tuple = ("waypoints",)

    def label(self, value: float, where: str = "value") -> str:
        """The category of level index ``value`` (raises naming ``where`` if it is none)."""
        i = int(value)
        if not self.labels or i != value or not 0 <= i < len(self.labels):
            raise ValueError(f"{where} = {value:g} is not a level index of "
                             f"{dict(enumerate(self.labels))}")
        return str(self.labels[i])


def categorical(labels: tuple, unit: str, help: str, missions: tuple) -> Parameter:
    """A :class:`Parameter` whose values are the indices of ``labels``."""
    levels = ", ".join(f"{i} = {lab}" for i, lab in enumerate(labels))
    return Parameter(unit, f"{help} (level index: {levels})",
                     0.0, float(len(labels) - 1), labels=tuple(labels), missions=missions)


_TRAY = ("tray",)
_BOTH = ("waypoints", "tray")


_PAYLOAD_FIELDS = {
    "mass": Parameter("kg", "mass of the payload (its inertia about its own COM scales with "
                      "the mass)", 0.0, low_open=True, missions=_BOTH),
    "mass_scale": Parameter("1", "factor on the payload's nominal mass (and inertia)", 0.0,
                            low_open=True, missions=_BOTH),
    "com_dx": Parameter("m", "offset added to the payload's nominal COM, body x",
                        missions=_BOTH),
    "com_dy": Parameter("m", "offset added to the payload's nominal COM, body y",
                        missions=_BOTH),
    "com_dz": Parameter("m", "offset added to the payload's nominal COM, body z",
                        missions=_BOTH),
}

#: Parameters by name.  ``payload.<field>`` applies to every payload of the scenario,
#: ``payload.<NAME>.<field>`` to the payload called NAME (overriding the former).
PARAMETERS: dict[str, Parameter] = {
    **{f"payload.{k}": v for k, v in _PAYLOAD_FIELDS.items()},
    "wind.speed": Parameter("m/s", "horizontal speed of the mean wind (direction from the "
                            "scenario unless wind.direction is varied)", 0.0, missions=_BOTH),
    "wind.direction": Parameter("rad", "direction the mean wind blows towards, from world +x "
                                "towards +y", missions=_BOTH),
    "gust.start": Parameter("s", "start of the scenario's first gust", 0.0, missions=_BOTH),
    "gust.duration": Parameter("s", "duration of the first gust", 0.0, low_open=True,
                               missions=_BOTH),
    "gust.speed": Parameter("m/s", "horizontal speed of the first gust, added to the mean wind",
                            0.0, missions=_BOTH),
    "gust.direction": Parameter("rad", "direction of the first gust, from world +x towards +y",
                                missions=_BOTH),
    "start.dx": Parameter("m", "initial position error along world x (inside the bound)",
                          missions=_BOTH),
    "start.dy": Parameter("m", "initial position error along world y (inside the bound)",
                          missions=_BOTH),
    "start.dz": Parameter("m", "initial position error along world z (inside the bound)",
                          missions=_BOTH),
    "start.dvx": Parameter("m/s", "initial velocity along world x"),
    "start.dvy": Parameter("m/s", "initial velocity along world y"),
    "start.dvz": Parameter("m/s", "initial velocity along world z"),
    "start.droll": Parameter("rad", "initial roll, inside the bound in the law's own error "
                             "coordinates: |2c sin droll| < k_q1 (c = 1 printed, 1/2 Mellinger "
                             "form, the smallest range over the robust laws flown)",
                             missions=_BOTH),
    "start.dpitch": Parameter("rad", "initial pitch, inside the bound as start.droll: "
                              "|2c sin dpitch| < k_q2", missions=_BOTH),
    "start.dyaw": Parameter("rad", "initial yaw error, inside the bound as start.droll: "
                            "|2c sin dyaw| < k_q3 (k_q3 = 0.25, c = 1: |dyaw| < 0.1253 rad)",
                            missions=_BOTH),
    "sensor.std_position": Parameter("m", "white position noise, standard deviation", 0.0),
    "sensor.std_velocity": Parameter("m/s", "white velocity noise, standard deviation", 0.0),
    "sensor.std_attitude": Parameter("rad", "white attitude noise per axis, standard deviation",
                                     0.0),
    "sensor.std_rate": Parameter("rad/s", "white body-rate noise, standard deviation", 0.0),
    "nominal.mass": Parameter("kg", "nominal mass m̄ of every model-based controller (over the "
                              "scenario's [nominal])", 0.0, low_open=True),
    "nominal.inertia_scale": Parameter("1", "factor on the scenario's nominal inertia J̄, for "
                                       "every model-based controller", 0.0, low_open=True),
    "robust.eps_p": Parameter("m/s", "boundary layer ε_p of every robust law (RSB, SMC, ...)",
                              0.0, low_open=True),
    "robust.eps_q": Parameter("rad/s", "boundary layer ε_q of every robust law", 0.0,
                              low_open=True),
    "rates.control": Parameter("Hz", "control rate (must divide the scenario's physics rate)",
                               0.0, low_open=True),
    "motors.time_constant_scale": Parameter("1", "factor on the vehicle's motor time constants "
                                            "(up and down)", 0.0, low_open=True),
    "fault.rotor_efficiency": Parameter("1", "thrust left to the faulty rotor from "
                                        "fault.rotor_time on (1 healthy, 0 lost)", 0.0, 1.0),
    "fault.rotor_time": Parameter("s", "time of the rotor fault", 0.0),
    "fault.rotor_index": Parameter("1", "the faulty rotor, 0..3 (default 0; an integer: "
                                   "choice:0,1,2,3)", 0.0, 3.0),
    "fault.dropout_time": Parameter("s", "start of the motion-capture dropout (the sensor "
                                    "holds its last sample)", 0.0),
    "fault.dropout_duration": Parameter("s", "duration of the motion-capture dropout", 0.0,
                                        low_open=True),
    # the tray mission's (chapter 4) measurement chain; a run flies the mission file with these
    # values merged over it (see campaigns.flight), as `blfquad run tray --set KEY=VALUE` would
    "allocation": categorical(("clip", "attitude-priority"), "", "how the rotors desaturate "
                              "(models.rotors), over the vehicle file's", ("waypoints", "tray")),
    "architecture": categorical(("mocap", "onboard"), "", "the tray mission's vehicle-"
                                "measurement architecture", _TRAY),
    "law.rate": Parameter("Hz", "the law's call rate: rates.control under architecture mocap, "
                          "onboard.control_rate under onboard (must divide the physics rate)",
                          0.0, low_open=True, missions=_TRAY),
    "mocap.std_position": Parameter("m", "motion-capture position noise, standard deviation",
                                    0.0, missions=_TRAY),
    "mocap.std_attitude": Parameter("rad", "motion-capture attitude noise per axis, standard "
                                    "deviation", 0.0, missions=_TRAY),
    "mocap.latency_samples": Parameter("1", "motion-capture latency in captures (an integer)",
                                       0.0, missions=_TRAY),
}

#: Controller keywords that take a category: ``gains.CTRL.KEYWORD`` is then the index of the
#: category in this tuple (``gains.fsblf.saturation = 1`` flies ``saturation = "axis"``).
CATEGORICAL_GAINS: dict[str, tuple[str, ...]] = {"saturation": SATURATION_FORMS}

_START_AXES = {"start.dx": 0, "start.dy": 1, "start.dz": 2}
_START_ATT = {"start.droll": 0, "start.dpitch": 1, "start.dyaw": 2}


def start_bounds(mission) -> tuple[np.ndarray, np.ndarray]:
    """The widest position (m) and attitude (rad) errors a sampled start may have, shape (3,)
    each: the mission's ``[bounds]``, times ``σ(0)`` of its ``[bounds.schedule]`` on the loops
    the schedule applies to.  A start beyond the steady bounds but inside ``k σ(0)`` is flown:
    the funnel laws start inside their own ``k(0)``, the static laws are refused by the engine
    (outcome *infeasible start*), as ``Mission.check`` does for the mission's own start."""
    b = mission.spec.bounds
    out = []
    for loop, k in (("position", b.position), ("attitude", b.attitude)):
        sch = mission.schedules()[f"{loop}_schedule"]
        out.append(np.asarray(k, float) * (1.0 if sch is None else float(sch.factor(0.0)[0])))
    return out[0], out[1]


def varied_payload(payload, values: dict):
    """The payload as a run carries it: ``payload.<NAME>.<field>`` over ``payload.<field>``
    (mass, else mass_scale, then com_dx/dy/dz added to the COM), the inertia about its own COM
    scaled with the mass; ``payload`` itself when nothing changes.

    Parameters
    ----------
    payload : Payload
        The mission's payload.
    values : dict
        The run's sampled values, by parameter name.
    """
    from ..models.quadrotor import Payload

    def get(f):  # the named payload's own value, else the general one
        return values.get(f"payload.{payload.name}.{f}", values.get(f"payload.{f}"))

    mass = payload.mass
    if get("mass") is not None:
        mass = float(get("mass"))
    elif get("mass_scale") is not None:
        mass = payload.mass * float(get("mass_scale"))
    cx, cy, cz = (float(c) + float(get(f"com_d{a}") or 0.0) for c, a in zip(payload.com, "xyz"))
    com = (cx, cy, cz)
    if (mass, com) == (payload.mass, tuple(payload.com)):
        return payload
    inertia = tuple(i * mass / payload.mass for i in payload.inertia)
    return Payload(mass, com=com, inertia=inertia, name=payload.name)


def horizontal(v) -> tuple[float, float]:
    """Speed (m/s) and direction (rad from +x towards +y) of a vector's x-y part."""
    speed = math.hypot(v[0], v[1])
    return speed, (math.atan2(v[1], v[0]) if speed > 0 else 0.0)


def varied_wind(mean, values: dict) -> tuple[float, float, float]:
    """The mean wind (m/s, world, 3 floats) of a run: ``wind.speed`` and ``wind.direction``
    replace the horizontal part of the mission's ``mean`` (each one's default the mission's)."""
    mean = tuple(float(w) for w in mean)
    if "wind.speed" not in values and "wind.direction" not in values:
        return mean  # type: ignore[return-value]
    speed0, dir0 = horizontal(mean)
    speed, direc = values.get("wind.speed", speed0), values.get("wind.direction", dir0)
    return (speed * math.cos(direc), speed * math.sin(direc), mean[2])


def varied_gusts(gusts, values: dict) -> list[tuple[float, float, tuple]]:
    """The gusts ``(start s, duration s, velocity (3,) m/s)`` of a run: ``gust.*`` replace the
    first gust's fields (speed and direction its horizontal velocity; a mission without a gust
    gets one, :meth:`Campaign.check` having required all four fields)."""
    gusts = list(gusts)
    if not any(n.startswith("gust.") for n in values):
        return gusts
    start, duration, vel = gusts[0] if gusts else (0.0, 0.0, (0.0, 0.0, 0.0))
    speed0, dir0 = horizontal(vel)
    speed, direc = values.get("gust.speed", speed0), values.get("gust.direction", dir0)
    vel = (speed * math.cos(direc), speed * math.sin(direc), vel[2])
    return [(values.get("gust.start", start), values.get("gust.duration", duration), vel),
            *gusts[1:]]


def perturbed_start(mission, values: dict, plant=None) -> np.ndarray:
    """The initial state of a run: the mission's :meth:`start_pose` plus the sampled
    ``start.dx/dy/dz`` (m, world), ``start.droll/dpitch/dyaw`` (rad, added to the Euler
    angles) and ``start.dvx/dvy/dvz`` (m/s) (:func:`~blfquad.scenarios.mission.start_state`;
    ``plant`` default the mission's)."""
    from ..scenarios.mission import start_state

    pos, yaw, roll, pitch = mission.start_pose()
    d = [values.get(f"start.d{a}", 0.0) for a in "xyz"]
    return start_state(plant or mission.plant, np.asarray(pos, float) + d,
                       yaw + values.get("start.dyaw", 0.0), roll + values.get("start.droll", 0.0),
                       pitch + values.get("start.dpitch", 0.0),
                       [values.get(f"start.dv{a}", 0.0) for a in "xyz"])


def start_errors(mission, x0) -> tuple[np.ndarray, np.ndarray]:
    """Position error (m) and Euler-angle error (rad, yaw wrapped to ``(-π, π]``) of the state
    ``x0`` against the mission's reference at ``t = 0`` (level, its yaw), shape (3,) each."""
    from .. import layout as L
    from ..rotations import quat_to_euler_np

    r0 = mission.reference.evaluate(0.0)
    att = np.asarray(quat_to_euler_np(np.asarray(x0, float)[L.QX_QUAT]), float).copy()
    att[2] = (att[2] - float(r0[L.QR_YAW]) + math.pi) % (2 * math.pi) - math.pi
    return np.asarray(x0, float)[L.QX_POS] - r0[L.QR_POS], att


def attitude_start_limits(mission, controllers) -> tuple[np.ndarray, list[str]]:
    """How far (rad) a start may be tilted or turned about each axis, strictly: the widest
    ``|Δ|`` with ``|2c sin Δ| < k`` for every robust law flown (its attitude error
    ``z_q = c (R_dᵀR − RᵀR_d)^∨`` is ``2c sin Δ`` for a pure rotation Δ about one axis;
    ``c = 1`` printed form, ``½`` with ``RobustGains.attitude_error_half``) and ``|Δ| < k`` for
    the other controllers, ``k`` the attitude bound of :func:`start_bounds`.

    Parameters
    ----------
    mission : Mission
    controllers : sequence of str
        The controllers flown (built with the mission's gains).

    Returns
    -------
    (ndarray, list of str)
        The limits, shape (3,), and per axis the rule that set it (for messages).
    """
    from ..controllers.robust import RobustLaw
    from ..studies import build_controller

    k = start_bounds(mission)[1]
    limits = np.full(3, math.pi / 2)
    why = ["|Δ| < π/2"] * 3
    for name in controllers:
        ctrl = build_controller(mission, name)
        for i, ki in enumerate(k):
            if isinstance(ctrl, RobustLaw):
                c = 0.5 if ctrl.gains.attitude_error_half else 1.0
                a = math.asin(ki / (2 * c)) if ki < 2 * c else math.pi / 2
                rule = f"|2c sin Δ| < k = {ki:g} with c = {c:g} for {name}"
            else:
                a, rule = float(ki), f"|Δ| < k = {ki:g} for {name}"
            if a < limits[i]:
                limits[i], why[i] = a, rule
    return limits, why


def check_start_errors(mission, x0, values: dict, kp, limits, why, where: str) -> None:
    """Refuse a sampled start ``x0`` outside the position bounds ``kp`` (m, shape (3,)) or the
    attitude limits of :func:`attitude_start_limits` (strictly), naming the parameter and its
    value.

    Raises
    ------
    ValueError
    """
    names = (*_START_AXES, *_START_ATT)
    units = ("m",) * 3 + ("rad",) * 3
    ep, ea = start_errors(mission, x0)
    for name, unit, e, k, rule in zip(names, units, np.r_[ep, ea], np.r_[kp, limits],
                                      ["|e| < k"] * 3 + list(why)):
        if not abs(e) < k:
            raise ValueError(f"{where}: {name} = {values.get(name, 0.0):g} {unit} gives the "
                             f"start error {e:+.4g} {unit}, outside the admissible "
                             f"±{k:.4g} {unit} ({rule})")


#: What each campaign parameter that is not itself a mission key writes into the run's mission
#: (:func:`run_overrides`), by name prefix: for ``--help``, the docs and the messages.
WRITES = {
    "payload.": "payloads (tray: payload)",
    "wind.": "wind.mean (tray: disturbance.wind)",
    "gust.": "wind.gusts (tray: disturbance.gusts)",
    "start.": "start (tray: start.offset and angles)",
    "nominal.inertia_scale": "nominal.inertia",
    "robust.": "gains.<every robust law>",
    "fault.": "faults",
    "law.rate": "rates.control (mocap) / onboard.control_rate (onboard)",
}


def writes(name: str) -> str:
    """The mission keys parameter ``name`` writes (:data:`WRITES`); ``name`` itself for a
    parameter that is a mission key."""
    return next((w for k, w in WRITES.items() if name == k or (k.endswith(".")
                                                               and name.startswith(k))), name)


def parameter_help() -> str:
    """One line per parameter, for ``--help``: what it is and the mission key it sets (``-> KEY``
    where that is not the parameter's own name, :func:`run_overrides`)."""
    where = {("waypoints",): " (waypoint missions)", _TRAY: " (tray missions)"}
    lines = ["  each one is the mission key of its name (as in the mission file and `blfquad run "
             "--set`), or writes the keys after ->"]
    for name, p in PARAMETERS.items():
        key = writes(name)
        lines.append(f"  {name:22s} [{p.unit}] {p.help}{where.get(p.missions, '')}"
                     + ("" if key == name else f" -> {key}"))
    lines.append(f"  {'payload.NAME.FIELD':22s} one payload's mass, mass_scale, com_dx/dy/dz")
    lines.append(f"  {'gains.CTRL.KEYWORD':22s} a controller constructor keyword, e.g. "
                 f"gains.rsb.mass")
    return "\n".join(lines)


#: prefixes of the parameters a run expresses over its mission's own tables (payload, wind,
#: gusts, start), as :func:`run_overrides` writes them
_PHYSICS = ("payload.", "wind.", "gust.", "start.")

#: the parameters that are a mission file's key as they are named (``gains.<controller>.<key>``
#: too), by mission kind; the others are written over the mission's tables by
#: :func:`run_overrides`
MISSION_KEYS = {
    "waypoints": ("sensor.std_position", "sensor.std_velocity", "sensor.std_attitude",
                  "sensor.std_rate", "nominal.mass", "rates.control",
                  "motors.time_constant_scale", "allocation"),
    "tray": ("architecture", "allocation", "mocap.std_position", "mocap.std_attitude",
             "mocap.latency_samples"),
}


def run_overrides(values: dict, seed: int, mission=None) -> dict:
    """The mission overrides of one run: the one rule by which a campaign's parameters become
    mission file values (what ``blfquad run MISSION --set`` would take), for both mission kinds;
    :mod:`blfquad.campaigns.flight` merges them over the campaign's mission and flies it.

    * Every parameter named like a mission key (:data:`MISSION_KEYS`, ``gains.<controller>.
      <keyword>``) sets that key; a categorical one (``allocation``, ``architecture``, a gain of
      :data:`CATEGORICAL_GAINS`) its label.
    * The others are transformations of the mission's own values: ``payload.*``
      (:func:`varied_payload`) rewrite the payloads (waypoint ``payloads``, tray ``[payload]``);
      ``wind.*`` and ``gust.*`` (:func:`varied_wind`, :func:`varied_gusts`) the mean wind and the
      first gust (waypoint ``[wind]``, tray ``[disturbance]``); ``start.d*`` add to the start
      (waypoint ``[start] position/roll/pitch/yaw/velocity``, tray ``[start] offset`` and
      angles); ``fault.*`` set the first rotor fault and mocap dropout of ``faults``
      (:func:`varied_faults`); ``nominal.inertia_scale`` scales ``nominal.inertia``;
      ``robust.eps_p``/``eps_q`` set ``gains.<law>.eps_p``/``eps_q`` of every robust law (a
      law's own ``gains.<law>.eps_p`` wins); ``law.rate`` is ``rates.control`` under the tray's
      architecture ``mocap`` and ``onboard.control_rate`` under ``onboard``.
    * The run's seed is the mission's ``seed``.

    Parameters
    ----------
    values : dict
        The run's values, by parameter name.
    seed : int
        The run's seed.
    mission : Mission, optional
        The campaign's mission, without the run's values (needed by every transformation; a
        tray mission is assumed without it).

    Raises
    ------
    ValueError
        Naming a parameter whose value the mission cannot take (not an integer, not a level, not
        a parameter of this mission kind).
    """
    kind = "tray" if mission is None else mission.kind
    out: dict = {"seed": int(seed)}
    physics = [n for n in values if n.startswith(_PHYSICS)]
    if physics:
        if mission is None:
            raise ValueError(f"{physics[0]}: a run's payload, wind, gust and start values are "
                             f"written over its mission's (none given)")
        merge_into(out, _tray_physics(values, mission) if kind == "tray"
                   else _waypoint_physics(values, mission))
    if kind != "tray":
        merge_into(out, _waypoint_transforms(values, mission))
    for name, v in values.items():
        if name in physics or (kind != "tray" and name in _TRANSFORMS):
            continue
        if name.startswith("gains."):
            _, ctrl, key = name.split(".", 2)
            value = (CATEGORICAL_GAINS[key][int(v)] if key in CATEGORICAL_GAINS else float(v))
            out.setdefault("gains", {}).setdefault(ctrl, {})[key] = value
        elif name == "law.rate" and kind == "tray":
            if v != int(v):
                raise ValueError(f"law.rate = {v:g} Hz is not a whole number of Hz")
        elif name in MISSION_KEYS.get(kind, ()):
            _set_key(out, name, _key_value(name, v))
        else:
            raise ValueError(f"{name}: not a {'tray' if kind == 'tray' else 'waypoint'}-mission "
                             f"parameter")
    if kind == "tray" and "law.rate" in values:  # after the architecture: the key depends on it
        rate = int(values["law.rate"])
        if out.get("architecture") == "onboard":
            out.setdefault("onboard", {})["control_rate"] = rate
        elif out.get("architecture") == "mocap":
            out.setdefault("rates", {})["control"] = rate
        else:
            raise ValueError("law.rate needs architecture among the run's parameters (it is "
                             "rates.control under mocap, onboard.control_rate under onboard)")
    return out


#: the waypoint-mission parameters :func:`_waypoint_transforms` writes
_TRANSFORMS = ("nominal.inertia_scale", "robust.eps_p", "robust.eps_q", "fault.rotor_efficiency",
               "fault.rotor_time", "fault.rotor_index", "fault.dropout_time",
               "fault.dropout_duration")


def merge_into(out: dict, extra: dict) -> None:
    """``extra`` merged into ``out`` in place (nested tables key by key)."""
    for k, v in extra.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            merge_into(out[k], v)
        else:
            out[k] = v


def _set_key(out: dict, name: str, value) -> None:
    *tables, key = name.split(".")
    for t in tables:
        out = out.setdefault(t, {})
    out[key] = value


def _key_value(name: str, v: float):
    """A mission key's value from a sampled float: a category's label, an integer, a float."""
    if PARAMETERS[name].labels:
        return PARAMETERS[name].label(v, name)
    if name in ("rates.control", "mocap.latency_samples"):
        if v != int(v):
            raise ValueError(f"{name} = {v:g} is not an integer")
        return int(v)
    return float(v)


def varied_faults(faults, v: dict) -> list:
    """The mission's ``faults`` with the sampled ``fault.*`` values of ``v``: the first rotor
    fault's (or a new one on rotor 0) index, efficiency and time; the first mocap dropout's (or a
    new one) time and duration."""
    from ..scenarios.mission import Fault

    out = list(faults)
    for kind, prefix, fields_ in (("rotor", "fault.rotor_", ("index", "efficiency", "time")),
                                  ("mocap_dropout", "fault.dropout_", ("time", "duration"))):
        given = {f: v[prefix + f] for f in fields_ if prefix + f in v}
        if not given:
            continue
        at = next((i for i, f in enumerate(out) if f.kind == kind), None)
        base = (out[at].model_dump(exclude_none=True) if at is not None
                else {"kind": kind, "index": 0} if kind == "rotor" else {"kind": kind})
        if "index" in given:
            if given["index"] != int(given["index"]):
                raise ValueError(f"fault.rotor_index = {given['index']:g} must be 0, 1, 2 or 3 "
                                 f"(vary it with choice:0,1,2,3)")
            given["index"] = int(given["index"])
        fault = Fault(**{**base, **given})
        if at is None:
            out.append(fault)
        else:
            out[at] = fault
    return out


def _waypoint_transforms(values: dict, mission) -> dict:
    """The ``nominal.inertia``, ``gains.<robust law>.eps_*`` and ``faults`` overrides of a
    waypoint run (see :func:`run_overrides`)."""
    out: dict = {}
    if "nominal.inertia_scale" in values:
        scale = float(values["nominal.inertia_scale"])
        out["nominal"] = {"inertia": [scale * float(j) for j in mission.nominal.inertia]}
    eps = {k: float(values[f"robust.{k}"]) for k in ("eps_p", "eps_q") if f"robust.{k}" in values}
    if eps:
        from ..controllers import registry
        from ..controllers.robust import RobustLaw

        out["gains"] = {name: dict(eps) for name, cls in registry.QUADROTOR_CONTROLLERS.items()
                        if issubclass(cls, RobustLaw)}
    if any(n.startswith("fault.") for n in values):
        out["faults"] = [f.model_dump(exclude_none=True)
                         for f in varied_faults(mission.spec.faults, values)]
    return out


def _waypoint_physics(values: dict, mission) -> dict:
    """The ``payloads``, ``[wind]`` and ``[start]`` overrides of a waypoint run (see
    :func:`run_overrides`)."""
    out: dict = {}
    if any(n.startswith("payload.") for n in values):
        tables = []
        for spec, plan in zip(mission.spec.payloads, mission.payloads):
            p = varied_payload(plan.payload, values)
            tables.append({**spec.model_dump(exclude_none=True), "mass": p.mass,
                           "com": list(p.com), "inertia": list(p.inertia)})
        out["payloads"] = tables
    wind: dict = {}
    if any(n.startswith("wind.") for n in values):
        wind["mean"] = list(varied_wind(mission.wind_mean, values))
    if any(n.startswith("gust.") for n in values):
        wind["gusts"] = [{"start": float(s), "duration": float(d), "velocity": list(vel)}
                         for s, d, vel in varied_gusts(mission.gusts, values)]
    if wind:
        out["wind"] = wind
    if any(n.startswith("start.") for n in values):
        pos, yaw, roll, pitch = mission.start_pose()
        d = [values.get(f"start.d{a}", 0.0) for a in "xyz"]
        out["start"] = {"position": [float(c) for c in np.asarray(pos, float) + d],
                        "yaw": yaw + values.get("start.dyaw", 0.0),
                        "roll": roll + values.get("start.droll", 0.0),
                        "pitch": pitch + values.get("start.dpitch", 0.0),
                        "velocity": [values.get(f"start.dv{a}", 0.0) for a in "xyz"]}
    return out


def _tray_physics(values: dict, mission) -> dict:
    """The ``[payload]``, ``[disturbance]`` and ``[start]`` overrides of a tray run (see
    :func:`run_overrides`)."""
    out: dict = {}
    base = mission.payload
    p = varied_payload(base, values)
    if p is not base:
        out["payload"] = {"mass": p.mass, "com": list(p.com), "inertia": list(p.inertia)}
    dist: dict = {}
    if any(n.startswith("wind.") for n in values):
        dist["wind"] = list(varied_wind(mission.wind_mean, values))
    if any(n.startswith("gust.") for n in values):
        dist["gusts"] = [{"start": float(s), "duration": float(d), "velocity": list(vel)}
                         for s, d, vel in varied_gusts(mission.gusts, values)]
    if dist:
        out["disturbance"] = dist
    if any(n.startswith("start.") for n in values):
        dv = [n for n in values if n.startswith("start.dv")]
        if dv:
            raise ValueError(f"{dv[0]}: the tray mission starts at rest (no start velocity)")
        st = mission.spec.start
        out["start"] = {"offset": [o + values.get(f"start.d{a}", 0.0)
                                   for o, a in zip(st.offset, "xyz")],
                        "roll": st.roll + values.get("start.droll", 0.0),
                        "pitch": st.pitch + values.get("start.dpitch", 0.0),
                        "yaw": st.yaw + values.get("start.dyaw", 0.0)}
    return out


def _flatten_vary(data: Any, prefix: str = "") -> dict:
    """``{payload: {mass: {dist: ...}}}`` -> ``{"payload.mass": {dist: ...}}``."""
    if not isinstance(data, dict):
        raise ConfigError(f"vary.{prefix}: expected a distribution table such as "
                          f"{{ dist = \"uniform\", low = 0, high = 1 }}, got {data!r}")
    out = {}
    for key, value in data.items():
        name = f"{prefix}.{key}" if prefix else str(key)
        if isinstance(value, dict) and "dist" not in value:
            out.update(_flatten_vary(value, name))
        else:
            out[name] = value
    return out


# ---------------------------------------------------------------------------------------------
# the campaign file
# ---------------------------------------------------------------------------------------------
class _Summary(StrictModel):
    worst_cases: int = Field(5, ge=0, description="worst runs listed per controller")
    bins: int = Field(6, ge=1, description="bins of the rate-against-parameter figures")


class CampaignFile(StrictModel):
    """Schema of a campaign file (see the module docstring and ``campaigns/data/pipe.toml``)."""

    name: str
    description: str = ""
    scenario: str
    runs: int = Field(gt=0)
    seed: int = Field(ge=0)
    controllers: list[str] = Field(min_length=1)
    chunk_size: int = Field(25, gt=0)
    record_rate: int = Field(10, gt=0)
    sensor_rate: int | None = Field(None, gt=0)
    reading: Literal["designed", "thesis"] = Field("designed", description=(
        "the gains flown (studies.readings): 'designed' by the rule of docs/design.md for the "
        "scenario with the campaign's overrides (which win over it), or the thesis's printed "
        "values"))
    compute_steps: int = Field(0, ge=0, le=100_000, description=(
        "> 0: each row also holds the compute per control step (columns compute_*_us), the "
        "controller stepped again on the first compute_steps recorded samples of its own "
        "flight (consecutive control steps when record_rate is the control rate)"))
    overrides: dict[str, Any] = {}
    vary: dict[str, Distribution] = {}
    # a designed experiment: parameter -> its value in run 0, 1, ..., runs - 1 (every column
    # `runs` long); run i flies row i of the table instead of a draw (see Campaign.sample)
    design: dict[str, list[float]] = {}
    # every run flies with `seed` itself instead of run_seed(seed, i): common random numbers,
    # so that the runs of a design differ only by their parameters
    common_seed: bool = False
    summary: _Summary = _Summary()

    @model_validator(mode="after")
    def _design(self):
        for name, col in self.design.items():
            if len(col) != self.runs:
                raise ValueError(f"design.{name} has {len(col)} values for runs = {self.runs} "
                                 f"(one per run)")
            if name in self.vary:
                raise ValueError(f"{name} is both in vary and in design; give it once")
        return self

    @model_validator(mode="after")
    def _name_and_size(self):
        if not _SAFE_NAME.fullmatch(self.name):
            raise ValueError(f"name = {self.name!r}: a campaign's name is its folder under "
                             f"results/campaigns, so it must be 1-100 letters, digits, '.', "
                             f"'_', '-' or '+', not starting with '.' or '-' (no '/'); use "
                             f"--out to write elsewhere")
        MAX_RUNS.check(self.runs, f"runs = {self.runs}")
        return self

    @model_validator(mode="after")
    def _controllers(self):
        from ..controllers import registry

        for name in self.controllers:
            if name not in registry.QUADROTOR_CONTROLLERS:
                raise ValueError(f"unknown controller {name!r} (known: "
                                 f"{sorted(registry.QUADROTOR_CONTROLLERS)})")
        if len(set(self.controllers)) != len(self.controllers):
            raise ValueError(f"controllers must be unique, got {self.controllers}")
        return self


#: what a campaign name may be (it becomes a folder name)
_SAFE_NAME = re.compile(r"[A-Za-z0-9_+][A-Za-z0-9._+-]{0,99}")


def safe_name(text: str) -> str:
    """``text`` made into a campaign name (a safe folder name): other characters become ``_``."""
    out = re.sub(r"[^A-Za-z0-9._+-]", "_", text)[:100].lstrip(".-") or "campaign"
    return out


def run_seed(campaign_seed: int, run: int) -> int:
    """Seed of run ``run`` (a non-negative 63-bit integer) from the campaign seed.

    ``SeedSequence(campaign_seed, spawn_key=(run,))``: independent of the number of runs, the
    order they are flown in and the machine that flies them.
    """
    ss = np.random.SeedSequence(int(campaign_seed), spawn_key=(int(run),))
    return int(ss.generate_state(1, np.uint64)[0] >> np.uint64(1))


def parameter_rng(seed: int, name: str) -> np.random.Generator:
    """The generator of parameter ``name`` in the run with seed ``seed``."""
    key = zlib.crc32(name.encode("utf-8"))
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(1, key)))


@dataclass(frozen=True)
class Campaign:
    """A validated campaign, ready to fly (see :func:`load_campaign`).

    Attributes
    ----------
    spec : CampaignFile
    scenario_text : str
        The scenario file's content (so workers and replays need no access to the file).
    scenario_path : str
        Where it was read from (for messages).
    source : str
        The campaign file (or ``"<scenario NAME>"`` for a bare scenario).
    """

    spec: CampaignFile
    scenario_text: str
    scenario_path: str
    source: str = "<memory>"
    _cache: dict = field(default_factory=dict, compare=False, repr=False)

    # --- identity -------------------------------------------------------------------------
    def identity(self) -> dict:
        """What determines every row: not the number of runs, controllers or chunking."""
        from .. import __version__

        s = self.spec
        return dict(format=FORMAT_VERSION, blfquad=__version__, scenario=self.scenario_text,
                    overrides=s.overrides, seed=s.seed, record_rate=s.record_rate,
                    sensor_rate=s.sensor_rate,
                    vary={k: v.model_dump() for k, v in sorted(s.vary.items())},
                    # only when used, so that the fingerprints of earlier campaigns stay valid
                    **({"design": dict(sorted(s.design.items()))} if s.design else {}),
                    **({"common_seed": True} if s.common_seed else {}),
                    # the compute columns change the rows' schema (absent: as before them)
                    **({"compute_steps": s.compute_steps} if s.compute_steps else {}))

    @cached_property
    def fingerprint(self) -> str:
        """SHA-256 (hex) of :meth:`identity`: results with equal fingerprints can be merged."""
        text = json.dumps(self.identity(), sort_keys=True, default=str)
        return hashlib.sha256(text.encode("utf-8")).hexdigest()

    def to_payload(self) -> dict:
        """A plain, picklable dict that :meth:`from_payload` turns back into this campaign."""
        return dict(spec=self.spec.model_dump(), scenario_text=self.scenario_text,
                    scenario_path=self.scenario_path, source=self.source)

    @classmethod
    def from_payload(cls, payload: dict) -> Campaign:
        spec = validate(CampaignFile, payload["spec"], payload.get("source", "<payload>"))
        return cls(spec, payload["scenario_text"], payload["scenario_path"],
                   payload.get("source", "<payload>"))

    def with_changes(self, **changes) -> Campaign:
        """A copy with top-level fields changed (validated again)."""
        data = {**self.spec.model_dump(), **changes}
        return Campaign(validate(CampaignFile, data, self.source), self.scenario_text,
                        self.scenario_path, self.source)

    # --- the scenario --------------------------------------------------------------------
    @property
    def mission(self):
        """The scenario as a :class:`~blfquad.scenarios.mission.WaypointMission`, built once."""
        if "mission" not in self._cache:
            self._cache["mission"] = build_mission(self.scenario_text, self.spec.overrides,
                                                   self.scenario_path)
        return self._cache["mission"]

    def seed_of(self, run: int) -> int:
        """Seed of run ``run``: :func:`run_seed`, or the campaign's seed with ``common_seed``."""
        return int(self.spec.seed) if self.spec.common_seed else run_seed(self.spec.seed, run)

    def seeds(self, runs=None) -> np.ndarray:
        """Seeds of runs ``0 .. runs-1`` (default the campaign's ``runs``), shape (runs,)."""
        n = self.spec.runs if runs is None else int(runs)
        return np.array([self.seed_of(i) for i in range(n)], dtype=np.int64)

    @property
    def inputs(self) -> list[str]:
        """The parameters a run's row records (``input.<name>``): drawn, then designed."""
        return [*self.spec.vary, *self.spec.design]

    def sample(self, seed: int, run: int | None = None) -> dict[str, float]:
        """The varied parameters' values of run ``run`` with seed ``seed`` (file order): the
        drawn ones from ``seed``, the designed ones from row ``run`` of the design (which a
        campaign with a design needs)."""
        out = {name: dist.sample(parameter_rng(seed, name))
               for name, dist in self.spec.vary.items()}
        if self.spec.design:
            if run is None or not 0 <= int(run) < self.spec.runs:
                raise ValueError(f"campaign {self.spec.name}: a designed run is named by its "
                                 f"index 0..{self.spec.runs - 1} (--run), got {run}")
            out.update({name: float(col[int(run)]) for name, col in self.spec.design.items()})
        return out

    def labels(self) -> dict[str, list[str]]:
        """The categories of every categorical input (level index -> label), by parameter."""
        out = {}
        for name in self.inputs:
            p = self.parameter(name, name, [pl.payload.name for pl in self.mission.payloads])
            if p.labels:
                out[name] = list(p.labels)
        return out

    # --- checks ----------------------------------------------------------------------------
    def check(self) -> None:
        """Everything that can fail without flying (raises :class:`ConfigError`)."""
        m = self.mission
        s = self.spec
        physics = m.spec.rates.physics
        flights = s.runs * len(s.controllers)
        MAX_CAMPAIGN_STEPS.check(
            flights * m.spec.duration * physics,
            f"{self.source}: runs = {s.runs} x {len(s.controllers)} controller(s) x "
            f"duration = {m.spec.duration:g} s x rates.physics = {physics} Hz")
        for key in ("record_rate", "sensor_rate"):
            v = getattr(s, key)
            if v is not None and physics % v:
                raise ConfigError(f"{self.source}: {key} = {v} Hz does not divide the "
                                  f"scenario's physics rate {physics} Hz")
        payloads = [p.payload.name for p in m.payloads]
        supports = {name: (f"{self.source}: vary.{name}", dist) for name, dist in s.vary.items()}
        supports.update({name: (f"{self.source}: design.{name}", Fixed(dist="fixed", value=0.0))
                         for name in s.design})
        for name, (where, dist) in supports.items():
            param = self.parameter(name, where, payloads)
            if m.kind not in param.missions:
                raise ConfigError(f"{where}: {name} applies to {' and '.join(param.missions)} "
                                  f"missions, not to this {m.kind} mission")
            if name in s.design:
                col = s.design[name]
                lo, hi = (min(col), max(col)) if col else (0.0, 0.0)
                for v in col if param.labels or name == "mocap.latency_samples" else ():
                    if v != int(v):
                        raise ConfigError(f"{where}: {v:g} is not an integer "
                                          f"{'level index' if param.labels else 'count'}")
            else:
                lo, hi = dist.support()
            if not (math.isfinite(lo) and math.isfinite(hi)):
                if param.low == -math.inf and param.high == math.inf:
                    continue
                raise ConfigError(f"{where}: the distribution is unbounded ([{lo}, {hi}]); "
                                  f"truncate it with low/high inside the parameter's domain")
            bad_low = lo < param.low or (param.low_open and lo <= param.low)
            bad_high = hi > param.high or (param.high_open and hi >= param.high)
            if bad_low or bad_high:
                lb = "(" if param.low_open else "["
                hb = ")" if param.high_open else "]"
                rule = (f" ({self.start_rule(name)})" if name in _START_AXES or name in _START_ATT
                        else "")
                raise ConfigError(f"{where}: values in [{lo:g}, {hi:g}] {param.unit} are "
                                  f"possible, outside the domain {lb}{param.low:.6g}, "
                                  f"{param.high:.6g}{hb} {param.unit}{rule}")
            if name.startswith("gains."):
                self._check_gain(name, lo, hi, where)
        self._check_conflicts()
        self._check_gusts()
        self._check_faults()
        self._check_tray_design()
        self._check_tray_start()

    def _check_tray_start(self) -> None:
        """A tray campaign's start errors at every corner of their supports: inside each flown
        controller's bounds at ``t = 0`` as the engine checks them, from a start at rest (the
        full-state law's ``z_2 = ż + Λ1 z`` too, against its ``k_2 = k̇ + Λ1 k``), in its own
        error coordinates."""
        from itertools import product

        from .. import layout as L
        from ..studies import build_controller

        m = self.mission
        names = [n for n in self.inputs if n in _START_AXES or n in _START_ATT]
        if m.kind != "tray" or not names:
            return
        sup = [self.spec.vary[n].support() if n in self.spec.vary
               else (min(self.spec.design[n]), max(self.spec.design[n])) for n in names]
        r0 = m.reference.evaluate(0.0)
        for name in self.spec.controllers:
            ctrl = build_controller(m, name)
            b = m.bounds_for(ctrl)
            lo, hi = b if not callable(b) else tuple(x[0] for x in b([0.0]))
            labels = getattr(ctrl, "error_names", ())
            for corner in product(*sup):
                values = dict(zip(names, corner))
                y = perturbed_start(m, values)[:L.QY_N]
                # with an engage the law flies from the measured state (sim.engage); its
                # position errors are judged against the mission's reference all the same
                r = r0 if m.engage is None else m.engage.at_engage(y, r0)
                ctrl.reset()
                e = ctrl.update(0.0, y, r).error.copy()
                ctrl.reset()
                e[L.QE_POS] += (r - r0)[L.QR_POS]
                bad = np.flatnonzero(~((e > lo) & (e < hi)))
                if bad.size:
                    j = int(bad[0])
                    label = labels[j] if j < len(labels) else f"e[{j}]"
                    raise ConfigError(
                        f"{self.source}: vary: the start {values} gives {name}'s error "
                        f"{label} = {e[j]:+.4g} at t = 0, outside its bound ({lo[j]:.4g}, "
                        f"{hi[j]:.4g}): infeasible from this start (narrow the start.* "
                        f"supports)")

    def _check_tray_design(self) -> None:
        """Every designed run of a tray mission gives a valid mission file (a rate that does not
        divide the physics rate fails here, naming the run, not after flying)."""
        if self.mission.kind != "tray" or not self.spec.design:
            return
        from ..scenarios.tray import TrayFile

        data = merge(loads_toml(self.scenario_text, self.scenario_path), self.spec.overrides)
        seen: set[str] = set()
        for i in range(self.spec.runs):
            where = f"{self.source}: design, run {i}"
            values = {n: float(c[i]) for n, c in self.spec.design.items()}
            try:
                over = run_overrides(values, self.spec.seed, self.mission)
            except ValueError as err:
                raise ConfigError(f"{where}: {err}") from None
            key = json.dumps(over, sort_keys=True)
            if key not in seen:
                seen.add(key)
                validate(TrayFile, merge(data, over), where)

    def parameter(self, name: str, where: str, payloads: list[str]) -> Parameter:
        """The :class:`Parameter` ``name`` stands for (raises naming it if it is unknown)."""
        if name in PARAMETERS:
            p = PARAMETERS[name]
            if name in _START_AXES or name in _START_ATT:
                return self._start_domain(name, p)
            return p
        parts = name.split(".")
        if parts[0] == "payload" and len(parts) == 3:
            if parts[1] not in payloads:
                raise ConfigError(f"{where}: the scenario has no payload {parts[1]!r} "
                                  f"(payloads: {payloads})")
            if parts[2] in _PAYLOAD_FIELDS:
                return _PAYLOAD_FIELDS[parts[2]]
            raise ConfigError(f"{where}: unknown payload field {parts[2]!r} (known: "
                              f"{sorted(_PAYLOAD_FIELDS)})")
        if parts[0] == "gains" and len(parts) == 3:
            if parts[2] in CATEGORICAL_GAINS:
                return categorical(CATEGORICAL_GAINS[parts[2]], "", f"{parts[1]}'s {parts[2]}",
                                   ("waypoints", "tray"))
            return Parameter("", "controller gain", missions=("waypoints", "tray"))
        raise ConfigError(f"{where}: unknown parameter {name!r} (known: "
                          f"{', '.join(PARAMETERS)}, payload.NAME.FIELD, gains.CTRL.KEYWORD)")

    def _start_domain(self, name: str, p: Parameter) -> Parameter:
        """Initial errors must start strictly inside the bounds (with the scenario's own; with
        a ``[bounds.schedule]``, inside its ``k σ(0)``: :func:`start_bounds`), the attitude in
        the laws' own error coordinates (:func:`attitude_start_limits`), counting the error
        the mission's own start already has."""
        m = self.mission
        ep, ea = start_errors(m, m.x0())
        if name in _START_AXES:
            i = _START_AXES[name]
            k, e0 = float(start_bounds(m)[0][i]), float(ep[i])
        else:
            i = _START_ATT[name]
            k, e0 = float(self.attitude_limits()[0][i]), float(ea[i])
        return Parameter(p.unit, p.help, -k - e0, k - e0, True, True, missions=p.missions)

    def start_rule(self, name: str) -> str:
        """Why a start parameter's domain is what it is (for messages)."""
        if name in _START_AXES:
            return "strictly inside the position bound, counting the mission's own start error"
        rule = self.attitude_limits()[1][_START_ATT[name]]
        return f"{rule}, counting the mission's own start error"

    def attitude_limits(self) -> tuple[np.ndarray, list[str]]:
        """:func:`attitude_start_limits` of the campaign's mission and controllers (cached)."""
        if "attitude_limits" not in self._cache:
            self._cache["attitude_limits"] = attitude_start_limits(self.mission,
                                                                   self.spec.controllers)
        return self._cache["attitude_limits"]

    def _check_gain(self, name: str, lo: float, hi: float, where: str) -> None:
        from ..controllers import registry
        from ..studies import build_controller

        _, ctrl, key = name.split(".")
        if ctrl not in registry.QUADROTOR_CONTROLLERS:
            raise ConfigError(f"{where}: unknown controller {ctrl!r} (known: "
                              f"{sorted(registry.QUADROTOR_CONTROLLERS)})")
        # a controller not flown now may be added later (its gains are sampled all the same,
        # so that adding it keeps every other row)
        base = dict(self.mission.spec.gains.get(ctrl, {}))
        labels = CATEGORICAL_GAINS.get(key)
        for value in sorted({lo, hi}):
            try:
                build_controller(self.mission, ctrl,
                                 {**base, key: labels[int(value)] if labels else value})
            except (TypeError, ValueError) as err:
                raise ConfigError(f"{where} = {value:g}: {err}") from None

    def _check_conflicts(self) -> None:
        names = set(self.spec.vary)
        has_mass = {n for n in names if n.split(".")[-1] == "mass" and n.startswith("payload.")}
        has_scale = {n for n in names if n.split(".")[-1] == "mass_scale"
                     and n.startswith("payload.")}
        if has_mass and has_scale:
            raise ConfigError(f"{self.source}: vary.{sorted(has_scale)[0]} and "
                              f"vary.{sorted(has_mass)[0]} both set payload masses; vary one")

    def _check_gusts(self) -> None:
        varied = [n for n in self.spec.vary if n.startswith("gust.")]
        if varied and not self.mission.gusts:
            missing = [n for n in ("gust.start", "gust.duration", "gust.speed", "gust.direction")
                       if n not in self.spec.vary]
            if missing:
                raise ConfigError(f"{self.source}: vary.{varied[0]}: the scenario has no gust to "
                                  f"take the other fields from; vary {', '.join(missing)} too")


    def _check_faults(self) -> None:
        kinds = {f.kind for f in self.mission.spec.faults}
        for kind, need in (("rotor", ("fault.rotor_efficiency", "fault.rotor_time")),
                           ("mocap_dropout", ("fault.dropout_time", "fault.dropout_duration"))):
            prefix = need[0].rsplit("_", 1)[0] + "_"
            varied = [n for n in self.spec.vary if n.startswith(prefix)]
            missing = [n for n in need if n not in self.spec.vary]
            if varied and kind not in kinds and missing:
                raise ConfigError(f"{self.source}: vary.{varied[0]}: the scenario has no "
                                  f"{kind!r} fault to take the other fields from; vary "
                                  f"{', '.join(missing)} too (a fixed value: NAME=VALUE)")


def expected_ranges(vary: dict) -> dict:
    """What a campaign states before flying about its payloads and wind, for the designed
    reading's disturbance bounds (:func:`blfquad.studies.design.mission_disturbance`): the
    supports of ``payload.mass_scale`` (``payload_scale``), of ``payload.com_dx``/``com_dy``
    (``com_offset``, m) and the largest ``wind.speed`` plus ``gust.speed`` (``wind_speed``,
    m/s), where the campaign varies them."""
    out: dict = {}
    if "payload.mass_scale" in vary:
        out["payload_scale"] = tuple(float(v) for v in vary["payload.mass_scale"].support())
    if "payload.com_dx" in vary or "payload.com_dy" in vary:
        out["com_offset"] = tuple(tuple(float(v) for v in vary[n].support()) if n in vary
                                  else (0.0, 0.0) for n in ("payload.com_dx", "payload.com_dy"))
    speeds = [vary[n].support()[1] for n in ("wind.speed", "gust.speed") if n in vary]
    if speeds:
        out["wind_speed"] = float(sum(speeds))
    return out


def build_mission(scenario_text: str, overrides: dict, source: str):
    """Build a mission (waypoints or tray, :func:`blfquad.studies.mission_from_data`) from a
    scenario file's text, with the campaign's overrides merged over it."""
    from ..studies import mission_from_data

    data = loads_toml(scenario_text, source)
    return mission_from_data(merge(data, overrides), f"{source} (with the campaign's overrides)")


# ---------------------------------------------------------------------------------------------
# loading
# ---------------------------------------------------------------------------------------------
def packaged_campaigns() -> list[str]:
    """Names of the campaign files shipped with blfquad."""
    return sorted(p.name.removesuffix(".toml") for p in _DATA.iterdir() if p.name.endswith(".toml"))


def _read_toml(path: Path) -> dict:
    return loads_toml(read_text(path, "campaign or scenario file"), path)


def _flat_keys(data, prefix: str = "") -> list[str]:
    if not isinstance(data, dict):
        return [prefix]
    return [k for key, v in data.items()
            for k in _flat_keys(v, f"{prefix}.{key}" if prefix else str(key))]


def _check_override_names(overrides, source: str) -> None:
    """Refuse a campaign parameter that is not a mission key given as a mission value
    (``[overrides]``, ``--set``): it has one name, and it is a ``[vary]`` name (a fixed value
    is ``--vary NAME=VALUE``); the message names the mission keys it writes."""
    if not isinstance(overrides, dict):
        return
    for key in _flat_keys(overrides):
        if key in PARAMETERS and writes(key) != key:
            raise ConfigError(
                f"{source}: overrides: {key} is a campaign parameter, not a key of the mission "
                f"file (it writes {writes(key)}): vary it, a fixed value as --vary {key}=VALUE "
                f"or {key} = {{ dist = \"fixed\", value = ... }} in [vary]")


def load_campaign(name_or_path: str | Path, changes: dict | None = None,
                  vary: dict | None = None, overrides: dict | None = None) -> Campaign:
    """Load, validate and check a campaign.

    Parameters
    ----------
    name_or_path : str or Path
        A packaged campaign (``"pipe"``, ``"ring"``), a campaign ``.toml`` file (it has a
        ``scenario`` key), or a scenario (packaged name or ``.toml``) to sweep with no
        variations but those in ``vary``.
    changes : dict, optional
        Top-level fields replaced before validation (``runs``, ``seed``, ``controllers``, ...).
    vary : dict, optional
        ``name -> distribution table`` merged over the file's ``[vary]``.
    overrides : dict, optional
        Scenario overrides merged over the file's ``[overrides]`` (e.g. ``{"duration": 5.0}``).

    Returns
    -------
    Campaign
        Checked: every failure raises :class:`~blfquad.config.ConfigError` naming the field.
    """
    from ..scenarios.mission import packaged_scenarios, scenario_path

    text = str(name_or_path)
    path = Path(text)
    if path.suffix == ".toml":
        data = _read_toml(path)
        source = str(path)
        if "scenario" not in data:
            if "waypoints" in data or "robot" in data:  # a mission file: sweep it bare
                data, source = {"scenario": str(path.resolve())}, f"<scenario {path}>"
            else:
                raise ConfigError(f"{path}: missing field 'scenario' (a campaign file names the "
                                  f"scenario it sweeps)")
        base_dir = path.parent
    elif text in packaged_campaigns():
        p = Path(str(_DATA / f"{text}.toml"))
        data, source, base_dir = _read_toml(p), str(p), p.parent
    elif text in packaged_scenarios():
        data, source, base_dir = {"scenario": text}, f"<scenario {text}>", Path(".")
    else:
        raise ConfigError(f"campaign {text!r} is neither packaged (campaigns: "
                          f"{packaged_campaigns()}, scenarios: {packaged_scenarios()}) nor a "
                          f".toml file")
    if "vary" in data:
        data["vary"] = _flatten_vary(data["vary"])
    if source.startswith("<scenario"):
        mission_defaults = {"name": safe_name(Path(data["scenario"]).stem), "runs": 100,
                            "seed": 0}
        data = {**mission_defaults, **data}
    data = {**data, **(changes or {})}
    if vary:
        data["vary"] = {**data.get("vary", {}), **_flatten_vary(vary)}
    if overrides:
        data["overrides"] = merge(data.get("overrides", {}), overrides)
    _check_override_names(data.get("overrides"), source)
    if "controllers" not in data and isinstance(data.get("scenario"), str):
        data["controllers"] = None  # filled from the scenario below
    scen = data.get("scenario")
    if not isinstance(scen, str):
        raise ConfigError(f"{source}: scenario = {scen!r}: expected a scenario name or path")
    if scen.endswith(".toml") and not Path(scen).is_absolute():
        scen = str((base_dir / scen).resolve())
    try:
        spath = scenario_path(scen)
    except ConfigError as err:
        raise ConfigError(f"{source}: scenario: {err}") from None
    try:
        scenario_text = read_text(spath, "scenario file")
    except ConfigError as err:
        raise ConfigError(f"{source}: scenario = {scen!r}: {err}") from None
    if data.get("controllers") is None:
        scen_data = loads_toml(scenario_text, spath)
        data["controllers"] = scen_data.get("controllers", ["rsb", "smc"])
    data["scenario"] = scen
    spec = validate(CampaignFile, data, source)
    if spec.reading == "designed":  # the design for the scenario as the campaign sets it
        from ..studies.readings import reading

        spec = spec.model_copy(update={"overrides": reading(
            spath, "designed", spec.overrides, expect=expected_ranges(spec.vary)).overrides})
    campaign = Campaign(spec, scenario_text, str(spath), source)
    campaign.check()
    return campaign
