"""Physics facts of the cable-suspended payload plant (models.slung): the constrained multibody
equations, the hybrid taut / slack switches, the ground phases and the release."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_allclose

from blfquad import layout as L
from blfquad.controllers.open_loop import ConstantWrench
from blfquad.models import slung as S
from blfquad.models.quadrotor import Payload, QuadrotorPlant
from blfquad.references.quadrotor import HoverReference
from blfquad.rotations import quat_to_rot_np
from blfquad.scenarios.payload_drop import ballistic_landing, ballistic_state
from blfquad.sim.simulate import Event, Limits, simulate

LP, LV = S.SX_LOAD_POS, S.SX_LOAD_VEL


def _quiet(pelican, **changes):
    """The Pelican without rotor drag (the facts below are about the cable)."""
    return dataclasses.replace(pelican.config, rotor_drag_coefficient=0.0,
                               rolling_moment_coefficient=0.0, **changes)


def _offset_vehicle(pelican, gravity=None):
    """A vehicle whose COM is off O (a rigid payload) and whose inertia is not diagonal."""
    cfg = pelican.config.with_payload(Payload(0.2, com=(0.03, -0.02, -0.06),
                                              inertia=(1e-3, 2e-3, 1.5e-3)))
    if gravity is not None:
        cfg = dataclasses.replace(cfg, gravity=gravity)
    return cfg


def _spinning_state(plant, rng):
    """Rotors off, the vehicle tumbling, the payload on the sphere moving across the cable."""
    cab = plant.cable
    # high enough that the 2 s of free fall (20 m) stay clear of the ground
    xq = QuadrotorPlant(plant.config).hover_state((0.0, 0.0, 30.0))
    xq[L.QX_ROTOR] = 0.0
    q = rng.normal(size=4)
    xq[L.QX_QUAT] = q / np.linalg.norm(q) * np.sign(q[0])
    xq[L.QX_OMEGA] = (1.0, -0.5, 0.8)
    xq[L.QX_VEL] = (0.2, 0.0, 0.1)
    R = quat_to_rot_np(xq[L.QX_QUAT])
    ra = np.asarray(cab.attach)
    anchor = xq[L.QX_POS] + R @ ra
    v_anchor = xq[L.QX_VEL] + R @ np.cross(xq[L.QX_OMEGA], ra)
    n = np.array([0.5, -0.3, -0.8])
    n /= np.linalg.norm(n)
    t = np.cross(n, [0.0, 0.0, 1.0])
    t /= np.linalg.norm(t)
    return plant.load_state(xq, anchor + cab.length * n, v_anchor + 3.0 * t)


def _energy(plant, x):
    """Kinetic (translation and rotation) plus potential energy of vehicle and payload, J."""
    cfg, cab = plant.config, plant.cable
    m, c, J, g = cfg.total_mass(), cfg.com(), cfg.inertia_about_com(), cfg.gravity
    R = quat_to_rot_np(x[:, L.QX_QUAT])
    w = x[:, L.QX_OMEGA]
    v_c = x[:, L.QX_VEL] + np.einsum("nij,nj->ni", R, np.cross(w, c))
    z_c = x[:, L.QX_POS][:, 2] + np.einsum("nij,j->ni", R, c)[:, 2]
    vehicle = (0.5 * m * np.sum(v_c ** 2, 1) + 0.5 * np.einsum("ni,ij,nj->n", w, J, w)
               + m * g * z_c)
    load = 0.5 * cab.mass * np.sum(x[:, LV] ** 2, 1) + cab.mass * g * x[:, LP][:, 2]
    return vehicle + load


def test_constrained_accelerations_keep_the_cable_and_the_momenta(pelican, rng):
    """At random taut states: the accelerations keep |d| = L to second order, and with no
    gravity and the rotors off the cable is internal (linear and angular momentum constant)."""
    cfg = _offset_vehicle(pelican, gravity=0.0)
    plant = S.SlungQuadrotorPlant(cfg, S.Cable(0.8, 0.35, attach=(0.05, 0.02, -0.1)))
    m, c, J, ml = cfg.total_mass(), cfg.com(), cfg.inertia_about_com(), plant.cable.mass
    ra = np.asarray(plant.cable.attach)
    for _ in range(5):
        x = _spinning_state(plant, rng)
        dx = plant.derivative(0.0, x, np.zeros(4))
        R = quat_to_rot_np(x[L.QX_QUAT])
        w, dw = x[L.QX_OMEGA], dx[L.QX_OMEGA]
        a_O = dx[L.QX_VEL]
        a_A = a_O + R @ (np.cross(dw, ra) + np.cross(w, np.cross(w, ra)))
        d = x[LP] - (x[L.QX_POS] + R @ ra)
        d_dot = x[LV] - (x[L.QX_VEL] + R @ np.cross(w, ra))
        assert abs(d @ (dx[LV] - a_A) + d_dot @ d_dot) < 1e-10 * (d_dot @ d_dot)
        # the tension is not zero here (it pulls the payload round): the check has content
        assert np.linalg.norm(dx[LV]) > 1.0
        r_c = x[L.QX_POS] + R @ c
        a_c = a_O + R @ (np.cross(dw, c) + np.cross(w, np.cross(w, c)))
        assert_allclose(m * a_c + ml * dx[LV], 0.0, atol=1e-10)
        dH = (m * np.cross(r_c, a_c) + R @ (J @ dw + np.cross(w, J @ w))
              + ml * np.cross(x[LP], dx[LV]))
        assert_allclose(dH, 0.0, atol=1e-9)


def test_taut_energy_is_conserved_to_fourth_order(pelican, rng):
    """Rotors off, no drag, the cable taut throughout: the energy error falls ~16x per halving of
    the step (RK4 with the projection back onto the sphere)."""
    cfg = _offset_vehicle(pelican)
    plant = S.SlungQuadrotorPlant(cfg, S.Cable(0.8, 0.35, attach=(0.05, 0.02, -0.1)))
    x0 = _spinning_state(plant, rng)
    errors = []
    for rate in (250, 500, 1000):
        # the swinging payload spins the light airframe past the default body-rate envelope
        res = simulate(plant, ConstantWrench(), HoverReference(), x0, 2.0, physics_rate=rate,
                       record_rate=50, limits=Limits.unlimited())
        assert res.outcome.ok, res.outcome
        assert np.all(res.x[:, S.SX_TAUT] == 1.0)  # taut all along: the phase under test
        e = _energy(plant, res.x)
        errors.append(np.max(np.abs(e - e[0])))
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert errors[-1] < 1e-6 * abs(_energy(plant, x0[None])[0])
    assert np.all((ratios > 12.0) & (ratios < 20.0)), (errors, ratios)


def _hanging(pelican, length, mass, swing=0.0, speed=0.0):
    """Thrust holding the total weight, cable at the COM (= O), the payload displaced by
    ``swing`` rad or moving across the cable at ``speed`` relative to the vehicle, with the
    centre of mass of the two at rest."""
    plant = S.SlungQuadrotorPlant(_quiet(pelican), S.Cable(length, mass))
    x0 = plant.hover_state((0.0, 0.0, 5.0))
    mq = plant.config.total_mass()
    x0[LP] = x0[L.QX_POS] + length * np.array([np.sin(swing), 0.0, -np.cos(swing)])
    x0[L.QX_VEL] = (-mass / (mq + mass) * speed, 0.0, 0.0)
    x0[LV] = (mq / (mq + mass) * speed, 0.0, 0.0)
    thrust = ConstantWrench([(mq + mass) * plant.config.gravity, 0.0, 0.0, 0.0])
    return plant, x0, thrust, mq


@pytest.mark.parametrize("mass", [0.2, 0.6])
def test_small_swings_have_the_two_body_pendulum_frequency(pelican, mass):
    """ω = √(g/L (1 + m_L/m_Q)): the vehicle, held up by a thrust equal to the total weight, swings
    against the payload about their common centre of mass."""
    length, swing = 1.2, 0.05
    plant, x0, thrust, mq = _hanging(pelican, length, mass, swing=swing)
    res = simulate(plant, thrust, HoverReference(), x0, 12.0, physics_rate=1000,
                   record_rate=1000)
    assert res.outcome.ok and np.all(res.x[:, S.SX_TAUT] == 1.0)
    rel = res.x[:, LP][:, 0] - res.x[:, L.QX_POS][:, 0]
    up = np.flatnonzero((rel[:-1] < 0) & (rel[1:] >= 0))
    t_up = res.t[up] - rel[up] * (res.t[up + 1] - res.t[up]) / (rel[up + 1] - rel[up])
    period = np.mean(np.diff(t_up))
    g = plant.config.gravity
    omega = np.sqrt(g / length * (1.0 + mass / mq))
    expected = 2 * np.pi / omega * (1.0 + swing ** 2 / 16)  # finite-amplitude correction
    assert abs(period / expected - 1.0) < 1e-5, (period, expected)
    # the mass-ratio correction is what the measurement resolves (it is 10 % or more here)
    assert abs(period * np.sqrt(g / length) / (2 * np.pi) - 1.0) > 0.05


def test_the_cable_goes_slack_where_the_tension_crosses_zero(pelican):
    """A swing of relative speed √(3 g' L) at the bottom (g' = g (1 + m_L/m_Q)) loses its tension
    at cos θ = -1/3, above the horizontal: the switch comes within the step that crosses it."""
    length, mass = 1.0, 0.4
    plant, x0, thrust, mq = _hanging(pelican, length, mass)
    g_eff = plant.config.gravity * (1.0 + mass / mq)
    plant, x0, thrust, mq = _hanging(pelican, length, mass, speed=np.sqrt(3 * g_eff * length))
    res = simulate(plant, thrust, HoverReference(), x0, 1.5, physics_rate=1000,
                   record_rate=1000)
    assert res.outcome.ok
    taut = res.x[:, S.SX_TAUT]
    k = int(np.argmax(taut == 0.0))
    assert k > 0 and np.all(taut[:k] == 1.0)
    d = res.x[:, LP] - res.x[:, L.QX_POS]
    cos = -d[:, 2] / np.linalg.norm(d, axis=1)
    assert cos[k - 1] > -1 / 3 >= cos[k], (cos[k - 1], cos[k])
    # and by the plant's own tension: positive up to the step before, negative at the switch
    pp = plant.params()
    assert S.slung_tension(res.x[k - 1], pp) > 0.0
    x_k = res.x[k].copy()
    x_k[S.SX_TAUT] = 1.0
    assert S.slung_tension(x_k, pp) < 0.0
    # slack: the payload flies free (no tension): its acceleration is gravity's
    acc = np.diff(res.x[k + 1:k + 40, LV], axis=0) / np.diff(res.t[k + 1:k + 40])[:, None]
    assert_allclose(acc, np.broadcast_to([0.0, 0.0, -plant.config.gravity], acc.shape),
                    atol=1e-9)


def test_a_released_payload_falls_ballistically_and_rests(pelican):
    """Released from a vehicle in level flight at 1.5 m/s, the payload follows the closed-form
    fall of payload_drop and rests where it lands (within the step's travel)."""
    plant = S.SlungQuadrotorPlant(_quiet(pelican), S.Cable(0.6, 0.3, ground_height=0.1))
    x0 = plant.hover_state((0.0, 0.0, 2.0))
    x0[L.QX_VEL] = x0[LV] = (1.5, 0.0, 0.0)
    mq = plant.config.total_mass()
    thrust = ConstantWrench([(mq + 0.3) * plant.config.gravity, 0.0, 0.0, 0.0])
    te = 0.3037
    release = Event(te, lambda c: c.with_cable_attached(False), "release", kind="drop",
                    payload="load")
    res = simulate(plant, thrust, HoverReference(), x0, 1.5, physics_rate=1000,
                   record_rate=1000, events=[release])
    assert res.outcome.ok
    x_rel = res.event_states[0]
    land = ballistic_landing(x_rel[LP], x_rel[LV], 0.1, gravity=plant.config.gravity, t0=te)
    flying = (res.t > te) & (res.t < land.time)
    for t, x in zip(res.t[flying], res.x[flying]):
        p, v = ballistic_state(x_rel[LP], x_rel[LV], t - te, plant.config.gravity)
        assert_allclose(x[LP], p, atol=1e-9)
        assert_allclose(x[LV], v, atol=1e-9)
    after = res.t >= land.time + 1e-3
    assert np.all(res.x[after, S.SX_GROUNDED] == 1.0)
    assert_allclose(res.x[after, LV], 0.0, atol=0)
    rest = res.x[-1, LP]
    assert rest[2] == 0.1
    assert np.linalg.norm(rest[:2] - land.point[:2]) <= 1.5 * 1e-3 + 1e-12  # one step of travel
    assert land.point[0] > 0.5  # it travelled: the check is on a real trajectory


def test_pick_up_lifts_off_when_the_tension_exceeds_the_weight(pelican):
    """The payload rests on the ground; the vehicle climbs on a thrust between its own weight and
    the total one: the cable goes taut and holds it (the payload stays down) until a push raises
    the tension above the payload's weight, then the payload lifts off."""
    length, mass = 1.0, 0.4
    plant = S.SlungQuadrotorPlant(_quiet(pelican), S.Cable(length, mass))
    cfg = plant.config
    g, mq = cfg.gravity, cfg.total_mass()
    xq = QuadrotorPlant(cfg).hover_state((0.0, 0.0, 0.7))
    xq[L.QX_ROTOR] = cfg.rotor_speed_for_thrust((mq + 0.5 * mass) * g / 4.0)
    x0 = plant.load_state(xq, (0.0, 0.0, 0.0))
    assert x0[S.SX_GROUNDED] == 1.0 and x0[S.SX_TAUT] == 0.0
    te = 1.5037
    push = Event(te, lambda c: c.with_external(force=(0.0, 0.0, 0.6 * mass * g)), "push",
                 kind="push")
    thrust = ConstantWrench([(mq + 0.5 * mass) * g, 0.0, 0.0, 0.0])
    res = simulate(plant, thrust, HoverReference(), x0, 2.5, physics_rate=1000,
                   record_rate=1000, events=[push])
    assert res.outcome.ok
    taut_at = res.t[np.argmax(res.x[:, S.SX_TAUT] == 1.0)]
    assert_allclose(taut_at, np.sqrt(2 * 0.3 / (0.5 * mass * g / mq)), atol=2e-3)  # climbed 0.3 m
    held = (res.t > taut_at + 0.01) & (res.t < te)
    assert np.all(res.x[held, S.SX_GROUNDED] == 1.0)
    assert np.all(res.x[held, LP][:, 2] == 0.0)
    assert_allclose(res.x[held, L.QX_POS][:, 2], length, atol=1e-9)  # held by the cable
    pp = plant.params()
    tension = np.array([S.slung_tension(x, pp) for x in res.x[held]])
    assert_allclose(tension, 0.5 * mass * g, rtol=1e-9)  # thrust minus the vehicle's weight
    lift = int(np.argmax(res.x[:, S.SX_GROUNDED] == 0.0))
    assert te < res.t[lift] <= te + 1e-3  # the step containing the push
    a = (0.1 * mass * g) / (mq + mass)  # what is left once both weights are carried
    later = res.t > te + 0.2
    assert_allclose(res.x[later, LP][:, 2], 0.5 * a * (res.t[later] - te) ** 2, rtol=1e-2)


def test_hover_state_is_an_equilibrium(pelican):
    plant = S.SlungQuadrotorPlant("pelican", S.Cable(1.0, 0.3))
    x = plant.hover_state((1.0, -2.0, 3.0), yaw=0.4)
    assert x.shape == (S.SX_N,) and x[S.SX_TAUT] == 1.0
    assert_allclose(plant.derivative(0.0, x, x[L.QX_ROTOR]), 0.0, atol=1e-12)
    assert_allclose(S.swing_angle(x[None]), 0.0, atol=1e-12)


def test_bad_cables_are_refused_naming_the_field(pelican):
    with pytest.raises(ValueError, match="Cable.length"):
        S.Cable(0.0, 0.3)
    with pytest.raises(ValueError, match="Cable.mass"):
        S.Cable(1.0, float("nan"))
    with pytest.raises(ValueError, match="Cable.attach"):
        S.Cable(1.0, 0.3, attach=(0.0, 0.0))
    plant = S.SlungQuadrotorPlant(pelican.config, S.Cable(1.0, 0.3))
    xq = pelican.hover_state((0.0, 0.0, 2.0))
    with pytest.raises(ValueError, match="beyond the cable length"):
        plant.load_state(xq, (0.0, 0.0, 0.5))


# --- the cable payload in a mission ------------------------------------------------------------
@pytest.fixture(scope="module")
def slung_flights():
    """The packaged slung mission in the designed reading, flown by a BLF law and the geometric
    baseline."""
    from blfquad.studies import fly_mission
    from blfquad.studies.readings import load_reading

    mission, _ = load_reading("slung", "designed")
    return mission, fly_mission(mission, ["rsb", "geometric"], workers=1)


def test_a_cable_mission_flies_picks_carries_and_delivers(slung_flights):
    """Pick-up from the ground, carry, lowering onto the target, release: the laws keep flying
    to the end, the payload hangs on the cable in between and comes to rest on the target."""
    mission, report = slung_flights
    plan = mission.cable_payloads[0]
    assert isinstance(mission.plant, S.SlungQuadrotorPlant)
    for f in report.flights:
        res = f.result
        assert f.flown_s == pytest.approx(mission.spec.duration), (f.controller, res.outcome)
        z_load = res.signal("load_z")
        assert np.all(z_load[res.t < plan.pick_time] == plan.position[2])  # resting
        carried = (res.signal("cable_taut") == 1.0) & (res.signal("load_grounded") == 0.0)
        assert np.max(z_load[carried]) > 1.0  # lifted on the cable
        assert f.swing[plan.name]["carried_s"] > 8.0
        assert 0.0 < f.swing[plan.name]["rms_deg"] <= f.swing[plan.name]["max_deg"] < 30.0
        (drop,) = f.drops
        assert drop.target == plan.name and drop.release_time == plan.release_time
        assert_allclose(drop.landing.point, res.x[-1, LP], atol=0)  # where it rests
        assert drop.hit, (f.controller, drop.landing.point)
        row = f.summary_row()
        assert row[f"swing_max_{plan.name}_deg"] == f.swing[plan.name]["max_deg"]
    rsb = report.flights[0]
    assert rsb.controller == "rsb" and rsb.result.outcome.ok, rsb.result.outcome


def test_missions_without_a_cable_keep_the_plain_plant():
    from blfquad.studies import load_mission

    mission = load_mission("pipe")
    assert type(mission.plant) is QuadrotorPlant and mission.x0().shape == (L.QX_N,)
    assert mission.cable_payloads == []


def test_cable_mission_files_are_checked(tmp_path):
    import tomllib
    from importlib import resources

    from blfquad.config import ConfigError
    from blfquad.studies.missions import mission_from_data

    text = (resources.files("blfquad.scenarios") / "data" / "slung.toml").read_text("utf-8")
    data = tomllib.loads(text)
    far = dict(data, cable_payloads=[dict(data["cable_payloads"][0], position=[3.0, 0.0, 0.0])])
    with pytest.raises(ConfigError, match=r"cable_payloads\[0\].*beyond the cable length"):
        mission_from_data(far, "far.toml")
    two = dict(data, cable_payloads=[data["cable_payloads"][0],
                                     dict(data["cable_payloads"][0], name="L2")])
    with pytest.raises(ConfigError, match="one cable payload"):
        mission_from_data(two, "two.toml")
    late = dict(data, cable_payloads=[dict(data["cable_payloads"][0], release_time=0.5)])
    with pytest.raises(ConfigError, match="release_time"):
        mission_from_data(late, "late.toml")


def test_campaign_parameters_vary_the_cable():
    from blfquad.campaigns.parameters import run_overrides
    from blfquad.studies import load_mission

    mission = load_mission("slung")
    over = run_overrides({"cable.length": 0.7, "cable.mass": 0.35}, 3, mission)
    (table,) = over["cable_payloads"]
    assert table["length"] == 0.7 and table["mass"] == 0.35 and table["name"] == "L1"
    varied = load_mission("slung", {k: v for k, v in over.items() if k != "seed"})
    assert varied.plant.cable.length == 0.7 and varied.plant.cable.mass == 0.35
    assert varied.plant.params()[S.SLUNG_PARAMS.offset("cable_length")] == 0.7
    with pytest.raises(ValueError, match="no cable payload"):
        run_overrides({"cable.mass": 0.3}, 0, load_mission("pipe"))
