"""Time-varying (funnel) bounds, issue #16: schedules, the funnel laws, monitoring, missions."""

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from blfquad import layout as L
from blfquad.analysis.metrics import bound_ratios
from blfquad.config import ConfigError
from blfquad.controllers import robust as R
from blfquad.controllers.open_loop import ConstantWrench
from blfquad.controllers.registry import DESCRIPTIONS, QUADROTOR_CONTROLLERS
from blfquad.controllers.robust import (
    FullStateBLFController,
    FullStateBLFFunnelController,
    RobustGains,
    RSBController,
    RSBFunnelController,
)
from blfquad.models.quadrotor import QuadrotorPlant, load_vehicle
from blfquad.references.quadrotor import HoverReference
from blfquad.references.schedules import (
    ConstantSchedule,
    ExponentialSchedule,
    SegmentSchedule,
    kappa_bar,
)
from blfquad.rotations import euler_to_quat_np
from blfquad.sim.result import OutcomeKind
from blfquad.sim.simulate import simulate
from blfquad.studies import build_controller, fly_mission, load_mission


# --- schedules ------------------------------------------------------------------------------
@pytest.mark.parametrize("schedule", [
    ExponentialSchedule(3.0, 1.5),
    ExponentialSchedule(0.5, 0.8),
    SegmentSchedule((2.0, 1.0, 2.5), (1.0, 3.0), 1.2),
], ids=["exp-widened", "exp-narrowed", "segments"])
def test_schedule_derivatives_are_the_analytic_ones(schedule):
    """σ̇ and σ̈ agree with central differences of σ and σ̇ (h = 1e-5 s) over [0, 5] s (at a
    join σ⃛ jumps, so the difference of σ̇ is off there by about h |Δσ⃛| / 4 ≈ 1e-4)."""
    t = np.linspace(0.0, 5.0, 501)
    h = 1e-5
    v, vp, vm = schedule.evaluate(t), schedule.evaluate(t + h), schedule.evaluate(t - h)
    assert np.allclose((vp[:, 0] - vm[:, 0]) / (2 * h), v[:, 1], atol=1e-6)
    assert np.allclose((vp[:, 1] - vm[:, 1]) / (2 * h), v[:, 2], atol=3e-4)
    assert np.all(v[:, 0] > 0)


def test_exponential_funnel_is_k0_to_k_infinity():
    s = ExponentialSchedule(3.0, 2.0)
    sig = s.factor([0.0, 0.5, 50.0])
    assert sig[0] == 3.0 and sig[2] == pytest.approx(1.0, abs=1e-12)
    assert sig[1] == pytest.approx(2.0 * np.exp(-1.0) + 1.0, rel=1e-14)


def test_segment_schedule_holds_its_levels_and_is_c2_at_the_joins():
    s = SegmentSchedule((2.0, 1.0), (4.0,), 1.5)
    v = s.evaluate([3.999, 4.0, 4.75, 5.5, 5.501, 9.0])
    assert v[1, 0] == 2.0 and v[3, 0] == 1.0 and v[5, 0] == 1.0
    assert v[2, 0] == pytest.approx(1.5)  # the smoothstep is symmetric about its middle
    # C²: σ̇ and σ̈ vanish at both ends of the transition
    assert np.allclose(v[[0, 1, 3, 4], 1:], 0.0, atol=1e-5)
    # the largest slope is 1.875 Δσ / T at the middle
    assert v[2, 1] == pytest.approx(-1.875 / 1.5)


def test_intervals_become_tight_segments_finished_before_entry():
    s = SegmentSchedule.from_intervals([(7.0, 11.0), (23.5, 27.5)], tight=1.0, loose=2.0,
                                       transition=1.5)
    assert s.levels == (2.0, 1.0, 2.0, 1.0, 2.0)
    assert s.times == (5.5, 11.0, 22.0, 27.5)
    inside = s.factor(np.linspace(7.0, 11.0, 41))
    assert np.all(inside == 1.0)


@pytest.mark.parametrize("make, field", [
    (lambda: SegmentSchedule((1.0, -0.5), (2.0,), 1.0), "schedule.levels[1]"),
    (lambda: SegmentSchedule((1.0, 2.0, 1.0), (2.0, 2.5), 1.0), "schedule.times[1]"),
    (lambda: SegmentSchedule((1.0, 2.0), (2.0,), 0.0), "schedule.transition"),
    (lambda: SegmentSchedule((1.0, 5.0), (2.0,), 0.1), "max_relative_rate"),
    (lambda: ExponentialSchedule(0.0, 1.0), "schedule.initial"),
    (lambda: ExponentialSchedule(3.0, -1.0), "schedule.rate"),
    (lambda: ExponentialSchedule(3.0, 40.0), "max_relative_rate"),
])
def test_bad_schedules_fail_naming_the_field_and_value(make, field):
    with pytest.raises(ValueError, match=field.replace("[", r"\[").replace("]", r"\]")):
        make()


def test_kappa_bar_dominates_the_relative_rate():
    """κ̄ = √((k̇/k)² + β) ≥ |k̇/k|, so Λ1 + κ̄ + k̇/k ≥ Λ1 > 0 even with β = 0."""
    for sig, sd, sdd, beta in ((2.0, -1.0, 0.5, 0.0), (1.5, 0.3, -0.2, 0.01), (1.0, 0.0, 0.0, 0.0)):
        kb, kbd = kappa_bar(sig, sd, sdd, beta)
        a = sd / sig
        assert kb >= abs(a) and kb + a >= 0.0
        if kb > 0:  # κ̄̇ = a ȧ / κ̄ with ȧ = σ̈/σ − a²
            assert kbd == pytest.approx(a * (sdd / sig - a * a) / kb)


# --- the funnel laws ------------------------------------------------------------------------
def _random_states(n, seed):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        y = np.zeros(L.QY_N)
        y[0:3] = rng.normal(0, 0.05, 3)
        y[3:6] = rng.normal(0, 0.2, 3)
        q = np.r_[1.0, rng.normal(0, 0.05, 3)]
        y[6:10] = q / np.linalg.norm(q)
        y[10:13] = rng.normal(0, 0.2, 3)
        r = np.zeros(L.QR_N)
        r[0:9] = rng.normal(0, 0.1, 9)
        yield y, r


def test_the_funnel_block_comes_after_the_existing_parameters():
    assert (R._MODE, R._SATF) == (0, 41)
    assert R._FUN == R._SGQ + 1  # after the adaptive block
    # then only the block pack() derives (issue #29)
    assert R._FUN_END == R._DI and R._DI + 3 == R._NP
    assert RSBController().params().shape == RSBFunnelController().params().shape
    assert RSBController().params()[R._FUN] == 0.0 and RSBFunnelController().params()[R._FUN] == 1.0


@pytest.mark.parametrize("plain, funnel", [(RSBController, RSBFunnelController),
                                           (FullStateBLFController, FullStateBLFFunnelController)])
def test_with_a_constant_schedule_and_beta_zero_the_funnel_law_is_the_plain_one(plain, funnel):
    """k(t) ≡ k and β = 0: κ̄ = κ̄̇ = 0, so commands and errors equal the plain law's to the
    bit, over successive steps (the command filter's memory included)."""
    a = plain()
    b = funnel(position_schedule=ConstantSchedule(), attitude_schedule=ConstantSchedule())
    for k, (y, r) in enumerate(_random_states(40, 3)):
        ca, cb = a.update(0.002 * k, y, r), b.update(0.002 * k, y, r)
        assert np.array_equal(ca.values, cb.values) and np.array_equal(ca.error, cb.error)


def test_a_varying_schedule_adds_kappa_bar_to_the_sliding_variable():
    """z_2 = ż + (Λ1 + κ̄) z in the full-state law's reported e[6:9] (position)."""
    sch = ExponentialSchedule(3.0, 1.0)
    ctrl = FullStateBLFFunnelController(position_schedule=sch)
    g = ctrl.gains
    for y, r in _random_states(5, 4):
        ctrl.reset()
        t = 0.0
        e = ctrl.update(t, y, r).error
        s = sch.evaluate([t])[0]
        kb = kappa_bar(s[0], s[1], s[2], g.funnel_beta)[0]
        z, zd = y[0:3] - r[0:3], y[3:6] - r[3:6]
        assert np.allclose(e[6:9], zd + (np.asarray(g.lambda1_p) + kb) * z, rtol=1e-12)
        assert kb == pytest.approx(2.0 / 3.0)


def test_error_bounds_at_is_k_sigma_and_the_default_repeats_the_static_bounds():
    sch = ExponentialSchedule(2.0, 1.0)
    ctrl = RSBFunnelController(position_schedule=sch)
    lo, hi = ctrl.error_bounds_at([0.0, 1.0])
    g = ctrl.gains
    assert hi.shape == (2, 6) and np.array_equal(lo, -hi)
    assert np.allclose(hi[1, :3], np.asarray(g.position_bound) * (np.exp(-1.0) + 1.0))
    assert np.allclose(hi[:, 3:], np.asarray(g.attitude_bound))
    lo_s, hi_s = RSBController().error_bounds_at(np.zeros(3))
    assert np.array_equal(hi_s, np.tile(RSBController().error_bounds()[1], (3, 1)))
    # the full-state law's z_2 bound: k_2(t) = k̇ + (Λ1 + κ̄(t)) k(t)
    fs = FullStateBLFFunnelController(position_schedule=sch)
    k = fs.error_bounds_at([0.0])[1][0]
    gf = fs.gains
    assert np.allclose(k[6:9], np.asarray(gf.velocity_bound)
                       + (np.asarray(gf.lambda1_p) + 0.5) * 2.0 * np.asarray(gf.position_bound))


def test_funnel_controllers_are_registered():
    for name in ("rsb-funnel", "fsblf-funnel"):
        assert name in QUADROTOR_CONTROLLERS and name in DESCRIPTIONS


# --- monitoring -----------------------------------------------------------------------------
_PLANT = QuadrotorPlant(load_vehicle("pelican"))


def test_the_engine_monitors_time_varying_bounds_at_each_control_step():
    """A constant hover error e_z = −0.1 m against k(t) = 0.3 − 0.1 t: the bound reaches it at
    t = 2 s, so the violation is booked at the first control step with k ≤ 0.1 (not at the
    static bound, which it never leaves), and peak_ratio is the largest e/k(t)."""
    def bounds(t):
        k = np.tile(np.r_[0.3 - 0.1 * t][:, None], (1, 6)) * np.ones((len(t), 6))
        return -k, k

    x0 = _PLANT.hover_state((0.0, 0.0, 1.0))
    ctrl = ConstantWrench((_PLANT.config.total_mass() * 9.81, 0.0, 0.0, 0.0))  # hover
    res = simulate(_PLANT, ctrl, HoverReference((0.0, 0.0, 1.1)), x0, 2.5, physics_rate=500,
                   control_rate=100, bounds=bounds, record_rate="full")
    assert res.outcome.kind is OutcomeKind.BOUND_VIOLATED
    assert res.outcome.time == pytest.approx(2.0, abs=0.011)
    assert "(-0.1" in res.outcome.message
    lo, hi = res.bounds_at_records()
    assert np.allclose(hi[:, 2], 0.3 - 0.1 * res.t)
    ratio = bound_ratios(res)
    assert np.nanmax(ratio[:, 2]) == pytest.approx(res.peak_ratio[2], rel=1e-3)
    static = simulate(_PLANT, ctrl, HoverReference((0.0, 0.0, 1.1)), x0, 2.5, physics_rate=500,
                      control_rate=100, bounds=(-0.3, 0.3))
    assert static.outcome.ok and static.bounds_t is None


def test_bad_time_varying_bounds_fail_naming_the_value():
    def bounds(t):
        k = np.tile((1.0 - t)[:, None], (1, 6))
        return -k, k

    with pytest.raises(ValueError, match="lower < 0 < upper.*at t = 1"):
        simulate(_PLANT, ConstantWrench(), HoverReference(), _PLANT.hover_state(), 2.0,
                 physics_rate=100, bounds=bounds)


# --- missions -------------------------------------------------------------------------------
_FLY = {"gains": {"rsb": {"eps_p": 1.0}, "rsb-funnel": {"eps_p": 1.0}}}  # ε_p that flies m̄ = 2


def test_a_pipe_schedule_is_tight_in_the_pipe_and_the_funnel_law_flies_it():
    m = load_mission("pipe", {"duration": 12.0, **_FLY, "bounds": {"schedule": {
        "kind": "passages", "tight": 1.0, "loose": 2.0, "transition": 1.5}}})
    assert m.passage_intervals() == [(7.0, 11.0)]  # pipe 1: x from 2 to 5 m at t = 7 … 11 s
    ctrl = build_controller(m, "rsb-funnel")
    assert ctrl.position_schedule.times == (5.5, 11.0)
    assert ctrl.attitude_schedule.is_constant
    report = fly_mission(m, ["rsb", "rsb-funnel"])
    rsb, fun = report.flights
    assert rsb.result.bounds_t is None and fun.result.bounds_t is not None
    lo, hi = fun.result.bounds_at_records()
    t = fun.result.t
    inside = (t >= 7.0) & (t <= 11.0)
    assert np.allclose(hi[inside, :3], rsb.result.error_upper[:3])  # as tight as rsb's in the pipe
    assert np.allclose(hi[t < 5.5, :3], 2 * rsb.result.error_upper[:3])
    assert fun.result.outcome.ok and np.all(fun.result.peak_ratio < 1.0)


def test_a_start_outside_the_bounds_is_refused_unless_a_funnel_widens_it():
    start = {"start": {"position": [0.0, 0.0, 1.25]}}  # e_z = −0.25 m, k_z = 0.16 m
    with pytest.raises(ConfigError, match="outside the bound ±0.16 m"):
        load_mission("pipe", {"duration": 3.0, **start})
    m = load_mission("pipe", {"duration": 3.0, **start, **_FLY, "bounds": {"schedule": {
        "kind": "exponential", "initial": 2.5, "rate": 0.5}}})
    rsb, fun = fly_mission(m, ["rsb", "rsb-funnel"]).flights
    assert rsb.result.outcome.kind is OutcomeKind.INFEASIBLE_START
    assert fun.result.outcome.ok, fun.result.outcome
    assert np.all(fun.result.peak_ratio < 1.0)
    init = [i for i in fun.assumptions.items if i.name == "initial errors"][0]
    assert init.holds and init.value == pytest.approx(0.25 / 0.4)


@pytest.mark.parametrize("override, field", [
    ({"kind": "exponential", "initial": 2.0}, "needs rate"),
    ({"kind": "segments", "levels": [1.0, 2.0], "times": [1.0], "transition": 1.0,
      "rate": 1.0}, "has no field rate"),
    ({"kind": "segments", "levels": [1.0, 0.0], "times": [1.0], "transition": 1.0},
     "schedule.levels\\[1\\] must be > 0, got 0.0"),
    ({"kind": "exponential", "initial": 2.0, "rate": 1.0, "applies_to": []}, "applies_to"),
])
def test_bad_bounds_schedules_fail_naming_the_field(override, field):
    with pytest.raises(ConfigError, match=field):
        load_mission("pipe", {"bounds": {"schedule": override}})


# --- closed loop: errors stay inside k(t) -----------------------------------------------------
# The exact model (as tests/test_full_state.py): near-instant motors, no rotor drag, the law's
# nominal values equal to the true ones, no disturbance; Mellinger's ½ attitude error, with which
# the proof's step ż_q ≈ q̇ − q̇_d holds to first order (docs/robust_law.md).
_CFG = dataclasses.replace(load_vehicle("x450"), rotor_drag_coefficient=0.0,
                           rolling_moment_coefficient=0.0, time_constant_up=1e-3,
                           time_constant_down=1e-3)
_EXACT_PLANT = QuadrotorPlant(_CFG)
_EXACT = RobustGains(mass=_CFG.total_mass(), inertia=_CFG.inertia, E_p=0.0, E_q=0.0,
                     disturbance_p=0.0, disturbance_q=0.0, attitude_error_half=True)
_FUNNEL = ExponentialSchedule(3.0, 1.0)


@settings(max_examples=12, deadline=None, derandomize=True)
@given(p=st.tuples(st.floats(-0.1, 0.1), st.floats(-0.1, 0.1), st.floats(-0.9, 0.9)),
       yaw=st.floats(-0.9, 0.9))
def test_errors_stay_inside_the_funnel_from_random_starts_inside_k0(p, yaw):
    """Starts inside k(0) = 3 k∞ (z up to 0.9 k(0), x and y up to 0.1 k(0), a yaw error up to
    0.9 of the attitude funnel) are accepted and stay inside k(t) → k∞ for 2 s.  Lateral
    starts are small: a lateral error is corrected through the attitude, and a large one makes
    the outer loop demand a tilt outside the attitude bound at once (docs/funnel.md, (a′))."""
    ctrl = RSBFunnelController(_EXACT, position_schedule=_FUNNEL, attitude_schedule=_FUNNEL)
    x0 = _EXACT_PLANT.hover_state((0.0, 0.0, 1.2))
    x0[L.QX_POS] += np.array(p) * 3.0 * np.asarray(_EXACT.position_bound)
    # z_q ≈ the rotation angle with the ½: yaw error up to 0.9 of k_q,ψ(0) = 3 × 0.25 rad
    x0[L.QX_QUAT] = euler_to_quat_np(0.0, 0.0, yaw * 3.0 * _EXACT.attitude_bound[2])
    res = simulate(_EXACT_PLANT, ctrl, HoverReference((0.0, 0.0, 1.2)), x0, 2.0,
                   physics_rate=2400, record_rate=100)
    assert res.outcome.ok, res.outcome  # none refused: every start is inside k(0), z_q(0) too
    assert np.all(res.peak_ratio < 1.0), res.peak_ratio
    # and the funnel did narrow: the bound at the end is within 14 % of k∞ (σ(2) = 1 + 2e⁻²)
    assert np.allclose(res.bounds_t[1][-1, :3],
                       (1 + 2 * np.exp(-2.0)) * np.asarray(_EXACT.position_bound))


def test_the_tray_mission_declares_a_schedule_for_the_full_state_funnel():
    sched = {"kind": "exponential", "initial": 2.0, "rate": 0.5, "applies_to": ["attitude"]}
    m = load_mission("tray", {"bounds": {"schedule": sched}})
    ctrl = build_controller(m, "fsblf-funnel")
    assert ctrl.position_schedule.is_constant and not ctrl.attitude_schedule.is_constant
    k0 = ctrl.error_bounds_at([0.0])[1][0]
    assert np.allclose(k0[3:6], 2.0 * np.asarray(m.spec.bounds.attitude))
    assert np.allclose(k0[:3], np.asarray(m.spec.bounds.position))
    assert m.bounds_for(ctrl) == ctrl.error_bounds_at  # monitored against its own k(t)
    with pytest.raises(ConfigError, match="passes through no pipe or ring"):
        load_mission("tray", {"bounds": {"schedule": {
            "kind": "passages", "tight": 1.0, "loose": 2.0, "transition": 1.0}}}).schedules()
