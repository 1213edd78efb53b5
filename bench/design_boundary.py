"""Check the pre-flight hover model (blfquad.controllers.design) against flown boundaries.

For each cell (control rate × motor time constants × nominal mass × attitude-error factor c) on
the RotorS Pelican (m = 1.055 kg, no payload, no wind):

* **predicted** ``G*``: :func:`~blfquad.controllers.design.loop_gain_boundary` (the outer gain
  ``G = (m̄/m)(Λ1p + Λ2p + ρ_p(0)/ε_p)`` at which the sampled hover loop's spectral radius
  crosses 1 as ``ε_p`` varies);
* **flown**: a 4 s hover of ``RSBController`` at ``(0, 0, 1.5)`` started at the model's hover
  point (height error ``z*``, level, at rest, rotors at the hover speed) displaced 5 mm in x
  (``z_2 = Λ1p · 5 mm`` = 0.5 mm/s, deep inside the boundary layer).  Perfect sensor at the
  control rate, physics 1 kHz RK4.  A flight **fails** if it does not complete (a bound left,
  a crash, a divergence) or if the pitch attitude error ``z_q,θ`` does not decay: its RMS over
  [3, 4] s is at least its RMS over [1, 2] s.  ``ε_p`` is bisected (in ``1/ε_p``, i.e. in
  ``G``) until the largest ``G`` that flies and the smallest that fails are within 2 %.

With ``--mission`` it also bisects the mission-level boundary on the first 12 s of the ``pipe``
mission (``load_mission("pipe", {"duration": 12, "nominal": {"mass": M}, "gains": {"rsb":
{"eps_p": E}}})``, pass = the RSB flight completes) in a few cells.

    PYTHONPATH=src nice python bench/design_boundary.py [--mission] [--quick]
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from blfquad.controllers import design as D
from blfquad.controllers.robust import RobustGains, RSBController
from blfquad.models.quadrotor import QuadrotorPlant, load_vehicle
from blfquad.references.quadrotor import HoverReference
from blfquad.sim.simulate import simulate_many

HOVER = (0.0, 0.0, 1.5)
OFFSET = 0.005  # m, initial x offset
DURATION = 4.0  # s
EARLY, LATE = (1.0, 2.0), (3.0, 4.0)
J_NOMINAL = (0.02, 0.02, 0.04)  # the pipe mission's printed J̄ (kg·m²), for both m̄
TOL = 0.02


def gains(mbar: float, half: bool, eps: float) -> RobustGains:
    return RobustGains(mass=mbar, inertia=J_NOMINAL, eps_p=eps, attitude_error_half=half)


def eps_of(g: RobustGains, m: float, G: float) -> float:
    room = G * m / g.mass - g.lambda1_p[0] - g.lambda2_p[0]
    return g.rho_p(0.0) / room if room > 0 else 1e6


def run_of(cell, G):
    fc, ms, mbar, half = cell
    veh = load_vehicle("pelican")
    veh = dataclasses.replace(veh, time_constant_up=veh.time_constant_up * ms,
                              time_constant_down=veh.time_constant_down * ms)
    m = veh.total_mass()
    g = gains(mbar, half, 1.0)
    g = dataclasses.replace(g, eps_p=eps_of(g, m, G))
    hp = D.hover_point(g, "rsb", m)
    plant = QuadrotorPlant(veh)
    x0 = plant.hover_state((HOVER[0] + OFFSET, HOVER[1], HOVER[2] + hp.z))
    return dict(plant=plant, controller=RSBController(g), reference=HoverReference(HOVER),
                x0=x0, duration=DURATION, physics_rate=1000, control_rate=fc, record_rate=250)


def fails(res) -> bool:
    if not res.outcome.ok:
        return True
    t, e = res.t, res.e[:, 4]  # z_q about the pitch axis

    def rms(a, b):
        k = (t >= a) & (t < b)
        return float(np.sqrt(np.mean(e[k] ** 2)))

    return rms(*LATE) >= rms(*EARLY)


def predicted(cell):
    fc, ms, mbar, half = cell
    g = gains(mbar, half, 1.0)
    return D.loop_gain_boundary("pelican", g, "rsb", load_vehicle("pelican").total_mass(), fc,
                                motor_scale=ms)


def flown_boundaries(cells, preds, workers=2):
    """Bisect every cell at once: (largest G that flew, smallest G that failed) per cell."""
    m = load_vehicle("pelican").total_mass()
    g_inf = [gains(c[2], c[3], 1e6) for c in cells]
    lo = [None] * len(cells)
    hi = [None] * len(cells)
    G_floor = [D.outer_gain(g, m) * 1.0001 for g in g_inf]
    guess = [p.G_star if np.isfinite(p.G_star) else 1.2 * f for p, f in zip(preds, G_floor)]
    trial = [max(0.8 * gs, f) for gs, f in zip(guess, G_floor)]
    flights = 0
    for _ in range(40):
        todo = [i for i in range(len(cells)) if trial[i] is not None]
        if not todo:
            break
        res = simulate_many([run_of(cells[i], trial[i]) for i in todo], workers=workers)
        flights += len(todo)
        for i, r in zip(todo, res):
            G = trial[i]
            if fails(r):
                hi[i] = G
            else:
                lo[i] = G
            if lo[i] is None:  # everything failed so far: go lower, down to G(ε_p → ∞)
                trial[i] = None if hi[i] <= G_floor[i] * 1.001 else max(hi[i] / 1.3, G_floor[i])
            elif hi[i] is None:
                trial[i] = lo[i] * 1.3 if lo[i] < 500 else None
            elif hi[i] / lo[i] > 1 + TOL:
                trial[i] = 0.5 * (lo[i] + hi[i])
            else:
                trial[i] = None
    return lo, hi, flights


def mission_boundary(mbar, fc, G0, workers=2):
    """Largest G that completes / smallest that ends early, on the first 12 s of pipe."""
    from blfquad.studies import fly_mission, load_mission

    m = load_vehicle("pelican").total_mass()
    g = gains(mbar, False, 1.0)

    def ok(G):
        mis = load_mission("pipe", {"duration": 12.0, "nominal": {"mass": mbar},
                                    "rates": {"control": fc},
                                    "gains": {"rsb": {"eps_p": eps_of(g, m, G)}}})
        rep = fly_mission(mis, ["rsb"], workers=workers)
        return rep.flights[0].result.outcome.ok

    lo, hi = None, None
    G = G0
    for _ in range(20):
        if ok(G):
            lo = G
        else:
            hi = G
        if lo is None:
            G = hi / 1.3
        elif hi is None:
            G = lo * 1.3
        elif hi / lo > 1 + TOL:
            G = 0.5 * (lo + hi)
        else:
            break
    return lo, hi


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--mission", action="store_true", help="also the pipe mission's boundary")
    ap.add_argument("--quick", action="store_true", help="only the 500 Hz cells")
    args = ap.parse_args()
    rates = (500,) if args.quick else (100, 250, 500, 1000)
    cells = [(fc, ms, mb, False) for fc in rates for ms in (0.5, 1.0, 2.0) for mb in (1.33, 2.0)]
    cells += [(fc, ms, mb, True) for fc in rates if fc in (100, 500)
              for ms in (0.5, 1.0, 2.0) for mb in (1.33, 2.0)]
    t0 = time.process_time()
    preds = [predicted(c) for c in cells]
    t1 = time.process_time()
    lo, hi, n = flown_boundaries(cells, preds)
    t2 = time.process_time()
    print(f"model: {t1 - t0:.1f} s CPU for {len(cells)} cells; flights: {n} in {t2 - t1:.1f} s CPU")
    print(f"{'control Hz':>10} {'motors':>6} {'m̄ kg':>5} {'c':>3} {'G* model':>9} "
          f"{'flies':>7} {'fails':>7} {'ratio':>6} {'≤15 %':>5}")
    misses = 0
    for c, p, a, b in zip(cells, preds, lo, hi):
        fc, ms, mb, half = c
        if a is not None and b is not None:
            flown = 0.5 * (a + b)
            ratio = p.G_star / flown if np.isfinite(p.G_star) else float("nan")
            ok = "yes" if abs(ratio - 1) <= 0.15 else "NO"
        elif a is None:  # failed even at G(ε_p → ∞)
            ratio = float("nan")
            ok = "yes" if not np.isfinite(p.G_star) else "NO"
        else:
            ratio, ok = float("nan"), "?"
        misses += ok != "yes"
        fmt = lambda v: "-" if v is None else f"{v:.1f}"  # noqa: E731
        print(f"{fc:>10} {ms:>6g} {mb:>5g} {'½' if half else '1':>3} {p.G_star:>9.1f} "
              f"{fmt(a):>7} {fmt(b):>7} {ratio:>6.2f} {ok:>5}")
    print(f"{len(cells) - misses}/{len(cells)} cells within 15 %")
    if args.mission:
        print("\npipe mission, first 12 s (c = 1, motors ×1): largest G completing / "
              "smallest ending")
        for mb in (1.33, 2.0):
            for fc in (100, 500):
                p = predicted((fc, 1.0, mb, False))
                a, b = mission_boundary(mb, fc, p.G_star)
                print(f"m̄ {mb:g} kg, {fc} Hz: model G* {p.G_star:.1f}, mission flies {a} fails {b}")
        print(f"total CPU {time.process_time() - t0:.1f} s")


if __name__ == "__main__":
    main()
