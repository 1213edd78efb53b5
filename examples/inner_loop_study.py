"""Issue #23 B/C: the inner loop's form × the attitude error's factor, on pipe (rsb) and tray
(fsblf).

Four flights per mission, one thing varied at a time: ``attitude_error_half`` ∈ {False (c = 1,
printed), True (c = ½)} × ``inner_loop`` ∈ {"printed", "consistent"}; every other value is the
mission's (pipe: the best-chance overrides m̄ = 1.345 kg, J̄ = (0.01364, 0.01361, 0.02308),
ε_p = 0.5 m/s; tray: the chapter-4 printed gains; tray-best: those with ε_p = 1 m/s and
noiseless mocap without latency).  Prints, per flight: outcome, flown time,
the largest |error|/bound of φ, θ, ψ (and, for fsblf, of z_2), and the RMS errors (m; the
attitude columns are z_q in degrees, so c = 1 reports about twice the angle).

    PYTHONPATH=src nice python examples/inner_loop_study.py            # both missions
    PYTHONPATH=src nice python examples/inner_loop_study.py pipe
    PYTHONPATH=src nice python examples/inner_loop_study.py tray-best  # ε_p = 1, clean mocap
"""

from __future__ import annotations

import sys

import numpy as np

from blfquad.studies import fly_mission, load_mission

PIPE_BASE = {"nominal": {"mass": 1.345, "inertia": [0.01364, 0.01361, 0.02308]},
             "gains": {"rsb": {"eps_p": 0.5}}}
# the tray's best cell of docs/chapter4_findings.md (onboard, 600 Hz, noiseless mocap without
# latency, ε_p = 1), where the chapter-4 law completes the mission with the printed form
TRAY_BEST = {"mocap": {"std_position": 0.0, "std_attitude": 0.0, "latency_samples": 0},
             "gains": {"fsblf": {"eps_p": 1.0}}}
CASES = [(half, form) for half in (False, True) for form in ("printed", "consistent")]


def _overrides(mission: str, law: str, half: bool, form: str) -> dict:
    base = {"pipe": PIPE_BASE, "tray-best": TRAY_BEST}.get(mission, {"gains": {law: {}}})
    gains = {**base["gains"][law], "attitude_error_half": half, "inner_loop": form}
    return {**base, "gains": {law: gains}}


def study(mission: str) -> None:
    law = "rsb" if mission == "pipe" else "fsblf"
    names = "phi theta psi" + (" z2_phi z2_theta z2_psi z2_x z2_y z2_z" if law == "fsblf" else "")
    print(f"\n{mission}, {law}")
    print(f"| c | inner_loop | outcome | flown [s] | max ratio {' '.join(names.split())} | "
          "RMS x y z [m] | RMS z_q [deg] |")
    for half, form in CASES:
        m = load_mission(mission.split("-")[0], _overrides(mission, law, half, form))
        f = fly_mission(m, [law]).flights[0]
        pr = np.asarray(f.result.peak_ratio)
        cols = [3, 4, 5] + ([9, 10, 11, 6, 7, 8] if law == "fsblf" else [])
        rms = [mm.rms for mm in f.metrics]
        ended = f.result.outcome.message if not f.result.outcome.ok else ""
        print(f"| {'1/2' if half else '1'} | {form} | {f.result.outcome.kind.value} | "
              f"{f.flown_s:.3f} | {' '.join(f'{pr[i]:.3f}' for i in cols)} | "
              f"{' '.join(f'{v:.3f}' for v in rms[:3])} | "
              f"{' '.join(f'{v:.2f}' for v in rms[3:6])} |"
              + (f" {ended[:90]}" if ended else ""))


if __name__ == "__main__":
    for name in sys.argv[1:] or ["pipe", "tray", "tray-best"]:
        study(name)
