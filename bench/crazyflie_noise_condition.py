"""Does the design rule's noise condition predict the crazyflie flights?  (issue #25)

For the crazyflie mission's designed rsb, at motion-capture position noise ``std_position`` =
0, 0.1, 0.25, 0.5 mm: the noise condition before flight (:func:`blfquad.studies.design.noise_rows`
on the mission with that ``[sensor]`` noise: least headroom, expected exceedances per flight)
against flights of the crazyflie campaign with every other factor held at its nominal value
(parcel mass ×1, no wind or gust, no start error) and the noise fixed at the level, RUNS runs
per level (the campaign's seeds: the noise realisations differ per run).

Usage: ``python bench/crazyflie_noise_condition.py [RUNS]`` (default 10)
"""

from __future__ import annotations

import math
import sys
import tempfile
from collections import Counter
from dataclasses import replace

import numpy as np

from blfquad.campaigns.runner import run_campaign
from blfquad.campaigns.spec import load_campaign
from blfquad.config import merge
from blfquad.controllers.design import GRAVITY, StateNoise, loop_model, noise_response
from blfquad.controllers.robust import RobustLaw
from blfquad.models.rotors import allocation_matrix
from blfquad.studies.controllers import build_controller
from blfquad.studies.design import MODE_NAMES, noise_rows
from blfquad.studies.missions import load_mission

LEVELS = (0.0, 1e-4, 2.5e-4, 5e-4)  # m
NOMINAL = {"payload.mass_scale": 1.0, "wind.speed": 0.0, "gust.speed": 0.0, "start.dx": 0.0,
           "start.dy": 0.0, "start.dz": 0.0, "start.dyaw": 0.0}


def fixed(values: dict) -> dict:
    return {k: {"dist": "fixed", "value": v} for k, v in values.items()}


def predicted(overrides: dict, std: float) -> tuple[float, float, str]:
    """(expected exceedances per flight, least headroom σ, where) of the designed rsb (the
    campaign's designed ``overrides``) on the mission with ``std`` (m) of position noise."""
    m = load_mission("crazyflie", merge(overrides, {"sensor": {"std_position": std}}))
    law = build_controller(m, "rsb")
    assert isinstance(law, RobustLaw)
    masses = sorted({round(c.total_mass(), 9) for _, _, c in m.payload_phases()})
    rows = noise_rows(m, law.gains, MODE_NAMES[int(law.mode)], masses)
    if not rows:
        return 0.0, math.inf, "no noise"
    w = min(rows, key=lambda r: -1.0 if math.isnan(r["headroom"]) else r["headroom"])
    return (sum(r["exceedances"] for r in rows), w["headroom"],
            f"{w['error']} of {w['loop']} at {w['mass']:g} kg, σ = {w['sigma']:.3g}")


def moment_headroom(overrides: dict, std: float) -> float:
    """Not the noise condition: the allocator's pitch-moment authority at hover (every rotor in
    ``[w_min², w_max²]`` at ``T = m g``) over the model's RMS of the commanded pitch moment
    (the x loop's actuator command, :func:`noise_response` with ``K`` as an extra error row),
    the least over the masses — how many σ of noise-driven moment the rotors can deliver."""
    m = load_mission("crazyflie", merge(overrides, {"sensor": {"std_position": std}}))
    law = build_controller(m, "rsb")
    assert isinstance(law, RobustLaw)
    v = m.vehicle
    Ainv = np.linalg.inv(allocation_matrix(v))
    lo, hi = v.min_rot_velocity ** 2, v.max_rot_velocity ** 2
    nz = StateNoise.of(m.sensor(), 1000)
    worst = math.inf
    for mass in sorted({round(c.total_mass(), 9) for _, _, c in m.payload_phases()}):
        base, d = Ainv @ np.array([mass * GRAVITY, 0, 0, 0]), Ainv @ np.array([0, 0, 1.0, 0])
        auth = min(min((hi - b) / (s * x) if s * x > 0 else (lo - b) / (s * x)
                       for b, x in zip(base, d) if x != 0) for s in (1.0, -1.0))
        lm = loop_model(v, law.gains, MODE_NAMES[int(law.mode)], mass, "x", 1000)
        lm = replace(lm, E=np.vstack([lm.E, lm.K]), errors=(*lm.errors, "M_c"))
        sig = noise_response(lm, 1000, nz).rms[-1]
        worst = min(worst, auth / sig if sig > 0 else math.inf)
    return worst


def main() -> None:
    runs = int(sys.argv[1]) if len(sys.argv) > 1 else 10
    col = [s for s in LEVELS for _ in range(runs)]
    # one campaign (one design): the noise a designed column, every other factor fixed
    camp = load_campaign("crazyflie", changes={
        "runs": len(col), "controllers": ["rsb"], "name": "noise-condition",
        "vary": fixed(NOMINAL), "design": {"sensor.std_position": col}})
    print(f"designed rsb on crazyflie; {runs} flights per level, only the noise varied; 'sat %': "
          f"median share of control steps with a rotor at its limit")
    with tempfile.TemporaryDirectory() as out:
        t = run_campaign(camp, out, progress=False).table.to_pandas()
    t["std"] = t["input.sensor.std_position"]
    print(f"{'std_position':>12} {'E[exits]/flight':>16} {'headroom σ':>11} {'M auth/σ':>9} "
          f"{'kept':>6} {'sat %':>6}  first left (median t)")
    for s in LEVELS:
        e, h, where = predicted(camp.spec.overrides, s)
        g = t[np.isclose(t["std"], s)]
        kept = int((g["outcome"] == "completed").sum())
        first = dict(Counter(m.split(" left")[0] for m in g["message"] if " left" in m))
        when = g.loc[g["outcome"] != "completed", "outcome_time_s"].dropna()
        tmed = float(np.median(when)) if len(when) else math.nan
        sat = 100 * float(np.median(g["saturation_fraction"]))
        mh = moment_headroom(camp.spec.overrides, s) if s > 0 else math.inf
        print(f"{s * 1e3:>9.2f} mm {e:>16.3g} {h:>11.3g} {mh:>9.3g} {kept:>2d}/{len(g):<3d} "
              f"{sat:>6.1f}  {first} ({tmed:.2f} s)   [{where}]", flush=True)


if __name__ == "__main__":
    main()
