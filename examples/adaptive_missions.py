"""The adaptive switching gain on the chapter-3 missions: the tables of docs/adaptive.md.

    PYTHONPATH=src python3 examples/adaptive_missions.py --scenario pipe --reading thesis
    PYTHONPATH=src python3 examples/adaptive_missions.py --scenario ring --reading best
    PYTHONPATH=src python3 examples/adaptive_missions.py --scenario pipe --reading designed
    PYTHONPATH=src python3 examples/adaptive_missions.py --scenario tray --family fsblf

Flies, in one batch through the compiled engine (as ``blfquad run`` does, without figures):

* ``blf-nominal`` — no switching term at all (ρ = 0), the control that isolates what ρ does;
* ``rsb`` — the printed switching gain ρ (thesis eqs. rho_p/rho_q_chap_3);
* ``rsb-adaptive`` — ρ = ρ_printed + K̂·φ, K̂ adapted online (the printed bounds kept);
* ``rsb-adaptive, bounds unknown`` — the same with ``E_p = E_q = disturbance_p =
  disturbance_q = 0``: the printed part of ρ is zero and the whole switching gain is adapted.

``--reading thesis`` is the mission as packaged (m̄ = 2 kg, ε_p = 0.1 m/s), ``designed`` the
design rule's reading (:func:`blfquad.studies.readings.reading`, docs/design.md), and ``best``
the former "best chance" configuration that docs/adaptive.md's tables were measured with: the
Assumption-2 nominal model (:func:`blfquad.studies.design.assumption2_nominal`) and
ε_p = 0.5 m/s for every robust law, a value read off flights (tuning; the ``future_*``
campaigns keep it the same way).  Each row: outcome, flown span, the
largest |e|/k and its axis, the range of ρ_p (m/s²) and ρ_q (rad/s²) flown, the largest K̂_0
of each loop; ``--set gains.rsb-adaptive.adapt_rate_p=[40,0,0]`` style overrides apply to the
adaptive rows (both), any other ``--set`` to the mission (every row).  ``--family fsblf`` flies
the chapter-4 laws (``fsblf-nominal``, ``fsblf``, ``fsblf-adaptive``) instead; their max |e|/k
covers their twelve guarded errors (``z2_*`` are the barriered ``z_2``).
"""

from __future__ import annotations

import argparse

import numpy as np

from blfquad.config import merge, parse_assignments
from blfquad.controllers import registry
from blfquad.controllers.robust import RobustLaw
from blfquad.sim.simulate import simulate_many
from blfquad.studies import build_controller, flight_kwargs, load_mission, measure_flight
from blfquad.studies.design import assumption2_nominal
from blfquad.studies.readings import READINGS, reading

UNKNOWN = dict(E_p=0.0, E_q=0.0, disturbance_p=0.0, disturbance_q=0.0)
BEST_EPS_P = 0.5  # m/s: the former best-chance reading's boundary layer (read off flights)


def best_overrides(scenario: str) -> dict:
    """The former best-chance configuration of ``scenario`` (module docstring): tuning, kept to
    reproduce docs/adaptive.md's tables."""
    mass, inertia = assumption2_nominal(load_mission(scenario))
    robust = [n for n, c in registry.QUADROTOR_CONTROLLERS.items() if issubclass(c, RobustLaw)]
    return {"nominal": {"mass": mass, "inertia": list(inertia)},
            "gains": {n: {"eps_p": BEST_EPS_P} for n in robust}}


def cases(family: str, extra: dict) -> list[tuple[str, str, dict]]:
    """(label, controller name, gain overrides) of the four rows of ``family`` (``rsb`` or
    ``fsblf``)."""
    nominal = "blf-nominal" if family == "rsb" else f"{family}-nominal"
    ad = f"{family}-adaptive"
    return [(f"{nominal} (rho = 0)", nominal, {}), (family, family, {}), (ad, ad, dict(extra)),
            (f"{ad}, bounds unknown", ad, {**UNKNOWN, **extra})]


def table(scenario: str, key: str, sets: list[str], family: str = "rsb",
          workers: int = 2) -> list[dict]:
    user = parse_assignments(sets) if sets else {}
    extra = dict(user.get("gains", {}).get(f"{family}-adaptive", {}))
    chosen = best_overrides(scenario) if key == "best" else reading(scenario, key).overrides
    mission = load_mission(scenario, merge(chosen, user))
    built = [(label, name, build_controller(mission, name, merge(
        mission.spec.gains.get(name, {}), ov) if ov else None)) for label, name, ov in
        cases(family, extra)]
    results = simulate_many([flight_kwargs(mission, c) for _, _, c in built], workers=workers)
    rows = []
    for (label, name, ctrl), res in zip(built, results):
        f = measure_flight(mission, name, ctrl, res, assumptions=False)
        pr = np.asarray(res.peak_ratio)
        row = dict(controller=label, outcome=res.outcome.kind.value, flown_s=f.flown_s,
                   horizon_s=f.horizon_s, max_ratio=float(pr.max()),
                   axis=ctrl.error_names[int(np.argmax(pr))])
        ad = ctrl.adaptation(res.controller_memory)
        if ad is not None:
            row.update(rho_p=ad["rho_p_range"], rho_q=ad["rho_q_range"],
                       K0_p_max=float(ad["K_p_max"][0]), K0_q_max=float(ad["K_q_max"][0]))
        rows.append(row)
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="pipe")
    ap.add_argument("--reading", choices=(*READINGS, "best"), default="thesis")
    ap.add_argument("--family", choices=("rsb", "fsblf"), default="rsb",
                    help="rsb (chapter 3) or fsblf (chapter 4, the tray)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    a = ap.parse_args(argv)
    print(f"{a.scenario}, {a.reading} reading" + (f", {' '.join(a.set)}" if a.set else ""))
    print("| controller | outcome | flown [s] | max abs(e)/k | rho_p range [m/s²] | "
          "rho_q range [rad/s²] | max K0_p | max K0_q |")
    print("|---|---|---|---|---|---|---|---|")
    for r in table(a.scenario, a.reading, a.set, a.family):
        rp = "{:.3g}–{:.3g}".format(*r["rho_p"]) if "rho_p" in r else "printed"
        rq = "{:.3g}–{:.3g}".format(*r["rho_q"]) if "rho_q" in r else "printed"
        kp = f"{r['K0_p_max']:.3g}" if "K0_p_max" in r else ""
        kq = f"{r['K0_q_max']:.3g}" if "K0_q_max" in r else ""
        print(f"| {r['controller']} | {r['outcome']} | {r['flown_s']:.3f} of {r['horizon_s']:g} "
              f"| {r['max_ratio']:.3f} ({r['axis']}) | {rp} | {rq} | {kp} | {kq} |")


if __name__ == "__main__":
    main()
