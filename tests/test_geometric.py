"""Attitude helpers and the geometric SE(3) controller flying the Pelican plant."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from blfquad import layout as L
from blfquad.controllers.attitude import attitude_error, desired_attitude
from blfquad.controllers.geometric import GeometricController
from blfquad.models.quadrotor import Payload
from blfquad.references.quadrotor import CircleReference, HoverReference
from blfquad.rotations import euler_to_quat_np, quat_to_euler_np, quat_to_rot_np
from blfquad.sim.simulate import Event, simulate

angles = st.floats(-1.2, 1.2)


@settings(max_examples=50, deadline=None)
@given(fx=st.floats(-5, 5), fy=st.floats(-5, 5), fz=st.floats(0.5, 20), psi=st.floats(-3, 3))
def test_desired_attitude_points_thrust_along_the_force_with_the_desired_yaw(fx, fy, fz, psi):
    Rd = np.empty((3, 3))
    n = desired_attitude(fx, fy, fz, psi, Rd)
    f = np.array([fx, fy, fz])
    assert_allclose(n, np.linalg.norm(f))
    assert_allclose(Rd[:, 2], f / np.linalg.norm(f), atol=1e-12)
    assert_allclose(Rd.T @ Rd, np.eye(3), atol=1e-12)
    assert_allclose(np.linalg.det(Rd), 1.0, atol=1e-12)
    yaw = np.arctan2(Rd[1, 0], Rd[0, 0])  # ZYX yaw of R_d
    assert_allclose(np.angle(np.exp(1j * (yaw - psi))), 0.0, atol=1e-9)


@settings(max_examples=50, deadline=None)
@given(phi=angles, theta=angles, psi=angles, a=st.floats(-0.3, 0.3), b=st.floats(-0.3, 0.3),
       c=st.floats(-0.3, 0.3))
def test_attitude_error_is_the_small_rotation_between_frames(phi, theta, psi, a, b, c):
    Rd = quat_to_rot_np(euler_to_quat_np(phi, theta, psi))
    assert_allclose(_err(Rd, Rd), 0.0, atol=1e-14)
    # R = R_d exp([δ]×): the error is sin(|δ|) δ/|δ|, i.e. ≈ δ for small δ
    d = np.array([a, b, c])
    ang = np.linalg.norm(d)
    K = np.array([[0, -d[2], d[1]], [d[2], 0, -d[0]], [-d[1], d[0], 0]])
    expK = np.eye(3) + (np.sin(ang) / ang if ang else 1) * K + \
        ((1 - np.cos(ang)) / ang**2 if ang else 0.5) * K @ K
    e = _err(Rd, Rd @ expK)
    assert_allclose(e, (np.sin(ang) / ang if ang else 1.0) * d, atol=1e-12)
    assert_allclose(_err(Rd @ expK, Rd), -e, atol=1e-12)  # antisymmetric in its arguments


def _err(Rd, R):
    out = np.empty(3)
    attitude_error(np.ascontiguousarray(Rd), np.ascontiguousarray(R), out)
    return out


def test_geometric_controller_recovers_from_an_offset(pelican):
    x0 = pelican.hover_state((0.4, -0.3, 0.7), yaw=0.3)
    res = simulate(pelican, GeometricController(), HoverReference((0, 0, 1), yaw=0.0), x0, 8.0,
                   record_rate=100)
    assert res.outcome.ok
    assert np.linalg.norm(res.e[-1, :3]) < 1e-3
    assert np.max(np.abs(res.e[-1, 3:5])) < 1e-3
    # RotorS's soft yaw gains (k_R = 0.035, k_Ω = 0.01 on J_zz = 0.02) give ω_n = 1.32 rad/s,
    # ζ = 0.19: the 0.3 rad heading error decays within the envelope 0.3·exp(−ζ ω_n t)
    envelope = 0.3 * np.exp(-0.19 * 1.32 * 8.0)
    assert abs(res.e[-1, 5]) < 1.2 * envelope
    euler = quat_to_euler_np(res.x[-1, L.QX_QUAT])
    assert_allclose(euler[:2], 0.0, atol=1e-3)
    assert_allclose(euler[2], res.e[-1, 5], atol=1e-4)  # for a level vehicle, e_ψ = yaw error


def test_geometric_controller_tracks_a_circle_with_a_payload_it_does_not_know(pelican):
    ref = CircleReference(center=(0, 0, 1.5), radius=1.0, angular_rate=1.0)
    r0 = ref.evaluate(0.0)
    x0 = pelican.hover_state(r0[:3])
    x0[L.QX_VEL] = r0[3:6]
    box = Payload(0.3, com=(0.01, 0.0, -0.05))
    res = simulate(pelican, GeometricController(), ref, x0, 20.0, record_rate=100,
                   events=[Event(5.0, lambda c: c.with_payload(box), "pick")])
    assert res.outcome.ok
    # no integral action: the unknown 0.3 kg settles at the altitude sag Δm g / k_x = 0.736 m
    sag = -res.e[-500:, 2].mean()
    assert_allclose(sag, 0.3 * 9.81 / 4.0, rtol=0.03)
    assert np.max(np.abs(res.e[:400, :3])) < 0.1  # before the pick: tight tracking
