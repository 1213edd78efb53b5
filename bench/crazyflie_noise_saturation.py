"""Is it the rotors?  The designed rsb on crazyflie at 0.25 mm of mocap noise, with the vehicle's
rotor range and with a wider one (a diagnosis, not a vehicle: ``max_rot_velocity`` ×3,
``min_rot_velocity`` ×0.5), same seeds, no wind: if the wider range keeps the bounds the noise
loses the flights through rotor saturation (docs/design.md, "A waypoint mission's sensor noise").

Usage: ``python bench/crazyflie_noise_saturation.py [STD_M]`` (default 2.5e-4; ~1 min after the
design, which takes ~3 min)
"""

from __future__ import annotations

import sys
from dataclasses import replace

from blfquad.config import merge
from blfquad.models.quadrotor import QuadrotorPlant
from blfquad.sim.simulate import simulate_many
from blfquad.studies import load_mission
from blfquad.studies.controllers import build_controller
from blfquad.studies.flights import flight_kwargs
from blfquad.studies.readings import designed


def main() -> None:
    std = float(sys.argv[1]) if len(sys.argv) > 1 else 2.5e-4
    ov = designed("crazyflie", None, ["rsb"]).overrides
    runs, labels = [], []
    for seed in (1, 2, 3):
        m = load_mission("crazyflie", merge(ov, {"sensor": {"std_position": std}, "seed": seed,
                                                 "wind": {"mean": [0.0, 0.0, 0.0], "gusts": []}}))
        kw = flight_kwargs(m, build_controller(m, "rsb"))
        cfg = kw["plant"].config
        wide = replace(cfg, max_rot_velocity=3.0 * cfg.max_rot_velocity,
                       min_rot_velocity=0.5 * cfg.min_rot_velocity)
        runs += [kw, {**kw, "plant": QuadrotorPlant(wide)}]
        labels += [f"seed {seed}, rotors {cfg.min_rot_velocity:.0f}-{cfg.max_rot_velocity:.0f}",
                   f"seed {seed}, rotors {wide.min_rot_velocity:.0f}-{wide.max_rot_velocity:.0f}"]
    for label, r in zip(labels, simulate_many(runs, workers=2)):
        print(f"{label:36s} rad/s: {r.outcome.message}; saturated {100 * r.saturation.fraction:.1f}"
              f" % of control steps")


if __name__ == "__main__":
    main()
