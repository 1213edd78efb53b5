"""Fly the tray mission with fsblf under variants that change one thing at a time (issue #23).

Each variant is a dict of overrides merged over a base reading; every flight reports its outcome,
the first violation, its time, the largest |e|/bound per barriered error, the rotor saturation
time and the RMS of each barriered error over a window.  Used to find *where* and *why* the
designed fsblf leaves its bounds (docs/design.md, "Where the tray fails").

    PYTHONPATH=src nice python bench/design_tray_probe.py --variants "base;noise0;lat0" \
        [--duration 10]

Variants are named in ``VARIANTS``; ``--base`` is a JSON dict of overrides (default: the designed
reading computed by :func:`blfquad.studies.design.design_mission` on the ½ form).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from blfquad.config import merge
from blfquad.sim.simulate import simulate_many
from blfquad.studies import load_mission
from blfquad.studies.controllers import build_controller
from blfquad.studies.flights import flight_kwargs

HALF = {"gains": {"fsblf": {"attitude_error_half": True}}}

VARIANTS = {
    "base": {},
    "noise0": {"mocap": {"std_position": 0.0, "std_attitude": 0.0}},
    "lat0": {"mocap": {"latency_samples": 0}},
    "mocap": {"architecture": "mocap"},
    "nopayload": {"payload": {"mass": 1e-6}},
    "engage0": {"engage": {"time": 0.0}},
    "nowind": {"disturbance": {"wind": [0.0, 0.0, 0.0], "pushes": []}},
}


def designed_overrides(base: dict | None = None) -> dict:
    """The designed reading of the tray for fsblf (½ form), from this branch's rule."""
    from blfquad.studies.design import design_mission
    m = load_mission("tray", merge(HALF, base or {}))
    d = design_mission(m, controllers=["fsblf"])
    return merge(HALF, d.overrides())


def fly(overrides: dict, duration: float | None, record: int | None, seeds=(None,),
        controller: str = "fsblf"):
    runs, ctrls = [], []
    for s in seeds:
        ov = dict(overrides)
        if s is not None:
            ov = merge(ov, {"seed": int(s)})
        if duration is not None:
            ov = merge(ov, {"duration": float(duration)})
        if record is not None:
            ov = merge(ov, {"rates": {"record": int(record)}})
        m = load_mission("tray", ov)
        c = build_controller(m, controller)
        ctrls.append(c)
        runs.append(flight_kwargs(m, c))
    return simulate_many(runs, workers=2)


def describe(res, t_from: float = 3.0) -> dict:
    e = res.e
    up = res.error_upper
    ratio = np.max(np.abs(e) / up, axis=0)
    w = res.t >= t_from
    rms = np.sqrt(np.mean(e[w] ** 2, axis=0)) if np.any(w) else np.full(e.shape[1], np.nan)
    return dict(outcome=str(res.outcome), peak_ratio=np.round(ratio, 3).tolist(),
                rms_over_bound=np.round(rms / up, 4).tolist(),
                saturated_frac=round(float(res.saturation.fraction), 4))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--variants", default="base")
    ap.add_argument("--base", default=None, help="JSON overrides (default: the designed reading)")
    ap.add_argument("--duration", type=float, default=None)
    ap.add_argument("--record", type=int, default=None)
    ap.add_argument("--seeds", default="")
    ap.add_argument("--controller", default="fsblf")
    a = ap.parse_args()
    base = json.loads(a.base) if a.base else designed_overrides()
    print("base overrides:", json.dumps(base))
    seeds = [int(s) for s in a.seeds.split(",") if s] or [None]
    for name in a.variants.split(";"):
        ov = merge(base, json.loads(name) if name.startswith("{") else VARIANTS[name])
        t0 = time.process_time()
        for res in fly(ov, a.duration, a.record, seeds, a.controller):
            print(name, json.dumps(describe(res)), f"cpu {time.process_time() - t0:.1f} s")


if __name__ == "__main__":
    main()
