"""Compute per control step of the Crazyflie firmware's controllers, flown through blfquad.

Flies a 4 s minimum-snap step (hover 1.5 s at (0, 0, 1) m, then 0.25 m to (0.2, -0.1, 1.1) m)
on the Crazyflie with the firmware's Lee controller at its 1 kHz main loop, records every
control step's measurement and reference, and times each firmware controller on that sequence
with :func:`blfquad.controllers.base.step_times_us` (the adapter's whole step: filling the
firmware's structs, the firmware's controller, its power distribution, battery compensation and
cap, the rotor thrusts and the command), beside blfquad's compiled geometric law for scale.
Then splits one adapter step into its parts.

Usage: ``CRAZYFLIE_FIRMWARE=PATH python examples/crazyflie_firmware_step_times.py``
(needs ``pip install 'blfquad[crazyflie]'``; the first run builds the bindings, ~30 s).
"""

from __future__ import annotations

import time

import numpy as np

from blfquad import layout as L
from blfquad.adapters import crazyflie_firmware as F
from blfquad.controllers.base import step_times_us
from blfquad.controllers.geometric import GeometricController
from blfquad.models.quadrotor import QuadrotorPlant
from blfquad.references.polynomial import MinimumSnapTrajectory
from blfquad.sim.simulate import simulate

VEHICLE = "cf2x_L250"


def main() -> None:
    build = F.build_bindings()
    how = "cached" if build.build_seconds is None else f"built in {build.build_seconds:.1f} s"
    print(f"bindings: {build.folder} ({how})")
    plant = QuadrotorPlant(VEHICLE)
    traj = MinimumSnapTrajectory(waypoints=[[0, 0, 1], [0, 0, 1], [0.2, -0.1, 1.1]],
                                 times=[0, 1.5, 3.5], stops=[1])
    res = simulate(plant, F.FirmwareController("lee"), traj, plant.hover_state((0, 0, 1)), 4.0,
                   physics_rate=1000, control_rate=1000, record_rate="full")
    t = res.t[:-1]
    y = res.x[:-1, :L.QY_N]
    r = np.array([traj.evaluate(ti) for ti in t])
    print(f"{len(t)} control steps; µs per step (median, 95th percentile, max):")
    for kind in F.FIRMWARE_CONTROLLERS:
        us = step_times_us(F.FirmwareController(kind), t, y, r)
        print(f"  cf-{kind:12s} {np.median(us):7.1f} {np.percentile(us, 95):7.1f} {us.max():8.1f}")
    us = step_times_us(GeometricController(), t, y, r)
    print(f"  {'geometric':15s} {np.median(us):7.2f}  (blfquad's compiled law)")
    print("one adapter step in parts, µs (fill structs / firmware controller / motor path):")
    for kind in F.FIRMWARE_CONTROLLERS:
        s = F.FirmwareController(kind).python_session()
        parts = np.zeros(3)
        for k in range(len(t)):
            t0 = time.perf_counter_ns()
            s.fill(k, y[k], r[k])
            t1 = time.perf_counter_ns()
            s.run_controller(k)
            t2 = time.perf_counter_ns()
            s.rotor_thrusts(s.motors())  # the motor path, as the session's own step
            parts += (t1 - t0, t2 - t1, time.perf_counter_ns() - t2)
        print(f"  cf-{kind:12s}", " / ".join(f"{p:.1f}" for p in parts / len(t) / 1e3))


if __name__ == "__main__":
    main()
