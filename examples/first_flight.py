"""A first flight: the pipe mission's first seconds, the robust BLF (rsb) beside SMC.

Loads the packaged ``pipe`` mission in the designed reading (the gains the design rule of
docs/design.md chooses before flying), flies ``rsb`` and ``smc`` for ``--duration`` s through
the compiled engine, prints each flight's outcome and largest |error|/bound, and writes two
figures into ``--out``: the position errors against their bounds and the 3D paths.

    PYTHONPATH=src python examples/first_flight.py [--duration 6] [--out results/first_flight]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from blfquad.analysis.mission_plots import plot_mission_errors, plot_path_3d
from blfquad.studies import fly_mission
from blfquad.studies.readings import load_reading


def main(duration: float, out: Path) -> None:
    mission, reading = load_reading("pipe", "designed", {"duration": duration})
    print(f"pipe, {reading.title}, {duration:g} s")
    report = fly_mission(mission, ["rsb", "smc"])
    for f in report.flights:
        print(f"  {f.controller:4s} {f.result.outcome.kind.value:16s} flew {f.flown_s:5.2f} s, "
              f"largest |e|/bound {f.max_ratio:.2f} (< 1: every bound kept)")
    out.mkdir(parents=True, exist_ok=True)
    written = plot_mission_errors(report, out)
    plot_path_3d(report, out / "path3d.png")
    for p in written[:1] + [out / "path3d.png"]:
        print(f"wrote {p}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=6.0, help="simulated time, s")
    ap.add_argument("--out", type=Path, default=Path("results/first_flight"))
    a = ap.parse_args()
    main(a.duration, a.out)
