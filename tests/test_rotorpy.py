"""RotorPy interoperability: our controllers on RotorPy's vehicles, our plant against RotorPy's.

RotorPy is the independent peer here: every comparison runs RotorPy's own ``Multirotor``,
``SE3Control``, trajectories and ``simulate``; nothing of RotorPy is re-implemented.

Tolerances come from the two integrators' own error estimates, computed in the test:

* ours (fixed-step RK4 at ``h``): the Richardson estimate ``(16/15)·|x_h − x_{h/2}|`` of the
  global error of the run at ``h`` (fourth order: halving ``h`` divides the error by 16);
* RotorPy's (``solve_ivp`` DOP853 at ``rtol = atol = 1e-10`` over each control step): the
  difference to the same run at ``1e-12``.

Two plants with the same equations may then differ by at most the sum of the two errors; the
tests allow twice that sum (the estimates are asymptotic, not bounds) plus 1e-11 for rounding.
Measured, the differences come out at 0.99–1.0 of our RK4 estimate, i.e. the plants agree to
the integration error, and a model difference above ~1e-7 (m, m/s, rad, rad/s) would fail.
"""

import copy

import numpy as np
import pytest

rotorpy = pytest.importorskip(
    "rotorpy",
    reason="RotorPy is the optional extra: pip install 'blfquad[rotorpy]' (rotorpy>=3,<4)",
)

from rotorpy.controllers.quadrotor_control import SE3Control  # noqa: E402
from rotorpy.estimators.nullestimator import NullEstimator  # noqa: E402
from rotorpy.sensors.external_mocap import MotionCapture  # noqa: E402
from rotorpy.sensors.imu import Imu  # noqa: E402
from rotorpy.simulate import simulate as rp_simulate  # noqa: E402
from rotorpy.trajectories.circular_traj import ThreeDCircularTraj  # noqa: E402
from rotorpy.vehicles.multirotor import Multirotor  # noqa: E402
from rotorpy.wind.default_winds import ConstantWind, NoWind, SinusoidWind  # noqa: E402
from rotorpy.world import World  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from blfquad import (  # noqa: E402
    CircleReference,
    GeometricController,
    QuadrotorPlant,
    RSBController,
)
from blfquad import simulate as our_simulate  # noqa: E402
from blfquad.adapters.rotorpy import (  # noqa: E402
    ABSTRACTIONS,
    BlfquadMultirotor,
    RotorPyController,
    convert_params,
    hummingbird_params,
    measurement_from_state,
    reference_from_flat,
    state_from_flat,
    state_to_x,
    x_to_state,
)
from blfquad.models.rotors import allocation_matrix  # noqa: E402
from blfquad.rotations import quat_to_rot_np  # noqa: E402

PARAMS = hummingbird_params()
CONV = convert_params(PARAMS)
W_HOVER = CONV.config.hover_rotor_speed()
TIGHT = {"method": "DOP853", "rtol": 1e-10, "atol": 1e-10}
TIGHTER = {"method": "DOP853", "rtol": 1e-12, "atol": 1e-12}
DT = 0.01  # s, RotorPy's usual step: commands held for 10 ms
ROUNDING = 1e-11
# A quiet motion-capture model: the controllers read the true state anyway (use_mocap=False);
# zero noise keeps RotorPy's recorded mocap channel deterministic too.
MOCAP = {k: np.zeros(3) for k in ("pos_noise_density", "vel_noise_density", "att_noise_density",
                                  "rate_noise_density")}
MOCAP.update(vel_artifact_max=0.0, vel_artifact_prob=0.0, rate_artifact_max=0.0,
             rate_artifact_prob=0.0)


# ---------------------------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------------------------
def _motor_command(t):
    """Open-loop motor speeds (RotorPy order r1 FL, r2 FR, r3 BR, r4 BL), rad/s.

    Roll and pitch moments ∝ cos (so attitude oscillates between level and ~15°), a yaw
    moment, a collective offset: over 3 s the vehicle reaches 4.6 m/s, yaws 70° and stays
    within 0.3 m of its height — enough airspeed to exercise drag, slow enough to stay sane.
    """
    roll = 0.01 * np.cos(2 * np.pi * 1.0 * t)
    pitch = 0.008 * np.cos(2 * np.pi * 0.8 * t)
    yaw = 0.02 * np.sin(2 * np.pi * 0.3 * t)
    coll = 0.003 + 0.01 * np.sin(2 * np.pi * 0.8 * t)
    mix = np.array([roll - pitch + yaw, -roll - pitch - yaw, -roll + pitch + yaw,
                    roll + pitch - yaw])
    return W_HOVER * (1.0 + coll + mix)


OPEN_LOOP_X0 = {"x": np.array([0.0, 0.0, 1.0]), "v": np.zeros(3),
                "q": np.array([0.0, 0.0, 0.0, 1.0]), "w": np.zeros(3), "wind": np.zeros(3),
                "rotor_speeds": np.full(4, W_HOVER)}


def _rp_vehicle(params, aero, integrator=None, x0=OPEN_LOOP_X0, **kw):
    return Multirotor(params, x0, aero=aero, integrator_kwargs=integrator, **kw)


def _our_vehicle(aero, physics_rate=1000, x0=OPEN_LOOP_X0):
    return BlfquadMultirotor(PARAMS, x0, aero=aero, physics_rate=physics_rate)


def _open_loop(vehicle, duration=3.0, wind=(0.0, 0.0, 0.0)):
    """Step a RotorPy-interface vehicle through the motor-speed sequence: arrays x, v, q, w."""
    s = copy.deepcopy(OPEN_LOOP_X0)
    s["wind"] = np.array(wind, float)
    out = [s]
    for k in range(int(round(duration / DT))):
        s = vehicle.step(s, {"cmd_motor_speeds": _motor_command(k * DT)}, DT)
        s["wind"] = np.array(wind, float)
        out.append(s)
    return {key: np.array([st[key] for st in out]) for key in ("x", "v", "q", "w")}


def _differences(a, b):
    """Max over the horizon of the norm of the difference per quantity (m, m/s, rad, rad/s)."""
    att = (Rotation.from_quat(a["q"]).inv() * Rotation.from_quat(b["q"])).magnitude()
    return {"position": np.linalg.norm(a["x"] - b["x"], axis=1).max(),
            "velocity": np.linalg.norm(a["v"] - b["v"], axis=1).max(),
            "attitude": att.max(),
            "body_rates": np.linalg.norm(a["w"] - b["w"], axis=1).max()}


def _tolerance(ours_h, ours_h2, rp, rp_tighter):
    est_ours = {k: v * 16.0 / 15.0 for k, v in _differences(ours_h, ours_h2).items()}
    est_rp = _differences(rp, rp_tighter)
    return {k: 2.0 * (est_ours[k] + est_rp[k]) + ROUNDING for k in est_ours}, est_ours


def _kd_only(params):
    """RotorPy parameters whose only aerodynamic term is the in-plane rotor drag k_d."""
    q = dict(params)
    q.update(c_Dx=0.0, c_Dy=0.0, c_Dz=0.0, k_z=0.0, k_h=0.0, k_flap=0.0)
    return q


def _rp_fly(vehicle, controller, trajectory, x0, duration, wind=None):
    world = World.empty((-10, 10, -10, 10, -10, 10))
    out = rp_simulate(world, x0, vehicle, controller, trajectory, wind or NoWind(),
                      Imu(sampling_rate=int(1 / DT)), MotionCapture(int(1 / DT), MOCAP),
                      NullEstimator(), duration, DT, 0.25, False, terminate=False)
    time, state, control, flat, exit_status = out[0], out[1], out[2], out[3], out[8]
    return dict(t=time, state=state, control=control, flat=flat, exit=exit_status)


CIRCLE = ThreeDCircularTraj(center=np.array([0.0, 0.0, 1.0]), radius=np.array([1.0, 1.0, 0.0]),
                            freq=np.array([0.2, 0.2, 0.0]))


# ---------------------------------------------------------------------------------------------
# parameters and conventions
# ---------------------------------------------------------------------------------------------
def test_hummingbird_converts_to_our_x_layout_with_rotorpys_allocation():
    cfg, order = CONV.config, CONV.order
    assert cfg.layout == "x"
    # our rotor j sits where RotorPy's rotor order[j] sits
    pos_rp = np.array([PARAMS["rotor_pos"][k] for k in CONV.rotor_keys])
    np.testing.assert_allclose(cfg.rotor_positions(), pos_rp[order], atol=1e-9)
    assert cfg.moment_constant == pytest.approx(PARAMS["k_m"] / PARAMS["k_eta"], rel=1e-15)
    assert cfg.time_constant_up == cfg.time_constant_down == PARAMS["tau_m"]
    # RotorPy's own allocation (rows T, Mx, My, Mz per unit rotor force) equals ours / k_f,
    # column by column after reordering: same geometry, spin senses and yaw constant.
    f_to_TM = Multirotor(PARAMS).f_to_TM
    np.testing.assert_allclose(allocation_matrix(cfg) / cfg.motor_constant, f_to_TM[:, order],
                               rtol=1e-9, atol=1e-12)
    assert set(CONV.unmodelled) == {"c_Dx", "c_Dy", "c_Dz", "k_z", "k_h"}
    assert convert_params(PARAMS, aero=False).config.rotor_drag_coefficient == 0.0


@pytest.mark.parametrize("change, message", [
    (dict(Ixy=1e-5), "diagonal inertia"),
    (dict(num_rotors=6), "quadrotors"),
    (dict(rotor_pos={"r1": np.array([0.1, 0.0, 0.0]), "r2": np.array([0.0, 0.2, 0.0]),
                     "r3": np.array([-0.1, 0.0, 0.0]), "r4": np.array([0.0, -0.2, 0.0])}),
     "explicit rotor positions"),
    (dict(rotor_directions=np.array([1, 1, 1, -1])), "two \\+1 and two -1"),
])
def test_conversion_refuses_what_our_config_cannot_express(change, message):
    with pytest.raises(ValueError, match=message):
        convert_params({**PARAMS, **change})


def test_state_conversion_round_trip_and_quaternion_convention():
    rng = np.random.default_rng(7)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    state = {"x": rng.normal(size=3), "v": rng.normal(size=3), "q": q, "w": rng.normal(size=3),
             "wind": np.zeros(3), "rotor_speeds": rng.uniform(300, 600, 4)}
    x = state_to_x(state, CONV)
    back = x_to_state(x, CONV)
    for k in state:
        np.testing.assert_array_equal(back[k], state[k])
    # scalar-last RotorPy quaternion and our scalar-first one are the same rotation
    np.testing.assert_allclose(quat_to_rot_np(measurement_from_state(state)[6:10]),
                               Rotation.from_quat(q).as_matrix(), atol=1e-15)
    r = reference_from_flat(CIRCLE.update(0.7))
    np.testing.assert_array_equal(r[:3], CIRCLE.update(0.7)["x"])
    np.testing.assert_array_equal(r[12:15], CIRCLE.update(0.7)["x_ddddot"])


def test_state_from_flat_starts_on_the_trajectory():
    s = state_from_flat(CIRCLE.update(0.0), PARAMS)
    f = CIRCLE.update(0.0)
    np.testing.assert_array_equal(s["x"], f["x"])
    # body z along the required specific force
    t = f["x_ddot"] + [0, 0, 9.81]
    np.testing.assert_allclose(Rotation.from_quat(s["q"]).as_matrix()[:, 2], t / np.linalg.norm(t),
                               atol=1e-15)
    # thrust of the rotor speeds carries m ‖ẍ + g e3‖
    assert PARAMS["k_eta"] * np.sum(s["rotor_speeds"] ** 2) == pytest.approx(
        PARAMS["mass"] * np.linalg.norm(t), rel=1e-12)
    # the circle's thrust direction turns at ω = 2π·0.2 rad/s about z: roll rate ω·sin(tilt)
    tilt = np.arctan2(np.linalg.norm(t[:2]), t[2])
    np.testing.assert_allclose(s["w"], [2 * np.pi * 0.2 * np.sin(tilt), 0.0, 0.0], atol=1e-12)


# ---------------------------------------------------------------------------------------------
# open loop: the same motor-speed sequence on both plants
# ---------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def open_loop_no_aero():
    return dict(
        rp=_open_loop(_rp_vehicle(PARAMS, False, TIGHT)),
        rp2=_open_loop(_rp_vehicle(PARAMS, False, TIGHTER)),
        ours=_open_loop(_our_vehicle(False, 1000)),
        ours2=_open_loop(_our_vehicle(False, 2000)),
    )


def test_open_loop_plants_agree_without_aerodynamics(open_loop_no_aero):
    r = open_loop_no_aero
    # the sequence really flies: several m/s, ~15° of tilt, tens of degrees of yaw
    assert np.linalg.norm(r["rp"]["v"], axis=1).max() > 3.0
    tol, est = _tolerance(r["ours"], r["ours2"], r["rp"], r["rp2"])
    diff = _differences(r["ours"], r["rp"])
    for k in diff:
        assert diff[k] <= tol[k], f"{k}: plants differ by {diff[k]:.3g} > tolerance {tol[k]:.3g}"
    # and the difference is the integration error, not below it by luck of a loose tolerance:
    assert diff["position"] > 0.5 * est["position"]


@pytest.fixture(scope="module")
def open_loop_rotor_drag():
    wind = (2.0, 1.0, 0.0)  # m/s: drag acts on the airspeed, so wind must enter both alike
    kd = _kd_only(PARAMS)
    return dict(
        rp=_open_loop(_rp_vehicle(kd, True, TIGHT), wind=wind),
        rp2=_open_loop(_rp_vehicle(kd, True, TIGHTER), wind=wind),
        full=_open_loop(_rp_vehicle(PARAMS, True, TIGHT), wind=wind),
        ours=_open_loop(_our_vehicle(True, 1000), wind=wind),
        ours2=_open_loop(_our_vehicle(True, 2000), wind=wind),
    )


@pytest.mark.slow  # seconds each; CI runs it (-m slow)
def test_open_loop_rotor_drag_is_rotorpys_in_plane_rotor_drag(open_loop_rotor_drag):
    """Our RotorS H-force ``−|ω| c_d v⊥`` equals RotorPy's ``k_d`` term, wind included."""
    r = open_loop_rotor_drag
    tol, _ = _tolerance(r["ours"], r["ours2"], r["rp"], r["rp2"])
    diff = _differences(r["ours"], r["rp"])
    for k in diff:
        assert diff[k] <= tol[k], f"{k}: plants differ by {diff[k]:.3g} > tolerance {tol[k]:.3g}"
    # With all of the Hummingbird's aerodynamics on, RotorPy's terms that our plant lacks
    # (induced inflow k_z above all, then translational lift, parasitic drag) separate the
    # open-loop flights by metres in 3 s (docs/rotorpy.md): the comparison above can tell.
    full = _differences(r["ours"], r["full"])
    assert full["position"] > 1e6 * tol["position"]


# ---------------------------------------------------------------------------------------------
# closed loop: RotorPy's SE3Control on both plants, through RotorPy's simulate
# ---------------------------------------------------------------------------------------------
@pytest.mark.slow  # seconds each; CI runs it (-m slow)
def test_se3control_tracks_alike_on_both_plants():
    x0 = state_from_flat(CIRCLE.update(0.0), PARAMS)
    T = 5.0

    def err(vehicle):
        run = _rp_fly(vehicle, SE3Control(PARAMS), CIRCLE, x0, T)
        assert run["exit"].name == "TIMEOUT"  # flew the whole horizon
        e = run["state"]["x"] - run["flat"]["x"]
        return {"x": e, "v": run["state"]["v"] - run["flat"]["x_dot"], "q": run["state"]["q"],
                "w": run["state"]["w"]}

    rp = err(_rp_vehicle(PARAMS, False, TIGHT, x0=x0))
    rp2 = err(_rp_vehicle(PARAMS, False, TIGHTER, x0=x0))
    ours = err(_our_vehicle(False, 1000, x0=x0))
    ours2 = err(_our_vehicle(False, 2000, x0=x0))
    tol, _ = _tolerance(ours, ours2, rp, rp2)
    diff = _differences(ours, rp)
    for k in diff:
        assert diff[k] <= tol[k], f"{k}: tracking differs by {diff[k]:.3g} > tolerance {tol[k]:.3g}"
    rms = {k: np.sqrt(np.mean(np.sum(v["x"] ** 2, axis=1)))
           for k, v in (("rp", rp), ("ours", ours))}
    assert rms["rp"] > 0.01  # a real tracking error (~2.3 cm), not a trivial zero
    assert abs(rms["ours"] - rms["rp"]) <= tol["position"]


# ---------------------------------------------------------------------------------------------
# the controller adapter
# ---------------------------------------------------------------------------------------------
WIND = SinusoidWind(np.array([1.0, 1.0, 0.3]), np.array([0.5, 0.3, 0.7]))
NOMINAL = dict(mass=0.55, inertia=(4e-3, 4e-3, 7.5e-3),  # 10 % heavy, ~10 % off in inertia
               eps_p=0.5)  # the printed 0.1 is too stiff an outer loop (docs/chapter3_findings.md)


@pytest.fixture(scope="module")
def rsb_on_rotorpy():
    x0 = state_from_flat(CIRCLE.update(0.0), PARAMS)
    out = {}
    for level in ABSTRACTIONS:
        ctrl = RotorPyController(RSBController(**NOMINAL), PARAMS)
        vehicle = Multirotor(PARAMS, x0, control_abstraction=level, aero=True)
        out[level] = (ctrl, _rp_fly(vehicle, ctrl, CIRCLE, x0, 5.0, wind=WIND))
    return out


def test_rsb_flies_rotorpys_multirotor_inside_its_bounds(rsb_on_rotorpy):
    ctrl, run = rsb_on_rotorpy["cmd_motor_speeds"]
    e = run["control"]["tracking_error"]
    assert e.shape == (run["t"].size, 6)
    np.testing.assert_allclose(e[:, :3], run["state"]["x"] - run["flat"]["x"], atol=1e-12)
    assert ctrl.first_violation is None
    assert np.all(np.abs(e) < ctrl.error_upper)
    # full RotorPy aerodynamics, sinusoidal wind, a wrong nominal model: still ~cm tracking
    assert np.abs(e[:, :3]).max() < 0.05


def test_both_abstraction_levels_fly_the_same(rsb_on_rotorpy):
    """Motor speeds (our allocation, our rotor order mapped to RotorPy's) and thrust + moments
    (RotorPy's allocation) give the same flight: the rotor order and spin senses are right."""
    a = rsb_on_rotorpy["cmd_motor_speeds"][1]["state"]
    b = rsb_on_rotorpy["cmd_ctbm"][1]["state"]
    for k in ("x", "v", "q", "w", "rotor_speeds"):
        np.testing.assert_allclose(a[k], b[k], atol=1e-9 * max(1.0, np.abs(a[k]).max()))


def test_control_dict_is_rotorpys_and_consistent():
    ctrl = RotorPyController(RSBController(**NOMINAL), PARAMS)
    x0 = state_from_flat(CIRCLE.update(0.0), PARAMS)
    out = ctrl.update(0.0, x0, CIRCLE.update(0.0))
    assert {"cmd_motor_speeds", "cmd_motor_thrusts", "cmd_thrust", "cmd_moment", "cmd_q",
            "cmd_w", "tracking_error"} <= set(out)
    # RotorPy's allocation of the motor thrusts gives back the commanded wrench (unclipped here)
    TM = Multirotor(PARAMS).f_to_TM @ out["cmd_motor_thrusts"]
    np.testing.assert_allclose(TM, np.r_[out["cmd_thrust"], out["cmd_moment"]], rtol=1e-9,
                               atol=1e-12)
    np.testing.assert_allclose(out["cmd_motor_thrusts"],
                               PARAMS["k_eta"] * out["cmd_motor_speeds"] ** 2)


def test_violation_is_recorded_and_terminates_rotorpys_run():
    # a 1 mm z bound cannot hold through the wind: the run must stop where the BLF is undefined
    # (its barrier gain is so stiff that the attitude may leave its bound first)
    ctrl = RotorPyController(RSBController(position_bound=(0.3, 0.3, 0.001), **NOMINAL), PARAMS)
    x0 = state_from_flat(CIRCLE.update(0.0), PARAMS)
    world = World.empty((-10, 10, -10, 10, -10, 10))
    out = rp_simulate(world, x0, Multirotor(PARAMS, x0), ctrl, CIRCLE, WIND, Imu(sampling_rate=100),
                      MotionCapture(100, MOCAP), NullEstimator(), 5.0, DT, 0.25, False,
                      terminate=ctrl.terminate)
    v = ctrl.first_violation
    bound = dict(zip(("x", "y", "z", "phi", "theta", "psi"), (0.3, 0.3, 0.001, 0.5, 0.5, 0.25)))
    assert v is not None and abs(v.error) >= bound[v.component]
    assert out[8] is v and f"{v.component} error" in out[8].value
    assert out[0][-1] == v.time < 5.0  # RotorPy checks terminate right after that control step
    ctrl.reset()
    assert ctrl.first_violation is None


def test_adapters_reproduce_our_engine():
    """Our geometric controller flown through both adapters inside RotorPy's simulate equals
    the same flight in our compiled engine (same RK4, same zero-order hold): the adapters add
    nothing but conversions."""
    cfg = CONV.config
    geo = GeometricController(cfg, position_gain=(3.25, 3.25, 7.5), velocity_gain=(2.0, 2.0, 4.5),
                              attitude_gain=544 * np.array(cfg.inertia),
                              rate_gain=46.64 * np.array(cfg.inertia))
    x0 = state_from_flat(CIRCLE.update(0.0), PARAMS)
    wind = (2.0, -1.0, 0.0)
    run = _rp_fly(BlfquadMultirotor(PARAMS, x0, aero=True), RotorPyController(geo, PARAMS), CIRCLE,
                  x0, 3.0, wind=ConstantWind(*wind))
    geo.reset()
    ref = CircleReference(center=(0, 0, 1), radius=1.0, angular_rate=2 * np.pi * 0.2)
    res = our_simulate(QuadrotorPlant(cfg.with_wind(wind)), geo, ref, state_to_x(x0, CONV), 3.0,
                       physics_rate=1000, control_rate=100, record_rate=100)
    n = res.t.size  # RotorPy's float time may add one step at the end
    np.testing.assert_allclose(run["t"][:n], res.t, atol=1e-12)
    np.testing.assert_allclose(run["state"]["x"][:n], res.x[:, 0:3], atol=1e-11)
    np.testing.assert_allclose(run["control"]["tracking_error"][:n], res.e, atol=1e-11)


# ---------------------------------------------------------------------------------------------
# `python tests/test_rotorpy.py` prints the measured numbers quoted in docs/rotorpy.md
# ---------------------------------------------------------------------------------------------
def _report() -> None:  # pragma: no cover - a measurement, not a test
    def row(label, d):
        print(f"  {label:52s} " + "  ".join(f"{k} {v:9.3g}" for k, v in d.items()))

    def with_terms(*names):
        return {**_kd_only(PARAMS), **{k: PARAMS[k] for k in names}}

    print("open loop, 3 s of the motor-speed sequence, max over the horizon of the difference"
          " (m, m/s, rad, rad/s)")
    for aero, w in ((False, (0.0, 0.0, 0.0)), (True, (2.0, 1.0, 0.0))):
        ours = _open_loop(_our_vehicle(aero, 1000), wind=w)
        ours2 = _open_loop(_our_vehicle(aero, 2000), wind=w)
        print(f" aero {'on, wind (2, 1, 0) m/s' if aero else 'off'}; ours vs ...")
        est = {k: v * 16 / 15 for k, v in _differences(ours, ours2).items()}
        row("(our RK4 1 kHz error estimate)", est)
        variants = [("RotorPy k_d only" if aero else "RotorPy", _kd_only(PARAMS))]
        if aero:
            variants += [("RotorPy k_d + parasitic drag c_D", with_terms("c_Dx", "c_Dy", "c_Dz")),
                         ("RotorPy k_d + induced inflow k_z", with_terms("k_z")),
                         ("RotorPy k_d + translational lift k_h", with_terms("k_h")),
                         ("RotorPy, full Hummingbird aero", PARAMS)]
        for label, prm in variants:
            rp = _open_loop(_rp_vehicle(prm, aero, TIGHT), wind=w)
            row(label + ", DOP853 1e-10", _differences(ours, rp))
        rp_default = _open_loop(_rp_vehicle(PARAMS, aero), wind=w)
        rp = _open_loop(_rp_vehicle(PARAMS, aero, TIGHT), wind=w)
        row("(RotorPy default RK45 vs its DOP853 1e-10)", _differences(rp_default, rp))

    print("closed loop, SE3Control, 5 s of the 0.2 Hz circle through RotorPy's simulate")
    x0 = state_from_flat(CIRCLE.update(0.0), PARAMS)
    for aero in (False, True):
        runs = {}
        vehicles = [("RotorPy DOP853 1e-10", _rp_vehicle(PARAMS, aero, TIGHT, x0=x0)),
                    ("RotorPy default RK45", _rp_vehicle(PARAMS, aero, x0=x0))]
        if aero:
            vehicles += [(f"RotorPy k_d{extra}", _rp_vehicle(prm, aero, TIGHT, x0=x0))
                         for extra, prm in (("", _kd_only(PARAMS)),
                                            (" + c_D", with_terms("c_Dx", "c_Dy", "c_Dz")),
                                            (" + k_z", with_terms("k_z")),
                                            (" + k_h", with_terms("k_h")))]
        vehicles.append(("ours RK4 1 kHz", _our_vehicle(aero, 1000, x0=x0)))
        for label, veh in vehicles:
            run = _rp_fly(veh, SE3Control(PARAMS), CIRCLE, x0, 5.0)
            runs[label] = run["state"]["x"] - run["flat"]["x"]
        print(f" aero {'on' if aero else 'off'}")
        for label, e in runs.items():
            n = np.linalg.norm(e, axis=1)
            d = np.linalg.norm(e - runs["ours RK4 1 kHz"], axis=1).max()
            print(f"  {label:22s} RMS |e_p| {np.sqrt(np.mean(n ** 2)) * 100:7.4f} cm, "
                  f"max {n.max() * 100:7.4f} cm, max |e_p - e_p,ours| {d:9.3g} m")


if __name__ == "__main__":
    _report()
