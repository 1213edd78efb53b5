"""Which part of the comparison's conditions the robust BLF cannot fly: control rate × start errors.

Flies the comparison's pipe campaign (``thesis.baselines.comparison_campaign``: the packaged
randomisation plus the rotor fault) for the compiled laws only, runs 0..11 (the comparison's
seeds), at 100, 200, 250 and 500 Hz, with the campaign's start errors and with them fixed at 0,
and prints how many runs each law completes and completes inside every bound.  It isolates the
two causes the comparison's README paragraph names (about 2 minutes on one core).

    PYTHONPATH=src python examples/comparison_rate_probe.py [--controllers rsb,smc] [--runs 12]
"""

from __future__ import annotations

import argparse

import numpy as np

from blfquad.campaigns.flight import Flyer
from blfquad.campaigns.spec import run_seed
from blfquad.thesis.baselines import FAULTS, ComparisonSpec, comparison_campaign

START_OFF = {f"start.d{a}": {"dist": "fixed", "value": 0.0} for a in ("x", "y", "z", "yaw")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--controllers", default="rsb,smc")
    ap.add_argument("--runs", type=int, default=12)
    ap.add_argument("--mission", default="pipe")
    args = ap.parse_args()
    ctrls = tuple(c.strip() for c in args.controllers.split(",") if c.strip())
    for start_off in (False, True):
        for rate in (100, 200, 250, 500):
            spec = ComparisonSpec(missions=(args.mission,), controllers=ctrls, runs=args.runs,
                                  rate=rate, vary={**FAULTS, **(START_OFF if start_off else {})})
            c = comparison_campaign(args.mission, spec)
            flyer = Flyer(c)
            horizon = c.mission.spec.duration
            for ctrl in ctrls:
                rows = [flyer.fly(i, run_seed(c.spec.seed, i), ctrl)[0] for i in range(args.runs)]
                done = [r["flown_s"] >= horizon - 1.0 / rate for r in rows]
                kept = sum(d and not r["bound_violated"] for d, r in zip(done, rows))
                print(f"{args.mission} start errors {'off' if start_off else 'on '} {rate:4d} Hz "
                      f"{ctrl:10s} completed {sum(done)}/{args.runs}, kept bounds "
                      f"{kept}/{args.runs}, median flown "
                      f"{np.median([r['flown_s'] for r in rows]):.2f} s", flush=True)


if __name__ == "__main__":
    main()
