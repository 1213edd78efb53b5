"""Fly blfquad's BLF controllers on RotorPy's own vehicle, trajectory and wind.

RotorPy's ``Multirotor`` (AscTec Hummingbird, all of RotorPy's aerodynamics on) follows RotorPy's
``ThreeDCircularTraj`` (1 m radius, 0.2 Hz, 1.26 m/s) in RotorPy's ``SinusoidWind``, run by
RotorPy's ``Environment`` at 100 Hz; the controllers are blfquad's RSB (thesis ch. 3) and the
full-state BLF (ch. 4) behind :class:`blfquad.adapters.rotorpy.RotorPyController`.  Their
nominal model is deliberately off (10 % heavy, ~10 % off in inertia) and knows nothing of
RotorPy's drag.  A BLF law is undefined outside its bounds, so each run stops at the first
violation (``terminate=adapter.terminate``), as our own engine does.

Prints, per controller: how the run ended, then for every error component the peak |error|,
its bound and their ratio (< 1: the bound held), and the RMS position error.

Usage: ``python examples/rotorpy_fly_blf.py [--duration 10] [--level cmd_ctbm] [--rate 500]``
(needs the extra: ``pip install 'blfquad[rotorpy]'``).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from rotorpy.environments import Environment
from rotorpy.trajectories.circular_traj import ThreeDCircularTraj
from rotorpy.vehicles.multirotor import Multirotor
from rotorpy.wind.default_winds import SinusoidWind

from blfquad.adapters.rotorpy import (
    ABSTRACTIONS,
    RotorPyController,
    hummingbird_params,
    state_from_flat,
)
from blfquad.controllers import robust

# What the flight software believes (m̄ kg, J̄ kg·m²); the Hummingbird is 0.5 kg,
# diag(3.65, 3.68, 7.03)e-3 kg·m².
NOMINAL = dict(mass=0.55, inertia=(4.0e-3, 4.0e-3, 7.5e-3))


def controllers():
    """(label, blfquad controller) pairs: RSB, and the full-state BLF when the package has it."""
    out = [("RSB (ch. 3)", robust.RSBController(**NOMINAL))]
    full_state = getattr(robust, "FullStateBLFController", None)
    if full_state is not None:
        out.append(("full-state BLF (ch. 4)", full_state(**NOMINAL)))
    else:
        print("(this blfquad has no FullStateBLFController yet: flying RSB only)")
    return out


def fly(label, controller, params, level, duration, rate):
    trajectory = ThreeDCircularTraj(center=np.array([0.0, 0.0, 1.0]),
                                    radius=np.array([1.0, 1.0, 0.0]),
                                    freq=np.array([0.2, 0.2, 0.0]))
    wind = SinusoidWind(amplitudes=np.array([1.0, 1.0, 0.3]), frequencies=np.array([0.5, 0.3, 0.7]))
    # start on the trajectory (position, velocity, attitude, body rates): a BLF's bounds must
    # hold from the first instant
    x0 = state_from_flat(trajectory.update(0.0), params)
    vehicle = Multirotor(params, initial_state=x0, control_abstraction=level, aero=True)
    adapter = RotorPyController(controller, params)
    env = Environment(vehicle, adapter, trajectory, wind_profile=wind, sim_rate=rate)
    t0 = time.perf_counter()
    result = env.run(t_final=duration, terminate=adapter.terminate)
    wall = time.perf_counter() - t0

    t = result["time"]
    e = result["control"]["tracking_error"]
    hi = adapter.error_upper
    print(f"\n{label} on RotorPy's Hummingbird, {level} at {rate} Hz: {t[-1]:.2f} s flown in "
          f"{wall:.2f} s wall")
    if adapter.first_violation is None:
        print(f"  outcome: flew {t[-1]:.2f} s inside every bound")
    else:
        print(f"  outcome: {adapter.first_violation.value}")
    print(f"  {'error':>10s} {'peak |e|':>10s} {'bound':>8s} {'peak/bound':>10s}")
    for i, name in enumerate(adapter.error_names):
        peak = np.abs(e[:, i]).max()
        print(f"  {name:>10s} {peak:10.4f} {hi[i]:8.3f} {peak / hi[i]:10.3f}")
    rms = np.sqrt(np.mean(np.sum(e[:, :3] ** 2, axis=1)))
    gust = np.abs(result["state"]["wind"]).max()
    print(f"  RMS position error {rms * 100:.2f} cm (wind up to {gust:.2f} m/s per axis)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="s (default 10)")
    ap.add_argument("--level", choices=ABSTRACTIONS, default="cmd_motor_speeds",
                    help="RotorPy control abstraction (default cmd_motor_speeds)")
    ap.add_argument("--rate", type=int, default=100,
                    help="RotorPy sim_rate = control rate, Hz (default 100)")
    args = ap.parse_args()
    params = hummingbird_params()
    for label, ctrl in controllers():
        fly(label, ctrl, params, args.level, args.duration, args.rate)


if __name__ == "__main__":
    main()
