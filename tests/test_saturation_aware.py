"""The saturation-aware robust law (controllers.saturation, rsb-aw): what it adds to the RSB and
where it is exactly the RSB."""

import numpy as np
import pytest

from blfquad import layout as L
from blfquad.analysis.feasibility import RotorLimits
from blfquad.controllers.registry import QUADROTOR_CONTROLLERS
from blfquad.controllers.saturation import RSBAWController, aux_advance, prioritize, thrust_excess
from blfquad.models.quadrotor import load_vehicle
from blfquad.models.rotors import pack_allocation
from blfquad.studies import build_controller, fly_mission, mission_from_data

VEHICLE = load_vehicle("pelican")
AP = pack_allocation(VEHICLE)
LIM = RotorLimits.of(VEHICLE)
T_MAX = LIM.max_thrust()


def hover(payload: float, nominal: float, duration: float, pick: float = 0.0,
          com=(0.0, 0.0, 0.0), **aw):
    data = dict(name="hover", duration=duration, vehicle="pelican", controllers=["rsb", "rsb-aw"],
                nominal=dict(mass=nominal, inertia=[0.01364, 0.01361, 0.02308]),
                bounds=dict(position=[0.3, 0.3, 0.16], attitude=[0.5, 0.5, 0.25]),
                start=dict(position=[0.0, 0.0, 1.5]),
                payloads=[dict(name="P", mass=payload, pick_time=pick, com=list(com))],
                waypoints=[dict(t=0.0, position=[0.0, 0.0, 1.5], stop=True),
                           dict(t=duration, position=[0.0, 0.0, 1.5], stop=True)],
                gains={"rsb": dict(eps_p=0.5), "rsb-aw": dict(eps_p=0.5, **aw)})
    return mission_from_data(data, "<test>")


def test_registered_and_built_from_the_mission():
    assert QUADROTOR_CONTROLLERS["rsb-aw"] is RSBAWController
    m = hover(0.4, 1.3, 2.0)
    ctrl = build_controller(m, "rsb-aw")
    assert isinstance(ctrl, RSBAWController)
    assert ctrl.gains.mass == 1.3 and ctrl.gains.eps_p == 0.5
    assert ctrl.gains.position_bound == (0.3, 0.3, 0.16)
    assert ctrl.vehicle.max_rot_velocity == VEHICLE.max_rot_velocity
    with pytest.raises(ValueError, match="aw_rate must be > 0"):
        RSBAWController(aw_rate=0.0)
    with pytest.raises(ValueError, match="aw_priority must be true or false"):
        RSBAWController(aw_priority="yes")


@pytest.mark.parametrize("priority", [False, True])
def test_without_saturation_it_is_the_rsb(priority):
    """Far from the rotor limits Δ = 0, χ stays 0 and the two laws fly bit-identical flights."""
    rep = fly_mission(hover(0.3, 1.3, 3.0, aw_priority=priority), ["rsb", "rsb-aw"])
    a, b = (f.result for f in rep.flights)
    assert a.saturation.steps == 0 and b.saturation.steps == 0
    np.testing.assert_array_equal(a.u, b.u)
    np.testing.assert_array_equal(a.e, b.e)


def test_prioritize_keeps_roll_and_pitch_and_stays_deliverable():
    out = np.empty(4)
    ok = np.array([15.0, 0.1, -0.1, 0.01])
    prioritize(ok, AP, out)
    np.testing.assert_array_equal(out, ok)  # deliverable: unchanged
    assert thrust_excess(ok, AP) == pytest.approx(0.0, abs=1e-12)
    high = np.array([30.0, 0.3, -0.2, 0.05])  # beyond the largest thrust, with moments
    prioritize(high, AP, out)
    assert out[1:3].tolist() == high[1:3].tolist() and out[3] == high[3]
    w = LIM.speeds(out)
    assert w.max() == pytest.approx(VEHICLE.max_rot_velocity, rel=1e-9)
    assert w.min() >= VEHICLE.min_rot_velocity
    assert out[0] < high[0]
    # a yaw moment no thrust can carry with these roll/pitch moments is cut, roll/pitch kept
    yaw = np.array([14.0, 0.2, 0.0, 2.0])
    prioritize(yaw, AP, out)
    assert out[1] == 0.2 and 0.0 <= out[3] < 2.0
    w = LIM.speeds(out)
    assert w.max() <= VEHICLE.max_rot_velocity * (1 + 1e-9) and w.min() >= -1e-6
    # the per-rotor clipping of the actuator stage loses part of the roll moment instead
    w2 = np.clip(np.linalg.solve(LIM.A, high), 0.0, VEHICLE.max_rot_velocity ** 2)
    assert abs((LIM.A @ w2)[1] - high[1]) > 1e-3


def test_auxiliary_system_is_the_exact_solution_of_its_ode():
    c, dt, delta = 3.0, 0.2, np.array([-2.0, 0.5, 1.0])
    chi1, chi2 = np.array([0.01, -0.02, 0.0]), np.array([0.1, 0.0, -0.3])
    x1, x2 = chi1.copy(), chi2.copy()
    aux_advance(c, dt, chi1, chi2, delta, np.full(3, 10.0))
    n = 20000  # RK4 of χ̇2 = −c χ2 + Δ, χ̇1 = −c χ1 + χ2
    h = dt / n

    def f(a, b):
        return -c * a + b, -c * b + delta

    for _ in range(n):
        k1 = f(x1, x2)
        k2 = f(x1 + h / 2 * k1[0], x2 + h / 2 * k1[1])
        k3 = f(x1 + h / 2 * k2[0], x2 + h / 2 * k2[1])
        k4 = f(x1 + h * k3[0], x2 + h * k3[1])
        x1 = x1 + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        x2 = x2 + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    np.testing.assert_allclose(chi1, x1, atol=1e-10)
    np.testing.assert_allclose(chi2, x2, atol=1e-10)
    # the clamp
    aux_advance(c, 5.0, chi1, chi2, np.array([-50.0, 0.0, 0.0]), np.full(3, 0.08))
    assert chi1[0] == -0.08


def test_a_thrust_deficit_moves_the_reference_down_and_the_error_stays_true():
    """Below the reference with more thrust asked than the rotors have: χ1_z < 0 (the law's
    reference follows the vehicle down), clamped to κ k_z; the reported error is the true one."""
    ctrl = RSBAWController(mass=2.6, eps_p=0.5, aw_rate=4.0, aw_limit=0.5, aw_priority=True)
    r = np.zeros(L.QR_N)
    r[2] = 1.5
    y = np.zeros(L.QY_N)
    y[2], y[6] = 1.5 - 0.05, 1.0
    for k in range(200):  # 2 s at 100 Hz
        cmd = ctrl.update(0.01 * k, y, r)
    chi = ctrl.auxiliary_state()
    assert -0.5 * 0.16 <= chi[2] < -0.01
    assert cmd.error[2] == pytest.approx(-0.05)
    assert np.all(LIM.speeds(cmd.values) <= VEHICLE.max_rot_velocity * (1 + 1e-9))


def test_heavy_pick_up_keeps_the_attitude_where_the_rsb_loses_it():
    """A 1.4 kg payload (total 2.46 kg, 86 % of the largest thrust) hung 2.5 cm off-centre is
    picked up at t = 1 s: the RSB's demand goes past the rotors, the actuator's per-rotor clipping
    takes the moments, and its attitude reaches the bound; rsb-aw with attitude first keeps its
    attitude error under a tenth of the bound — and sinks through its vertical bound instead
    (the trade it makes; its true vertical error is what is reported)."""
    m = hover(1.4, 1.345, 3.0, pick=1.0, com=(0.015, -0.02, -0.1), aw_priority=True)
    rsb, aw = fly_mission(m, ["rsb", "rsb-aw"]).flights
    att_rsb = rsb.result.peak_ratio[3:5].max()  # |z_q| / k_q at control rate (engine)
    att_aw = aw.result.peak_ratio[3:5].max()
    assert rsb.result.outcome.kind.value == "bound violated" and att_rsb >= 0.95
    assert rsb.result.saturation.steps > 0
    assert att_aw < 0.1
    assert aw.result.peak_ratio[2] > 1.0
    r = aw.result
    np.testing.assert_allclose(r.e[:, :3], r.x[:, :3] - r.r[:, :3], atol=1e-12)


def test_the_law_ends_where_its_barriers_are_undefined():
    """Beyond |z_q| = k_q (and |z̃| = k_p) the barrier is undefined: rsb-aw answers NaN, which
    ends a flight ("command not finite"); just inside it answers a finite command."""
    from blfquad.rotations import euler_to_quat_np

    r = np.zeros(L.QR_N)
    r[2] = 1.5
    y = np.zeros(L.QY_N)
    y[2] = 1.5
    # z_q = 2c sin(roll) against k_q = 0.5: c = 1 (printed) crosses it between 0.2 and 0.3 rad,
    # c = ½ (the default) between 0.45 and 0.55 rad
    for half, rolls in ((False, (0.2, 0.3)), (True, (0.45, 0.55))):
        for roll, finite in zip(rolls, (True, False)):
            ctrl = RSBAWController(mass=1.3, eps_p=0.5, attitude_error_half=half)
            y[L.QX_QUAT] = euler_to_quat_np(roll, 0.0, 0.0)
            cmd = ctrl.update(0.0, y, r)
            assert bool(np.all(np.isfinite(cmd.values))) is finite
    ctrl = RSBAWController(mass=1.3, eps_p=0.5)
    y[L.QX_QUAT] = (1.0, 0.0, 0.0, 0.0)
    y[2] = 1.5 - 0.17  # beyond k_z = 0.16 with χ = 0
    ctrl.reset()
    assert np.all(np.isnan(ctrl.update(0.0, y, r).values))
