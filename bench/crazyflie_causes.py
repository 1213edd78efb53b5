"""Why the designed rsb leaves its bounds on most randomised crazyflie runs: one factor at a time.

The crazyflie campaign (``campaigns/data/crazyflie.toml``) draws five factors per run: parcel
mass, breeze and gust, start errors, motion-capture noise.  This flies the designed rsb on the
same 20 sampled runs (same seeds) with all five drawn, then with each factor alone held at its
nominal value (mass scale 1, no wind or gust, no start error, no noise), and with each alone
drawn; it prints the bound-keeping rate of each and the first bound left.  The factor whose
removal restores bound-keeping (and whose presence alone breaks it) is the cause; the others
are ruled out at these ranges.

Usage: ``python bench/crazyflie_causes.py [RUNS]`` (default 20; about a minute on 2 cores)
"""

from __future__ import annotations

import sys
import tempfile
from collections import Counter

import numpy as np

from blfquad.campaigns.runner import run_campaign
from blfquad.campaigns.spec import load_campaign

FACTORS = {
    "parcel mass": {"payload.mass_scale": 1.0},
    "breeze and gust": {"wind.speed": 0.0, "gust.speed": 0.0},
    "start errors": {"start.dx": 0.0, "start.dy": 0.0, "start.dz": 0.0, "start.dyaw": 0.0},
    "mocap noise": {"sensor.std_position": 0.0},
}


def fixed(values: dict) -> dict:
    return {k: {"dist": "fixed", "value": v} for k, v in values.items()}


def fly(label: str, vary: dict, runs: int, out: str) -> None:
    camp = load_campaign("crazyflie", changes={"runs": runs, "controllers": ["rsb"],
                                               "name": f"causes-{len(vary)}"}, vary=vary)
    rep = run_campaign(camp, f"{out}/{abs(hash(label))}", progress=False)
    t = rep.table.to_pandas()
    kept = int((t["outcome"] == "completed").sum())
    first = Counter(m.split(" left")[0] for m in t["message"] if " left" in m)
    when = t["outcome_time_s"].dropna()
    print(f"  {label:34s} kept {kept:2d}/{len(t)}   first left: {dict(first)}"
          + (f"   median time {np.median(when):.2f} s" if len(when) else ""))


def main() -> None:
    runs = int(sys.argv[1]) if len(sys.argv) > 1 else 20
    print(f"designed rsb on {runs} crazyflie campaign runs (seed of the campaign file)")
    with tempfile.TemporaryDirectory() as out:
        fly("all five drawn", {}, runs, out)
        for name, nominal in FACTORS.items():
            fly(f"all but {name}", fixed(nominal), runs, out)
        for name in FACTORS:
            others = {k: v for n, f in FACTORS.items() if n != name for k, v in f.items()}
            fly(f"only {name}", fixed(others), runs, out)


if __name__ == "__main__":
    main()
