"""Faults in flight: a rotor losing thrust, a step gust or force, a motion-capture dropout, an IMU
bias jump — declared in a mission's ``[[faults]]`` tables, each ending in a reported outcome."""

from __future__ import annotations

import numpy as np
import pytest

from blfquad import layout as L
from blfquad.config import ConfigError
from blfquad.controllers.open_loop import ConstantWrench
from blfquad.models.quadrotor import QuadrotorPlant, pack_quadrotor
from blfquad.references.quadrotor import HoverReference
from blfquad.scenarios.mission import fault_events
from blfquad.scenarios.world import Ground, World
from blfquad.sensors.imu import ImuModel
from blfquad.sensors.state import MotionCaptureSensor, QuadrotorSensor
from blfquad.sim.result import OutcomeKind
from blfquad.sim.simulate import Event, simulate
from blfquad.studies import fly_mission, load_mission


# --- the plant's rotor efficiency -------------------------------------------------------------
def test_rotor_efficiency_is_packed_and_validated(pelican):
    cfg = pelican.config
    assert cfg.rotor_efficiency == (1.0, 1.0, 1.0, 1.0)
    faulty = cfg.with_rotor_efficiency(2, 0.8)
    assert faulty.rotor_efficiency == (1.0, 1.0, 0.8, 1.0)
    np.testing.assert_array_equal(pack_quadrotor(faulty)[L.QP_ROTOR_EFF], [1, 1, 0.8, 1])
    for index, eff in ((4, 0.5), (-1, 0.5), (0, 1.5), (0, -0.1), (0, float("nan"))):
        with pytest.raises(ValueError, match="rotor"):
            cfg.with_rotor_efficiency(index, eff)


def test_a_weaker_rotor_thrusts_less_in_proportion(pelican):
    x = pelican.hover_state((0, 0, 1))
    w = x[L.QX_ROTOR]
    healthy = pelican.derivative(0.0, x, w)
    weak = QuadrotorPlant(pelican.config.with_rotor_efficiency(0, 0.8)).derivative(0.0, x, w)
    assert healthy[5] == pytest.approx(0.0, abs=1e-9)  # hover: no vertical acceleration
    kf, m = pelican.config.motor_constant, pelican.config.total_mass()
    assert weak[5] == pytest.approx(-0.2 * kf * w[0] ** 2 / m, rel=1e-12)
    assert np.any(np.abs(weak[10:13]) > 1e-3)  # the lost thrust and reaction torque turn it


def test_a_lost_rotor_uncontrolled_rolls_yaws_and_crashes_never_nan(pelican):
    cfg = pelican.config
    hover = ConstantWrench((cfg.total_mass() * cfg.gravity, 0.0, 0.0, 0.0))
    lost = Event(0.2, lambda c: c.with_rotor_efficiency(0, 0.0), "rotor 0 lost", kind="fault")
    res = simulate(pelican, hover, HoverReference((0, 0, 2)), pelican.hover_state((0, 0, 2)),
                   6.0, events=[lost], world=World((Ground(0.0),)))
    assert res.outcome.kind is OutcomeKind.CRASHED
    assert np.all(np.isfinite(res.x))
    after = res.t > 0.5
    assert np.max(np.abs(res.x[after, 12])) > 0.5  # yaw rate, rad/s
    assert np.max(np.abs(res.x[after, 10:12])) > 0.5  # roll/pitch rate, rad/s
    assert np.all(np.abs(res.x[res.t < 0.2, 10:13]) < 1e-9)  # nothing before the fault


def test_a_stuck_rotor_is_driven_to_its_speed_whatever_its_command(pelican):
    cfg = pelican.config
    assert cfg.rotor_stuck == (-1.0, -1.0, -1.0, -1.0)
    x = pelican.hover_state((0, 0, 1))
    w = x[L.QX_ROTOR].copy()
    speed = 0.8 * w[1]
    stuck = QuadrotorPlant(cfg.with_rotor_stuck(1, speed))
    np.testing.assert_array_equal(pack_quadrotor(stuck.config)[L.QP_ROTOR_STUCK],
                                  [-1, speed, -1, -1])
    for cmd in (w, 1.2 * w, 0.5 * w):  # any command: rotor 1 behaves as if commanded `speed`
        as_if = cmd.copy()
        as_if[1] = speed
        np.testing.assert_array_equal(stuck.derivative(0.0, x, cmd),
                                      pelican.derivative(0.0, x, as_if))
    assert stuck.derivative(0.0, x, w)[L.QX_ROTOR][1] < 0.0  # spinning down to `speed`
    free = QuadrotorPlant(cfg.with_rotor_stuck(1, speed).with_rotor_stuck(1, -1.0))
    np.testing.assert_array_equal(free.derivative(0.0, x, 1.2 * w),
                                  pelican.derivative(0.0, x, 1.2 * w))
    for index, value in ((4, speed), (0, cfg.max_rot_velocity * 1.01), (0, float("nan")),
                         (0, -0.5)):
        with pytest.raises(ValueError, match="rotor"):
            cfg.with_rotor_stuck(index, value)


# --- faults in a mission file -----------------------------------------------------------------
SHORT = {"duration": 6.0, "controllers": ["rsb"]}


def _fly(faults, controllers=("rsb",)):
    mission = load_mission("pipe", {**SHORT, "faults": faults})
    return fly_mission(mission, list(controllers))


def test_a_full_efficiency_rotor_fault_changes_nothing_bit_for_bit():
    clean = _fly([]).flights[0].result
    same = _fly([{"kind": "rotor", "index": 1, "efficiency": 1.0, "time": 2.0}]).flights[0].result
    np.testing.assert_array_equal(clean.x, same.x)
    np.testing.assert_array_equal(clean.t, same.t)
    assert str(clean.outcome) == str(same.outcome)


def test_a_lost_rotor_in_a_mission_ends_in_a_reported_outcome_never_nan():
    report = _fly([{"kind": "rotor", "index": 0, "efficiency": 0.0, "time": 2.0}],
                  ("rsb", "smc"))
    for f in report.flights:
        assert f.result.outcome.kind is not OutcomeKind.COMPLETED, f.controller
        assert np.all(np.isfinite(f.result.x)), f.controller
        assert str(f.result.outcome)


def test_gust_and_force_faults_add_for_their_duration_and_compose(pelican):
    faults = load_mission("pipe", {**SHORT, "faults": [
        {"kind": "gust", "time": 1.0, "duration": 2.0, "vector": [3.0, 0.0, 0.0]},
        {"kind": "force", "time": 1.5, "duration": 1.0, "vector": [0.0, -2.0, 0.0]},
    ]}).spec.faults
    evs = fault_events(faults)
    assert [e.time for e in evs] == [1.0, 1.5, 2.5, 3.0]
    assert all(e.kind == "fault" for e in evs)
    cfg = pelican.config.with_wind((1.0, 0.0, 0.0))
    for e, (wind, force) in zip(evs, [((4, 0, 0), (0, 0, 0)), ((4, 0, 0), (0, -2, 0)),
                                      ((4, 0, 0), (0, 0, 0)), ((1, 0, 0), (0, 0, 0))]):
        cfg = e.apply(cfg)
        np.testing.assert_allclose(cfg.wind, wind)
        np.testing.assert_allclose(cfg.force_ext, force)


@pytest.mark.parametrize("fault, words", [
    ({"kind": "rotor", "time": 1.0, "efficiency": 0.5}, "needs index"),
    ({"kind": "rotor", "time": 1.0, "index": 4, "efficiency": 0.5}, "index"),
    ({"kind": "rotor", "time": 1.0, "index": 0, "efficiency": 1.2}, "efficiency"),
    ({"kind": "gust", "time": 1.0, "vector": [1, 0, 0]}, "needs duration"),
    ({"kind": "force", "time": -1.0, "duration": 1, "vector": [1, 0, 0]}, "time"),
    ({"kind": "mocap_dropout", "time": 1.0, "duration": 1.0, "index": 1}, "no field index"),
    ({"kind": "imu_bias", "time": 1.0, "vector": [0.1, 0, 0]}, "needs an IMU"),
    ({"kind": "stuck", "time": 1.0}, "kind"),
    ({"kind": "gust", "time": 1.0, "duration": 1.0, "vector": [1, 0, 0], "speed": 3}, "speed"),
])
def test_a_bad_fault_is_refused_naming_the_field(fault, words):
    with pytest.raises(ConfigError, match=words) as err:
        load_mission("pipe", {**SHORT, "faults": [fault]})
    assert "faults" in str(err.value)


# --- sensor faults ----------------------------------------------------------------------------
def _states(n, dt):
    """A vehicle moving along x at 1 m/s, one state per ``dt``."""
    xs = np.zeros((n, L.QX_N))
    xs[:, 0] = np.arange(n) * dt
    xs[:, 3] = 1.0
    xs[:, 6] = 1.0
    return xs


def _read(sensor, xs, dt):
    sp = sensor.params()
    nz = np.zeros(max(sensor.n_noise, 1))
    ys = np.empty((xs.shape[0], L.QY_N))
    for k, x in enumerate(xs):
        sensor.fn(k * dt, x, sp, nz, ys[k])
    return ys


def test_a_perfect_sensor_holds_its_last_sample_through_a_dropout():
    dt = 0.01
    xs = _states(200, dt)
    ys = _read(QuadrotorSensor(dropouts=[(0.5, 1.0)]), xs, dt)
    before, during, after = np.arange(50), np.arange(50, 100), np.arange(100, 200)
    np.testing.assert_array_equal(ys[before], xs[before, :L.QY_N])
    assert np.all(ys[during] == ys[49])  # the last sample before the dropout, held
    np.testing.assert_array_equal(ys[after], xs[after, :L.QY_N])
    np.testing.assert_array_equal(_read(QuadrotorSensor(), xs, dt), xs[:, :L.QY_N])


def test_motion_capture_holds_the_pose_through_a_dropout_and_reanchors_after():
    dt = 1.0 / 60
    xs = _states(120, dt)
    sensor = MotionCaptureSensor(60, latency_samples=1, std_position=0.0, std_attitude=0.0,
                                 std_gyro=0.0, dropouts=[(0.5, 1.0)])
    ys = _read(sensor, xs, dt)
    clean = _read(MotionCaptureSensor(60, latency_samples=1, std_position=0.0,
                                      std_attitude=0.0, std_gyro=0.0), xs, dt)
    k0, k1 = 30, 60  # first capture inside, first after the dropout
    np.testing.assert_array_equal(ys[:k0], clean[:k0])
    assert np.all(ys[k0:k1, :6] == ys[k0 - 1, :6])  # position and velocity estimate held
    # after it the delivered pose is the one-capture-old pose again, with no velocity spike
    np.testing.assert_allclose(ys[k1:, 0], xs[k1 - 1:-1, 0], atol=1e-12)
    assert np.max(np.abs(ys[k1:, 3] - 1.0)) <= np.max(np.abs(ys[k0 - 1, 3] - 1.0)) + 1e-12


def test_an_imu_bias_jump_shows_from_its_time_on():
    rate = 100
    xs = np.zeros((100, L.QX_N))
    xs[:, 6] = 1.0
    imu = ImuModel(rate, gyro_bias=(0.0, 0.0, 0.0), accel_bias=(0.0, 0.0, 0.0),
                   bias_jumps=[(0.5, "gyro", (0.1, 0.0, -0.2)), (0.3, "accel", (0, 0.5, 0))])
    out = imu.sample(xs)
    assert np.all(out[:50, :3] == 0.0)
    np.testing.assert_allclose(out[50:, :3], np.tile([0.1, 0.0, -0.2], (50, 1)))
    np.testing.assert_allclose(out[:30, 3:], np.tile([0, 0, 9.81], (30, 1)))
    np.testing.assert_allclose(out[30:, 3:], np.tile([0, 0.5, 9.81], (70, 1)))
    noisy = imu.draw(np.random.default_rng(1), 100)  # the jump rides on the drawn bias path
    plain = ImuModel(rate, gyro_bias=(0.0, 0.0, 0.0), accel_bias=(0.0, 0.0, 0.0)).draw(
        np.random.default_rng(1), 100)
    np.testing.assert_allclose(noisy[50:, 6:9] - plain[50:, 6:9], np.tile([0.1, 0, -0.2], (50, 1)))
    np.testing.assert_array_equal(noisy[:30], plain[:30])
    with pytest.raises(ValueError, match="bias_jumps"):
        ImuModel(rate, bias_jumps=[(0.5, "magnetometer", (0, 0, 0))])


def test_sensor_faults_reach_a_tray_missions_sensors():
    m = load_mission("tray", {"architecture": "mocap", "faults": [
        {"kind": "mocap_dropout", "time": 3.0, "duration": 0.5}]})
    assert isinstance(m.sensor(), MotionCaptureSensor)
    np.testing.assert_array_equal(m.sensor().dropouts, [1, 3.0, 3.5])
    with pytest.raises(ConfigError, match="needs an IMU"):
        load_mission("tray", {"architecture": "mocap", "faults": [
            {"kind": "imu_bias", "time": 1.0, "vector": [0.1, 0, 0]}]})
    onboard = load_mission("tray", {"architecture": "onboard", "faults": [
        {"kind": "imu_bias", "time": 1.0, "vector": [0.1, 0, 0], "sensor": "accel"},
        {"kind": "mocap_dropout", "time": 3.0, "duration": 0.5}]}).sensor()
    assert onboard.imu.bias_jumps[0][:2] == (1.0, "accel")
    np.testing.assert_array_equal(onboard.dropouts, [1, 3.0, 3.5])


def test_a_rotor_stuck_at_full_speed_in_a_mission_ends_in_a_reported_outcome():
    w_max = load_mission("pipe", SHORT).vehicle.max_rot_velocity
    report = _fly([{"kind": "stuck_rotor", "index": 2, "speed": w_max, "time": 2.0}])
    res = report.flights[0].result
    assert res.outcome.kind is not OutcomeKind.COMPLETED
    assert np.all(np.isfinite(res.x)) and str(res.outcome)
    after = res.t > 2.5
    assert np.allclose(res.x[after, L.QX_ROTOR.start + 2], w_max, rtol=1e-3)


def test_a_stuck_speed_outside_the_vehicles_range_is_refused_before_flying():
    with pytest.raises(ConfigError, match=r"faults\[0\]\.speed.*rad/s"):
        _ = load_mission("pipe", {**SHORT, "faults": [
            {"kind": "stuck_rotor", "index": 0, "speed": 1e5, "time": 1.0}]}).events


@pytest.mark.parametrize("name, changes", [
    ("pipe", {"faults": [{"kind": "rotor", "index": 0, "efficiency": 0.5, "time": 6.0}]}),
    ("pipe", {"faults": [{"kind": "force", "time": 9.0, "duration": 1.0, "vector": [1, 0, 0]}]}),
    ("tray", {"duration": 10.0, "faults": [{"kind": "mocap_dropout", "time": 12.0,
                                            "duration": 0.5}]}),
])
def test_a_fault_at_or_after_the_missions_end_is_refused(name, changes):
    with pytest.raises(ConfigError, match=r"faults\[0\]\.time.*mission's end"):
        load_mission(name, {**SHORT, **changes} if name == "pipe" else changes)


def test_a_mission_with_a_dropout_flies_to_a_reported_outcome():
    report = _fly([{"kind": "mocap_dropout", "time": 2.0, "duration": 0.5}])
    f = report.flights[0]
    assert np.all(np.isfinite(f.result.x)) and str(f.result.outcome)


# --- campaigns --------------------------------------------------------------------------------
def _fixed(value):
    return {"dist": "fixed", "value": value}


def test_a_campaign_varies_the_rotor_fault_and_the_dropout():
    from blfquad.campaigns.flight import Flyer
    from blfquad.campaigns.spec import load_campaign, run_seed

    c = load_campaign("pipe", changes={"runs": 2, "controllers": ["rsb"]},
                      overrides={"duration": 4.0}, vary={
                          "fault.rotor_efficiency": {"dist": "uniform", "low": 0.6, "high": 1.0},
                          "fault.rotor_time": _fixed(1.5),
                          "fault.rotor_index": {"dist": "choice", "values": [2]},
                          "fault.dropout_time": _fixed(2.0),
                          "fault.dropout_duration": _fixed(0.25)})
    flyer = Flyer(c)
    setup = flyer.setup(run_seed(c.spec.seed, 0))
    eff = setup.values["fault.rotor_efficiency"]
    assert 0.6 <= eff <= 1.0
    rotor = [e for e in setup.kwargs["events"] if e.label.startswith("rotor")]
    assert [e.time for e in rotor] == [1.5]
    assert rotor[0].apply(flyer.mission.vehicle).rotor_efficiency == (1.0, 1.0, eff, 1.0)
    np.testing.assert_array_equal(setup.kwargs["sensor"].dropouts, [1, 2.0, 2.25])
    row, res = flyer.fly(0, run_seed(c.spec.seed, 0), "rsb")
    assert row["outcome"] != "error" and np.all(np.isfinite(res.x))


def test_a_campaign_fault_without_a_scenario_fault_needs_its_time():
    from blfquad.campaigns.spec import load_campaign

    with pytest.raises(ConfigError, match="fault.rotor_time"):
        load_campaign("pipe", vary={"fault.rotor_efficiency": _fixed(0.5)})
    with pytest.raises(ConfigError, match="fault.rotor_efficiency"):
        load_campaign("pipe", vary={"fault.rotor_efficiency": _fixed(1.5),
                                    "fault.rotor_time": _fixed(1.0)})


def test_a_campaign_varies_the_stuck_rotor_force_and_imu_bias_faults():
    from blfquad.campaigns.flight import Flyer
    from blfquad.campaigns.spec import load_campaign, run_seed

    c = load_campaign("pipe", changes={"runs": 1, "controllers": ["rsb"]},
                      overrides={"duration": 4.0}, vary={
                          "fault.stuck_speed": {"dist": "uniform", "low": 500.0, "high": 600.0},
                          "fault.stuck_time": _fixed(1.0),
                          "fault.stuck_index": {"dist": "choice", "values": [3]},
                          "fault.force_time": _fixed(2.0),
                          "fault.force_duration": _fixed(0.5),
                          "fault.force_y": _fixed(-1.5)})
    flyer = Flyer(c)
    setup = flyer.setup(run_seed(c.spec.seed, 0))
    speed = setup.values["fault.stuck_speed"]
    evs = {e.label: e for e in setup.kwargs["events"] if e.kind == "fault"}
    stuck = next(e for label, e in evs.items() if label.startswith("rotor 3 stuck"))
    assert stuck.time == 1.0
    assert stuck.apply(flyer.mission.vehicle).rotor_stuck == (-1.0, -1.0, -1.0, speed)
    on = evs["force fault on"]
    assert (on.time, evs["force fault off"].time) == (2.0, 2.5)
    np.testing.assert_array_equal(on.apply(flyer.mission.vehicle).force_ext, [0.0, -1.5, 0.0])
    # the IMU bias of an onboard tray mission, its sensor's
    t = load_campaign("tray", changes={"runs": 1, "controllers": ["fsblf"]},
                      overrides={"architecture": "onboard", "duration": 6.0}, vary={
                          "fault.bias_time": _fixed(1.0), "fault.bias_z": _fixed(0.05)})
    jumps = Flyer(t).setup(run_seed(t.spec.seed, 0)).kwargs["sensor"].imu.bias_jumps
    assert [(j[0], j[1], tuple(j[2])) for j in jumps] == [(1.0, "gyro", (0.0, 0.0, 0.05))]


def test_a_campaign_fault_time_is_checked_against_the_missions_end():
    from blfquad.campaigns.spec import load_campaign

    with pytest.raises(ConfigError, match=r"fault.rotor_time.*mission's end"):
        load_campaign("pipe", overrides={"duration": 20.0}, vary={
            "fault.rotor_efficiency": _fixed(0.5),
            "fault.rotor_time": {"dist": "uniform", "low": 10.0, "high": 25.0}})
    with pytest.raises(ConfigError, match=r"fault.stuck_speed.*rotor range"):
        load_campaign("pipe", vary={"fault.stuck_speed": _fixed(1e4),
                                    "fault.stuck_time": _fixed(1.0)})
    with pytest.raises(ConfigError, match=r"fault.force_x, y or z"):
        load_campaign("pipe", vary={"fault.force_time": _fixed(1.0),
                                    "fault.force_duration": _fixed(1.0)})
    with pytest.raises(ConfigError, match="tray"):
        load_campaign("pipe", vary={"fault.bias_time": _fixed(1.0), "fault.bias_x": _fixed(0.1)})
