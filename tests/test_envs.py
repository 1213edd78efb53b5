"""blfquad.envs: a mission as a Gymnasium environment on the compiled engine."""

from __future__ import annotations

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

from blfquad import layout as L  # noqa: E402
from blfquad import simulate  # noqa: E402
from blfquad.envs import ENV_ID, MissionEnv, make_vector_env  # noqa: E402
from blfquad.studies import build_controller, flight_kwargs, load_mission  # noqa: E402


@pytest.fixture(scope="module")
def pipe():
    return load_mission("pipe")


def test_check_env_passes_for_both_action_levels(pipe):
    check_env(MissionEnv(pipe, duration=0.1), skip_render_check=True)
    check_env(MissionEnv("ring", action="rotor_speeds", normalize_actions=True, duration=0.1),
              skip_render_check=True)


def test_registered_id_makes_the_env():
    env = gym.make(ENV_ID, mission="pipe", duration=0.1)
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=1)
    assert env.observation_space.contains(obs)


def test_blf_through_the_wrench_action_reproduces_simulate(pipe):
    """A BLF controller reading the observation and commanding the wrench flies exactly the
    flight blfquad.simulate flies with it in the loop."""
    ctrl = build_controller(pipe, "blf-nominal")
    duration = 1.0
    kw = flight_kwargs(pipe, ctrl)
    kw.update(duration=duration, record_rate=kw["control_rate"])
    res = simulate(**kw)
    assert res.outcome.kind.value == "completed"
    env = MissionEnv(pipe, normalize_actions=False, duration=duration)  # the law's wrench, SI
    obs, info = env.reset(seed=pipe.seed)
    ctrl.reset()
    states, commands = [env.state], []
    done = False
    while not done:
        u = ctrl.update(info["t"], obs[:L.QY_N], obs[L.QY_N:]).values
        commands.append(u)
        obs, reward, terminated, truncated, info = env.step(u)
        states.append(env.state)
        done = terminated or truncated
    assert truncated and not terminated
    assert len(states) == res.x.shape[0] == env.n_periods + 1
    np.testing.assert_allclose(np.array(states), res.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.array(commands), res.u[:-1], rtol=0, atol=1e-7)


def test_cost_is_zero_inside_the_bounds_and_positive_outside(pipe):
    env = MissionEnv(pipe, normalize_actions=False, duration=0.1)  # SI units
    hover = env.action_space.low.copy()
    hover[0] = pipe.plant.config.total_mass() * 9.81
    hover[1:] = 0.0
    env.reset(seed=0)
    _, reward, _, _, info = env.step(hover)
    assert info["cost"] == 0.0 and info["cost_bounds"] == 0.0 and info["cost_contact"] == 0.0
    assert 0.0 < reward <= env.control_dt
    x0 = pipe.x0().copy()
    x0[0] += 0.45  # 1.5 times the 0.3 m bound in x
    env.reset(seed=0, options={"x0": x0})
    _, reward, _, _, info = env.step(hover)
    assert info["cost_bounds"] == pytest.approx(0.5, abs=0.01)
    assert info["cost"] >= info["cost_bounds"] > 0.0
    assert reward == 0.0


def test_observations_stay_in_the_space_and_a_fall_terminates(pipe):
    env = MissionEnv(pipe, normalize_actions=False, duration=1.0)  # np.zeros(4): no thrust
    obs, _ = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    env.action_space.seed(3)
    for _ in range(20):
        obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs)
        assert not (terminated or truncated)
    # no thrust: the vehicle falls 1.5 m onto the ground (≈ 0.55 s) and the episode ends
    env.reset(seed=3)
    steps, terminated, info = 0, False, {}
    while not terminated:
        _, _, terminated, truncated, info = env.step(np.zeros(4))
        steps += 1
        assert not truncated
    assert info["outcome"] == "crashed"
    assert 0.45 < info["t"] < 0.7
    with pytest.raises(RuntimeError):
        env.step(np.zeros(4))


def test_normalized_actions_map_onto_the_physical_box(pipe):
    env = MissionEnv(pipe, normalize_actions=True, duration=0.1)
    phys = MissionEnv(pipe, normalize_actions=False, duration=0.1)
    np.testing.assert_allclose(env.command(-np.ones(4)), phys.action_space.low)
    np.testing.assert_allclose(env.command(np.ones(4)), phys.action_space.high)
    assert env.action_space.low.tolist() == [-1.0] * 4


def test_vector_env_equals_independent_single_envs(pipe):
    n, steps = 3, 25
    venv = make_vector_env(pipe, n, duration=0.1, normalize_actions=False)
    obs, _ = venv.reset(seed=10)
    assert obs.shape == (n, L.QY_N + L.QR_N)
    rng = np.random.default_rng(0)
    hover = pipe.plant.config.total_mass() * 9.81
    actions = [np.column_stack([hover + rng.normal(0, 2, n), rng.normal(0, 0.05, (n, 3))])
               for _ in range(steps)]
    v_obs, v_rew, v_cost = [], [], []
    for a in actions:
        o, r, term, trunc, info = venv.step(a)
        v_obs.append(o)
        v_rew.append(r)
        v_cost.append(info["cost"])
    venv.close()
    v_obs_a = np.array(v_obs)
    assert not np.allclose(v_obs_a[:, 0], v_obs_a[:, 1])  # the vehicles differ
    for i in range(n):
        env = MissionEnv(pipe, normalize_actions=False, duration=0.1)
        env.reset(seed=10 + i)
        for k, a in enumerate(actions):
            o, r, _, _, info = env.step(a[i])
            np.testing.assert_array_equal(o, v_obs_a[k, i])
            assert r == v_rew[k][i] and info["cost"] == v_cost[k][i]


def test_contact_with_an_obstacle_costs_one_per_period_and_flies_on():
    env = MissionEnv("ring", normalize_actions=False, duration=0.1)
    x0 = env.mission.x0().copy()
    x0[:3] = (4.0, 0.6, 1.5)  # on the tube of ring 1 (centre (4, 0, 1.5), diameter 1.2 m)
    hover = np.array([env.mission.plant.config.total_mass() * 9.81, 0.0, 0.0, 0.0])
    env.reset(seed=0, options={"x0": x0})
    _, _, terminated, truncated, info = env.step(hover)
    assert info["cost_contact"] == 1.0 and not (terminated or truncated)
    assert info["cost"] == info["cost_bounds"] + 1.0
    env.reset(seed=0)
    _, _, _, _, info = env.step(hover)
    assert info["cost_contact"] == 0.0


def test_check_env_gives_no_warning_with_the_default_spaces(pipe):
    """Finite observation bounds and a normalised action space: Gymnasium's checker is silent
    (it warned three times with the unbounded observation and the physical action box)."""
    import warnings

    for env in (MissionEnv(pipe, duration=0.1), MissionEnv("ring", action="rotor_speeds",
                                                           duration=0.1)):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            check_env(env, skip_render_check=True)
        assert [str(w.message) for w in caught] == []
        assert np.all(np.isfinite(env.observation_space.high))
        assert env.action_space.low.tolist() == [-1.0] * 4
        assert env.action_space.high.tolist() == [1.0] * 4


@pytest.mark.parametrize("action, error", [
    (None, TypeError), (np.zeros(3), ValueError), (np.zeros((2, 2)), ValueError),
    (np.zeros(4, complex), TypeError), (np.zeros(4, bool), TypeError),
    (np.array([None] * 4), TypeError), ("abcd", TypeError), ([1, 2, [3], 4], TypeError)])
def test_an_action_that_is_not_four_real_numbers_is_refused(pipe, action, error):
    env = MissionEnv(pipe, duration=0.1)
    env.reset(seed=0)
    with pytest.raises(error, match="action"):
        env.step(action)


@pytest.mark.parametrize("change, what", [
    (lambda x: np.full(17, np.nan), "x0"), (lambda x: x[:16], "x0"),
    (lambda x: np.r_[1e300, x[1:]], "position"), (lambda x: np.r_[x[:3], -1e9, x[4:]],
                                                  "velocity"),
    (lambda x: np.r_[x[:6], np.zeros(4), x[10:]], "quaternion"),
    (lambda x: x.astype(complex), "x0")])
def test_a_start_state_that_cannot_fly_is_refused_at_reset(pipe, change, what):
    env = MissionEnv(pipe, duration=0.1)
    with pytest.raises((ValueError, TypeError), match=what):
        env.reset(seed=0, options={"x0": change(pipe.x0().copy())})


@pytest.mark.parametrize("kwargs, what", [
    (dict(duration=float("inf")), "duration"), (dict(duration="10"), "duration"),
    (dict(duration=-1.0), "duration"), (dict(start_spread=float("inf")), "start_spread"),
    (dict(start_spread=float("nan")), "start_spread"), (dict(start_spread=None), "start_spread")])
def test_bad_env_arguments_name_the_argument(pipe, kwargs, what):
    with pytest.raises((ValueError, TypeError), match=what):
        MissionEnv(pipe, **kwargs)


@pytest.mark.parametrize("n", [0, -1, 2.5, True, None])
def test_make_vector_env_refuses_a_bad_count(pipe, n):
    with pytest.raises(ValueError, match="num_envs"):
        make_vector_env(pipe, n, duration=0.1)
