"""Model facts of the Euler–Lagrange plants and the thesis's 2-DoF manipulator."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from blfquad.models.manipulator import (
    ManipulatorConfig,
    ManipulatorPlant,
    solve_small,
)

N_STATES = 50


def _random_states(rng, n=N_STATES):
    q = rng.uniform(-np.pi, np.pi, (n, 2))
    qd = rng.uniform(-3.0, 3.0, (n, 2))
    return q, qd


def _mdot(plant, q, qd, h=1e-6):
    """Ṁ = dM/dt along q̇, by central differences (independent of any Coriolis formula)."""
    return (plant.mass_matrix(q + h * qd) - plant.mass_matrix(q - h * qd)) / (2 * h)


def test_mass_matrix_matches_printed_formula_at_known_angles():
    plant = ManipulatorPlant()
    # q2 = 0: M11 = (15)(0.04) + 5*0.1*(0.1 + 0.4) = 0.85, M12 = 5*0.1*(0.1 + 0.2) = 0.15
    assert_allclose(plant.mass_matrix([0.3, 0.0]), [[0.85, 0.15], [0.15, 0.05]], rtol=1e-12)
    # q2 = pi/2: cos q2 = 0 -> M11 = 0.65, M12 = 0.05
    assert_allclose(plant.mass_matrix([0.0, np.pi / 2]), [[0.65, 0.05], [0.05, 0.05]],
                    rtol=1e-12, atol=1e-15)


def test_gravity_matches_printed_formula():
    plant = ManipulatorPlant()
    g = plant.terms([0.0, 0.0], [0.0, 0.0])["g"]
    # g1 = m1 l1 g + m2 g (l2 + l1) = (2 + 1.5) 9.81, g2 = m2 g l2 = 0.5 * 9.81
    assert_allclose(g, [3.5 * 9.81, 0.5 * 9.81], rtol=1e-12)
    g = plant.terms([np.pi / 2, 0.0], [0.0, 0.0])["g"]  # arm straight up: no gravity torque
    assert_allclose(g, [0.0, 0.0], atol=1e-12)


def test_mass_matrix_symmetric_positive_definite(rng):
    plant = ManipulatorPlant()
    q, _ = _random_states(rng)
    for qi in q:
        M = plant.mass_matrix(qi)
        assert_allclose(M, M.T, rtol=0, atol=0)
        eig = np.linalg.eigvalsh(M)
        assert eig.min() > 1e-3  # uniformly PD: det M = m2 l2² l1² (m1 + m2 sin² q2) > 0


def test_consistent_coriolis_makes_mdot_minus_2c_skew_symmetric(rng):
    plant = ManipulatorPlant(ManipulatorConfig(coriolis="consistent"))
    q, qd = _random_states(rng)
    for qi, qdi in zip(q, qd):
        N = _mdot(plant, qi, qdi) - 2 * plant.coriolis_matrix(qi, qdi)
        assert_allclose(N + N.T, 0.0, atol=1e-8)


def test_printed_coriolis_is_not_skew_symmetric_thesis_typo(rng):
    """The printed C (C21 = 0, C22 = h q̇2) breaks Ṁ - 2C skew-symmetry: (N + Nᵀ)_22 = -4 h q̇2."""
    cfg = ManipulatorConfig()
    plant = ManipulatorPlant(cfg)
    q, qd = _random_states(rng)
    worst = 0.0
    for qi, qdi in zip(q, qd):
        N = _mdot(plant, qi, qdi) - 2 * plant.coriolis_matrix(qi, qdi)
        h = cfg.m2 * cfg.l1 * cfg.l2 * np.sin(qi[1])
        assert_allclose((N + N.T)[1, 1], -4 * h * qdi[1], atol=1e-8)
        worst = max(worst, np.abs(N + N.T).max())
    assert worst > 0.1  # far from skew on ordinary states, not a rounding effect


def test_printed_and_consistent_differ_only_in_second_row():
    q, qd = np.array([0.2, 0.7]), np.array([1.3, -0.4])
    Cp = ManipulatorPlant().coriolis_matrix(q, qd)
    Cc = ManipulatorPlant(ManipulatorConfig(coriolis="consistent")).coriolis_matrix(q, qd)
    h = 5.0 * 0.2 * 0.1 * np.sin(0.7)
    assert_allclose(Cp, [[-h * qd[1], -h * qd.sum()], [0.0, h * qd[1]]], rtol=1e-12)
    assert_allclose(Cc, [[-h * qd[1], -h * qd.sum()], [h * qd[0], 0.0]], rtol=1e-12)


@pytest.mark.parametrize("coriolis", ["printed", "consistent"])
def test_deriv_solves_the_euler_lagrange_equation(rng, coriolis):
    plant = ManipulatorPlant(ManipulatorConfig(coriolis=coriolis))
    q, qd = _random_states(rng)
    taus = rng.uniform(-50, 50, (N_STATES, 2))
    ts = rng.uniform(0, 30, N_STATES)
    for qi, qdi, tau, t in zip(q, qd, taus, ts):
        x = np.concatenate([qi, qdi])
        dx = plant.derivative(t, x, tau)
        assert_allclose(dx[:2], qdi, rtol=0, atol=0)
        terms = plant.terms(qi, qdi)
        C = plant.coriolis_matrix(qi, qdi)
        assert_allclose(terms["Cqd"], C @ qdi, atol=1e-12)
        d = 0.5 * np.sin(0.5 * t) * np.ones(2)
        assert_allclose(plant.disturbance(t), d, rtol=1e-12)
        f = 0.5 * np.sign(qdi)
        residual = terms["M"] @ dx[2:] + C @ qdi + terms["g"] + f + d - tau
        assert_allclose(residual, 0.0, atol=1e-10)


def test_holding_torque_is_an_equilibrium():
    plant = ManipulatorPlant()
    x = plant.rest_state([0.4, -0.3])
    tau = plant.terms(x[:2], x[2:])["g"]  # d(0) = 0, f(0) = 0
    assert_allclose(plant.derivative(0.0, x, tau), 0.0, atol=1e-12)


def _energy(plant, cfg, x):
    q, qd = x[:2], x[2:]
    M = plant.mass_matrix(q)
    U = cfg.gravity * (cfg.m1 * cfg.l1 * np.sin(q[0])
                       + cfg.m2 * (cfg.l1 * np.sin(q[0]) + cfg.l2 * np.sin(q[0] + q[1])))
    return 0.5 * qd @ M @ qd + U


@pytest.mark.parametrize("coriolis, conserved", [("consistent", True), ("printed", False)])
def test_energy_of_the_free_arm(coriolis, conserved):
    """Unforced, frictionless: energy is conserved only with the Christoffel-consistent C."""
    cfg = ManipulatorConfig(coriolis=coriolis, friction=(0.0, 0.0),
                            disturbance_amplitude=(0.0, 0.0))
    plant = ManipulatorPlant(cfg)
    x = np.array([0.3, 1.0, 0.5, -1.5])
    h, tau = 1e-4, np.zeros(2)
    e0 = _energy(plant, cfg, x)
    for k in range(5000):  # 0.5 s of RK4
        t = k * h
        k1 = plant.derivative(t, x, tau)
        k2 = plant.derivative(t, x + 0.5 * h * k1, tau)
        k3 = plant.derivative(t, x + 0.5 * h * k2, tau)
        k4 = plant.derivative(t, x + h * k3, tau)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    drift = abs(_energy(plant, cfg, x) - e0) / abs(e0)
    if conserved:
        assert drift < 1e-8
    else:
        assert drift > 1e-3


def test_solve_small_matches_numpy(rng):
    for n in (1, 2, 3, 5):
        A = rng.standard_normal((n, n)) + n * np.eye(n)
        b = rng.standard_normal(n)
        x = np.empty(n)
        solve_small(A.ravel().copy(), b.copy(), n, x)
        assert_allclose(x, np.linalg.solve(A, b), rtol=1e-10)
    # a matrix needing a row swap (zero leading pivot)
    A = np.array([[0.0, 1.0], [2.0, 3.0]])
    x = np.empty(2)
    solve_small(A.ravel().copy(), np.array([1.0, 8.0]), 2, x)
    assert_allclose(x, [2.5, 1.0])


def test_plant_interface():
    plant = ManipulatorPlant()
    assert plant.kind == "euler_lagrange"
    assert (plant.nx, plant.n_input) == (4, 2)
    assert plant.default_sensor().ny == 4
    assert plant.default_actuator().command_level == "joint_torque"
    x = np.array([1.0, 2.0, 3.0, 4.0])
    plant.post_step(x, plant.params())
    assert_allclose(x, [1.0, 2.0, 3.0, 4.0])


@pytest.mark.parametrize("field, value", [
    ("m1", -1.0), ("l2", 0.0), ("gravity", float("nan")), ("friction", (0.5, -0.1)),
    ("disturbance_amplitude", (1.0, 2.0, 3.0)), ("disturbance_frequency", -0.5),
    ("coriolis", "christoffel"),
])
def test_config_rejects_bad_values_naming_field_and_value(field, value):
    with pytest.raises(ValueError) as err:
        ManipulatorConfig(**{field: value})
    assert field in str(err.value)
    assert repr(value) in str(err.value) or str(value) in str(err.value)
