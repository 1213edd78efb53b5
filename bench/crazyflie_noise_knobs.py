"""What the model says the designed crazyflie rsb would need to meet the noise condition.

At 0.5 mm of mocap position noise: the condition (expected exceedances, least headroom) and the
hover loop's spectral radius (x, z; per control period) with one of the rule's knobs moved —
the command filter's frequency, Λ2q, Λ2p(x, y) — and the largest ``std_position`` at which the
designed law meets ``NOISE_BUDGET`` (bisection).  Nothing is flown.

Usage: ``python bench/crazyflie_noise_knobs.py`` (~3 min: the design)
"""

from __future__ import annotations

import math
from dataclasses import replace

from scipy.optimize import brentq

from blfquad.config import merge
from blfquad.controllers import design as D
from blfquad.studies import load_mission
from blfquad.studies.controllers import build_controller
from blfquad.studies.design import noise_rows
from blfquad.studies.readings import designed

MASSES = (0.0319, 0.0369)  # kg: before and after the parcel


def main() -> None:
    ov = designed("crazyflie", None, ["rsb"]).overrides

    def mission(std: float):
        return load_mission("crazyflie", merge(ov, {"sensor": {"std_position": std}}))

    m = mission(5e-4)
    g0 = build_controller(m, "rsb").gains

    def show(g, label: str) -> None:
        rad = max(D.spectral_radius(m.vehicle, g, "rsb", ms, 1000, axes=("x", "z"))
                  for ms in MASSES)
        rows = noise_rows(m, g, "rsb", MASSES)
        w = min(rows, key=lambda r: -1.0 if math.isnan(r["headroom"]) else r["headroom"])
        print(f"{label:26s} ρ {rad:.6f}  E[exits] {sum(r['exceedances'] for r in rows):.3g}  "
              f"least {w['headroom']:.3g} σ on {w['error']} of {w['loop']}")

    show(g0, "designed")
    for f in (0.7, 0.5):
        show(replace(g0, filter_frequency=g0.filter_frequency * f), f"filter frequency ×{f}")
    for f in (0.5, 0.25):
        show(replace(g0, lambda2_q=tuple(x * f for x in g0.lambda2_q)), f"Λ2q ×{f}")
        show(replace(g0, lambda2_p=(g0.lambda2_p[0] * f, g0.lambda2_p[1] * f, g0.lambda2_p[2])),
             f"Λ2p(x, y) ×{f}")

    def total(std: float) -> float:
        mm = mission(std)
        return sum(r["exceedances"] for r in noise_rows(mm, build_controller(mm, "rsb").gains,
                                                        "rsb", MASSES))

    s = brentq(lambda s: math.log(total(s) + 1e-300) - math.log(D.NOISE_BUDGET), 1e-4, 5e-4,
               xtol=1e-7)
    print(f"the designed rsb meets the budget {D.NOISE_BUDGET:g} up to std_position = "
          f"{s * 1e3:.3f} mm")


if __name__ == "__main__":
    main()
