"""Clip vs attitude-priority allocation on the pipe mission's first 2 s
(docs/actuator_limits.md §5).

    PYTHONPATH=src python examples/allocation_start_offsets.py

Flies ``rsb`` (``eps_p = 0.5``, the thrust-limit campaign's nominal model) on the Pelican from
three offset starts, once per allocation: ``clip`` and ``attitude-priority`` (the library's two,
chosen with ``dataclasses.replace(vehicle, allocation=...)``) and, as a comparison only, ``fixed
collective`` — attitude priority whose yaw step may *not* move the collective (PX4's
``mixYaw`` without its 15 % overshoot), defined in this file.  Prints the outcome, the time flown
(to the end, or to when a bound was first left) and the fraction of control steps in which the
delivered wrench differed from the commanded (of the steps flown).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numba import njit

from blfquad import layout as L
from blfquad.models.quadrotor import QuadrotorPlant
from blfquad.models.rotors import RotorAllocator, record_saturation
from blfquad.sim.simulate import simulate
from blfquad.studies import build_controller, load_mission
from blfquad.studies.flights import flight_kwargs

OVERRIDES = {"duration": 2.0, "nominal": {"mass": 1.345, "inertia": [0.01364, 0.01361, 0.02308]},
             "gains": {"rsb": {"eps_p": 0.5}}}
#: start yaw (rad) and position offset from the mission's start (m, world)
STARTS = {"yaw 0.12 rad, 0.1 m lateral": (0.12, (0.0, 0.1, 0.0)),
          "yaw 0.20 rad, 0.1 m lateral": (0.20, (0.0, 0.1, 0.0)),
          "yaw 0, 0.1 m lateral + 0.05 m up": (0.0, (0.0, 0.1, 0.05))}


@njit(cache=True)
def allocate_fixed_collective(u, ap, w_cmd, sat):
    """Roll/pitch first (scaled as in attitude-priority), the collective nearest the command
    with them, then the largest yaw fraction that fits at *that* collective."""
    lo, hi = ap[L.QA_W_MIN] ** 2, ap[L.QA_W_MAX] ** 2
    w2, b, rp, yw = np.empty(4), np.empty(4), np.empty(4), np.empty(4)
    inside = True
    for i in range(4):
        v = 0.0
        for j in range(4):
            v += ap[L.QA_AINV0 + 4 * i + j] * u[j]
        inside = inside and lo <= v <= hi
        w2[i] = v
    if not inside:
        for i in range(4):
            a0 = L.QA_AINV0 + 4 * i
            b[i], yw[i] = ap[a0], ap[a0 + 3] * u[3]
            rp[i] = ap[a0 + 1] * u[1] + ap[a0 + 2] * u[2]
        s = 1.0  # the largest roll/pitch scale with a fitting collective (pairwise intervals)
        for i in range(4):
            for j in range(4):
                h = rp[j] / b[j] - rp[i] / b[i]
                if h > 0.0:
                    s = min(s, (hi / b[j] - lo / b[i]) / h)
        c_lo, c_hi = -np.inf, np.inf
        for i in range(4):
            rp[i] *= max(s, 0.0)
            c_lo, c_hi = max(c_lo, (lo - rp[i]) / b[i]), min(c_hi, (hi - rp[i]) / b[i])
        c = min(max(u[0], c_lo), c_hi)
        mu = 1.0
        for i in range(4):
            base = c * b[i] + rp[i]
            if yw[i] > 0.0:
                mu = min(mu, (hi - base) / yw[i])
            elif yw[i] < 0.0:
                mu = min(mu, (base - lo) / -yw[i])
        for i in range(4):
            w2[i] = min(max(c * b[i] + rp[i] + max(mu, 0.0) * yw[i], lo), hi)
    for i in range(4):
        w_cmd[i] = np.sqrt(w2[i])
    record_saturation(u, ap, w_cmd, sat, not inside)


class FixedCollectiveAllocator(RotorAllocator):
    """The comparison allocation above as an actuator stage."""

    @property
    def fn(self):
        return allocate_fixed_collective


def main() -> None:
    mission = load_mission("pipe", OVERRIDES)
    start = mission.x0()[L.QX_POS]
    print(f"{'start':34s} {'allocation':18s} {'outcome':16s} {'flown [s]':>9s} "
          f"{'saturated':>9s}  first bound left")
    for label, (yaw, offset) in STARTS.items():
        for name in ("clip", "attitude-priority", "fixed collective"):
            mode = "clip" if name == "clip" else "attitude-priority"
            plant = QuadrotorPlant(dataclasses.replace(mission.vehicle, allocation=mode))
            kw = flight_kwargs(mission, build_controller(mission, "rsb"))
            kw.update(plant=plant, x0=plant.hover_state(start + np.asarray(offset), yaw),
                      actuator=FixedCollectiveAllocator(plant.config)
                      if name == "fixed collective" else plant.default_actuator(),
                      engage=None)  # the start taken at once: what the allocation meets
            res = simulate(**kw)
            flown = res.outcome.time if res.outcome.time is not None else \
                (res.t[-1] if res.t.size else 0.0)
            print(f"{label:34s} {name:18s} {res.outcome.kind.value:16s} {flown:9.3f} "
                  f"{res.saturation.fraction:9.3f}  "
                  f"{'' if res.outcome.ok else res.outcome.message}")


if __name__ == "__main__":
    main()
