"""Wall time of one 20 s closed-loop circle: RotorPy's simulator and ours, same vehicle and rates.

Both fly RotorPy's AscTec Hummingbird (``rotorpy.vehicles.hummingbird_params``; ours converted by
:func:`blfquad.adapters.rotorpy.convert_params`, each plant with its own aerodynamics on) around
the same horizontal circle (1 m radius, 0.2 Hz, at 1 m height), control at 100 Hz:

* RotorPy: its sequential ``simulate`` with its ``SE3Control`` on its ``Multirotor`` (default
  ``solve_ivp`` RK45 over each 10 ms step, its IMU / mocap / null estimator in the loop), exactly
  what ``Environment.run`` does;
* blfquad: our compiled engine with our geometric SE(3) controller (Lee et al. 2010, the same
  law as ``SE3Control``: gains ``k_x = m·kp_pos``, ``k_R = J·kp_att``, ...), fixed-step RK4 at
  1 kHz (our default) and at 100 Hz (RotorPy's step), recording at 100 Hz like RotorPy;
* for scale, RotorPy's ``simulate`` flying ``SE3Control`` on our plant
  (:class:`~blfquad.adapters.rotorpy.BlfquadMultirotor`): RotorPy's Python loop with our
  compiled physics.

Prints each wall time, real-time factor (simulated s per wall s), the ratios to RotorPy, and each
run's RMS tracking error as a check that all fly the same circle.  Our first call (loading the
Numba cache, or compiling on a fresh machine) is timed separately and excluded.

Usage: ``python bench/bench_rotorpy.py`` (needs ``pip install 'blfquad[rotorpy]'``).
"""

from __future__ import annotations

import time

import numpy as np
from rotorpy.controllers.quadrotor_control import SE3Control
from rotorpy.estimators.nullestimator import NullEstimator
from rotorpy.sensors.external_mocap import MotionCapture
from rotorpy.sensors.imu import Imu
from rotorpy.simulate import simulate as rp_simulate
from rotorpy.trajectories.circular_traj import ThreeDCircularTraj
from rotorpy.vehicles.multirotor import Multirotor
from rotorpy.wind.default_winds import NoWind
from rotorpy.world import World

from blfquad import CircleReference, QuadrotorPlant, simulate
from blfquad.adapters.rotorpy import (
    BlfquadMultirotor,
    convert_params,
    geometric_like_se3control,
    hummingbird_params,
    state_from_flat,
    state_to_x,
)

DURATION = 20.0  # s
RATE = 100  # Hz, control (and RotorPy's step)
FREQ = 0.2  # Hz, circle


def rotorpy_run(vehicle, params, x0, trajectory):
    mocap = {k: 0.0005 * np.ones(3) for k in ("pos_noise_density", "vel_noise_density",
                                             "att_noise_density", "rate_noise_density")}
    mocap.update(vel_artifact_max=5, vel_artifact_prob=0.001, rate_artifact_max=1,
                 rate_artifact_prob=0.0002)  # Environment's defaults
    world = World.empty((-3, 3, -3, 3, -3, 3))
    t0 = time.perf_counter()
    out = rp_simulate(world, x0, vehicle, SE3Control(params), trajectory, NoWind(),
                      Imu(sampling_rate=RATE), MotionCapture(RATE, mocap), NullEstimator(),
                      DURATION, 1.0 / RATE, 0.25, False, terminate=False)
    wall = time.perf_counter() - t0
    e = out[1]["x"] - out[3]["x"]
    return wall, float(np.sqrt(np.mean(np.sum(e ** 2, axis=1)))), out[8].name


def ours_run(plant, ctrl, ref, x0, physics_rate):
    t0 = time.perf_counter()
    res = simulate(plant, ctrl, ref, x0, DURATION, physics_rate=physics_rate, control_rate=RATE,
                   record_rate=RATE)
    wall = time.perf_counter() - t0
    assert res.outcome.ok, res.outcome
    return wall, float(np.sqrt(np.mean(np.sum(res.e[:, :3] ** 2, axis=1))))


def main() -> None:
    params = hummingbird_params()
    cfg = convert_params(params).config
    traj = ThreeDCircularTraj(center=np.array([0.0, 0.0, 1.0]), radius=np.array([1.0, 1.0, 0.0]),
                              freq=np.array([FREQ, FREQ, 0.0]))
    x0_rp = state_from_flat(traj.update(0.0), params)

    plant = QuadrotorPlant(cfg)
    geo = geometric_like_se3control(params, convert_params(params))
    ref = CircleReference(center=(0.0, 0.0, 1.0), radius=1.0, angular_rate=2 * np.pi * FREQ)
    x0 = state_to_x(x0_rp, convert_params(params))

    t0 = time.perf_counter()
    simulate(plant, geo, ref, x0, 0.1, physics_rate=1000, control_rate=RATE)
    first = time.perf_counter() - t0

    rp_wall, rp_rms, rp_exit = rotorpy_run(Multirotor(params, x0_rp, aero=True), params, x0_rp,
                                           traj)
    w1k, rms1k = ours_run(plant, geo, ref, x0, 1000)
    w100, rms100 = ours_run(plant, geo, ref, x0, 100)
    mix_wall, mix_rms, _ = rotorpy_run(BlfquadMultirotor(params, x0_rp, aero=True), params,
                                       x0_rp, traj)

    print(f"{DURATION:g} s circle (r = 1 m, {FREQ:g} Hz), RotorPy Hummingbird, control {RATE} Hz; "
          f"one run each\n")
    print(f"{'simulator':58s} {'wall s':>8s} {'x real time':>11s} {'RotorPy/this':>12s} "
          f"{'RMS err cm':>10s}")
    rows = [
        (f"RotorPy simulate + SE3Control + Multirotor (RK45), {rp_exit}", rp_wall, rp_rms),
        ("blfquad simulate + geometric, RK4 at 1000 Hz", w1k, rms1k),
        ("blfquad simulate + geometric, RK4 at 100 Hz", w100, rms100),
        ("RotorPy simulate + SE3Control + our plant (RK4 1000 Hz)", mix_wall, mix_rms),
    ]
    for name, wall, rms in rows:
        print(f"{name:58s} {wall:8.3f} {DURATION / wall:11.1f} {rp_wall / wall:12.1f} "
              f"{rms * 100:10.2f}")
    print(f"\nblfquad's first call (Numba cache load or compile, 0.1 s flight), excluded above: "
          f"{first:.2f} s")


if __name__ == "__main__":
    main()
