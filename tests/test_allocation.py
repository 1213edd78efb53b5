"""The two rotor allocations (models.rotors): "clip" is the old per-rotor clipping bit for bit;
"attitude-priority" keeps roll/pitch, then the collective, and gives up yaw first."""

import dataclasses
from importlib import resources

import numpy as np
import pytest
from numba import njit

from blfquad import layout as L
from blfquad.config import ConfigError
from blfquad.models.quadrotor import Payload, QuadrotorPlant, load_vehicle
from blfquad.models.rotors import (
    ALLOCATIONS,
    RotorAllocator,
    allocate,
    allocation_matrix,
    pack_allocation,
)

PELICAN = load_vehicle("pelican")
X450 = load_vehicle("x450")
VEHICLES = {"pelican": PELICAN, "x450": X450}


@njit(cache=True)
def old_allocate(u, ap, w_cmd, sat):
    """The allocator before the attitude-priority mode (verbatim copy): the reference of "clip"."""
    lo = ap[L.QA_W_MIN] ** 2
    hi = ap[L.QA_W_MAX] ** 2
    clipped = False
    for i in range(4):
        w2 = 0.0
        for j in range(4):
            w2 += ap[L.QA_AINV0 + 4 * i + j] * u[j]
        if w2 < lo:
            w2 = lo
            clipped = True
        elif w2 > hi:
            w2 = hi
            clipped = True
        w_cmd[i] = np.sqrt(w2)
    sat[L.SAT_CALLS] += 1.0
    if clipped:
        sq = 0.0
        dT = 0.0
        for i in range(4):
            d = -u[i]
            for j in range(4):
                d += ap[L.QA_A0 + 4 * i + j] * w_cmd[j] * w_cmd[j]
            sq += d * d
            if i == 0:
                dT = abs(d)
        sat[L.SAT_STEPS] += 1.0
        sat[L.SAT_SUM] += np.sqrt(sq)
        if dT > sat[L.SAT_MAX]:
            sat[L.SAT_MAX] = dT


def limits(cfg):
    return cfg.min_rot_velocity ** 2, cfg.max_rot_velocity ** 2


def wide_wrenches(cfg, n, seed):
    """``n`` wrenches (n, 4), many outside what the rotors reach: thrust 0..1.5 T_max, moments up
    to 1.5x the largest each axis has at mid thrust."""
    rng = np.random.default_rng(seed)
    A = allocation_matrix(cfg)
    lo, hi = limits(cfg)
    t_max = A[0].sum() * hi
    m_max = np.abs(A[1:]).sum(axis=1) * (hi - lo) / 2
    return np.column_stack([rng.uniform(0.0, 1.5 * t_max, n),
                            rng.uniform(-1.5, 1.5, (n, 3)) * m_max])


def run(u, ap):
    w = np.empty(4)
    sat = np.zeros(L.SAT_N)
    allocate(np.ascontiguousarray(u, float), ap, w, sat)
    return w, sat


def feasible_collective(cfg, moments, c_grid):
    """Brute force: which collectives of ``c_grid`` (N) keep every rotor in range with
    ``moments`` (..., 3) (the grid checked rotor by rotor, no interval algebra)."""
    A_inv = np.linalg.inv(allocation_matrix(cfg))
    lo, hi = limits(cfg)
    w2 = (c_grid[:, None, None] * A_inv[None, None, :, 0]
          + np.einsum("ij,...j->...i", A_inv[:, 1:], moments)[None])
    return np.all((w2 >= lo) & (w2 <= hi), axis=-1)  # (n_c, ...)


# ---------------------------------------------------------------------------------------------
def test_clip_is_the_old_allocator_bit_for_bit():
    for cfg in VEHICLES.values():
        ap = pack_allocation(cfg, "clip")
        sat_new, sat_old = np.zeros(L.SAT_N), np.zeros(L.SAT_N)
        clipped = 0
        for u in wide_wrenches(cfg, 2000, seed=1):
            w_new, w_old = np.empty(4), np.empty(4)
            allocate(u, ap, w_new, sat_new)
            old_allocate(u, ap, w_old, sat_old)
            assert np.array_equal(w_new, w_old)
            clipped += int(np.any(w_new == cfg.max_rot_velocity) or np.any(w_new == 0.0))
        assert np.array_equal(sat_new, sat_old)
        assert sat_new[L.SAT_CALLS] == 2000 and sat_new[L.SAT_STEPS] == clipped > 500


@pytest.mark.parametrize("name", sorted(VEHICLES))
@pytest.mark.parametrize("mode", sorted(ALLOCATIONS))
def test_inside_the_range_both_give_the_exact_inverse(name, mode):
    cfg = VEHICLES[name]
    lo, hi = limits(cfg)
    A = allocation_matrix(cfg)
    ap = pack_allocation(cfg, mode)
    rng = np.random.default_rng(2)
    for w2 in rng.uniform(lo, hi, (300, 4)):
        u = A @ w2
        w, sat = run(u, ap)
        np.testing.assert_allclose(w ** 2, w2, rtol=1e-9, atol=1e-6 * hi)
        np.testing.assert_allclose(A @ w ** 2, u, rtol=0, atol=1e-9 * A[0].sum() * hi)
        assert sat[L.SAT_STEPS] == 0 and sat[L.SAT_SUM] == 0.0


@pytest.mark.parametrize("name", sorted(VEHICLES))
def test_attitude_priority_keeps_roll_pitch_whenever_they_fit(name):
    cfg = VEHICLES[name]
    lo, hi = limits(cfg)
    A = allocation_matrix(cfg)
    ap = pack_allocation(cfg, "attitude-priority")
    us = wide_wrenches(cfg, 1500, seed=3)
    c_grid = np.linspace(0.0, A[0].sum() * hi, 4001)
    rp_fits = feasible_collective(cfg, np.column_stack([us[:, 1:3], 0 * us[:, 0]]),
                                  c_grid).any(axis=0)
    assert 300 < rp_fits.sum() < 1500  # the set has both kinds
    for u, fits in zip(us, rp_fits):
        w, _ = run(u, ap)
        assert np.all(w >= cfg.min_rot_velocity) and np.all(w <= cfg.max_rot_velocity)
        got = A @ w ** 2
        if fits:
            np.testing.assert_allclose(got[1:3], u[1:3], rtol=0, atol=1e-9)
        else:  # scaled down uniformly: same direction, shorter, and the most that fits
            s = np.dot(got[1:3], u[1:3]) / np.dot(u[1:3], u[1:3])
            assert 0.0 <= s < 1.0
            np.testing.assert_allclose(got[1:3], s * u[1:3], rtol=0, atol=1e-9)
            more = feasible_collective(cfg, np.r_[1.01 * s * u[1:3], 0.0], c_grid)
            assert not more.any()


@pytest.mark.parametrize("name", sorted(VEHICLES))
def test_yaw_gives_way_last_and_as_little_as_the_rotors_need(name):
    """A yaw command that cannot fit: roll/pitch still exact, the delivered yaw has the commanded
    sign and is the largest that fits with any collective (brute force over μ and collective)."""
    cfg = VEHICLES[name]
    lo, hi = limits(cfg)
    A = allocation_matrix(cfg)
    ap = pack_allocation(cfg, "attitude-priority")
    t_max = A[0].sum() * hi
    mz_max = np.abs(A[3]).sum() * (hi - lo) / 2  # the most yaw any collective gives
    rng = np.random.default_rng(4)
    c_grid = np.linspace(0.0, t_max, 2001)
    mu_grid = np.linspace(0.0, 1.0, 401)
    checked = 0
    for _ in range(40):
        mz = rng.choice([-1, 1]) * rng.uniform(1.2, 3.0) * mz_max
        mxy = rng.uniform(-0.15, 0.15, 2) * mz_max / cfg.moment_constant * cfg.arm_length
        u = np.r_[rng.uniform(0.3, 0.9) * t_max, mxy, mz]
        w, sat = run(u, ap)
        got = A @ w ** 2
        assert np.all(w >= cfg.min_rot_velocity) and np.all(w <= cfg.max_rot_velocity)
        if not feasible_collective(cfg, np.r_[mxy, 0.0], c_grid).any():
            continue  # roll/pitch alone do not fit: tested above
        checked += 1
        np.testing.assert_allclose(got[1:3], mxy, rtol=0, atol=1e-9)
        mu = got[3] / mz
        assert 0.0 <= mu < 1.0 and sat[L.SAT_STEPS] == 1
        moments = np.column_stack([np.tile(mxy, (mu_grid.size, 1)), mu_grid * mz])
        ok = feasible_collective(cfg, moments, c_grid).any(axis=0)
        mu_brute = mu_grid[ok].max()
        assert mu_brute <= mu + 1e-9 and mu - mu_brute <= 2 * (mu_grid[1] - mu_grid[0])
    assert checked >= 20


def test_yaw_that_fits_keeps_the_thrust_nearest_the_command():
    """Roll/pitch and yaw fit but the thrust commanded does not: all moments kept, the collective
    moved to the nearest thrust that fits (the end of the band of fitting collectives)."""
    cfg = PELICAN
    A = allocation_matrix(cfg)
    lo, hi = limits(cfg)
    ap = pack_allocation(cfg, "attitude-priority")
    m = np.array([0.3, -0.2, 0.05])
    c_grid = np.linspace(0.0, A[0].sum() * hi, 200001)
    ok = feasible_collective(cfg, m[None], c_grid)[:, 0]
    for T, end in ((1.2 * A[0].sum() * hi, c_grid[ok].max()), (0.0, c_grid[ok].min())):
        w, _ = run(np.r_[T, m], ap)
        got = A @ w ** 2
        np.testing.assert_allclose(got[1:], m, rtol=0, atol=1e-9)
        assert abs(got[0] - end) <= c_grid[1] - c_grid[0]


def test_not_finite_commands_pass_through_as_clip_does():
    for mode in ALLOCATIONS:
        w, sat = run([np.nan, 0.0, 0.0, 0.0], pack_allocation(PELICAN, mode))
        assert np.all(np.isnan(w)) and sat[L.SAT_STEPS] == 0


# --- the vehicle property ---------------------------------------------------------------------
def test_vehicles_choose_their_allocation_and_a_mission_can_switch_it():
    assert PELICAN.allocation == "clip" and X450.allocation == "clip"
    assert RotorAllocator(PELICAN).params()[L.QA_MODE] == L.QA_MODE_CLIP
    x450 = dataclasses.replace(X450, allocation="attitude-priority")
    assert QuadrotorPlant(x450).default_actuator().params()[L.QA_MODE] == \
        L.QA_MODE_ATTITUDE_PRIORITY
    switched = dataclasses.replace(PELICAN, allocation="attitude-priority")
    assert QuadrotorPlant(switched).default_actuator().allocation == "attitude-priority"
    # the plant's own events (payloads) keep it
    assert switched.with_payload(Payload(0.1)).allocation == "attitude-priority"


def test_a_bad_allocation_is_an_error_naming_field_and_value(tmp_path):
    with pytest.raises(ValueError, match=r"QuadrotorConfig\.allocation.*'mixer'"):
        dataclasses.replace(PELICAN, allocation="mixer")
    with pytest.raises(ValueError, match=r"allocation.*'mixer'"):
        RotorAllocator(PELICAN, allocation="mixer")
    text = (resources.files("blfquad.models") / "vehicles" / "pelican.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace('allocation = "clip"', 'allocation = "mixer"'))
    with pytest.raises(ConfigError, match=r"rotors\.allocation = 'mixer'"):
        load_vehicle(bad)


def test_the_rotor_speed_helper_reports_saturation_in_either_mode():
    hover = PELICAN.total_mass() * PELICAN.gravity
    for mode in ALLOCATIONS:
        alloc = RotorAllocator(PELICAN, allocation=mode)
        w, clipped = alloc.rotor_speeds((hover, 0.0, 0.0, 0.0))
        assert not clipped and np.allclose(w, PELICAN.hover_rotor_speed())
        w, clipped = alloc.rotor_speeds((hover, 0.0, 0.0, 0.47))  # the start-yaw demand
        assert clipped
    # at hover thrust a 0.47 N m yaw demand: clip delivers no roll/pitch for 0.3 N m of roll,
    # attitude-priority delivers the roll exactly
    u = (hover, 0.3, 0.0, 0.47)
    clip_w, _ = RotorAllocator(PELICAN, "clip").rotor_speeds(u)
    prio_w, _ = RotorAllocator(PELICAN, "attitude-priority").rotor_speeds(u)
    A = allocation_matrix(PELICAN)
    assert abs((A @ clip_w ** 2)[1]) < 1e-12
    assert abs((A @ prio_w ** 2)[1] - 0.3) < 1e-9


def test_the_saturation_aware_law_predicts_the_thrust_of_the_vehicle_s_allocation():
    from blfquad.controllers.saturation import thrust_excess

    A = allocation_matrix(PELICAN)
    for mode in ALLOCATIONS:
        ap = pack_allocation(PELICAN, mode)
        for u in wide_wrenches(PELICAN, 200, seed=5):
            w, _ = run(u, ap)
            assert abs(thrust_excess(u, ap) - ((A @ w ** 2)[0] - u[0])) < 1e-9


# --- a thrust polynomial (the identified Crazyflies): the same algebra in virtual speeds ------
CRAZYFLIES = ("cf2x_L250", "cf21B_500")


def motor_thrusts(cfg, n, seed, over=0.0):
    """``n`` sets of four motor thrusts (n, 4), N: uniform in the rotors' thrust range, widened
    by ``over`` x that range on each side (clipped at 0)."""
    lo, hi = cfg.rotor_thrust(cfg.min_rot_velocity), cfg.rotor_thrust(cfg.max_rot_velocity)
    rng = np.random.default_rng(seed)
    return np.maximum(rng.uniform(lo - over * (hi - lo), hi + over * (hi - lo), (n, 4)), 0.0)


@pytest.mark.parametrize("name", CRAZYFLIES)
@pytest.mark.parametrize("mode", sorted(ALLOCATIONS))
def test_a_thrust_polynomial_in_range_gives_the_speeds_of_the_thrusts(name, mode):
    """The wrench ``A f / k_f`` of motor thrusts ``f`` within the rotors' range is allocated to
    the speeds whose thrusts (``k_f w² + k_1 w + k_0``) are ``f``, in either mode."""
    cfg = load_vehicle(name)
    assert cfg.has_thrust_polynomial()
    A, ap = allocation_matrix(cfg), pack_allocation(cfg, mode)
    for f in motor_thrusts(cfg, 500, seed=7):
        w, sat = run(A @ (f / cfg.motor_constant), ap)
        np.testing.assert_allclose(w, cfg.rotor_speed_for_thrust(f), rtol=1e-12)
        np.testing.assert_allclose(cfg.rotor_thrust(w), f, rtol=1e-10)
        assert sat[L.SAT_STEPS] == 0


@pytest.mark.parametrize("name", CRAZYFLIES)
def test_a_thrust_polynomial_clipped_is_each_rotor_speed_clipped_to_its_limits(name):
    """Out of range, "clip" in virtual speeds is the rotor-speed action's clip of the real
    speeds (:func:`blfquad.envs.mission.clip_rotor_speeds`) to [w_min, w_max]: the limits are
    the virtual speeds of the real ones, so both clip the same rotors at the same speeds."""
    from blfquad.envs.mission import RotorSpeedClip

    cfg = load_vehicle(name)
    A, ap = allocation_matrix(cfg), pack_allocation(cfg, "clip")
    clip = RotorSpeedClip(cfg)
    cp = clip.params()
    n_low = n_high = 0
    for f in motor_thrusts(cfg, 1000, seed=8, over=0.3):
        w, sat = run(A @ (f / cfg.motor_constant), ap)
        w_clip, sat_clip = np.empty(4), np.zeros(L.SAT_N)
        clip.fn(cfg.rotor_speed_for_thrust(f), cp, w_clip, sat_clip)
        np.testing.assert_allclose(w, w_clip, rtol=1e-12)
        assert sat[L.SAT_STEPS] == sat_clip[L.SAT_STEPS]
        n_low += int(np.any(w_clip == cfg.min_rot_velocity))
        n_high += int(np.any(w_clip == cfg.max_rot_velocity))
    assert n_low > 200 and n_high > 200  # both limits met, often


def test_held_rotor_speeds_fly_as_their_wrench_through_the_clip_allocator():
    """In the engine on cf2x_L250: rotor-speed commands held through the rotor-speed clip fly
    the flight of their wrench ``A f(w) / k_f`` through the plant's allocator in "clip" mode,
    one rotor above w_max and one below w_min (the actuate stage and the polynomial's packed
    terms, end to end)."""
    from blfquad.controllers.open_loop import ConstantWrench
    from blfquad.envs.mission import HoldRotorSpeeds, RotorSpeedClip
    from blfquad.references.quadrotor import HoverReference
    from blfquad.sim.simulate import simulate

    cfg = load_vehicle("cf2x_L250")
    plant = QuadrotorPlant(cfg)
    w_c = np.array([1.1 * cfg.max_rot_velocity, 0.9 * cfg.min_rot_velocity, 2100.0, 1900.0])
    wrench = allocation_matrix(cfg) @ (cfg.rotor_thrust(w_c) / cfg.motor_constant)
    kw = dict(reference=HoverReference((0.0, 0.0, 1.0)), x0=plant.hover_state((0, 0, 1)),
              duration=0.1, physics_rate=1000, control_rate=500, record_rate="full")
    a = simulate(plant, HoldRotorSpeeds(w_c), actuator=RotorSpeedClip(cfg), **kw)
    b = simulate(plant, ConstantWrench(wrench), actuator=RotorAllocator(cfg, "clip"), **kw)
    assert a.saturation.fraction == b.saturation.fraction == 1.0
    np.testing.assert_allclose(b.x[-1, L.QX_ROTOR], a.x[-1, L.QX_ROTOR], rtol=1e-12)
    assert np.abs(a.x[:, L.QX_POS] - b.x[:, L.QX_POS]).max() < 1e-12
