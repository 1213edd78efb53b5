"""A quadrotor mission as a :class:`gymnasium.Env`, flown by the compiled engine.

One :meth:`MissionEnv.step` is one control period of the mission: the action is held (zero-order
hold, as the engine holds every controller's command) while the engine's own compiled
:func:`~blfquad.sim.engine.run_loop` integrates the plant over the period's physics steps — the
plant's derivative and post-step, its rotor allocation (wrench action) or a clip to the rotor
limits (rotor-speed action), the mission's payload and wind events at their exact times, the
world (obstacles, ground, box) and the state envelope (:class:`~blfquad.sim.simulate.Limits`).
Nothing of the dynamics is written here: the period runs ``run_loop`` with the open-loop
:class:`~blfquad.controllers.open_loop.ConstantWrench` step as its "controller", whose command
is the action, and its records are packed as every flight's are, by
:func:`~blfquad.sim.simulate.prepare` from a :class:`~blfquad.sim.simulate.RunSpec`.

Spaces
------
observation : Box(-OBS_HIGH, OBS_HIGH, (31,), float64)
    The measurement ``y`` (13: position m, velocity m/s, quaternion, body rates rad/s — the
    mission's sensor, noise included) then the reference ``r`` (18: desired position and its
    four derivatives, yaw, yaw rate, yaw acceleration) at the period's start; the layouts of
    :mod:`blfquad.layout`.  ``y, r = obs[:13], obs[13:]`` is what a blfquad controller reads.
    The box is finite (:data:`OBS_HIGH`: positions within 10 km, speeds 1 km/s, body rates
    1000 rad/s, the quaternion's entries 1.5, the reference's derivatives 1e4 in SI units) and
    far beyond any flight the engine lets go on (its envelope, :class:`~blfquad.sim.simulate.
    Limits`, ends one long before); a true state beyond it ends the episode as ``diverged``
    and the observation is clipped into the box.  ``reset`` refuses a start state beyond it.
action : Box(-1, 1, (4,), float64) (default) or Box(low, high, (4,), float64)
    The physical command: ``action="wrench"``: collective thrust (N) and body moments (N·m),
    bounded by what the rotors can produce per axis (thrust ``[4 k_f ω_min², 4 k_f ω_max²]``,
    moment j ``±Σ_i |A_ji| ω_max²`` with ``A`` the allocation matrix); ``action="rotor_speeds"``:
    rotor-speed commands (rad/s) in ``[ω_min, ω_max]``.  By default (``normalize_actions=True``)
    the action is normalised: ``a ∈ [-1, 1]⁴`` is mapped affinely onto that box,
    ``command = low + (a + 1) (high − low) / 2`` (:meth:`MissionEnv.command`; so ``-1`` is
    ``low``, ``+1`` is ``high``); ``normalize_actions=False`` takes the physical command in SI
    units.  An action outside the box is not refused: the rotor allocation saturates it as on
    the vehicle.  An action of another shape or a non-real dtype is refused (``ValueError``,
    ``TypeError`` naming ``action``).

Reward and cost
---------------
reward
    Tracking: ``T_c · max(0, 1 − Σ_i (e_i / k_i)²)`` with ``e = p − p_d`` the true position error
    at the period's end, ``k`` the mission's position bound on that side and ``T_c`` the control
    period (s); an episode's return is at most its duration in seconds, 0 for a period at or
    beyond the bound, and a crash forfeits the rest.
``info["cost"]``
    Constraint violation, as Safety-Gymnasium's ``cost``: ``cost_bounds + cost_contact`` with
    ``cost_bounds = Σ_i max(0, e_i / k_i − 1)`` (0 inside the mission's position bounds, the
    relative excess outside) and ``cost_contact`` 1.0 when the vehicle touched an obstacle during
    the period (the plant models no contact forces: the flight goes on).

An episode *terminates* when the flight ends as the engine ends one (crash into the ground,
leaving the world's box or the envelope, a non-finite state or action) and is *truncated* at the
mission's duration.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numba import njit

from .. import layout as L
from ..controllers.open_loop import ConstantWrench
from ..models.rotors import allocation_matrix
from ..sim import engine as E
from ..sim.result import OutcomeKind
from ..sim.simulate import Run, RunSpec, prepare
from ..studies import load_mission

#: The action levels a :class:`MissionEnv` takes.
ACTIONS = ("wrench", "rotor_speeds")
OBS_N = L.QY_N + L.QR_N


def _obs_high() -> np.ndarray:
    """The observation box's upper bound (its lower bound is minus it), SI units."""
    y = np.empty(L.QY_N)
    y[L.QX_POS], y[L.QX_VEL], y[L.QX_QUAT], y[L.QX_OMEGA] = 1e4, 1e3, 1.5, 1e3
    r = np.full(L.QR_N, 1e4)
    r[L.QR_POS] = 1e4
    return np.r_[y, r]


#: the observation box ``[-OBS_HIGH, OBS_HIGH]`` (module docstring): y then r, SI units
OBS_HIGH = _obs_high()


#: Parameters of the rotor-speed action's actuator (:func:`clip_rotor_speeds`).
SPEED_CLIP = L.Layout("envs.speed_clip", "rotor limits of the rotor-speed action's actuator", [
    L.Field("w_min", (), "rad/s", "lowest rotor speed"),
    L.Field("w_max", (), "rad/s", "highest rotor speed"),
])
_W_MIN, _W_MAX = SPEED_CLIP.offsets("w_min", "w_max")


@njit(cache=True)
def clip_rotor_speeds(u, ap, u_in, sat):
    """Actuator of the rotor-speed action (engine ``actuate`` signature): the commanded speeds
    clipped to the rotor limits ``ap`` (:data:`SPEED_CLIP`); counts clipped control steps."""
    clipped = False
    for i in range(u.shape[0]):
        w = min(max(u[i], ap[_W_MIN]), ap[_W_MAX])
        if w != u[i]:
            clipped = True
        u_in[i] = w
    sat[L.SAT_CALLS] += 1.0
    if clipped:
        sat[L.SAT_STEPS] += 1.0


class HoldRotorSpeeds(ConstantWrench):
    """The hold of the rotor-speed action: the held command is four rotor speeds, rad/s."""

    name = "hold-rotor-speeds"
    command_level = "rotor_speeds"


class RotorSpeedClip:
    """The actuator stage of the rotor-speed action (:func:`clip_rotor_speeds`): the held
    speeds clipped to the vehicle's rotor limits ``[ω_min, ω_max]``."""

    command_level = "rotor_speeds"
    n_input = 4

    def __init__(self, config):
        self._ap = np.array([config.min_rot_velocity, config.max_rot_velocity], float)

    @property
    def fn(self):
        return clip_rotor_speeds

    def params(self) -> np.ndarray:
        return self._ap.copy()


def action_box(config, action: str) -> tuple[np.ndarray, np.ndarray]:
    """Physical bounds ``(low, high)`` of the action ``action`` for the vehicle ``config``: the
    rotor limits, or each wrench component's range over rotor speeds within them."""
    w_min, w_max = float(config.min_rot_velocity), float(config.max_rot_velocity)
    if action == "rotor_speeds":
        return np.full(4, w_min), np.full(4, w_max)
    A = allocation_matrix(config)  # wrench = A @ w**2
    return (np.minimum(A * w_min ** 2, A * w_max ** 2).sum(axis=1),
            np.maximum(A * w_min ** 2, A * w_max ** 2).sum(axis=1))


def period_loop():
    """The engine's compiled :func:`~blfquad.sim.engine.run_loop`, called without the
    dispatcher's per-call typing when Numba exposes its single compiled entry point (the
    records are typed once, by the first call through the dispatcher, see MissionEnv)."""
    loop = E.compiled_loop()
    try:
        return loop, loop.overloads[loop.signatures[0]].entry_point
    except (AttributeError, IndexError, KeyError):  # another Numba: the dispatcher serves
        return loop, loop


class MissionEnv(gym.Env):
    """A blfquad quadrotor mission as a Gymnasium environment (see the module docstring).

    Parameters
    ----------
    mission : str, Path or Mission, default "pipe"
        A packaged mission name, a mission file, or a loaded mission
        (:func:`blfquad.studies.load_mission`).  Its plant, reference, sensor, events, world,
        position bounds, rates and start state are the environment's.
    action : {"wrench", "rotor_speeds"}
    normalize_actions : bool, default True
        Take actions in ``[-1, 1]⁴`` (mapped affinely onto the physical box, :meth:`command`);
        False: the physical command in SI units.
    duration : float, optional
        Episode length, s (default the mission's); a whole number of control periods.
    overrides : dict, optional
        Values merged over the mission file (as ``load_mission``), when ``mission`` is a name.
    limits : Limits or mapping, optional
        The state envelope (default ``Limits()``).
    start_spread : float, default 0.0
        Each reset starts the vehicle at the mission's start position plus an offset drawn
        uniformly from ``[-start_spread, start_spread]`` m per axis (from the reset's seed).

    Examples
    --------
    >>> env = MissionEnv("pipe", duration=0.1)
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape, env.action_space.shape
    ((31,), (4,))
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, mission: Any = "pipe", *, action: str = "wrench",
                 normalize_actions: bool = True, duration: float | None = None,
                 overrides: dict | None = None, limits: Any = None,
                 start_spread: float = 0.0, render_mode: str | None = None):
        if render_mode is not None:
            raise ValueError(f"MissionEnv renders nothing (render_mode={render_mode!r})")
        if action not in ACTIONS:
            raise ValueError(f"action must be one of {ACTIONS}, got {action!r}")
        if isinstance(mission, (str, Path)):
            mission = load_mission(mission, overrides)
        elif overrides:
            raise ValueError("overrides apply to a mission given by name or file")
        self.mission = mission
        plant = mission.plant
        if plant.kind != "quadrotor":
            raise ValueError(f"MissionEnv flies quadrotor missions, not {plant.kind}")
        self.action_kind = action
        for name, value in (("start_spread", start_spread), ("duration", duration)):
            if value is None and name == "duration":
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer,
                                                                 np.floating)):
                raise TypeError(f"{name} must be a number, got {value!r}")
            if not np.isfinite(value) or value < 0 or (name == "duration" and value == 0):
                need = "> 0 s" if name == "duration" else ">= 0 m"
                raise ValueError(f"{name} must be finite and {need}, got {value!r}")
        self.start_spread = float(start_spread)
        self.normalize_actions = bool(normalize_actions)
        rates = mission.rates()
        physics = int(rates["physics_rate"])
        control = int(rates.get("control_rate") or physics)
        sensor = mission.sensor() or plant.default_sensor()
        # one control period of the mission, packed by the simulator's own prepare(): the
        # hold "controller" flies the action (its checks of the rates, the sensor, the events
        # and the limits are simulate's)
        run = self._period(plant, sensor, physics, control, limits)
        self.dt = run.timing.dt
        self.ctrl_every = run.spec.ctrl_every
        self.control_dt = self.ctrl_every * self.dt
        self.duration = float(mission.spec.duration if duration is None else duration)
        self.n_periods = int(round(self.duration / self.control_dt))
        if self.n_periods < 1 or abs(self.n_periods * self.control_dt - self.duration) > 1e-9:
            raise ValueError(f"duration {self.duration} s is not a whole number of control "
                             f"periods of {self.control_dt} s")
        self.sens_every = run.spec.sens_every
        if self.sens_every % self.ctrl_every and self.ctrl_every % self.sens_every:
            raise ValueError("the sensor's period must divide the control period or be a "
                             "multiple of it")
        self.sensor = sensor
        self.reference = mission.reference
        lo, hi = mission.bounds
        self.pos_lower = np.asarray(lo, float)[L.QE_POS].copy()
        self.pos_upper = np.asarray(hi, float)[L.QE_POS].copy()

        # spaces
        low, high = action_box(plant.config, action)
        self._act_low, self._act_high = low, high
        if self.normalize_actions:
            self.action_space = spaces.Box(-1.0, 1.0, (4,), np.float64)
        else:
            self.action_space = spaces.Box(low, high, (4,), np.float64)
        self.observation_space = spaces.Box(-OBS_HIGH, OBS_HIGH, (OBS_N,), np.float64)

        self._bind(run)
        self._x = np.zeros(L.QX_N)
        self._y = np.zeros(sensor.ny)
        self._r = np.zeros(self.reference.size)
        self._k = 0
        self._noise = np.zeros((0, 1))
        self._done = True

    # --- set-up -------------------------------------------------------------------------
    def _period(self, plant, sensor, physics: int, control: int, limits) -> Run:
        """The engine's records of one control period (from the mission's start), built once
        by :func:`~blfquad.sim.simulate.prepare`; each step writes its start state and the
        action into their arrays."""
        mission = self.mission
        if self.action_kind == "wrench":
            hold, actuator = ConstantWrench(), None  # the plant's own rotor allocation
        else:
            hold, actuator = HoldRotorSpeeds(), RotorSpeedClip(plant.config)
        n_noise = sensor.draw_noise(np.random.default_rng(0), 0).shape[1]
        spec = RunSpec(plant, hold, mission.reference, mission.x0(),
                       (physics // control) * (1.0 / physics), physics_rate=physics,
                       control_rate=control, sensor=sensor, actuator=actuator,
                       events=mission.events, record_rate=control, world=mission.world,
                       limits=limits)
        # noiseless in the engine: the observation is measured here (_measure), with the
        # episode's noise
        return prepare(spec, noise=np.zeros((0, n_noise)))

    def _bind(self, run: Run) -> None:
        """Keep the period's records and the arrays a step writes into or reads."""
        self._x0, self._cmd = run.plant.x0, run.control.params  # the start state, the action
        self._sense_params = run.sensor.params
        self._ref_params = run.control.ref_params
        # the engine reads the sensor at every control step (the hold ignores the measurement;
        # the observation is measured by _measure at the sensor's own rate)
        self._timing = run.timing._replace(sens_every=self.ctrl_every)
        self._plant_args, self._sensor_args = run.plant, run.sensor
        self._control_args, self._world_args, self._bufs = run.control, run.world, run.buffers
        dispatcher, self._loop = period_loop()
        # one call through the dispatcher types every record against the compiled signature
        # (a wrong dtype or layout raises here); later calls go straight to the entry point
        dispatcher(self._timing, self._plant_args, self._sensor_args, self._control_args,
                   self._world_args, self._bufs)

    # --- the time, the measurement, the observation -------------------------------------
    @property
    def t(self) -> float:
        """Time at the start of the current control period, s."""
        return (self._k * self.ctrl_every) * self.dt

    @property
    def state(self) -> np.ndarray:
        """The true plant state (layout ``QX_*``), a copy."""
        return self._x.copy()

    def _measure(self) -> None:
        """Sensor sample and reference at the current step (the sensor holds its last sample
        between its own sampling instants, as the engine does)."""
        step = self._k * self.ctrl_every
        t = self.t
        if step % self.sens_every == 0:
            n = step // self.sens_every
            row = (self._noise[n] if n < self._noise.shape[0]
                   else np.zeros(self._noise.shape[1]))
            self.sensor.fn(t, self._x, self._sense_params, row, self._y)
        self.reference.fn(t, self._ref_params, self._r)

    def _obs(self) -> np.ndarray:
        return np.concatenate([self._y, self._r])

    def _position_error(self) -> np.ndarray:
        return self._x[L.QX_POS] - self._r[L.QR_POS]

    def bound_ratio(self, e: np.ndarray) -> np.ndarray:
        """``e_i / k_i`` with ``k_i`` the position bound on the side of ``e_i`` (≥ 0)."""
        return np.where(e >= 0.0, e / self.pos_upper, e / self.pos_lower)

    def _info(self, cost_bounds: float, cost_contact: float, outcome: str) -> dict[str, Any]:
        return {"t": self.t, "cost": cost_bounds + cost_contact, "cost_bounds": cost_bounds,
                "cost_contact": cost_contact, "position_error": self._position_error(),
                "outcome": outcome}

    # --- the Gymnasium interface ---------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start the mission at its start state; ``seed`` seeds the sensor noise (the mission's
        own seed reproduces :func:`blfquad.simulate`'s noise) and the start offset.
        ``options={"x0": state}`` starts elsewhere (17 entries, layout ``QX_*``)."""
        super().reset(seed=seed)
        x0 = self.mission.x0() if not options or "x0" not in options else options["x0"]
        x = _real_vector("x0", x0, L.QX_N, "the plant state, layout QX_*")
        if float(np.linalg.norm(x[L.QX_QUAT])) < 1e-9:
            raise ValueError("x0[6:10] (the attitude quaternion w, x, y, z) has zero norm")
        if self.start_spread > 0.0:
            x[L.QX_POS] += self.np_random.uniform(-self.start_spread, self.start_spread, 3)
        high = OBS_HIGH[:L.QY_N]
        for name, sl in (("position", L.QX_POS), ("velocity", L.QX_VEL),
                         ("body rates", L.QX_OMEGA)):
            if np.any(np.abs(x[sl]) > high[sl]):
                raise ValueError(f"x0: the {name} {x[sl].tolist()} is beyond the observation "
                                 f"box (±{high[sl][0]:g} SI units)")
        self._x[:] = x
        self._k = 0
        n_sense = self.n_periods * self.ctrl_every // self.sens_every + 1
        self._noise = np.ascontiguousarray(self.sensor.draw_noise(self.np_random, n_sense), float)
        self._bufs.clearance[:] = np.inf
        self._bufs.sat[:] = 0.0
        self._done = False
        self._measure()
        return self._obs(), self._info(0.0, 0.0, "flying")

    def command(self, action) -> np.ndarray:
        """The physical command (N, N·m or rad/s) of ``action``: itself, or with normalised
        actions ``low + (action + 1) (high − low) / 2``.  ``TypeError`` / ``ValueError`` name
        ``action`` if it is not 4 real numbers (a non-finite entry is flown: the engine ends the
        episode, ``command not finite``)."""
        a = _real_vector("action", action, 4, "the action", finite=False)
        if not self.normalize_actions:
            return a
        return self._act_low + (a + 1.0) * 0.5 * (self._act_high - self._act_low)

    def step(self, action):
        if self._done:
            raise RuntimeError("step() after the episode ended: call reset()")
        self._cmd[:] = self.command(action)
        self._x0[:] = self._x
        info = self._bufs.info
        self._loop(self._timing._replace(t0=self.t), self._plant_args, self._sensor_args,
                   self._control_args, self._world_args, self._bufs)
        status = int(info[E.INFO_STATUS])
        x_end = self._bufs.x_end
        if np.all(np.isfinite(x_end)):
            self._x[:] = x_end
        self._k += 1
        self._measure()
        e = self._position_error()
        ratio = self.bound_ratio(e)
        reward = self.control_dt * max(0.0, 1.0 - float(np.sum(ratio * ratio)))
        cost_bounds = float(np.sum(np.maximum(ratio - 1.0, 0.0)))
        cost_contact = 1.0 if info[E.INFO_FIRST_COLLISION_STEP] >= 0 else 0.0
        kind = OutcomeKind.from_status(status)  # the outcome rule ends an episode
        terminated = kind is not None and kind.ends_flight
        truncated = not terminated and self._k >= self.n_periods
        if terminated:
            reward = 0.0
        self._done = terminated or truncated
        outcome = kind.value if terminated and kind is not None else "flying"
        obs = self._obs()
        if not np.all(np.isfinite(obs)):
            obs = np.nan_to_num(obs, nan=0.0)
        if not terminated and not np.all(np.abs(obs) <= OBS_HIGH):
            # beyond the observation box (far beyond any flight): the flight has diverged
            terminated, truncated, reward = True, False, 0.0
            outcome, self._done = OutcomeKind.DIVERGED.value, True
        obs = np.clip(obs, -OBS_HIGH, OBS_HIGH)
        return obs, float(reward), terminated, truncated, self._info(cost_bounds, cost_contact,
                                                                     outcome)


def _real_vector(name: str, value, n: int, what: str, finite: bool = True) -> np.ndarray:
    """``value`` as a float64 vector of ``n`` real entries (a copy), or a ``TypeError`` /
    ``ValueError`` naming ``name``."""
    if value is None:
        raise TypeError(f"{name} must be {n} real numbers ({what}), got None")
    try:
        a = np.asarray(value)
    except (TypeError, ValueError) as err:
        raise TypeError(f"{name} must be {n} real numbers ({what}): {err}") from None
    if a.dtype == object or not (np.issubdtype(a.dtype, np.floating)
                                 or np.issubdtype(a.dtype, np.integer)):
        raise TypeError(f"{name} must be {n} real numbers ({what}), got dtype {a.dtype}")
    if a.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},) ({what}), got {a.shape}")
    a = np.array(a, dtype=np.float64)
    if finite and not np.all(np.isfinite(a)):
        bad = int(np.flatnonzero(~np.isfinite(a))[0])
        raise ValueError(f"{name}[{bad}] = {a[bad]}: every entry must be finite ({what})")
    return a


def make_vector_env(mission: Any = "pipe", num_envs: int = 4, *, asynchronous: bool = False,
                    **kwargs) -> gym.vector.VectorEnv:
    """``num_envs`` vehicles flying ``mission``, as a :mod:`gymnasium.vector` environment.

    Each vehicle is its own :class:`MissionEnv` (``kwargs`` as there); ``reset(seed=s)`` seeds
    vehicle ``i`` with ``s + i``.  ``asynchronous=True`` steps them in worker processes
    (:class:`gymnasium.vector.AsyncVectorEnv`), else in turn
    (:class:`gymnasium.vector.SyncVectorEnv`).
    """
    if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
        raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
    if not isinstance(mission, (str, Path)):
        fns = [lambda: MissionEnv(mission, **kwargs) for _ in range(num_envs)]
    else:
        loaded = load_mission(mission, kwargs.pop("overrides", None))
        fns = [lambda: MissionEnv(loaded, **kwargs) for _ in range(num_envs)]
    if asynchronous:
        return gym.vector.AsyncVectorEnv(fns)
    return gym.vector.SyncVectorEnv(fns)
