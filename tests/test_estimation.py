"""Onboard estimation against known answers: IMU bias at rest, Mahony's bias estimate, the
Kalman filter's steady state (discrete Riccati), latency compensation, the CA tracker."""

import numpy as np
import pytest
import scipy.linalg as sl
from numpy.testing import assert_allclose

from blfquad.estimation import MahonyFilter, PositionVelocityKF, ca_kalman_track
from blfquad.sensors.imu import GRAVITY, ICM20602, ImuModel


def _static(n, quat=(1.0, 0.0, 0.0, 0.0)):
    x = np.zeros(17)
    x[6:10] = quat
    return np.tile(x, (n, 1))


def test_icm20602_datasheet_values():
    assert_allclose(ICM20602["gyro_noise_density"], 0.004 * np.pi / 180)
    assert_allclose(ICM20602["accel_noise_density"], 100e-6 * 9.81)
    imu = ImuModel(1000)
    assert_allclose(imu.std_gyro, 0.004 * np.pi / 180 * np.sqrt(1000))


def test_static_imu_gives_the_bias_back():
    bg, ba = np.array([0.01, -0.005, 0.008]), np.array([0.1, -0.2, 0.05])
    imu = ImuModel(600, gyro_bias=bg, accel_bias=ba, gyro_bias_walk=0.0, accel_bias_walk=0.0)
    m = imu.sample(_static(60000), np.random.default_rng(3))
    # white noise std / sqrt(N): 1.7e-3/245 = 7e-6 rad/s, 0.024/245 = 1e-4 m/s²
    assert_allclose(m[:, :3].mean(0), bg, atol=3e-5)
    assert_allclose(m[:, 3:].mean(0) - [0, 0, GRAVITY], ba, atol=4e-4)
    assert_allclose(m[:, :3].std(0), imu.std_gyro, rtol=0.02)


def test_tilted_static_imu_sees_gravity_in_body_axes():
    phi = 0.3
    q = (np.cos(phi / 2), np.sin(phi / 2), 0.0, 0.0)  # roll about x
    m = ImuModel(500).sample(_static(10, q))  # noiseless, no bias
    assert_allclose(m[:, 3:], np.tile([0, GRAVITY * np.sin(phi), GRAVITY * np.cos(phi)], (10, 1)),
                    atol=1e-12)


def test_bias_random_walk_grows_as_sqrt_time():
    imu = ImuModel(100, gyro_bias=np.zeros(3), accel_bias=np.zeros(3), gyro_bias_walk=1e-3)
    paths = np.stack([imu.draw(np.random.default_rng(s), 1001)[:, 6] for s in range(400)])
    assert_allclose(paths[:, -1].std(), 1e-3 * np.sqrt(10.0), rtol=0.1)  # K √t at t = 10 s


def test_mahony_recovers_the_gyro_bias_at_rest():
    bg = np.array([0.01, -0.005, 0.008])
    imu = ImuModel(600, gyro_bias=bg, accel_bias=np.zeros(3), gyro_bias_walk=0.0,
                   accel_bias_walk=0.0)
    m = imu.sample(_static(600 * 60), np.random.default_rng(1))
    f = MahonyFilter(k_p=1.0, k_i=0.3)
    head = np.array([1.0, 0.0, 0.0, 0.0])
    for row in m:
        f.update(row[:3], row[3:], 1 / 600, q_head=head)
    assert_allclose(f.bias, bg, atol=1e-4)
    assert_allclose(abs(f.quaternion[0]), 1.0, atol=1e-6)


def test_mahony_converges_from_a_wrong_attitude():
    phi = 0.4
    q = np.array([np.cos(phi / 2), np.sin(phi / 2), 0.0, 0.0])
    m = ImuModel(500).sample(_static(5000, q))
    f = MahonyFilter(k_p=2.0, k_i=0.0)
    for row in m:
        f.update(row[:3], row[3:], 1 / 500, q_head=q)
    assert_allclose(f.quaternion, q, atol=1e-6)


@pytest.mark.parametrize("decimation", [1, 10])
def test_kf_steady_state_covariance_is_the_riccati_solution(decimation):
    T, sa, sp = 1 / 600, 0.05, 1e-3
    kf = PositionVelocityKF(T, sa, sp)
    for n in range(20 * 600 + 1):  # ends on a measurement step
        kf.step(np.zeros(3), np.zeros(3) if n % decimation == 0 else None)
    F = np.array([[1, T], [0, 1]])
    G = np.array([[T * T / 2], [T]])
    Q = sa**2 * G @ G.T
    Fk = [np.linalg.matrix_power(F, k) for k in range(decimation + 1)]
    FN, QN = Fk[decimation], sum(Fk[k] @ Q @ Fk[k].T for k in range(decimation))
    H = np.array([[1.0, 0.0]])
    Pm = sl.solve_discrete_are(FN.T, H.T, QN, np.array([[sp**2]]))  # prior, at measurements
    K = Pm @ H.T / (H @ Pm @ H.T + sp**2)
    for axis in range(3):
        assert_allclose(kf.covariance(axis)[:2, :2], (np.eye(2) - K @ H) @ Pm, rtol=1e-6)
        assert_allclose(kf.covariance(axis)[2], 0.0)  # no bias state without its variances


def test_kf_with_a_bias_state_matches_the_three_state_riccati_solution():
    T, sa, sp, sb, D = 1 / 100, 0.05, 1e-3, 1e-4, 5
    kf = PositionVelocityKF(T, sa, sp, std_bias_walk=sb, std_b0=0.2)
    for n in range(200 * 100 + 1):
        kf.step(np.zeros(3), np.zeros(3) if n % D == 0 else None)
    F = np.array([[1, T, -T * T / 2], [0, 1, -T], [0, 0, 1]])
    G = np.array([[T * T / 2], [T], [0.0]])
    Q = sa**2 * G @ G.T + np.diag([0, 0, sb**2])
    Fk = [np.linalg.matrix_power(F, k) for k in range(D + 1)]
    QN = sum(Fk[k] @ Q @ Fk[k].T for k in range(D))
    H = np.array([[1.0, 0.0, 0.0]])
    Pm = sl.solve_discrete_are(Fk[D].T, H.T, QN, np.array([[sp**2]]))
    K = Pm @ H.T / (H @ Pm @ H.T + sp**2)
    assert_allclose(kf.covariance(1), (np.eye(3) - K @ H) @ Pm, rtol=1e-5)


def test_kf_learns_a_constant_accelerometer_bias_at_rest():
    kf = PositionVelocityKF(1 / 600, 0.03, 5e-4, 10, std_p0=5e-4, std_v0=0.01,
                            std_bias_walk=4e-6, std_b0=0.15)
    b = np.array([0.2, -0.1, 0.05])
    rng = np.random.default_rng(2)
    for n in range(600 * 30):
        z = rng.standard_normal(3) * 5e-4 if n % 10 == 0 else None
        kf.step(b + rng.standard_normal(3) * 0.03, z)
    assert_allclose(kf.bias, b, atol=0.01)
    assert_allclose(kf.estimate, 0.0, atol=2e-3)


@pytest.mark.parametrize("latency", [1, 2])
def test_latency_compensation_removes_the_lag(latency):
    """A 2 rad/s sinusoid measured every 10 IMU steps, ``latency`` captures late: the delayed
    measurement lags by up to 2·latency/60 m; the re-propagated estimate by < 1e-4 m."""
    T, D, w = 1 / 600, 10, 2.0
    L = latency * D
    kf = PositionVelocityKF(T, 0.05, 1e-4, L, p0=(0, 0, 0), v0=(w, 0, 0), std_p0=1e-4,
                            std_v0=1e-4)
    t = np.arange(3000) * T
    p = np.sin(w * t)
    # the interval-mean acceleration an IMU reports (exact for this path)
    a = np.r_[0.0, (w * np.cos(w * t[1:]) - w * np.cos(w * t[:-1])) / T]
    err, lag = [], []
    for n in range(1, t.size):
        z = np.array([p[max(n - L, 0)], 0, 0]) if n % D == 0 else None
        est = kf.step(np.array([a[n], 0, 0]), z)
        if n > 300:
            err.append(est[0] - p[n])
            lag.append(p[max(n - L, 0)] - p[n])
    assert np.max(np.abs(lag)) > 0.9 * w * L * T
    assert np.max(np.abs(err)) < 1e-4


def test_ca_kalman_tracks_a_circle_without_double_differences():
    rate, w, r = 60, 2 * np.pi / 35, 1.0
    t = np.arange(60 * 40) / rate
    z = np.c_[r * np.cos(w * t), r * np.sin(w * t)]
    z_noisy = z + np.random.default_rng(0).standard_normal(z.shape) * 5e-4
    est = ca_kalman_track(z_noisy, rate, q=0.05, std=5e-4)
    late = slice(rate * 10, None)
    v_true = np.c_[-r * w * np.sin(w * t), r * w * np.cos(w * t)]
    a_true = -w * w * z
    assert np.sqrt(np.mean((est[late, 1] - v_true[late]) ** 2)) < 0.01
    assert np.sqrt(np.mean((est[late, 2] - a_true[late]) ** 2)) < 0.05
    # the double finite difference of the same samples, for scale
    acc_fd = np.diff(z_noisy, 2, axis=0) * rate**2
    assert np.std(acc_fd[late], axis=0).min() > 1.0


def test_unknown_or_bad_parameters_raise():
    with pytest.raises(ValueError, match="rate"):
        ImuModel(0)
    with pytest.raises(ValueError, match="delay_steps"):
        PositionVelocityKF(0.01, 0.1, 0.1, -1)
    with pytest.raises(ValueError, match="k_p"):
        MahonyFilter(k_p=-1)
