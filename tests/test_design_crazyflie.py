"""The design rule on a Crazyflie-scale vehicle (issue #25): where the base gains leave the hover
loops unstable, the rule chooses the loop gains from the vehicle's bandwidth (the model's, not a
flight's), and fails with a clear error where the model has no solution; the Pelican missions'
designed gains stay what they were.  Model only, no flight."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from blfquad.controllers import design as D
from blfquad.studies import build_controller, load_mission
from blfquad.studies.design import assumption2_nominal, design_mission, mission_disturbance

MARGIN = 2.0


@pytest.fixture(scope="module")
def cf():
    """The crazyflie mission as the designed reading builds it (Mellinger's ½), its rsb design."""
    mission = load_mission("crazyflie", {"gains": {"rsb": {"attitude_error_half": True}}})
    d = design_mission(mission, ["rsb"], disturbance=mission_disturbance(mission))
    return mission, d


def test_base_gains_fail_for_the_stated_reason(cf):
    """The diagnosis the bandwidth step rests on: with the printed Λ the pitch loop alone is
    unstable at any ε_q (Λ1q = 24 > 1/τ̄ ≈ 8.2 rad/s: the Routh condition of
    τ̄ s³ + s² + k_d s + k_p), and the x loop stays unstable at ε_p → ∞ even with Λ2p / 64,
    because its stiffness B0p = 1/k_p² = 278 1/s² is the bound's, not a gain."""
    mission, d = cf
    v = mission.vehicle
    g = build_controller(mission, "rsb").gains
    m_bar, J_bar = assumption2_nominal(mission)
    g = replace(g, mass=m_bar, inertia=J_bar)
    tau = D.motor_time_constant(v)
    assert g.lambda1_q[1] > 1.0 / tau
    m = min(d.masses)
    calm = replace(g, eps_q=1e9, eps_p=1e9)  # the robust terms off: the nominal loops alone
    assert D.spectral_radius(v, calm, "rsb", m, 1000, axes=("pitch",)) > 1.0
    soft = replace(calm, lambda1_q=(5.0, 5.0, 8.0), lambda2_q=(50.0, 50.0, 15.0),
                   lambda2_p=tuple(a / 64 for a in g.lambda2_p))
    assert D.spectral_radius(v, soft, "rsb", m, 1000, axes=("pitch",)) < 1.0
    assert D.spectral_radius(v, soft, "rsb", m, 1000, axes=("x",)) > 1.0
    assert 1.0 / g.position_bound[0] ** 2 == pytest.approx(277.8, rel=1e-3)


def test_crazyflie_design_is_finite_and_meets_the_models_conditions(cf):
    mission, d = cf
    res = d.results["rsb"]
    gains = res.robust_gains(build_controller(mission, "rsb").gains)
    for f in ("lambda1_p", "lambda2_p", "lambda1_q", "lambda2_q"):
        vals = np.asarray(getattr(gains, f), float)
        assert np.all(np.isfinite(vals)) and np.all(vals > 0), f
    assert math.isfinite(gains.eps_p) and gains.eps_p > 0
    assert math.isfinite(gains.eps_q) and gains.eps_q > 0
    assert any("vehicle's bandwidth" in n for n in res.notes)
    v, fc = mission.vehicle, d.control_rate
    for m in d.masses:
        # stable at every mass on every loop, and over the actuator gains ×½..×2 on x and y
        assert D.spectral_radius(v, gains, "rsb", m, fc, d.sensor_rate) < 1.0
        for axis in ("x", "y"):
            model = D.loop_model(v, gains, "rsb", m, axis, fc)
            for k in (1 / MARGIN, MARGIN):
                Phi, n = D.sampled_loop(replace(model, K=model.K * k), fc)
                assert np.max(np.abs(np.linalg.eigvals(Phi))) ** (1 / n) < 1.0, (axis, m, k)
            assert D.gain_margin(v, gains, "rsb", m, fc, axis=axis) >= MARGIN
    # step 2's condition G ≤ G*/margin, and the inner loops alone with their 6 dB
    assert res.margin >= MARGIN * (1 - 2e-3)
    assert res.inner_margin >= MARGIN
    assert res.spectral_radius < 1.0
    # the payload steps' z rule met (step 3)
    assert res.z_design is not None and res.z_design.feasible


def test_no_solution_is_a_clear_error_not_a_nan():
    """Motors 3 × slower: no gains on the grid keep the x loop stable with its margin."""
    mission = load_mission("crazyflie", {"gains": {"rsb": {"attitude_error_half": True}}})
    g = build_controller(mission, "rsb").gains
    m_bar, J_bar = assumption2_nominal(mission)
    with pytest.raises(ValueError, match=r"no loop gains keep the 'x' loop stable.*spectral "
                                         r"radius .* ≥ 1.*B0p = 278"):
        D.design(mission.vehicle, [0.0319], m_bar, J_bar, 1000, base_gains=g, mode="rsb",
                 motor_scale=3.0)


def test_pelican_missions_keep_their_designed_gains():
    """The bandwidth step is reached only where the rule used to pass a NaN on: the ring's rsb
    design is the one the designed reading flew before it (docs/design.md)."""
    mission = load_mission("ring", {"gains": {"rsb": {"attitude_error_half": True}}})
    d = design_mission(mission, ["rsb"], disturbance=mission_disturbance(mission))
    over = d.overrides()
    assert over["nominal"] == {"mass": 1.345, "inertia": [0.01358, 0.01364, 0.02304]}
    rsb = over["gains"]["rsb"]
    assert set(rsb) == {"disturbance_p", "disturbance_q", "eps_p", "eps_q", "lambda1_p",
                        "lambda2_p"}
    assert rsb["eps_p"] == pytest.approx(1.7795259161606747, rel=1e-9)
    assert rsb["eps_q"] == 1.0
    assert rsb["lambda1_p"] == [0.1, 0.1, 0.1] and rsb["lambda2_p"] == [6.0, 6.0, 9.52]
    assert not any("bandwidth" in n for n in d.results["rsb"].notes)


def test_nominal_inertia_keeps_three_significant_digits(cf):
    """The Assumption-2 J̄ of a 1.7e-5 kg·m² vehicle is not rounded to 2e-5 (19 % off)."""
    mission, d = cf
    assert d.nominal["inertia"] == [1.74e-05, 1.74e-05, 2.99e-05]


def test_designed_rsb_flies_through_the_gate_inside_its_bounds(cf):
    """The check, not the tuning: the first 5 s of the mission (take-off hover, through the gate
    at 4.5 s) with the designed gains keep every error inside its bound, no contact."""
    from blfquad.config import merge
    from blfquad.studies import fly_mission

    _, d = cf
    over = merge({"gains": {"rsb": {"attitude_error_half": True}}, "duration": 5.0},
                 d.overrides())
    mission = load_mission("crazyflie", over)
    (flight,) = fly_mission(mission, ["rsb"]).flights
    res = flight.result
    assert res.outcome.ok, res.outcome
    assert np.all(res.peak_ratio < 1.0), res.peak_ratio
    assert not flight.hit_obstacles
