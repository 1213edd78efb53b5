"""The Crazyflie firmware's controllers through blfquad.adapters.crazyflie_firmware.

Needs a firmware tree (``CRAZYFLIE_FIRMWARE=PATH``; the bindings are built once per session, in
the cache, never in the tree); without it every test but the tree checks skips with the reason.
The struct filling is pinned by the firmware's own test values (``test_python/
test_controller_*.py``, ``test_power_distribution.py``) and its own maths (``quat2rpy``,
``poly4d_eval``); the flights check physics facts (hover, a step, the steady-state height offset
of a law without an integrator under the firmware's mass, the yaw frame).
"""

from __future__ import annotations

import math
import os
import sys

import numpy as np
import pytest

from blfquad import layout as L
from blfquad.adapters import crazyflie_firmware as F
from blfquad.controllers import registry
from blfquad.controllers.base import step_times_us
from blfquad.models.quadrotor import QuadrotorPlant, load_vehicle
from blfquad.models.rotors import allocation_matrix
from blfquad.references.polynomial import MinimumSnapTrajectory
from blfquad.references.quadrotor import HoverReference
from blfquad.sensors.state import QuadrotorSensor
from blfquad.sim.simulate import simulate

TREE = os.environ.get(F.FIRMWARE_ENV)
needs_firmware = pytest.mark.skipif(
    not TREE, reason=f"{F.FIRMWARE_ENV} is not set: no Crazyflie firmware tree to build the "
                     f"bindings from (set {F.FIRMWARE_ENV}=PATH to a crazyflie-firmware checkout)")
KINDS = tuple(F.FIRMWARE_CONTROLLERS)
VEHICLE = "cf2x_L250"


@pytest.fixture(scope="session")
def build():
    return F.build_bindings(TREE)


def hover_y(p=(0.0, 0.0, 1.0), yaw=0.0, v=(0.0, 0.0, 0.0), omega=(0.0, 0.0, 0.0)):
    y = np.zeros(L.QY_N)
    y[L.QX_POS], y[L.QX_VEL], y[L.QX_OMEGA] = p, v, omega
    y[L.QX_QUAT] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
    return y


def vec(v) -> np.ndarray:
    """A cffirmware ``struct vec`` as an array (3,)."""
    return np.array([v.x, v.y, v.z])


def ref(p=(0.0, 0.0, 1.0), yaw=0.0):
    r = np.zeros(L.QR_N)
    r[L.QR_POS] = p
    r[L.QR_YAW] = yaw
    return r


# --- the tree (no firmware needed) ----------------------------------------------------------------
def test_a_missing_or_foreign_tree_is_named(tmp_path, monkeypatch):
    monkeypatch.delenv(F.FIRMWARE_ENV, raising=False)
    with pytest.raises(F.FirmwareError, match=F.FIRMWARE_ENV):
        F.firmware_tree(None)
    with pytest.raises(F.FirmwareError, match="does not exist"):
        F.firmware_tree(tmp_path / "nowhere")
    (tmp_path / "Makefile").write_text("all:\n")
    with pytest.raises(F.FirmwareError, match=r"not a crazyflie-firmware tree.*cffirmware\.i"):
        F.firmware_tree(tmp_path)


def test_the_identity_follows_the_sources_not_the_build(tmp_path):
    (tmp_path / "src").mkdir()
    (tmp_path / "src" / "a.c").write_text("int a;\n")
    first = F.tree_identity(tmp_path)
    (tmp_path / "build").mkdir()
    (tmp_path / "build" / "x.o").write_text("object")
    assert F.tree_identity(tmp_path) == first
    (tmp_path / "src" / "a.c").write_text("int a = 1;\n")
    assert F.tree_identity(tmp_path) != first


def _fake_tree(root):
    for m in F.TREE_MARKERS:
        (root / m).parent.mkdir(parents=True, exist_ok=True)
        (root / m).write_text("")
    return root


def test_a_failing_build_shows_the_tail_of_make(tmp_path):
    with pytest.raises(F.FirmwareError, match="inside the firmware tree"):
        F.build_bindings(_fake_tree(tmp_path), cache=tmp_path / "cache")
    (tmp_path / "Makefile").write_text("cf2_defconfig:\n\t@echo broken-config-step; exit 3\n")
    cache = tmp_path.parent / f"{tmp_path.name}-cache"
    if not (F.shutil.which("make") and F.shutil.which("swig")):
        pytest.skip("make or swig missing")
    with pytest.raises(F.FirmwareError,
                       match=r"(?s)make cf2_defconfig.*exit 2.*broken-config-step"):
        F.build_bindings(tmp_path, cache=cache)
    assert list(cache.iterdir()) == []  # the partial copy is gone: nothing looks cached


@pytest.fixture
def registered(monkeypatch):
    """The four registered for one test (the registry restored after it)."""
    monkeypatch.setattr(registry, "QUADROTOR_CONTROLLERS", dict(registry.QUADROTOR_CONTROLLERS))
    monkeypatch.setattr(registry, "DESCRIPTIONS", dict(registry.DESCRIPTIONS))
    F.register()
    F.register()  # idempotent


def test_importing_the_adapter_registers_nothing():
    """In a fresh process (this one's registry may hold what other tests registered)."""
    import subprocess
    import sys

    code = ("import blfquad.adapters.crazyflie_firmware, blfquad.campaigns.flight; "
            "from blfquad.controllers import registry; "
            "print(any(n.startswith('cf-') for n in registry.QUADROTOR_CONTROLLERS))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "False"


def test_the_four_are_registered_names(registered):
    for kind, (name, _) in F.FIRMWARE_CONTROLLERS.items():
        cls = registry.QUADROTOR_CONTROLLERS[name]
        assert cls is F.NAMED[name] and cls.kind_flown == kind and name in registry.DESCRIPTIONS
    with pytest.raises(ValueError, match="taken"):
        registry.register("rsb", F.FirmwarePid, "no")


def test_bad_options_are_named():
    with pytest.raises(ValueError, match="kind"):
        F.FirmwareController("pidd")
    with pytest.raises(ValueError, match="battery_voltage"):
        F.FirmwareController("pid", battery_voltage=7.4)
    with pytest.raises(ValueError, match="command"):
        F.FirmwareController("pid", command="pwm")
    with pytest.raises(ValueError, match="X layout"):
        F.FirmwareController("pid", vehicle="pelican")  # a plus layout


# --- the build ------------------------------------------------------------------------------------
@needs_firmware
def test_the_build_is_cached(build):
    assert build.folder.parent == F.cache_root() and (build.folder / "build").is_dir()
    assert build.folder.name == f"{build.identity}-{sys.implementation.cache_tag}"
    assert build.build_seconds is None or build.build_seconds > 0  # timed when it was built
    again = F.build_bindings(TREE)
    assert again is build


@needs_firmware
def test_a_cached_build_runs_no_make(build, monkeypatch):
    """A new process (no build remembered) finds the build on disk and runs nothing."""
    monkeypatch.setattr(F, "_BUILDS", {})

    def no_make(*args, **kwargs):
        raise AssertionError("make ran although the build is cached")

    monkeypatch.setattr(F, "_run", no_make)
    again = F.build_bindings(TREE)
    assert again.folder == build.folder and again.build_seconds is None
    assert again.module is build.module
    assert build.platform["THRUST_MAX"] * 4 == pytest.approx(
        build.module.powerDistributionGetMaxThrust())


# --- the structs, pinned by the firmware's own tests ----------------------------------------------
@needs_firmware
@pytest.mark.parametrize("kind", KINDS)
def test_the_firmware_tests_state_through_the_adapter(build, kind):
    """test_python/test_controller_<kind>.py: all-zero state and setpoint at step 100; the
    controller's mode and zero roll/pitch/yaw (legacy) or torques (force/torque) — through our
    filling of the structs from y and r."""
    cf = build.module
    s = F.FirmwareController(kind).python_session()
    y = hover_y(p=(0.0, 0.0, 0.0))
    s(0.1, y, ref(p=(0.0, 0.0, 0.0)), np.zeros(4), np.zeros(6))  # step = 100
    assert s.ticks == [100]
    st, se = s.state, s.sensors
    for a in (st.attitude.roll, st.attitude.pitch, st.attitude.yaw, st.position.x, st.position.y,
              st.position.z, st.velocity.x, st.velocity.y, st.velocity.z, se.gyro.x, se.gyro.y,
              se.gyro.z):
        assert a == 0
    q = st.attitudeQuaternion
    assert (q.x, q.y, q.z, q.w) == (0, 0, 0, 1)  # as test_controller_brescianini.py sets it
    c = s.control
    if kind in ("pid", "mellinger"):
        assert c.controlMode == cf.controlModeLegacy
        assert (c.roll, c.pitch, c.yaw) == (0, 0, 0)
        assert c.thrust > 0
    else:
        assert c.controlMode == cf.controlModeForceTorque
        assert (c.torqueX, c.torqueY, c.torqueZ) == (0, 0, 0)
        assert c.thrustSi == pytest.approx(build.platform["CF_MASS"] * 9.81, rel=1e-3)


@needs_firmware
def test_the_pid_thrust_equals_the_firmware_tests_own_call(build):
    """The firmware test's structs (z abs 0, x/y/yaw velocity 0) and ours give PID the same
    hover thrust at step 100 (its position loop runs there)."""
    cf = build.module
    cf.controllerPidInit()
    control, setpoint = cf.control_t(), cf.setpoint_t()
    setpoint.mode.z = cf.modeAbs
    setpoint.mode.x = setpoint.mode.y = setpoint.mode.yaw = cf.modeVelocity
    cf.controllerPid(control, setpoint, cf.sensorData_t(), cf.state_t(), 100)
    theirs = control.thrust
    s = F.FirmwareController("pid").python_session()
    s(0.1, hover_y(p=(0.0, 0.0, 0.0)), ref(p=(0.0, 0.0, 0.0)), np.zeros(4), np.zeros(6))
    assert s.control.thrust == theirs and theirs > 0


@needs_firmware
def test_attitude_and_setpoint_rates_follow_the_firmware_maths(build):
    """state.attitude is the firmware's quat2rpy in degrees with the legacy pitch inversion;
    setpoint.attitudeRate is poly4d_eval's omega (the high-level commander's) in deg/s."""
    cf = build.module
    rng = np.random.default_rng(7)
    s = F.FirmwareController("mellinger").python_session()
    for i in range(20):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        y = hover_y()
        y[L.QX_QUAT] = q
        y[L.QX_OMEGA] = rng.normal(size=3)
        # a random 7th-degree piece; its evaluation at t = 0.4 s is the reference
        poly = cf.poly4d()
        coef = rng.normal(scale=0.3, size=(4, 8))
        for d in range(4):
            for k in range(8):
                cf.poly4d_set(poly, d, k, float(coef[d, k]))
        poly.duration = 1.0
        ev = cf.poly4d_eval(poly, 0.4)
        r = np.zeros(L.QR_N)
        r[L.QR_POS], r[L.QR_VEL] = vec(ev.pos), vec(ev.vel)
        r[L.QR_ACC], r[L.QR_JERK] = vec(ev.acc), vec(ev.jerk)
        r[L.QR_YAW] = ev.yaw
        t = np.polynomial.polynomial.polyder(coef[3])
        r[L.QR_YAW_RATE] = np.polynomial.polynomial.polyval(0.4, t)
        s.fill(i, y, r)
        rpy = cf.quat2rpy(cf.mkquat(*q[1:], q[0]))
        att = s.state.attitude
        assert att.roll == pytest.approx(math.degrees(rpy.x), abs=2e-4)
        assert att.pitch == pytest.approx(-math.degrees(rpy.y), abs=2e-4)
        assert att.yaw == pytest.approx(math.degrees(rpy.z), abs=2e-4)
        assert s.sensors.gyro.y == pytest.approx(math.degrees(y[L.QX_W0 + 1]))  # not inverted
        rate = s.setpoint.attitudeRate
        w = np.degrees(vec(ev.omega))
        assert [rate.roll, rate.pitch, rate.yaw] == pytest.approx(w, rel=1e-4, abs=1e-3)
        assert s.setpoint.attitude.yaw == pytest.approx(math.degrees(ev.yaw), rel=1e-6)
        assert s.setpoint.mode.x == s.setpoint.mode.z == s.setpoint.mode.yaw == cf.modeAbs
        assert s.setpoint.mode.roll == s.setpoint.mode.quat == cf.modeDisable


# --- the motors -----------------------------------------------------------------------------------
@needs_firmware
def test_the_legacy_mixing_is_the_firmwares(build):
    """test_power_distribution.py's legacy cases, through the session's motor path."""
    cf = build.module
    s = F.FirmwareController("pid").python_session()
    for thrust, roll, pitch, yaw, want in [(10, 0, 0, 0, (10, 10, 10, 10)),
                                           (0, 10, 0, 0, (-5, -5, 5, 5)),
                                           (0, 0, 12, 0, (6, -6, -6, 6)),
                                           (0, 0, 0, 20, (20, -20, 20, -20))]:
        c = s.control
        c.controlMode = cf.controlModeLegacy
        c.thrust, c.roll, c.pitch, c.yaw = thrust, roll, pitch, yaw
        s.motors()
        m = s.uncapped.motors
        assert (m.m1, m.m2, m.m3, m.m4) == want


@needs_firmware
@pytest.mark.parametrize("axis", [0, 1, 2, 3])
def test_force_torque_reaches_the_vehicle_as_the_firmware_meant(build, axis):
    """A force/torque control_t comes out as the wrench it asks for on the Crazyflie: M1..M4
    mapped to the vehicle's rotors with the firmware's spins; yaw scaled by the vehicle's
    torque/thrust ratio over the firmware's THRUST2TORQUE (the firmware's model of it)."""
    cf = build.module
    s = F.FirmwareController("lee").python_session()
    for _ in range(600):  # the battery filter settles from 4.2 V to the battery (b = 0.01)
        s.supply_voltage += 0.01 * (s.ctrl.battery_voltage - s.supply_voltage)
    asked = np.array([0.30, 0.0, 0.0, 0.0])
    asked[axis] += [0.02, 2e-4, 2e-4, 5e-5][axis]
    c = s.control
    c.controlMode = cf.controlModeForceTorque
    c.thrustSi, c.torqueX, c.torqueY, c.torqueZ = asked
    f = s.rotor_thrusts(s.motors())
    got = allocation_matrix(s.ctrl.vehicle) @ (f / s.ctrl.vehicle.motor_constant)
    scale = np.ones(4)
    scale[3] = s.ctrl.vehicle.moment_constant / build.platform["THRUST2TORQUE"]
    assert scale[3] != 1.0
    # one PWM count is 1/65535 of the motor voltage: < 1e-5 N per motor at hover
    tol = np.array([4e-5, 4e-5 * 0.033, 4e-5 * 0.033, 4e-5 * 0.0074])  # N; N m at the arms
    assert np.all(np.abs(got - asked * scale) <= tol), (got, asked * scale)
    assert s.capped_steps == 0


@needs_firmware
def test_the_cap_is_the_firmwares(build):
    s = F.FirmwareController("lee", battery_voltage=3.7).python_session()
    s.supply_voltage = 3.7
    c = s.control
    c.controlMode = build.module.controlModeForceTorque
    c.thrustSi, c.torqueX, c.torqueY, c.torqueZ = 2.0, 0.0, 0.0, 0.0  # far beyond 4 motors
    f = s.motors()
    assert s.capped_steps == 1 and list(s.pwm) == [65535] * 4
    want = sum(k * 3.7 ** i for i, k in enumerate(s.model.coefficients))
    assert f == pytest.approx([want] * 4)
    c.thrustSi = 4 * 0.9 * build.platform["THRUST_MIN"]  # below THRUST_MIN per motor: off
    assert list(s.motors()) == [0.0] * 4


# --- the schedule ---------------------------------------------------------------------------------
@needs_firmware
@pytest.mark.parametrize("kind", KINDS)
def test_the_loops_run_on_the_firmwares_ticks(build, kind):
    """Attitude at 500 Hz (even ticks), position at 100 Hz (every 10th): what the control_t
    changes on, with a reference and a state that change at every tick."""
    s = F.FirmwareController(kind).python_session()
    changed = {"thrust": [], "attitude": []}
    prev = None
    for k in range(0, 41):  # from t = 0, as a flight starts: every loop runs at tick 0
        y = hover_y(p=(0.0, 0.0, 1.0 - 1e-3 * k), omega=(1e-2 * k, -1e-2 * k, 0.0))
        y[L.QX_QUAT] = (1.0, 1e-3 * k, 2e-3 * k, 0.0)
        s(k / 1000, y, ref(p=(0.01 * k, 0.0, 1.0)), np.zeros(4), np.zeros(6))
        c = s.control
        now = ((c.thrustSi if c.controlMode == 1 else c.thrust),
               ((c.torqueX, c.torqueY) if c.controlMode == 1 else (c.roll, c.pitch)))
        if prev is not None:
            if now[0] != prev[0]:
                changed["thrust"].append(k)
            if now[1] != prev[1]:
                changed["attitude"].append(k)
        prev = now
    assert s.ticks == list(range(0, 41))
    if kind == "pid":  # thrust from the position loop, attitude loop at 500 Hz
        assert changed["thrust"] == [10, 20, 30, 40]
        assert changed["attitude"] == list(range(2, 41, 2))
    elif kind in ("mellinger", "lee"):  # the whole law at 500 Hz
        assert changed["thrust"] == list(range(2, 41, 2))
        assert changed["attitude"] == list(range(2, 41, 2))
    else:  # Brescianini: the law at 100 Hz, the body-rate loop every tick
        assert changed["thrust"] == [10, 20, 30, 40]
        assert changed["attitude"] == list(range(1, 41))


@needs_firmware
def test_the_main_loop_rate_is_required(build):
    plant = QuadrotorPlant(VEHICLE)
    with pytest.raises(RuntimeError, match="1000 Hz main loop"):
        simulate(plant, F.FirmwareController("lee"), HoverReference((0, 0, 1)),
                 plant.hover_state((0, 0, 1)), 0.02, physics_rate=1000, control_rate=500)


# --- flights --------------------------------------------------------------------------------------
def _step_flight(ctrl, yaw):
    plant = QuadrotorPlant(VEHICLE)
    traj = MinimumSnapTrajectory(waypoints=[[0, 0, 1], [0, 0, 1], [0.2, -0.1, 1.1]],
                                 times=[0, 1.5, 3.5], yaw=yaw, stops=[1])
    # a motion-capture-grade state: the vehicle is never exactly level (see test_brescianini_nan)
    sensor = QuadrotorSensor(std_position=1e-4, std_velocity=1e-3, std_attitude=1e-4,
                             std_rate=1e-3)
    return simulate(plant, ctrl, traj, plant.hover_state((0, 0, 1), yaw=yaw), 6.0,
                    physics_rate=1000, control_rate=1000, record_rate=100, sensor=sensor, seed=3)


@needs_firmware
@pytest.mark.parametrize("kind", KINDS)
def test_each_hovers_and_steps_to_a_waypoint(build, kind):
    """Hover at (0, 0, 1) for 1.5 s, then a 0.25 m minimum-snap step; the firmware's mass
    (CF_MASS) is below the vehicle's, so a law without a height integrator (Lee, Brescianini)
    settles below the waypoint by (m - m̄) g / (m̄ k_z), its own gain k_z (1/s²)."""
    yaw = 0.0 if kind == "brescianini" else 0.3  # Brescianini: see the yaw test below
    ctrl = F.FirmwareController(kind)
    res = _step_flight(ctrl, yaw)
    assert res.outcome.kind.name == "COMPLETED"
    t, e = res.t, res.e
    hover = (t > 1.0) & (t <= 1.5)
    end = t > 5.0
    vehicle = load_vehicle(VEHICLE)
    m_fw = build.platform["CF_MASS"]
    assert m_fw < vehicle.mass  # the firmware believes in a lighter Crazyflie
    assert np.abs(e[hover, 0:2]).max() < 0.005, kind  # horizontal: no model error there
    assert np.abs(e[end, 0:2]).max() < 0.02, kind
    assert np.abs(e[end, 3:5]).max() < 0.05, kind  # level
    assert np.abs(e[end, 5]).max() < 0.01, kind  # on heading
    k_z = {"lee": 7.0, "brescianini": 1 / 0.3 ** 2}.get(kind)  # Kpos_P.z; 1/tau_z² (1/s²)
    if k_z is not None:  # no integrator: the proportional offset of the weight error
        dz = -(vehicle.mass - m_fw) * vehicle.gravity / (m_fw * k_z)
        assert e[end, 2].mean() == pytest.approx(dz, rel=0.05), kind
    else:  # PID, Mellinger: their integrators take the weight error out, slowly (smaller at
        # the end than in the hover, and within 3 cm)
        assert np.abs(e[end, 2]).mean() < np.abs(e[hover, 2]).mean(), kind
        assert np.abs(e[end, 2]).max() < 0.03, kind
    assert ctrl.last_session.nonfinite_steps == 0 and ctrl.last_session.capped_steps == 0


@needs_firmware
@pytest.mark.parametrize("kind", KINDS)
def test_the_horizontal_force_points_at_the_target_at_any_heading(build, kind):
    """A +x position error at heading 0 and π/2 (the body's x along world x, then world y):
    the law must tilt the thrust toward world +x: a positive y torque (nose down, FLU) at
    heading 0, a positive x torque (right side down) at π/2.  The firmware's
    Brescianini (at commit 2a18fc2) turns it the other way at π/2: its attDesiredFull =
    qqmul(pitch-roll, yaw), and the firmware's qqmul(q, p) composes as p ⊗ q (its qvrot
    rotates by p, then q, against its own comment), so the yaw is applied after the tilt and
    the horizontal force turns with twice the heading.  Pinned here as the firmware's
    behaviour (it makes Brescianini spiral out at headings far from 0)."""
    cf = build.module
    s = F.FirmwareController(kind).python_session()
    torque = {}
    for psi in (0.0, math.pi / 2):
        s._started, s.tick_prev = False, None  # a fresh init for each heading
        s(0.0, hover_y(yaw=psi), ref(p=(0.1, 0.0, 1.0), yaw=psi), np.zeros(4), np.zeros(6))
        c = s.control
        if c.controlMode == cf.controlModeForceTorque:
            torque[psi] = np.array([c.torqueX, c.torqueY])
        else:  # legacy: roll, and pitch inverted
            torque[psi] = np.array([c.roll, -c.pitch], float)
    a, b = torque[0.0], torque[math.pi / 2]
    assert a[1] > 0 and abs(a[0]) < 0.1 * a[1]  # nose down toward +x
    if kind == "brescianini":
        assert b[0] < 0 and abs(b[1]) < 0.1 * abs(b[0])  # the firmware's 2ψ turn
    else:
        assert b[0] > 0 and abs(b[1]) < 0.1 * b[0]


@needs_firmware
def test_brescianini_nan_on_an_exactly_level_state(build):
    """The firmware's Brescianini returns NaN torques for some exactly level states with no
    horizontal error (vnormalize's z · (1/z) = 1 - 2⁻²⁴ passes the arc-minute test, and the
    rotation axis is vnormalize of a zero cross product): the motors get no thrust until its
    next 100 Hz update.  A measurement with any noise never meets it (the flights
    above use one)."""
    s = F.FirmwareController("brescianini").python_session()
    y = hover_y(p=(0.0, 0.0, 0.9985500960046881), v=(0.0, 0.0, -0.03342467174734079))
    s(0.0, y, ref(), np.zeros(4), np.zeros(6))
    assert s.nonfinite_steps == 1 and list(s.pwm) == [0, 0, 0, 0]


def test_a_mission_builds_them_by_name(registered):
    """studies.build_controller finds the registered name and the class flies the mission's
    vehicle with the mission's [gains.cf-lee] (nothing is built before a flight)."""
    from types import SimpleNamespace

    from blfquad.studies import build_controller

    class Mission:  # what build_controller and for_mission read of a mission
        spec = SimpleNamespace(gains={"cf-lee": {"battery_voltage": 3.9}})
        source = "a test mission"
        vehicle = load_vehicle(VEHICLE)

    ctrl = build_controller(Mission(), "cf-lee")
    assert isinstance(ctrl, F.FirmwareLee) and ctrl.kind == "lee"
    assert ctrl.vehicle is Mission.vehicle and ctrl.battery_voltage == 3.9


@needs_firmware
def test_rotor_speed_command_flies_the_same_flight(build):
    """command="rotor_speeds" through the rotor-speed clip flies the flight the wrench command
    flies through the plant's allocator in "clip" mode (it inverts A f / k_f back to the same ω
    and clips each rotor alone, as the rotor-speed clip does).  The flight meets the rotors'
    limits (the firmware's motor model gives a motor up to 0.14 N here, the vehicle 0.12 N), so
    the vehicle's own "attitude-priority" allocation flies another flight (2.4e-3 m apart)."""
    from blfquad.models.rotors import RotorAllocator

    plant = QuadrotorPlant(VEHICLE)
    v = load_vehicle(VEHICLE)
    kw = dict(reference=HoverReference((0.1, 0.0, 1.05), yaw=0.2), x0=plant.hover_state((0, 0, 1)),
              duration=1.0, physics_rate=1000, control_rate=1000)
    a = simulate(plant, F.FirmwareController("mellinger"), actuator=RotorAllocator(v, "clip"),
                 **kw)
    b = simulate(plant, F.FirmwareController("mellinger", command="rotor_speeds"),
                 actuator=F.rotor_speed_actuator(v), **kw)
    assert b.saturation.steps > 0  # the clip acted
    assert a.saturation.steps == b.saturation.steps
    assert np.abs(a.x[:, L.QX_POS] - b.x[:, L.QX_POS]).max() < 1e-9


@needs_firmware
@pytest.mark.parametrize("kind", KINDS)
def test_compute_per_step_is_measured(build, kind):
    n = 200
    t = np.arange(n) / 1000
    y = np.tile(hover_y(), (n, 1))
    y[:, L.QX_P0 + 2] += 1e-4 * np.arange(n)
    r = np.tile(ref(), (n, 1))
    us = step_times_us(F.FirmwareController(kind), t, y, r)
    assert us.shape == (n,) and np.all(us > 0)


@needs_firmware
@pytest.mark.parametrize("kind", ["pid", "brescianini"])
def test_a_flight_after_another_starts_afresh(build, kind):
    """PID and Brescianini keep their state in C globals: a flight flown after a different one
    equals the same flight flown after itself (each session starts them as from boot)."""
    plant = QuadrotorPlant(VEHICLE)

    def fly(p):
        return simulate(plant, F.FirmwareController(kind), HoverReference(p),
                        plant.hover_state((0, 0, 1)), 0.5, physics_rate=1000, control_rate=1000)

    fly((0.2, 0.1, 1.2))
    a = fly((0.05, 0.0, 1.0))
    b = fly((0.05, 0.0, 1.0))
    assert np.array_equal(a.x, b.x)


@needs_firmware
@pytest.mark.parametrize("cls", list(F.NAMED.values()) + [F.FirmwareController],
                         ids=lambda c: c.__name__)
def test_controller_interface(build, cls):
    """test_controller_interface.py's walk, for the four (it leaves them out: no tree there)."""
    from blfquad.sim.engine import ensure_role

    ctrl = cls(command="rotor_speeds") if cls is F.FirmwareController else cls()
    assert ctrl.name.startswith("cf-") and ctrl.plant_kind == "quadrotor"
    cp = ctrl.params()
    assert cp.ndim == 1 and cp.dtype == np.float64 and cp.flags.c_contiguous
    lo, hi = ctrl.error_bounds()
    assert lo.shape == hi.shape == (ctrl.n_error,) == (len(ctrl.error_names),)
    ensure_role(ctrl.step_fn, "ctrl")
    y, r = hover_y(p=(0.01, -0.02, 1.0)), ref()
    ctrl.reset()
    cmd = ctrl.update(0.0, y, r)
    assert cmd.level == ctrl.command_level and cmd.values.shape == (ctrl.n_command,)
    assert np.all(np.isfinite(cmd.values)) and np.all(np.isfinite(cmd.error))
    ctrl.reset()
    again = ctrl.update(0.0, y, r)  # the same input after reset gives the same command
    np.testing.assert_array_equal(again.values, cmd.values)
    with pytest.raises(ValueError, match="measurement"):
        ctrl.update(0.001, np.full(13, np.nan), r)


@needs_firmware
def test_interleaved_flights_of_a_global_state_controller_are_refused(build):
    from blfquad.sim.simulate import simulate_many

    plant = QuadrotorPlant(VEHICLE)
    specs = [dict(plant=plant, controller=F.FirmwareController(k), reference=HoverReference(),
                  x0=plant.hover_state((0, 0, 1)), duration=0.3, physics_rate=1000,
                  control_rate=1000) for k in ("pid", "pid")]
    alone = simulate_many(specs, workers=1)  # one after another: both fly, the same flight
    assert np.array_equal(alone[0].x, alone[1].x)
    s0 = F.FirmwareController("pid").python_session()
    s1 = F.FirmwareController("pid").python_session()
    y, r = hover_y(), ref()
    s0(0.0, y, r, np.zeros(4), np.zeros(6))
    s1(0.0, y, r, np.zeros(4), np.zeros(6))
    with pytest.raises(RuntimeError, match="C globals.*workers=1"):
        s0(0.001, y, r, np.zeros(4), np.zeros(6))


@needs_firmware
def test_a_controller_pickles_with_its_tree_not_its_bindings(build):
    import pickle

    ctrl = F.FirmwareController("lee", firmware=build)
    ctrl.update(0.0, hover_y(), ref())
    back = pickle.loads(pickle.dumps(ctrl))
    assert back._firmware == build.tree and back.last_session is None
    assert back.build.folder == build.folder  # built again from the cache: the same bindings
    assert np.array_equal(back.update(0.0, hover_y(), ref()).values,
                          F.FirmwareController("lee").update(0.0, hover_y(), ref()).values)


CF_MISSION = """
name = "cf-hop"
description = "Crazyflie: hover, then a 0.3 m minimum-snap step"
duration = 4.0
vehicle = "cf2x_L250"
controllers = ["cf-mellinger", "cf-lee"]

[rates]
physics = 1000
control = 1000   # the firmware's main loop
record = 100

[nominal]
mass = 0.0319
inertia = [16.8e-6, 16.8e-6, 29.8e-6]

[bounds]
position = [0.1, 0.1, 0.1]
attitude = [0.5, 0.5, 0.5]

[start]
position = [0.0, 0.0, 1.0]
yaw = 0.0

[[waypoints]]
t = 0.0
position = [0.0, 0.0, 1.0]
stop = true
[[waypoints]]
t = 1.0
position = [0.0, 0.0, 1.0]
stop = true
[[waypoints]]
t = 3.0
position = [0.3, 0.0, 1.0]
stop = true
"""


@needs_firmware
def test_a_mission_file_flies_them(build, registered, tmp_path):
    """A mission file naming cf-mellinger and cf-lee flies through studies, end to end: Lee's
    height offset (CF_MASS, no integrator: 0.140 m) leaves the mission's 0.1 m bound."""
    from blfquad.studies import load_mission
    from blfquad.studies.flights import fly_mission

    path = tmp_path / "cf_hop.toml"
    path.write_text(CF_MISSION)
    rows = {r["controller"]: r for r in fly_mission(load_mission(path), workers=1).summary_rows()}
    assert rows["cf-mellinger"]["outcome"] == "completed" and rows["cf-mellinger"]["flown_s"] == 4.0
    assert rows["cf-mellinger"]["max_ratio"] < 1.0
    assert rows["cf-lee"]["outcome"] == "bound violated" and rows["cf-lee"]["max_ratio"] > 1.0
