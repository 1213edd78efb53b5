"""The parameter table of a campaign and what one sampled run becomes.

This module holds the parameters a campaign can vary and their transformations into mission
overrides (the file schema is :mod:`blfquad.campaigns.spec`, the distributions the values are
drawn from :mod:`blfquad.campaigns.distributions`):

* :data:`PARAMETERS` (a :class:`Parameter` each: unit, physical domain, help, the mission kinds
  it applies to; :func:`categorical` for one that takes a category), :data:`PAYLOAD_FIELDS`,
  :data:`CATEGORICAL_GAINS`, and for ``--help`` :data:`WRITES`, :func:`writes` and
  :func:`parameter_help`;
* :func:`run_overrides`, the one rule by which a run's sampled values become the mission file
  values it flies (:data:`MISSION_KEYS` set their own key; payload, wind, gust, start and fault
  values are written over the mission's own: :func:`varied_payload`, :func:`varied_wind`,
  :func:`varied_gusts`, :func:`varied_turbulence`, :func:`varied_faults`), and
  :func:`merge_into`;
* the bounds and checks of a sampled start: :func:`start_bounds`, :func:`perturbed_start`,
  :func:`start_errors`, :func:`attitude_start_limits` (in the robust laws' own error
  coordinates, ``|2c sin Δ| < k``) and :func:`check_start_errors`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..controllers.robust import SATURATION_FORMS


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
#: the categories of ``turbulence.intensity``: none, then MIL-F-8785C's named levels
TURBULENCE_LEVELS = ("none", "light", "moderate", "severe")


#: The fields a payload parameter can vary: ``payload.<field>`` (every payload) and
#: ``payload.<NAME>.<field>`` (the payload called NAME) are these.
PAYLOAD_FIELDS = {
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
    **{f"payload.{k}": v for k, v in PAYLOAD_FIELDS.items()},
    "wind.speed": Parameter("m/s", "horizontal speed of the mean wind (direction from the "
                            "scenario unless wind.direction is varied)", 0.0, missions=_BOTH),
    "wind.direction": Parameter("rad", "direction the mean wind blows towards, from world +x "
                                "towards +y", missions=_BOTH),
    "turbulence.w20": Parameter("m/s", "Dryden turbulence (MIL-F-8785C): the wind speed at 20 ft "
                                "(6.1 m) that sets its intensity, sigma_w = 0.1 W20 (0: none)",
                                0.0, missions=_BOTH),
    "turbulence.intensity": categorical(TURBULENCE_LEVELS, "", "Dryden turbulence level: W20 = "
                                        "0, 15, 30, 45 kt", _BOTH),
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
                                        "fault.rotor_time on (1 healthy, 0 lost)", 0.0, 1.0,
                                        missions=_BOTH),
    "fault.rotor_time": Parameter("s", "time of the rotor fault", 0.0, missions=_BOTH),
    "fault.rotor_index": Parameter("1", "the faulty rotor, 0..3 (default 0; an integer: "
                                   "choice:0,1,2,3)", 0.0, 3.0, missions=_BOTH),
    "fault.stuck_speed": Parameter("rad/s", "speed the stuck rotor is driven to from "
                                   "fault.stuck_time on, whatever its command", 0.0,
                                   missions=_BOTH),
    "fault.stuck_time": Parameter("s", "time the rotor sticks", 0.0, missions=_BOTH),
    "fault.stuck_index": Parameter("1", "the stuck rotor, 0..3 (default 0; choice:0,1,2,3)",
                                   0.0, 3.0, missions=_BOTH),
    "fault.force_time": Parameter("s", "start of the external force step", 0.0, missions=_BOTH),
    "fault.force_duration": Parameter("s", "duration of the external force step", 0.0,
                                      low_open=True, missions=_BOTH),
    **{f"fault.force_{a}": Parameter("N", f"world {a} component of the external force step",
                                     missions=_BOTH) for a in "xyz"},
    "fault.bias_time": Parameter("s", "time of the IMU bias jump (an onboard tray mission)", 0.0,
                                 missions=_TRAY),
    **{f"fault.bias_{a}": Parameter("rad/s or m/s²", f"body {a} component of the IMU bias jump "
                                    f"(the fault's sensor: gyro unless the mission's says accel)",
                                    missions=_TRAY) for a in "xyz"},
    "fault.dropout_time": Parameter("s", "start of the motion-capture dropout (the sensor "
                                    "holds its last sample)", 0.0, missions=_BOTH),
    "fault.dropout_duration": Parameter("s", "duration of the motion-capture dropout", 0.0,
                                        low_open=True, missions=_BOTH),
    "cable.length": Parameter("m", "cable length of the mission's cable payload", 0.0,
                              low_open=True),
    "cable.mass": Parameter("kg", "mass of the mission's cable payload", 0.0, low_open=True),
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

#: The initial position errors, by parameter name: the axis (world x, y, z) each one moves.
START_AXES = {"start.dx": 0, "start.dy": 1, "start.dz": 2}
#: The initial attitude errors, by parameter name: the Euler angle (roll, pitch, yaw) each one
#: turns.
START_ANGLES = {"start.droll": 0, "start.dpitch": 1, "start.dyaw": 2}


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
    gets one, :meth:`~blfquad.campaigns.spec.Campaign.check` having required all four fields)."""
    gusts = list(gusts)
    if not any(n.startswith("gust.") for n in values):
        return gusts
    start, duration, vel = gusts[0] if gusts else (0.0, 0.0, (0.0, 0.0, 0.0))
    speed0, dir0 = horizontal(vel)
    speed, direc = values.get("gust.speed", speed0), values.get("gust.direction", dir0)
    vel = (speed * math.cos(direc), speed * math.sin(direc), vel[2])
    return [(values.get("gust.start", start), values.get("gust.duration", duration), vel),
            *gusts[1:]]


def varied_turbulence(values: dict) -> dict | None:
    """The turbulence level of a run as a mission's turbulence fields (``w20``, ``intensity``:
    the one given, the other None so that it replaces the mission's), or None when the run
    varies neither ``turbulence.w20`` nor ``turbulence.intensity``."""
    w20, level = values.get("turbulence.w20"), values.get("turbulence.intensity")
    if w20 is None and level is None:
        return None
    if w20 is not None and level is not None:
        raise ValueError("turbulence.w20 and turbulence.intensity both set the turbulence "
                         "level: vary one of them")
    if w20 is not None:
        return {"w20": float(w20), "intensity": None}
    assert level is not None
    label = PARAMETERS["turbulence.intensity"].label(float(level), "turbulence.intensity")
    return ({"w20": 0.0, "intensity": None} if label == "none"
            else {"w20": None, "intensity": label})


def _gust_tables(gusts, values: dict) -> list[dict]:
    """:func:`varied_gusts` as the mission file's gust tables (both mission kinds spell a gust
    ``start``, ``duration``, ``velocity``)."""
    return [{"start": float(s), "duration": float(d), "velocity": list(vel)}
            for s, d, vel in varied_gusts(gusts, values)]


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
    names = (*START_AXES, *START_ANGLES)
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
    "turbulence.": "wind.kind = dryden, wind.w20 / wind.intensity (tray: disturbance.turbulence)",
    "start.": "start (tray: start.offset and angles)",
    "nominal.inertia_scale": "nominal.inertia",
    "robust.": "gains.<every robust law>",
    "fault.": "faults",
    "cable.": "cable_payloads",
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
_PHYSICS = ("payload.", "wind.", "gust.", "start.", "turbulence.")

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
      first gust (waypoint ``[wind]``, tray ``[disturbance]``); ``turbulence.*``
      (:func:`varied_turbulence`) the Dryden level (waypoint ``[wind]`` with ``kind =
      "dryden"``, tray ``[disturbance.turbulence]``); ``start.d*`` add to the start
      (waypoint ``[start] position/roll/pitch/yaw/velocity``, tray ``[start] offset`` and
      angles); ``fault.*`` set the first fault of each kind in ``faults`` (rotor, stuck
      rotor, force, IMU bias, mocap dropout; :func:`varied_faults`); ``nominal.inertia_scale``
      scales ``nominal.inertia``;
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
    faults = [n for n in values if n.startswith("fault.")]
    if faults:
        if mission is None:
            raise ValueError(f"{faults[0]}: a run's faults are written over its mission's "
                             f"(none given)")
        out["faults"] = [f.model_dump(exclude_none=True)
                         for f in varied_faults(mission.spec.faults, values)]
    for name, v in values.items():
        if name in physics or name in faults or (kind != "tray" and name in _TRANSFORMS):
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
_TRANSFORMS = ("nominal.inertia_scale", "robust.eps_p", "robust.eps_q", "cable.length",
               "cable.mass")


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


#: the faults campaign parameters set: (kind, parameter prefix, scalar fields, whether
#: ``PREFIX{x,y,z}`` set the components of its ``vector``, the fields that have no default)
FAULT_PARAMETERS = (
    ("rotor", "fault.rotor_", ("index", "efficiency", "time"), False, ("efficiency", "time")),
    ("stuck_rotor", "fault.stuck_", ("index", "speed", "time"), False, ("speed", "time")),
    ("force", "fault.force_", ("time", "duration"), True, ("time", "duration")),
    ("imu_bias", "fault.bias_", ("time",), True, ("time",)),
    ("mocap_dropout", "fault.dropout_", ("time", "duration"), False, ("time", "duration")),
)


def varied_faults(faults, v: dict) -> list:
    """The mission's ``faults`` with the sampled ``fault.*`` values of ``v``
    (:data:`FAULT_PARAMETERS`): for each kind, the first such fault of the mission (or a new one:
    on rotor 0, with a zero vector) with the sampled fields and vector components."""
    from ..scenarios.mission import Fault

    out = list(faults)
    for kind, prefix, fields_, vector, _ in FAULT_PARAMETERS:
        given = {f: v[prefix + f] for f in fields_ if prefix + f in v}
        axes = {i: v[prefix + a] for i, a in enumerate("xyz") if vector and prefix + a in v}
        if not given and not axes:
            continue
        at = next((i for i, f in enumerate(out) if f.kind == kind), None)
        base = (out[at].model_dump(exclude_none=True) if at is not None else {"kind": kind})
        if at is None and "index" in fields_:
            base["index"] = 0
        if axes:
            vec = list(base.get("vector", (0.0, 0.0, 0.0)))
            for i, value in axes.items():
                vec[i] = float(value)
            given["vector"] = vec
        if "index" in given:
            if given["index"] != int(given["index"]):
                raise ValueError(f"{prefix}index = {given['index']:g} must be 0, 1, 2 or 3 "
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
    cable = {n.removeprefix("cable."): float(values[n]) for n in ("cable.length", "cable.mass")
             if n in values}
    if cable:
        tables = getattr(mission.spec, "cable_payloads", [])
        if not tables:
            raise ValueError(f"cable.{next(iter(cable))}: the mission {mission.name!r} has no "
                             f"cable payload ([[cable_payloads]])")
        out["cable_payloads"] = [{**tables[0].model_dump(exclude_none=True), **cable}]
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
        wind["gusts"] = _gust_tables(mission.gusts, values)
    turbulence = varied_turbulence(values)
    if turbulence is not None:
        wind.update(kind="dryden", **turbulence)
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
        dist["gusts"] = _gust_tables(mission.gusts, values)
    turbulence = varied_turbulence(values)
    if turbulence is not None:
        dist["turbulence"] = turbulence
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
