"""The z loop's payload-step model and rule (issue #23, docs/design.md "Payload steps")."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from blfquad.controllers.design import (
    PayloadTransition,
    _nu_z,
    design_payload_z,
    hover_point,
    moment_thrust_floor,
    payload_responses,
)
from blfquad.controllers.robust import MODE_RSB, RobustGains
from blfquad.models.quadrotor import GRAVITY, load_vehicle

G = RobustGains(mass=1.345, inertia=(0.01364, 0.01361, 0.02308), eps_p=3.111)
V = load_vehicle("pelican")


def test_the_z_law_is_the_rsb_law_written_out():
    """``_nu_z`` (the law the design's z-loop simulation flies, compiled) against the RSB z law
    of the thesis written out here: ν = −Λ1 v − z/(k² − z²) − Λ2 z2 − ρ_p z2/max(|z2|, ε_p),
    ρ_p = (E_p |ν̄| + E_p g + (1 + E_p) d_p/m̄)/(1 − E_p), z2 = v + Λ1 z."""
    g = replace(G, lambda1_p=(1.0, 1.0, 0.1), lambda2_p=(6.0, 6.0, 6.0))
    k = g.position_bound[2]
    for z, v in [(-0.12, 0.4), (-0.03, -0.2), (0.0, 0.0), (0.05, 1.5), (0.14, -3.0)]:
        z2 = v + 0.1 * z  # inside and outside the layer ε_p
        nub = -0.1 * v - z / (k * k - z * z) - 6.0 * z2
        rho = (g.E_p * abs(nub) + g.E_p * GRAVITY + (1 + g.E_p) * g.disturbance_p / g.mass) / (
            1 - g.E_p)
        nu, nub_got, rho_got = _nu_z(g, MODE_RSB, True, z, v)
        assert nub_got == pytest.approx(nub, rel=1e-12, abs=1e-12)
        assert rho_got == pytest.approx(rho, rel=1e-12)
        assert nu == pytest.approx(nub - rho * z2 / max(abs(z2), g.eps_p), rel=1e-12, abs=1e-12)
        assert _nu_z(g, MODE_RSB, False, z, v) == (nub_got, nub_got, 0.0)


def test_no_step_stays_at_the_hover_point():
    """mass unchanged: the model starts where the law carries the weight and stays there."""
    r = payload_responses(V, G, "rsb", PayloadTransition("pick", 1.5, 1.5), 500)[0]
    z = hover_point(G, "rsb", 1.5).z
    assert r.peak == pytest.approx(abs(z) / 0.16, rel=1e-6)
    assert r.thrust_min == pytest.approx(1.5 * GRAVITY, rel=1e-6)
    assert r.thrust_max == pytest.approx(1.5 * GRAVITY, rel=1e-6)


def test_pick_up_settles_at_the_heavy_hover_point_and_damping_cuts_the_overshoot():
    tr = PayloadTransition("pick", 1.055, 1.855)
    lo, hi = payload_responses(V, G, "rsb", tr, 500, lambda2_z=[3.0, 30.0], duration=4.0)
    for r in (lo, hi):  # the new equilibrium is the law's hover point of the heavy mass
        assert r.z_after == pytest.approx(hover_point(
            replace(G, lambda2_p=(6.0, 6.0, 3.0 if r is lo else 30.0)), "rsb", 1.855).z)
        assert r.peak >= abs(r.z_after) / 0.16 * (1 - 1e-3)  # (the slow mode of Λ2 = 30)
    # z overshoots below its new equilibrium, more with the weaker damping
    assert lo.peak > hi.peak
    assert lo.peak > 1.2 * abs(lo.z_after) / 0.16
    # the pick-up asks more than the weight of the heavy phase for a while
    assert lo.thrust_max > 1.855 * GRAVITY


def test_thrust_floor_on_a_plus_layout_is_2M_over_l():
    """w_min = 0 on the Pelican: the allocator keeps a moment M about one axis in range while
    the collective thrust is at least 2 M / l (docs/design.md)."""
    assert moment_thrust_floor(V, (0.2, 0.0)) == pytest.approx(2 * 0.2 / V.arm_length, rel=1e-9)
    assert moment_thrust_floor(V, (0.1, 0.3)) == pytest.approx(2 * 0.3 / V.arm_length, rel=1e-9)
    fast = replace(V, min_rot_velocity=100.0)
    assert moment_thrust_floor(fast, (0.0, 0.0)) == pytest.approx(
        4 * V.motor_constant * 100.0 ** 2, rel=1e-9)


def test_rule_meets_its_allowance_where_it_can_and_says_so_otherwise():
    steps = [PayloadTransition("pick", 1.055, 1.855, (0.157, 0.118)),
             PayloadTransition("drop", 1.855, 1.055, (0.157, 0.118))]
    d = design_payload_z(V, G, "rsb", steps, 500)
    assert d.feasible and d.usage <= 1.0 and d.gain_margin >= 2.0
    assert d.lambda1_z == G.lambda1_p[2]  # Λ1p,z moved only if needed
    assert all(r.peak <= 0.5 for r in d.responses)
    # a weight beyond what the barrier and the grid can hold inside k_z/2: not feasible
    heavy = [PayloadTransition("pick", 1.055, 2.6, (0.0, 0.0))]
    h = design_payload_z(V, G, "rsb", heavy, 500, margin_z=10.0)
    assert not h.feasible and "best compromise" in h.note and math.isfinite(h.usage)
