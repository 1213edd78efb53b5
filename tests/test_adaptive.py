"""The adaptive switching gain of the robust laws (rsb-adaptive, fsblf-adaptive;
docs/adaptive.md)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal

from blfquad import layout as L
from blfquad.analysis.assumptions import adaptive_obligations, check_assumptions
from blfquad.config import merge
from blfquad.controllers import registry
from blfquad.controllers.robust import (
    ROBUST_MEMORY,
    FullStateBLFAdaptiveController,
    FullStateBLFController,
    RobustGains,
    RSBAdaptiveController,
    RSBController,
    adapt_gain,
)
from blfquad.models.quadrotor import QuadrotorPlant, load_vehicle
from blfquad.references.quadrotor import HoverReference
from blfquad.rotations import euler_to_quat_np
from blfquad.sim.simulate import simulate, simulate_many
from blfquad.studies import build_controller, flight_kwargs, load_mission

#: the printed bounds set to zero: the whole switching gain is adapted ("bounds unknown")
UNKNOWN = dict(E_p=0.0, E_q=0.0, disturbance_p=0.0, disturbance_q=0.0)
STILL = dict(adapt_rate_p=(0.0, 0.0, 0.0), adapt_rate_q=(0.0, 0.0, 0.0))


# --- the scalar law --------------------------------------------------------------------------
@settings(max_examples=200, deadline=None)
@given(k0=st.floats(0.0, 50.0), rate=st.floats(0.0, 100.0), leak=st.floats(1e-3, 10.0),
       cap=st.floats(0.0, 20.0), seed=st.integers(0, 2**31))
def test_the_adapted_gain_stays_in_its_invariant_interval(k0, rate, leak, cap, seed):
    """For any drive 0 ≤ a ≤ A and any step sizes, K̂ stays in [0, max(K̂(0), γA/σ)]."""
    rng = np.random.default_rng(seed)
    hi = max(k0, rate * cap / leak)
    k = k0
    for a, dt in zip(rng.uniform(0.0, cap, 300), rng.uniform(0.0, 0.5, 300)):
        k = adapt_gain(k, rate, leak, a, dt)
        assert -1e-12 <= k <= hi * (1 + 1e-12) + 1e-12


@settings(max_examples=100, deadline=None)
@given(k0=st.floats(0.0, 50.0), rate=st.floats(0.0, 100.0), leak=st.floats(0.0, 10.0),
       a=st.floats(0.0, 20.0), dt=st.floats(1e-4, 2.0))
def test_the_adapted_gain_is_the_exact_solution(k0, rate, leak, a, dt):
    """Two half steps equal one whole step under a held drive (the exact solution's semigroup
    property, which explicit Euler does not have), and without drive K̂ decays as e^{−σt}."""
    whole = adapt_gain(k0, rate, leak, a, dt)
    half = adapt_gain(adapt_gain(k0, rate, leak, a, dt / 2), rate, leak, a, dt / 2)
    assert half == pytest.approx(whole, rel=1e-9, abs=1e-9)
    assert adapt_gain(k0, rate, leak, 0.0, dt) == pytest.approx(k0 * np.exp(-leak * dt),
                                                               rel=1e-12, abs=1e-300)
    if leak > 0:  # the fixed point of a held drive is γa/σ
        assert adapt_gain(rate * a / leak, rate, leak, a, dt) == pytest.approx(
            rate * a / leak, rel=1e-9, abs=1e-12)


def test_adaptation_gains_are_validated_naming_the_field():
    with pytest.raises(ValueError, match=r"adapt_rate_p .*>= 0.*-1"):
        RobustGains(adapt_rate_p=(-1.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="adapt_rate_q"):
        RobustGains(adapt_rate_q=(1.0, float("nan"), 0.0))
    with pytest.raises(ValueError, match=r"adapt_leak_q must be >= 0, got -0.5"):
        RobustGains(adapt_leak_q=-0.5)
    with pytest.raises(ValueError, match=r"adapt_leak_p must be > 0 when adapt_rate_p"):
        RobustGains(adapt_leak_p=0.0)
    RobustGains(adapt_leak_p=0.0, adapt_rate_p=0.0)  # no adaptation: no leakage needed
    with pytest.raises(TypeError, match="unknown"):
        RSBAdaptiveController(adapt_rate=1.0)


# --- the same law, switched on by a packed parameter -----------------------------------------
def _states(rng, n=6):
    """Measurements near hover at 1 m: errors inside the bounds, and outside the thin boundary
    layers of :data:`THIN` (so the gains adapt)."""
    pelican = QuadrotorPlant("pelican")
    for _ in range(n):
        y = pelican.hover_state(rng.uniform(-0.003, 0.003, 3) + (0, 0, 1))[:L.QY_N]
        y[L.QX_VEL] = rng.uniform(-0.03, 0.03, 3)
        y[L.QX_QUAT] = euler_to_quat_np(*rng.uniform(-0.01, 0.01, 3))
        y[L.QX_OMEGA] = rng.uniform(-0.3, 0.3, 3)
        yield y


#: boundary layers thinner than the states' z_2 (m/s, rad/s) and small printed bounds (a printed
#: ρ_p of 0.07 m/s²: the tilt commanded stays inside k_q)
THIN = dict(eps_p=0.02, eps_q=0.05, E_p=0.0, E_q=0.0, disturbance_p=0.1, disturbance_q=0.005)


@pytest.mark.parametrize("plain, adaptive", [(RSBController, RSBAdaptiveController),
                                             (FullStateBLFController,
                                              FullStateBLFAdaptiveController)])
def test_adaptive_law_is_the_plain_law_off_and_at_its_initial_value(plain, adaptive, rng):
    r = np.zeros(L.QR_N)
    r[2] = 1.0
    a, b, still = plain(**THIN), adaptive(**THIN), adaptive(**THIN, **STILL)
    lo, hi = a.error_bounds()
    differs = 0
    for k, y in enumerate(_states(rng)):
        t = 0.002 * k
        ca, cb, cs = (c.update(t, y, r) for c in (a, b, still))
        assert np.all((lo < ca.error) & (ca.error < hi))  # the law is defined here
        assert_array_equal(ca.values, cs.values)  # adaptation off: the same command, bit for bit
        assert_array_equal(ca.error, cs.error)
        if k == 0:  # K̂ = 0 at the first command: the plain law's command exactly
            assert_array_equal(ca.values, cb.values)
        else:  # (the attitude error follows: R_d comes from the adapted outer command)
            differs += not np.allclose(ca.values, cb.values)
    assert differs > 0  # and then it adapts: these states are outside the boundary layers
    ad = b.adaptation()
    assert np.all(ad["K_p"] >= 0) and ad["K_p"][0] > 0 and ad["K_q"][0] > 0
    assert ad["K_p"][1] == ad["K_p"][2] == 0.0  # default rates adapt K̂_0 only
    assert a.adaptation() is None


def test_adaptation_reads_a_memory_of_the_right_shape():
    c = RSBAdaptiveController()
    with pytest.raises(RuntimeError, match="no update"):
        c.adaptation()
    with pytest.raises(ValueError, match=rf"shape \({ROBUST_MEMORY.n},\), got \(8,\)"):
        c.adaptation(np.zeros(8))


def test_the_adaptive_laws_are_registered():
    for name, cls in (("rsb-adaptive", RSBAdaptiveController),
                      ("fsblf-adaptive", FullStateBLFAdaptiveController)):
        assert registry.QUADROTOR_CONTROLLERS[name] is cls
        assert "adapt" in registry.DESCRIPTIONS[name]


# --- flights ---------------------------------------------------------------------------------
def _hover_with(force, torque, duration):
    """rsb-adaptive (bounds unknown) holding hover at 1 m against a constant external force
    (world, N) and torque (body, N m) — both beyond the printed bounds 0.5 N and 0.0245 N m —
    with boundary layers (ε_p = 0.2 m/s, ε_q = 0.3 rad/s) the disturbance's transient leaves."""
    plant = QuadrotorPlant(load_vehicle("pelican").with_external(force, torque))
    c = RSBAdaptiveController(**UNKNOWN, eps_p=0.2, eps_q=0.3)
    res = simulate(plant, c, HoverReference((0, 0, 1)), plant.hover_state((0, 0, 1)), duration,
                   record_rate=100)
    return c, res


def test_the_adapted_gain_stays_bounded_under_a_disturbance_beyond_the_printed_bounds():
    force, torque = (1.2, -0.8, 0.0), (0.03, -0.03, 0.0)
    c, short = _hover_with(force, torque, 10.0)
    _, long = _hover_with(force, torque, 20.0)
    assert short.outcome.ok and long.outcome.ok, (short.outcome, long.outcome)
    a, b = c.adaptation(short.controller_memory), c.adaptation(long.controller_memory)
    assert a["K_p_max"][0] > 0.05 and a["K_q_max"][0] > 0.05  # it did adapt
    # no drift: the second 10 s under the same disturbance raise neither gain's peak
    assert_allclose(b["K_p_max"], a["K_p_max"], rtol=1e-9)
    assert_allclose(b["K_q_max"], a["K_q_max"], rtol=1e-9)
    # and the leakage brings K̂ back down once z_2 is inside the boundary layer
    assert b["K_p"][0] < 0.5 * b["K_p_max"][0] and b["K_q"][0] < 0.5 * b["K_q_max"][0]
    # the law's invariant bound γ max‖z_2p‖/σ (K̂_0's drive is ‖z_2p‖), with z_2p = ż_p + Λ1 z_p
    # from the record (× 2: the record samples it at 100 Hz, the law at 500 Hz)
    g = c.gains
    z2p = long.x[:, L.QX_VEL] + g.lambda1_p[0] * (long.x[:, L.QX_POS] - (0, 0, 1))
    bound = g.adapt_rate_p[0] * 2 * np.max(np.linalg.norm(z2p, axis=1)) / g.adapt_leak_p
    assert b["K_p_max"][0] <= bound


def test_a_flight_returns_the_controller_memory_alone_and_in_a_batch():
    plant = QuadrotorPlant(load_vehicle("pelican").with_external((1.0, 0.0, 0.0)))
    kw = dict(plant=plant, controller=RSBAdaptiveController(**UNKNOWN),
              reference=HoverReference((0, 0, 1)), x0=plant.hover_state((0, 0, 1)),
              duration=2.0)
    alone = simulate(**kw).controller_memory
    batch = [r.controller_memory for r in simulate_many([kw, kw])]  # the parallel kernel
    assert alone.shape == (ROBUST_MEMORY.n,) and alone[0] == 1.0  # initialised
    for m in batch:
        assert_array_equal(m, alone)


#: the configuration docs/adaptive.md measured (its ε_p = 0.5 was read off flights: tuning)
MEASURED = {"nominal": {"mass": 1.345, "inertia": [0.01364, 0.01361, 0.02308]},
            "gains": {n: {"eps_p": 0.5} for n in ("rsb", "smc", "blf-nominal", "rsb-adaptive",
                                                  "rsb-funnel", "rsb-aw")}}


def _pipe_with_a_side_force(duration=13.0):
    """The pipe mission as docs/adaptive.md measured it (the Assumption-2 nominal model and
    ε_p = 0.5, the configuration called "best chance" then) with a 1.5 N force along x from 8 to
    12 s (three times the printed 0.5 N outer-loop bound), flown to ``duration`` s."""
    fault = [dict(kind="force", time=8.0, duration=4.0, vector=[1.5, 0.0, 0.0])]
    return load_mission("pipe", merge(MEASURED, dict(duration=duration, faults=fault)))


def test_on_pipe_with_a_side_force_the_printed_rho_fails_and_the_adaptive_law_keeps_the_bounds():
    """Measured, not designed (docs/adaptive.md): the printed-ρ RSB leaves its attitude bound
    just after the force comes on; rsb-adaptive with the printed bounds kept does too (its ρ is
    at least the printed one); with the bounds unknown it keeps every bound — as does the law
    without ρ (blf-nominal): what fails is the printed outer ρ_p/ε_p, not a too small ρ."""
    m = _pipe_with_a_side_force()
    gains = merge(m.spec.gains.get("rsb-adaptive", {}), UNKNOWN)
    ctrls = [build_controller(m, "rsb"), build_controller(m, "rsb-adaptive"),
             build_controller(m, "rsb-adaptive", gains), build_controller(m, "blf-nominal")]
    rsb, kept, unknown, nominal = simulate_many([flight_kwargs(m, c) for c in ctrls])
    for res in (rsb, kept):
        assert not res.outcome.ok
        assert 8.0 < res.outcome.time < 8.5 and res.outcome.message.startswith("theta")
    assert unknown.outcome.ok and nominal.outcome.ok, (unknown.outcome, nominal.outcome)
    assert np.max(unknown.peak_ratio) < 0.8
    ad = ctrls[2].adaptation(unknown.controller_memory)
    # z_2p never left the 0.5 m/s layer in these 13 s, so ρ_p stayed 0 (the outer loop flew as
    # blf-nominal's); the attitude loop's gain did adapt
    assert ad["rho_p_range"] == (0.0, 0.0)
    assert ad["rho_q_range"][1] > 0.5


# --- the proof obligations on a flight ---------------------------------------------------------
def test_proof_obligations_decide_by_the_numbers():
    g = RobustGains()  # ε_p = 0.5 m/s, Λ1p = 0.1 1/s, k_z = 0.16 m; ε_q = 1, Λ1q k_q ≥ 2
    items = {i.name: i for i in adaptive_obligations(g, 0.275, 0.212, 1.034)}
    assert items["adaptive: inner input gain"].holds
    layer_p = items["adaptive: layer residual, p"]
    assert not layer_p.holds and layer_p.value == pytest.approx(2 * 0.5 * 0.275 / (0.1 * 0.16))
    assert items["adaptive: layer residual, q"].holds  # 2·1·0.212/(8·0.25) = 0.212
    assert not items["adaptive: regressor ‖ν̄_p‖ adapted"].holds  # default γ_1 = 0
    exact = {i.name: i for i in adaptive_obligations(
        RobustGains(adapt_rate_p=(20.0, 1.0, 0.0)), 0.0, 0.0, -0.1)}
    assert exact["adaptive: regressor ‖ν̄_p‖ adapted"].holds
    residual = exact["adaptive: layer residual, p"]
    assert residual.holds and residual.value == 0
    assert not exact["adaptive: inner input gain"].holds


def test_an_adaptive_flight_is_checked_against_its_own_obligations():
    m = load_mission("pipe", dict(duration=1.0))
    reports = {}
    for name in ("rsb", "rsb-adaptive"):
        c = build_controller(m, name)
        reports[name] = check_assumptions(m, c, simulate(**flight_kwargs(m, c)))
    plain = {i.name for i in reports["rsb"].items}
    adaptive = {i.name for i in reports["rsb-adaptive"].items}
    assert "mass ratio, without payload" in plain and "mass ratio, without payload" not in adaptive
    assert "initial errors" in adaptive and "adaptive: inner input gain" in adaptive
    assert not reports["rsb-adaptive"].holds  # obligation 3 fails on pipe (docs/adaptive.md)
