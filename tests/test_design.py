"""The pre-flight hover model of the robust laws (blfquad.controllers.design) and the mission
design wrapper (blfquad.studies.design): the linearisation against finite differences of the
compiled law and plant, the discretisation against a hand-derived case, the motor lag against
the plant's motor model, and the rule's promises."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from blfquad import layout as L
from blfquad.controllers import design as D

# the law's memory layout (private to robust.py; a test may read it to set the filter state)
from blfquad.controllers.robust import (
    _M_F,
    _M_INIT,
    _M_T,
    _M_U,
    MODE_RSB,
    ROBUST_MEMORY,
    RobustGains,
    robust_step,
)
from blfquad.models.quadrotor import GRAVITY, load_vehicle, pack_quadrotor, quadrotor_deriv

VEH = load_vehicle("pelican")
M_TRUE = VEH.total_mass()


def _gains(**kw):
    base = dict(mass=2.0, inertia=(0.02, 0.02, 0.04), eps_p=0.6)
    base.update(kw)
    return RobustGains(**base)


def _law_jacobian(g: RobustGains, hp: D.HoverPoint, fc: int):
    """Finite differences of robust_step about the hover point: d(M_y)/d(p_x, v_x, θ, ω_y,
    x_1, x_2, u) and the filter memory after the step, each over the same seven."""
    cp = g.pack(MODE_RSB)
    dt = 1.0 / fc
    t = 1.0

    def step(w):
        p, v, th, om, x1, x2, uf = w
        y = np.zeros(L.QY_N)
        y[0], y[2], y[3] = p, hp.z, v
        y[6], y[8] = math.cos(th / 2), math.sin(th / 2)  # pitch θ about body y
        y[11] = om
        mem = np.zeros(ROBUST_MEMORY.n)
        mem[_M_INIT], mem[_M_T] = 1.0, t - dt
        mem[_M_F + 2], mem[_M_F + 3], mem[_M_U + 1] = x1, x2, uf
        r = np.zeros(L.QR_N)
        u, e = np.zeros(4), np.zeros(6)
        robust_step(t, y, r, cp, mem, u, e)
        return np.r_[u[2], mem[_M_F + 2], mem[_M_F + 3], mem[_M_U + 1]]

    h = 1e-6
    J = np.empty((4, 7))
    for k in range(7):
        d = np.zeros(7)
        d[k] = h
        J[:, k] = (step(d) - step(-d)) / (2 * h)
    return J


@pytest.mark.parametrize("half", [False, True])
def test_law_linearisation_matches_compiled_law(half):
    g = _gains(attitude_error_half=half)
    model = D.loop_model(VEH, g, "rsb", M_TRUE, "x", control_rate=500)
    J = _law_jacobian(g, model.hover, 500)
    np.testing.assert_allclose(J[0], model.K[0], rtol=2e-4, atol=1e-6)
    np.testing.assert_allclose(J[1:], model.F, rtol=2e-4, atol=1e-6)


def test_z_law_linearisation_matches_compiled_law():
    g = _gains()
    model = D.loop_model(VEH, g, "rsb", M_TRUE, "z", control_rate=500)
    hp = model.hover
    cp = g.pack(MODE_RSB)

    def thrust(dz, dv):
        y = np.zeros(L.QY_N)
        y[2], y[5], y[6] = hp.z + dz, dv, 1.0
        mem = np.zeros(ROBUST_MEMORY.n)
        u, e = np.zeros(4), np.zeros(6)
        robust_step(0.0, y, np.zeros(L.QR_N), cp, mem, u, e)
        return u[0]

    # at the hover point the law delivers the weight, and its slopes are K
    assert thrust(0.0, 0.0) == pytest.approx(M_TRUE * GRAVITY, rel=1e-9)
    h = 1e-6
    kz = (thrust(h, 0) - thrust(-h, 0)) / (2 * h)
    kv = (thrust(0, h) - thrust(0, -h)) / (2 * h)
    np.testing.assert_allclose([kz, kv], model.K[0], rtol=1e-4)


def test_plant_linearisation_matches_compiled_plant():
    """A, B of the x loop against finite differences of quadrotor_deriv at hover: the state
    (p, v, θ, ω) directly, the moment state through a differential front/back rotor speed."""
    model = D.loop_model(VEH, _gains(), "rsb", M_TRUE, "x")
    pp = pack_quadrotor(VEH)
    w0 = VEH.hover_rotor_speed()

    def deriv(p, v, th, om, dw):
        x = np.zeros(L.QX_N)
        x[0], x[3] = p, v
        x[6], x[8] = math.cos(th / 2), math.sin(th / 2)
        x[11] = om
        x[L.QX_ROTOR] = w0
        x[13] -= dw  # front rotor slower, back rotor faster: a pitch moment M = 4 a k_f w0 dw
        x[15] += dw
        out = np.zeros(L.QX_N)
        quadrotor_deriv(0.0, x, x[L.QX_ROTOR].copy(), pp, out)
        return np.r_[out[0], out[3], 2 * out[8] / math.cos(th / 2), out[11]]

    h = 1e-6
    A = model.A
    for k in range(4):
        d = np.zeros(5)
        d[k] = h
        col = (deriv(*d) - deriv(*(-d))) / (2 * h)
        np.testing.assert_allclose(col, A[:4, k], rtol=1e-5, atol=1e-7)
    # moment column: M per dw is 4 a k_f w0 (two rotors, 2 k_f w0 each, arm a)
    dM = 4 * VEH.arm_length * VEH.motor_constant * w0
    col = (deriv(0, 0, 0, 0, h) - deriv(0, 0, 0, 0, -h)) / (2 * h) / dM
    np.testing.assert_allclose(col, A[:4, 4], rtol=1e-6, atol=1e-9)


def test_motor_pair_first_harmonic_is_the_mean_time_constant():
    """The plant's asymmetric motor model, a differential pair driven sinusoidally about hover:
    the moment's first harmonic matches 1/(τ̄ s + 1), τ̄ = (τ_up + τ_down)/2, within 2 % in gain
    and 2° in phase, and closer than a lag on either time constant."""
    pp = pack_quadrotor(VEH)
    w0 = VEH.hover_rotor_speed()
    tau = D.motor_time_constant(VEH)
    h = 2e-5
    for Om in (30.0, 80.0):
        n_per = int(round(2 * math.pi / Om / h))
        n = 12 * n_per
        x = np.zeros(L.QX_N)
        x[6] = 1.0
        x[L.QX_ROTOR] = w0
        out = np.zeros(L.QX_N)
        ts = np.arange(n) * h
        s = np.empty(n)
        for k in range(n):
            a = 5.0 * math.sin(Om * ts[k])  # rad/s of differential command
            cmd = np.array([w0 - a, w0, w0 + a, w0])
            s[k] = 0.5 * (x[15] - x[13])
            quadrotor_deriv(0.0, x, cmd, pp, out)  # explicit Euler at 20 µs (τ ≥ 12.5 ms)
            x[13:17] += h * out[13:17]
        keep = slice(6 * n_per, 12 * n_per)
        H = 2 * np.mean(s[keep] * np.exp(-1j * Om * ts[keep])) / (-1j * 5.0)
        model = 1.0 / (1j * Om * tau + 1.0)
        assert abs(abs(H) / abs(model) - 1) < 0.02
        assert abs(np.angle(H / model, deg=True)) < 2.0
        for t_other in (VEH.time_constant_up, VEH.time_constant_down):
            other = 1.0 / (1j * Om * t_other + 1.0)
            assert abs(H - model) < abs(H - other)


def test_the_kept_discretisations_and_hover_roots_are_the_ones_computed_afresh():
    """``zoh`` and the hover root are kept per argument set (a design asks for the same few
    thousands of times): what is kept is what a fresh computation gives, to the bit, and a
    kept matrix cannot be changed by a caller."""
    from scipy.linalg import expm

    model = D.loop_model(VEH, _gains(), "rsb", M_TRUE, "x")
    Ad, Bd = D.zoh(model.A, model.B, 1.0 / 500)
    n = model.A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n:] = model.A, model.B
    E = expm(M * (1.0 / 500))
    np.testing.assert_array_equal(Ad, E[:n, :n])
    np.testing.assert_array_equal(Bd, E[:n, n:])
    assert D.zoh(model.A, model.B, 1.0 / 500)[0] is Ad  # kept
    assert not np.array_equal(D.zoh(model.A, model.B, 1.0 / 250)[0], Ad)
    with pytest.raises(ValueError, match="read-only"):
        Ad[0, 0] = 0.0
    g = _gains(lambda2_p=(6.0, 6.0, 9.0))
    kept = D.hover_point(g, "rsb", 1.3 * g.mass)
    D._hover_z.cache_clear()
    assert D.hover_point(g, "rsb", 1.3 * g.mass) == kept
    assert D.hover_point(replace(g, lambda2_p=(6.0, 6.0, 12.0)), "rsb", 1.3 * g.mass).z != kept.z


def test_a_kept_loop_radius_is_the_one_computed_afresh():
    """``loop_radius`` keeps ρ(Φ)^(1/n) per loop and timing: the kept value is the direct one,
    to the bit, and a loop that differs in its gain or its latency is computed afresh."""
    model = D.loop_model(VEH, _gains(), "rsb", M_TRUE, "x", control_rate=500)

    def direct(m, latency=0.0):
        Phi, n = D.sampled_loop(m, 500, 250, latency)
        return float(np.max(np.abs(np.linalg.eigvals(Phi)))) ** (1.0 / n)

    D._RADII.clear()
    assert D.loop_radius(model, 500, 250) == direct(model)
    assert D.loop_radius(model, 500, 250) == direct(model) and len(D._RADII) == 1  # kept
    louder = replace(model, K=model.K * 1.5)
    assert D.loop_radius(louder, 500, 250) == direct(louder) != direct(model)
    assert D.loop_radius(model, 500, 250, 0.004) == direct(model, 0.004) != direct(model)
    assert len(D._RADII) == 3


def test_discrete_loop_equals_hand_derived_yaw_case():
    """Yaw, sensor at the control rate, no latency: Φ = [[A_d + B_d K, 0], ...] by hand,
    with A_d, B_d the exact ZOH of the third-order yaw plant."""
    g = _gains()
    model = D.loop_model(VEH, g, "rsb", M_TRUE, "yaw")
    fc = 250
    Phi, n = D.sampled_loop(model, fc)
    assert n == 1
    Ad, Bd = D.zoh(model.A, model.B, 1.0 / fc)
    # hand-derived: the yaw plant ṙ = (M − c_ψ r)/I_z, Ṁ = (M_c − M)/τ̄ and the law
    # M_c = J̄_z (−(2c B0 + 2c Λ1 (Λ2 + κ)) ψ − (2c Λ1 + Λ2 + κ) r), c from the gains
    c, l1, l2 = (0.5 if g.attitude_error_half else 1.0), g.lambda1_q[2], g.lambda2_q[2]
    b0 = 1.0 / g.attitude_bound[2] ** 2
    kq = g.rho_q(0.0, 0.0, 0.0, np.zeros(3)) / g.eps_q
    K = g.inertia[2] * np.array([-(2 * c * b0 + 2 * c * l1 * (l2 + kq)), -(2 * c * l1 + l2 + kq)])
    closed = Ad + Bd @ K[None, :] @ np.eye(2, 3)
    ev_hand = np.sort_complex(np.linalg.eigvals(closed))
    ev = np.linalg.eigvals(Phi)
    ev = np.sort_complex(ev[np.abs(ev) > 1e-9])
    np.testing.assert_allclose(ev, ev_hand, rtol=1e-9, atol=1e-12)
    # and A_d is the analytic exponential: the angle integrates the rate
    Iz = VEH.inertia_about_com()[2, 2]
    tau = D.motor_time_constant(VEH)
    cpsi = -model.A[1, 1] * Iz
    assert model.A[1, 2] == pytest.approx(1 / Iz)
    assert model.A[2, 2] == pytest.approx(-1 / tau)
    assert Ad[1, 1] == pytest.approx(math.exp(-cpsi / Iz / fc), rel=1e-12)


def test_sensor_hold_and_latency_lift_the_loop():
    """Sensor at the control rate gives one control period; a slower sensor lifts over its
    period; a latency adds a capture FIFO; every Φ finite; a non-integer latency is refused."""
    g = _gains()
    model = D.loop_model(VEH, g, "rsb", M_TRUE, "x", control_rate=500)
    P1, n1 = D.sampled_loop(model, 500)
    P2, n2 = D.sampled_loop(model, 500, sensor_rate=100)
    P3, n3 = D.sampled_loop(model, 500, sensor_rate=100, latency=0.01)
    assert (n1, n2, n3) == (1, 5, 5)
    assert P3.shape[0] == P2.shape[0] + 4
    for P in (P1, P2, P3):
        assert np.all(np.isfinite(P))
    # delay costs stability: the spectral radius per control period grows with the latency
    r = [D.spectral_radius(VEH, g, "rsb", M_TRUE, 500, 100, lat, axes=("x",)) for lat in (0, 0.02)]
    assert r[1] > r[0]
    with pytest.raises(ValueError, match="latency"):
        D.sampled_loop(model, 500, sensor_rate=100, latency=0.015)


def test_spectral_radius_grows_with_inverse_eps():
    g = _gains()
    radii = [D.spectral_radius(VEH, replace(g, eps_p=e), "rsb", M_TRUE, 500, axes=("x",))
             for e in (4.0, 1.0, 0.5, 0.25, 0.1)]
    assert all(np.isfinite(radii))
    assert all(b > a for a, b in zip(radii, radii[1:]))
    assert radii[0] < 1.0 < radii[-1]


def test_boundary_is_where_the_radius_crosses_one():
    g = _gains()
    b = D.loop_gain_boundary(VEH, g, "rsb", M_TRUE, 500)
    assert np.isfinite(b.G_star) and b.axis == "x"
    assert D.outer_gain(replace(g, eps_p=b.eps_star), M_TRUE) == pytest.approx(b.G_star)
    below = D.spectral_radius(VEH, replace(g, eps_p=b.eps_star * 1.01), "rsb", M_TRUE, 500)
    above = D.spectral_radius(VEH, replace(g, eps_p=b.eps_star / 1.01), "rsb", M_TRUE, 500)
    assert below < 1.0 < above
    # slower motors, lower boundary
    slow = D.loop_gain_boundary(VEH, g, "rsb", M_TRUE, 500, motor_scale=1.5)
    assert slow.G_star < b.G_star


def test_design_keeps_gain_below_boundary_over_the_masses():
    masses = [M_TRUE, M_TRUE + 0.4, M_TRUE + 0.8]
    res = D.design(VEH, masses, 1.345, (0.02, 0.02, 0.04), 500, base_gains=RobustGains())
    assert res.G_max <= res.G_star / 2.0 * (1 + 1e-6)
    assert res.margin >= 2.0 * (1 - 1e-3)
    assert res.spectral_radius < 1.0 and res.inner_margin >= 2.0
    for v in (res.G_max, res.G_star, res.margin, res.spectral_radius, res.gains["eps_p"],
              res.gains["eps_q"]):
        assert np.isfinite(v)
    assert res.notes and all(isinstance(n, str) for n in res.notes)
    g = res.robust_gains()
    assert max(D.outer_gain(g, m) for m in masses) == pytest.approx(res.G_max)


def test_bad_input_names_the_field():
    with pytest.raises(ValueError, match="axis"):
        D.loop_model(VEH, _gains(), "rsb", M_TRUE, "w")
    with pytest.raises(ValueError, match="mode"):
        D.loop_model(VEH, _gains(), "pid", M_TRUE)
    with pytest.raises(ValueError, match="control_rate"):
        D.closed_loop(VEH, _gains(), "rsb", M_TRUE, 0)
    with pytest.raises(ValueError, match="margin"):
        D.design(VEH, [M_TRUE], 1.3, (0.02, 0.02, 0.04), 500, margin=0.5)
    with pytest.raises(ValueError, match="mass"):
        D.hover_point(_gains(), "rsb", -1.0)


# --- the mission wrapper (studies layer) -------------------------------------------------------
def test_design_mission_overrides_round_trip(tmp_path):
    import tomllib

    from blfquad.studies import build_controller, load_mission
    from blfquad.studies.design import assumption2_nominal, design_mission, toml_text

    mission = load_mission("pipe")
    d = design_mission(mission, ["rsb", "blf-nominal"])
    over = d.overrides()
    assert over["nominal"]["mass"] == assumption2_nominal(mission)[0]
    assert "eps_p" in over["gains"]["rsb"] and "eps_p" not in over["gains"]["blf-nominal"]
    # the masses are the payload phases' (pipe: bare, + B1 0.4 kg, + B2 0.8 kg)
    assert d.masses == pytest.approx((M_TRUE, M_TRUE + 0.4, M_TRUE + 0.8))
    r = d.results["rsb"]
    assert r.G_max <= r.G_star / d.margin * (1 + 1e-6)
    for row in d.rows():
        assert row["controller"] in ("rsb", "blf-nominal")
        assert all(np.isfinite(row[k]) for k in ("eps_q", "G_max", "spectral_radius"))
    assert "rsb" in d.text()
    # TOML round trip, and load_mission accepts the overrides as they are
    path = d.write_overrides(tmp_path / "design.toml")
    with open(path, "rb") as f:
        assert tomllib.load(f) == over
    flown = load_mission("pipe", over)
    ctrl = build_controller(flown, "rsb")
    assert ctrl.gains.eps_p == pytest.approx(over["gains"]["rsb"]["eps_p"])
    assert ctrl.gains.mass == pytest.approx(over["nominal"]["mass"])
    # the writer: nested tables, quoted keys, lists, booleans, special floats
    data = {"a": 1, "b": {"c d": [1.5, -2e-7], "e": {"f": "x\"y", "g": True}}, "h": float("inf")}
    back = tomllib.loads(toml_text(data))
    assert back == data
    with pytest.raises(TypeError, match="set"):
        toml_text({"a": {1, 2}})
    with pytest.raises(ValueError, match="geometric"):
        design_mission(mission, ["geometric"])


def test_design_mission_reads_the_tray_timing():
    from blfquad.analysis.loop import mission_timing
    from blfquad.studies import load_mission

    mission = load_mission("tray", {"architecture": "mocap"})
    fc, fs, lat, notes = mission_timing(mission)
    assert (fs, lat) == (mission.spec.mocap.rate, pytest.approx(
        mission.spec.mocap.latency_samples / mission.spec.mocap.rate))
    assert fc == mission.spec.rates.control and notes


# --- issue #23 "bounds that hold": two-rate sampling and the noise model ---------------------
def _tray_gains():
    g = RobustGains.chapter4()
    return replace(g, attitude_error_half=True, mass=1.5658, inertia=(0.01582, 0.01582, 0.02807),
                   eps_p=1.8, lambda2_p=(3.11, 3.11, 3.11))


def test_fresh_attitude_channels_stabilise_what_a_60hz_hold_does_not():
    """The same gains at 600 Hz with (p, v) held at 60 Hz: with attitude and rate held at 60 Hz
    too the loop is unstable; read afresh each tick (onboard IMU + filter) it is stable."""
    g = _tray_gains()
    held = D.spectral_radius("x450", g, "full_state", 1.73, 600, 60, axes=("x",))
    fresh = D.spectral_radius("x450", g, "full_state", 1.73, 600, 60, axes=("x",), fast="attitude")
    assert held > 1.0 > fresh


def _noise(**kw):
    base = dict(imu_rate=600, mocap_rate=60, latency_samples=1, std_position=5e-4,
                std_accel=0.024, std_gyro=1.7e-3, kf_std_position=5e-4, kf_std_accel=0.055,
                kf_std_bias_walk=4e-6, ref_std_position=5e-4, ref_jerk_density=0.05)
    base.update(kw)
    return D.OnboardNoise(**base)


def test_noise_response_is_linear_in_the_noise():
    """The vehicle's noise sources scaled by 2 (the filter's assumed noise, hence its gain, kept;
    no set-point noise, whose filter's gain would move with it): every RMS doubles, exactly."""
    model = D.loop_model("x450", _tray_gains(), "full_state", 1.73, "x", 600, fast="attitude")
    a = D.noise_response(model, 600, _noise(ref_std_position=0.0))
    b = D.noise_response(model, 600, _noise(std_position=1e-3, std_accel=0.048, std_gyro=3.4e-3,
                                            ref_std_position=0.0))
    assert np.all(np.isfinite(a.rms)) and np.all(a.rms > 0)
    np.testing.assert_allclose(b.rms / a.rms, 2.0, rtol=1e-6)
    quiet = D.noise_response(model, 600, _noise(std_position=0.0, std_accel=0.0, std_gyro=0.0,
                                                ref_std_position=0.0))
    np.testing.assert_allclose(quiet.rms, 0.0, atol=1e-12)


def test_reference_filter_variance_matches_the_compiled_filter():
    """The set-point filter's steady-state gain (DARE) predicts the velocity noise that
    ``ca_kalman_track`` produces on pure measurement noise (seeded), within 5 %."""
    from scipy.linalg import solve_discrete_lyapunov

    from blfquad.estimation.kalman import ca_kalman_track
    nz = _noise()
    F, K = D.reference_gain(nz)
    A = (np.eye(3) - np.outer(K, [1.0, 0.0, 0.0])) @ F
    P = solve_discrete_lyapunov(A, np.outer(K, K) * nz.ref_std_position ** 2)
    rng = np.random.default_rng(3)
    z = rng.standard_normal((40000, 1)) * nz.ref_std_position
    out = ca_kalman_track(z, 60.0, nz.ref_jerk_density, nz.ref_std_position)
    flown = np.std(out[2000:, 1, 0])
    np.testing.assert_allclose(flown, np.sqrt(P[1, 1]), rtol=0.05)


def test_expected_exceedances_follow_rice():
    assert D.expected_exceedances(0.1, 10.0, 0.4, 0.0, 76.0) == pytest.approx(
        2 * 76 * 10 * np.exp(-8.0))
    assert D.expected_exceedances(float("nan"), 10.0, 0.4, 0.0, 76.0) == float("inf")


# --- step 0: the disturbance bounds from the mission (docs/design.md "Disturbance bounds") ----
def test_payload_weight_moment_is_m_g_times_the_offset():
    """At hover in still air the moment about O that holds a payload's centre of mass is its
    weight times the horizontal offset, and the rotors' drag is nil."""
    from blfquad.analysis.feasibility import required_wrench, rotor_drag
    from blfquad.models.quadrotor import Payload

    m, c = 0.5, (0.03, -0.04, -0.1)
    cfg = replace(VEH, payloads=(Payload(m, com=c, inertia=(1e-4, 1e-4, 1e-4), name="p"),))
    w = required_wrench(cfg, np.zeros(L.QR_N), np.zeros(3), np.zeros(3))
    assert float(np.linalg.norm(w[1:3])) == pytest.approx(m * GRAVITY * math.hypot(c[0], c[1]))
    assert w[0] == pytest.approx(cfg.total_mass() * GRAVITY)
    force, moment = rotor_drag(cfg, np.zeros(3), np.zeros(3))
    assert not force.any() and not moment.any()
    # in a wind the H-force is the plant's −4 ω_h c_d (v − w), horizontal
    force, _ = rotor_drag(cfg, np.zeros(3), np.array([2.0, 0.0, 1.0]))
    assert force == pytest.approx([8.0 * cfg.hover_rotor_speed() * cfg.rotor_drag_coefficient,
                                   0.0, 0.0])


def test_ring_disturbance_covers_the_heavy_payload_moment():
    from blfquad.studies import load_mission
    from blfquad.studies.design import mission_disturbance

    mission = load_mission("ring")
    b2 = next(p for p in mission.payloads if p.payload.name == "B2").payload
    moment = b2.mass * GRAVITY * math.hypot(b2.com[0], b2.com[1])
    d = mission_disturbance(mission)
    assert d.payload_moment >= moment * (1 - 1e-9) and d.moment >= d.payload_moment
    # the campaign's range: 1.5 × the mass, the COM up to 0.05 m further out
    wide = mission_disturbance(mission, (0.5, 1.5), ((-0.01, 0.05), (-0.03, 0.03)), 5.0)
    assert wide.payload_moment >= 1.5 * b2.mass * GRAVITY * math.hypot(b2.com[0] + 0.05, 0.03)
    assert wide.force > d.force > RobustGains().disturbance_p


def test_design_mission_step0_is_opt_in():
    from blfquad.studies import load_mission
    from blfquad.studies.design import design_mission, mission_disturbance

    mission = load_mission("ring")
    plain = design_mission(mission, ["rsb"]).overrides()["gains"]["rsb"]
    assert "disturbance_q" not in plain  # the designed reading's printed bounds
    g = design_mission(mission, ["rsb"], disturbance=True).overrides()["gains"]["rsb"]
    assert g["disturbance_q"] == pytest.approx(mission_disturbance(mission).moment)
    assert g["disturbance_q"] >= 0.8 * GRAVITY * 0.02  # B2: 0.8 kg, 0.02 m ahead of O
    given = replace(mission_disturbance(mission), moment=0.5)
    g = design_mission(mission, ["rsb"], disturbance=given).overrides()["gains"]["rsb"]
    assert g["disturbance_q"] == 0.5


def test_design_step0_only_raises_the_disturbance_bounds():
    base = RobustGains()
    low = D.design(VEH, [M_TRUE], 1.345, (0.02, 0.02, 0.04), 500, base_gains=base,
                   disturbance=(0.1, 1e-3))
    assert low.gains["disturbance_p"] == base.disturbance_p
    assert low.gains["disturbance_q"] == base.disturbance_q
    high = D.design(VEH, [M_TRUE], 1.345, (0.02, 0.02, 0.04), 500, base_gains=base,
                    disturbance=(1.2, 0.4))
    assert (high.gains["disturbance_p"], high.gains["disturbance_q"]) == (1.2, 0.4)
    assert high.inner_margin >= 2.0 and high.margin >= 2.0 * (1 - 1e-3)
    with pytest.raises(ValueError, match="disturbance"):
        D.design(VEH, [M_TRUE], 1.345, (0.02, 0.02, 0.04), 500, disturbance=(-1.0, 0.0))
