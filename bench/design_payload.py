"""Check the z loop's payload-step model against flights (issue #23, docs/design.md "Payload
steps").

For each payload scale ``s`` (both payloads' masses × s) the mission is flown with the designed
overrides (or ``--lambda2z``/``--lambda1z``), deterministically (no mocap noise: the model has
none), up to just past B2's drop, recorded at the control rate; the predicted peak ``|z|/k_z``
at B2's pick-up and drop and the smallest rotor speed after the drop are set beside the flown
ones.  Run: ``PYTHONPATH=src nice python bench/design_payload.py [--mission pipe] [--scales
0.5 1 1.5] [--lambda2z 18]``.
"""

from __future__ import annotations

import argparse
import copy
import time
import tomllib

import numpy as np

from blfquad import simulate
from blfquad.analysis.loop import mission_payload_transitions
from blfquad.controllers.design import payload_responses
from blfquad.studies import load_mission
from blfquad.studies.controllers import build_controller
from blfquad.studies.flights import flight_kwargs
from blfquad.studies.missions import scenario_path
from blfquad.studies.readings import designed


def fly(name: str, scale: float, lam1z, lam2z, controller: str = "rsb", extra=None):
    read = designed(name, extra or {})
    over = copy.deepcopy(read.overrides)
    g = over.setdefault("gains", {}).setdefault(controller, {})
    ctrl0 = build_controller(load_mission(name, over), controller).gains
    l1, l2 = list(ctrl0.lambda1_p), list(ctrl0.lambda2_p)
    if lam1z is not None:
        l1[2] = lam1z
    if lam2z is not None:
        l2[2] = lam2z
    g["lambda1_p"], g["lambda2_p"] = l1, l2
    with open(scenario_path(name), "rb") as f:
        pays = tomllib.load(f)["payloads"]
    for p in pays:
        p["mass"] = p["mass"] * scale
    last = max(p["drop_time"] for p in pays)
    over.update(payloads=pays, duration=last + 2.0)
    over.setdefault("rates", {})["record"] = int(load_mission(name).rates()["control_rate"])
    mission = load_mission(name, over)
    ctrl = build_controller(mission, controller)
    kw = flight_kwargs(mission, ctrl)
    res = simulate(**kw)
    return mission, ctrl, res


def window(res, t0, t1, k):
    i = (res.t >= t0) & (res.t <= t1)
    z = res.x[0, i, 2] - res.r[0, i, 2] if res.x.ndim == 3 else res.x[i, 2] - res.r[i, 2]
    w = res.x[0, i, 13:17] if res.x.ndim == 3 else res.x[i, 13:17]
    return float(np.max(np.abs(z)) / k), float(w.min()), float(w.max())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--mission", default="pipe")
    ap.add_argument("--scales", type=float, nargs="+", default=[0.5, 1.0, 1.5])
    ap.add_argument("--lambda1z", type=float, default=None)
    ap.add_argument("--lambda2z", type=float, default=None)
    a = ap.parse_args()
    print("| scale | Λ1z | Λ2z | step | t s | model peak | flown peak | model w_min | flown w_min"
          " | model w_max | flown w_max | outcome |")
    print("|---:|---:|---:|:--|---:|---:|---:|---:|---:|---:|---:|:--|")
    for s in a.scales:
        t = time.time()
        mission, ctrl, res = fly(a.mission, s, a.lambda1z, a.lambda2z)
        g = ctrl.gains
        k = g.position_bound[2]
        fc = int(mission.rates()["control_rate"])
        for tr, t_ev in mission_payload_transitions(mission, times=True):
            r = payload_responses(mission.vehicle, g, "rsb", tr, fc)[0]
            if t_ev > res.t[-1]:
                continue
            fp, fw0, fw1 = window(res, t_ev, t_ev + 2.0, k)
            kind = res.outcome.kind
            print(f"| {s:g} | {g.lambda1_p[2]:g} | {g.lambda2_p[2]:g} | {tr.label} | {t_ev:g} | "
                  f"{r.peak:.3f} | {fp:.3f} | {r.w_min:.0f} | {fw0:.0f} | {r.w_max:.0f} | "
                  f"{fw1:.0f} | {kind.value if hasattr(kind, 'value') else kind} |")
        print(f"<!-- {time.time() - t:.0f} s -->")


if __name__ == "__main__":
    main()
