"""The onboard estimation stack flown by the engine, and the tray mission's architectures."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from blfquad.config import ConfigError
from blfquad.estimation import OnboardEstimator
from blfquad.references.tracking import MocapTrackedReference, RobotCircle
from blfquad.sensors.imu import ImuModel
from blfquad.sim.result import OutcomeKind
from blfquad.studies import fly_mission, load_mission

QUIET = {"mocap": {"std_position": 0.0, "std_attitude": 0.0},
         "gains": {"fsblf": {"eps_p": 1.0}}}


def _sense(sensor, xs, seed=0):
    sp = sensor.params()
    nz = sensor.draw_noise(np.random.default_rng(seed), len(xs))
    y = np.zeros(13)
    out = []
    for n, x in enumerate(xs):
        sensor.fn(n / sensor.rate, x, sp, nz[n], y)
        out.append(y.copy())
    return np.array(out)


def _moving(n, rate, v=(0.3, -0.2, 0.1)):
    t = np.arange(n) / rate
    xs = np.zeros((n, 17))
    xs[:, 0:3] = np.outer(t, v) + [1.0, 0.0, 1.2]
    xs[:, 3:6] = v
    xs[:, 6] = 1.0
    return xs


def test_onboard_position_loop_inputs_change_at_the_output_rate_only():
    imu = ImuModel(600)
    s = OnboardEstimator(imu, mocap_rate=60, latency_samples=1, output_rate=60)
    y = _sense(s, _moving(600, 600))
    changes = np.flatnonzero(np.any(np.diff(y[:, :6], axis=0) != 0, axis=1)) + 1
    assert np.all(changes % 10 == 0)  # held between 60 Hz publications
    assert np.count_nonzero(np.any(np.diff(y[:, 10:13], axis=0) != 0, axis=1)) > 590  # 600 Hz


def test_onboard_estimate_compensates_the_mocap_latency():
    """Constant velocity, noiseless mocap two captures late, unbiased IMU: the estimate at a
    publication is the current position, not the 33 ms old one (6 mm behind at 0.37 m/s)."""
    imu = ImuModel(600, gyro_bias=np.zeros(3), accel_bias=np.zeros(3), gyro_noise_density=0.0,
                   accel_noise_density=0.0, gyro_bias_walk=0.0, accel_bias_walk=0.0)
    s = OnboardEstimator(imu, mocap_rate=60, latency_samples=2, std_position=0.0,
                         std_attitude=0.0)
    xs = _moving(1200, 600)
    y = _sense(s, xs)
    late = slice(600, None, 10)
    assert_allclose(y[late, :3], xs[late, :3], atol=5e-4)
    assert_allclose(y[late, 3:6], xs[late, 3:6], atol=5e-3)


def test_onboard_stack_recovers_the_gyro_bias_in_flight_noise():
    bg = np.array([0.012, -0.008, 0.01])
    imu = ImuModel(600, gyro_bias=bg, accel_bias=np.zeros(3))
    s = OnboardEstimator(imu, k_i=0.3)
    xs = _moving(600 * 30, 600, v=(0.0, 0.0, 0.0))
    y = _sense(s, xs, seed=4)
    assert_allclose(y[-600:, 10:13].mean(0), 0.0, atol=2e-4)  # ω_m − b̂ → 0 at rest


def test_kf_set_point_removes_the_latency_lag_of_the_robot():
    robot = RobotCircle()
    args = (robot, 1.2, 40.0, 60, 1, 0.0, 9)
    lsq = MocapTrackedReference(*args, estimator="lsq")
    kf = MocapTrackedReference(*args, estimator="kf", jerk_density=0.05)
    t = np.arange(600, 1800) / 60.0  # cruising
    true = robot.position(t)
    e_lsq = np.array([lsq.evaluate(ti)[:2] for ti in t]) - true
    e_kf = np.array([kf.evaluate(ti)[:2] for ti in t]) - true
    # the lsq fit is one capture late: 0.18 m/s x 16.7 ms = 3 mm
    assert np.max(np.linalg.norm(e_lsq, axis=1)) > 2.5e-3
    assert np.max(np.linalg.norm(e_kf, axis=1)) < 5e-4


def test_the_tray_mission_declares_its_architecture_and_loop_rates():
    m = load_mission("tray")  # the file's default: onboard (see tray.toml)
    assert m.architecture == "onboard" and m.rates()["control_rate"] == 600
    assert "[architecture: onboard; IMU 600 Hz, attitude loop 600 Hz, position loop 60 Hz]" \
        in m.spec.description
    single = load_mission("tray", {"architecture": "mocap"})
    assert single.rates()["control_rate"] == 60 and single.reference_filter == "lsq"
    assert "architecture: mocap" in single.spec.description
    o = load_mission("tray", {"architecture": "onboard", "onboard": {"control_rate": 240}})
    assert o.rates()["control_rate"] == 240 and o.sensor().rate == 600
    assert isinstance(o.sensor(), OnboardEstimator) and o.reference_filter == "kf"
    assert "position loop 60 Hz" in o.architecture_text()
    with pytest.raises(ConfigError, match="onboard.imu_rate"):
        load_mission("tray", {"architecture": "onboard", "onboard": {"imu_rate": 700}})
    with pytest.raises(ConfigError, match="architecture"):
        load_mission("tray", {"architecture": "gps"})


def test_onboard_architecture_flies_the_chapter4_law_where_the_single_rate_one_fails():
    """Noiseless mocap one capture late, ε_p = 1, chapter-4 gains; onboard: ICM-20602 noise
    and its drawn biases (seed 0)."""
    onboard = fly_mission(load_mission("tray", {**QUIET, "architecture": "onboard",
                                                 "onboard": {"control_rate": 240}}), ["fsblf"])
    single = fly_mission(load_mission("tray", {**QUIET, "architecture": "mocap"}), ["fsblf"])
    f = onboard.flights[0]
    assert f.result.outcome.kind is OutcomeKind.COMPLETED
    assert f.drops[0].hit
    assert single.flights[0].result.outcome.kind is not OutcomeKind.COMPLETED


def _case_i_term(zx, per_axis, k2=0.65, rho=1.0):
    """``z₂ᵀD₂(Δν + η)`` at ``z₂ = (zx, 0.2, 0)`` with the worst ``η`` (‖η‖ = ρ along D₂z₂)."""
    z = np.array([zx, 0.2, 0.0])
    D = 1.0 / (k2**2 - z**2)
    eta = rho * D * z / np.linalg.norm(D * z)
    dnu = -rho * (np.sign(z) if per_axis else z / np.linalg.norm(z))
    return float(z @ (D * (dnu + eta)))


def test_case_i_gap_of_the_chapter4_proof_and_the_per_axis_variant_closing_it():
    # the issue's numbers: positive, and growing without bound towards the barrier
    assert_allclose([_case_i_term(z, False) for z in (0.6, 0.649, 0.6499)], [0.3415, 22.0, 221.0],
                    rtol=2e-3)
    # per-axis saturation: -ρ‖D₂z₂‖₁ + ρ‖D₂z₂‖₂ <= 0
    assert all(_case_i_term(z, True) < 0 for z in (0.6, 0.649, 0.6499))


def test_the_per_axis_saturation_is_a_gain_option_and_the_default_is_the_thesis_vector_one():
    from blfquad.controllers.robust import FullStateBLFController, RobustGains

    assert RobustGains().saturation == "vector"
    with pytest.raises(ValueError, match="saturation"):
        RobustGains(saturation="box")
    y = np.zeros(13)
    y[6] = 1.0
    y[3:6] = (0.3, 0.05, 0.0)  # a velocity error off the diagonal: z₂p not along an axis
    r = np.zeros(18)
    u = [FullStateBLFController(saturation=s).update(0.0, y, r).values for s in ("vector", "axis")]
    # ‖z₂p‖ = 0.30 > ε_p: the vector law pushes along z₂p/‖z₂p‖, the per-axis one along sign(z₂p)
    assert not np.allclose(u[0], u[1])
    assert_allclose(u[0][0], u[1][0], rtol=0.05)  # same thrust scale
