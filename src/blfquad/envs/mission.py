"""A quadrotor mission as a :class:`gymnasium.Env`, flown by the compiled engine.

One :meth:`MissionEnv.step` is one control period of the mission: the action is held (zero-order
hold, as the engine holds every controller's command) while the engine's own compiled
:func:`~blfquad.sim.engine.run_loop` integrates the plant over the period's physics steps — the
plant's derivative and post-step, its rotor allocation (wrench action) or a clip to the rotor
limits (rotor-speed action), the mission's payload and wind events at their exact times, the
world (obstacles, ground, box) and the state envelope (:class:`~blfquad.sim.simulate.Limits`).
Nothing of the dynamics is written here: the period runs ``run_loop`` with the open-loop
:class:`~blfquad.controllers.open_loop.ConstantWrench` step as its "controller", whose command
is the action.

Spaces
------
observation : Box(-inf, inf, (31,), float64)
    The measurement ``y`` (13: position m, velocity m/s, quaternion, body rates rad/s — the
    mission's sensor, noise included) then the reference ``r`` (18: desired position and its
    four derivatives, yaw, yaw rate, yaw acceleration) at the period's start; the layouts of
    :mod:`blfquad.layout`.  ``y, r = obs[:13], obs[13:]`` is what a blfquad controller reads.
action : Box(low, high, (4,), float64)
    ``action="wrench"``: collective thrust (N) and body moments (N·m), bounded by what the rotors
    can produce per axis (thrust ``[4 k_f ω_min², 4 k_f ω_max²]``, moment j ``±Σ_i |A_ji| ω_max²``
    with ``A`` the allocation matrix); ``action="rotor_speeds"``: rotor-speed commands (rad/s) in
    ``[ω_min, ω_max]``.  ``normalize_actions=True`` maps ``[-1, 1]⁴`` affinely onto the same box.
    An action outside the box is not refused: the rotor allocation saturates it as on the vehicle.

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
from ..sim.simulate import Limits
from ..studies import load_mission

#: The action levels a :class:`MissionEnv` takes.
ACTIONS = ("wrench", "rotor_speeds")
OBS_N = L.QY_N + L.QR_N


@njit(cache=True)
def clip_rotor_speeds(u, ap, u_in, sat):
    """Actuator of the rotor-speed action (engine ``actuate`` signature): the commanded speeds
    clipped to ``[ap[0], ap[1]]`` rad/s, the rotor limits; counts clipped control steps."""
    clipped = False
    for i in range(u.shape[0]):
        w = min(max(u[i], ap[0]), ap[1])
        if w != u[i]:
            clipped = True
        u_in[i] = w
    sat[L.SAT_CALLS] += 1.0
    if clipped:
        sat[L.SAT_STEPS] += 1.0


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
    normalize_actions : bool, default False
        Take actions in ``[-1, 1]⁴`` (mapped onto the physical box) instead of SI units.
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
                 normalize_actions: bool = False, duration: float | None = None,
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
        if not start_spread >= 0.0:
            raise ValueError(f"start_spread must be >= 0 m, got {start_spread!r}")
        self.start_spread = float(start_spread)
        self.normalize_actions = bool(normalize_actions)
        rates = mission.rates()
        physics = int(rates["physics_rate"])
        control = int(rates.get("control_rate") or physics)
        if physics % control:
            raise ValueError(f"control rate {control} Hz does not divide physics {physics} Hz")
        self.dt = 1.0 / physics
        self.ctrl_every = physics // control
        self.control_dt = self.ctrl_every * self.dt
        self.duration = float(mission.spec.duration if duration is None else duration)
        self.n_periods = int(round(self.duration / self.control_dt))
        if self.n_periods < 1 or abs(self.n_periods * self.control_dt - self.duration) > 1e-9:
            raise ValueError(f"duration {self.duration} s is not a whole number of control "
                             f"periods of {self.control_dt} s")
        sensor = mission.sensor() or plant.default_sensor()
        self.sens_every = self.ctrl_every if sensor.rate is None else physics // int(sensor.rate)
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
        self.observation_space = spaces.Box(-np.inf, np.inf, (OBS_N,), np.float64)

        # the engine's records for one control period, built once (arrays mutated in place)
        self._build_records(plant, sensor, limits)
        self._x = np.zeros(L.QX_N)
        self._y = np.zeros(sensor.ny)
        self._r = np.zeros(self.reference.size)
        self._k = 0
        self._noise = np.zeros((0, 1))
        self._done = True

    # --- set-up -------------------------------------------------------------------------
    def _build_records(self, plant, sensor, limits) -> None:
        mission = self.mission
        events = sorted(mission.events, key=lambda ev: ev.time)
        cfg, times, vectors = plant.config, [], []
        for ev in events:  # each event's configuration, folded in time order (as simulate)
            cfg = ev.apply(cfg)
            times.append(float(ev.time))
            vectors.append(plant.pack(cfg))
        pp0 = np.ascontiguousarray(plant.params(), float)
        if self.action_kind == "wrench":
            act = plant.default_actuator()
            actuate, ap = act.fn, np.ascontiguousarray(act.params(), float)
        else:
            actuate = clip_rotor_speeds
            ap = np.array([plant.config.min_rot_velocity, plant.config.max_rot_velocity], float)
        world = mission.world
        if world is None:
            world_fn, wp, n_obst = E.no_world, np.zeros(1), 0
        else:
            world_fn, wp = world.fn, np.ascontiguousarray(world.params(plant), float)
            n_obst = len(world.obstacle_names())
        rows = Limits.of(limits).rows()
        self._sense_params = np.ascontiguousarray(sensor.params(), float)
        self._ref_params = np.ascontiguousarray(self.reference.params(), float)
        self._cmd = np.zeros(L.QU_N)  # the held action: ConstantWrench's parameter vector
        self._x0 = np.zeros(L.QX_N)
        hold = ConstantWrench()
        n_noise = sensor.draw_noise(np.random.default_rng(0), 0).shape[1]
        self._timing = E.Timing(t0=0.0, dt=self.dt, n_steps=self.ctrl_every,
                                ctrl_every=self.ctrl_every, sens_every=self.ctrl_every,
                                rec_every=self.ctrl_every)
        self._plant_args = E.PlantArgs(
            x0=self._x0, deriv=E.role_address(plant.deriv, "deriv"),
            post_step=E.role_address(plant.post_step, "post_step"), params=pp0,
            event_times=np.array(times, float),
            event_params=np.array(vectors, float).reshape(len(vectors), pp0.shape[0]),
            actuate=E.role_address(actuate, "actuate"), actuator_params=ap, n_input=4)
        self._sensor_args = E.SensorArgs(sense=E.role_address(sensor.fn, "sense"),
                                         params=self._sense_params, ny=sensor.ny,
                                         noise=np.zeros((0, n_noise)))
        self._control_args = E.ControlArgs(
            ref=E.role_address(self.reference.fn, "ref"), ref_params=self._ref_params,
            step=E.role_address(hold.step_fn, "ctrl"), params=self._cmd, memory=np.zeros(1),
            n_command=L.QU_N, n_error=L.QE_N, lower=np.full(L.QE_N, -np.inf),
            upper=np.full(L.QE_N, np.inf), stop_on_violation=False)
        self._world_args = E.WorldArgs(
            check=E.role_address(world_fn, "world"), params=wp, stop_on_collision=False,
            limit_slices=np.array([(sl.start, sl.stop) for _, sl, _ in rows],
                                  np.int64).reshape(len(rows), 2),
            limit_max=np.array([m for _, _, m in rows], float))
        nx, nr = L.QX_N, self.reference.size
        self._bufs = E.Buffers(
            t=np.zeros(2), x=np.zeros((2, nx)), r=np.zeros((2, nr)), u=np.zeros((2, L.QU_N)),
            e=np.zeros((2, L.QE_N)), viol_steps=np.zeros(L.QE_N, np.int64),
            peak_ratio=np.zeros(L.QE_N), sat=np.zeros(L.SAT_N), clearance=np.full(n_obst, np.inf),
            event_states=np.zeros((len(events), nx)), x_end=np.zeros(nx),
            x_contact=np.zeros(nx), info=np.zeros(E.INFO_N, np.int64))
        dispatcher, self._loop = period_loop()
        self._x0[:] = self.mission.x0()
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
        own seed reproduces :func:`blfquad.simulate`'s noise) and the start offset.  ``options={"x0": state}``
        starts elsewhere (17 entries, layout ``QX_*``)."""
        super().reset(seed=seed)
        x0 = self.mission.x0() if not options or "x0" not in options else options["x0"]
        self._x[:] = np.asarray(x0, float)
        if self.start_spread > 0.0:
            self._x[L.QX_POS] += self.np_random.uniform(-self.start_spread, self.start_spread, 3)
        self._k = 0
        n_sense = self.n_periods * self.ctrl_every // self.sens_every + 1
        self._noise = np.ascontiguousarray(self.sensor.draw_noise(self.np_random, n_sense), float)
        self._bufs.clearance[:] = np.inf
        self._bufs.sat[:] = 0.0
        self._done = False
        self._measure()
        return self._obs(), self._info(0.0, 0.0, "flying")

    def command(self, action) -> np.ndarray:
        """The physical command (N, N·m or rad/s) of ``action``."""
        a = np.asarray(action, float).reshape(4)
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
        return obs, float(reward), terminated, truncated, self._info(cost_bounds, cost_contact,
                                                                     outcome)


def make_vector_env(mission: Any = "pipe", num_envs: int = 4, *, asynchronous: bool = False,
                    **kwargs) -> gym.vector.VectorEnv:
    """``num_envs`` vehicles flying ``mission``, as a :mod:`gymnasium.vector` environment.

    Each vehicle is its own :class:`MissionEnv` (``kwargs`` as there); ``reset(seed=s)`` seeds
    vehicle ``i`` with ``s + i``.  ``asynchronous=True`` steps them in worker processes
    (:class:`gymnasium.vector.AsyncVectorEnv`), else in turn
    (:class:`gymnasium.vector.SyncVectorEnv`).
    """
    if not isinstance(mission, (str, Path)):
        fns = [lambda: MissionEnv(mission, **kwargs) for _ in range(num_envs)]
    else:
        loaded = load_mission(mission, kwargs.pop("overrides", None))
        fns = [lambda: MissionEnv(loaded, **kwargs) for _ in range(num_envs)]
    if asynchronous:
        return gym.vector.AsyncVectorEnv(fns)
    return gym.vector.SyncVectorEnv(fns)
