"""The compiled lumped-uncertainty terms of the assumption check agree with the formula written
out in NumPy (rotation matrices, ``np.cross``, ``np.linalg.solve``) row by row."""
from __future__ import annotations

import numpy as np
from numpy.testing import assert_allclose

from blfquad import layout as L
from blfquad.analysis.assumptions import lumped_disturbances
from blfquad.controllers.attitude import attitude_el_model, euler_rate_matrix, euler_rates
from blfquad.models.rotors import allocation_matrix
from blfquad.rotations import quat_to_euler_np, quat_to_rot_np
from blfquad.sim.simulate import simulate
from blfquad.studies import build_controller, load_mission
from blfquad.studies.flights import flight_kwargs


def _numpy_terms(mission, controller, res, k):
    """``(d_p, d_q)`` of row ``k``: ``m⁻¹(|m̄ − m| g + ‖R f e₃ − m v̇ − m g e₃‖)`` and
    ``‖J⁻¹(Wᵀ(τ − I ω̇ − ω × I ω) + (C − C̄) q̇)‖``."""
    t = res.t[k]
    cfg = next(c for a, b, c in mission.payload_phases()
               if a <= t and (t < b or b >= mission.spec.duration))
    x = res.x[k].copy()
    out = np.empty(L.QX_N)
    mission.plant.deriv(float(t), x, x[L.QX_ROTOR].copy(), mission.plant.pack(cfg), out)
    wrench = allocation_matrix(cfg) @ x[L.QX_ROTOR] ** 2
    m, g, inertia = cfg.total_mass(), cfg.gravity, cfg.inertia_about_com()
    e3 = np.array([0.0, 0.0, 1.0])
    R = quat_to_rot_np(x[L.QX_QUAT][None])[0]
    d_p = R @ (wrench[0] * e3) - m * out[L.QX_VEL] - m * g * e3
    dp = (abs(controller.gains.mass - m) * g + np.linalg.norm(d_p)) / m
    phi, theta, _ = quat_to_euler_np(x[L.QX_QUAT][None])[0]
    w, wdot = x[L.QX_OMEGA], out[L.QX_OMEGA]
    W, qdot = np.empty((3, 3)), np.empty(3)
    J, C, Jb, Cb = (np.empty((3, 3)) for _ in range(4))
    euler_rate_matrix(phi, theta, W)
    euler_rates(phi, theta, w, qdot)
    attitude_el_model(phi, theta, qdot, np.ascontiguousarray(np.diag(inertia)), J, C)
    attitude_el_model(phi, theta, qdot, np.asarray(controller.gains.inertia, float), Jb, Cb)
    d_q = W.T @ (wrench[1:] - (inertia @ wdot + np.cross(w, inertia @ w)))
    return dp, np.linalg.norm(np.linalg.solve(J, d_q + (C - Cb) @ qdot))


def test_the_compiled_terms_are_the_numpy_formula():
    m = load_mission("tray")  # a payload on board, then released
    ctrl = build_controller(m, "fsblf")
    kw = flight_kwargs(m, ctrl)
    kw.update(bounds=(-np.inf, np.inf), duration=3.0, record_rate=100)
    res = simulate(**kw)
    assert res.n > 100
    dp, dq, _, _ = lumped_disturbances(m, ctrl, res)
    rows = np.linspace(0, res.n - 1, 25).astype(int)
    want = np.array([_numpy_terms(m, ctrl, res, k) for k in rows])
    assert np.all(want > 0)
    assert_allclose(dp[rows], want[:, 0], rtol=1e-12)
    assert_allclose(dq[rows], want[:, 1], rtol=1e-12)
