"""Where a cold ``blfquad reproduce`` spends its time, and the compile profile its estimate uses
(issue #28, item 1).

Every measurement runs in a fresh process with an empty Numba cache (a new ``NUMBA_CACHE_DIR``),
as on a fresh installation.

``python bench/cold_reproduce.py table [--quick] [--only STUDIES]``
    one cold ``reproduce`` in-process: seconds of the import, of the warm-up's compile (each
    top-level compiled function), of the flights and outputs, and of the compiles after the
    warm-up; prints a Markdown table (docs/compile_time.md), and the warm-up's estimate beside
    the time it took.
``python bench/cold_reproduce.py profile``
    the top-level compiles of each study kind's warm-up, each kind in its own cold process, and
    the probe time of this machine: writes ``src/blfquad/compile_profile.json``.

``python bench/cold_reproduce.py first [--command C] [--runs N] [--compare-with OTHER/src]``
    the command ``C`` (``reproduce``, the default, or ``run-pipe``) as a user's first run makes
    it (its second process allowed, an empty Numba cache and kept-results folder, a fresh
    process each time): the wall seconds of each run, this tree's and OTHER's interleaved,
    their least and median and the ratios.

``BLFQUAD_BACKGROUND=0`` is set in every process of ``table`` and ``profile`` so that the engine
compiles in the measured process (with a second process the engine's 3 s are hidden behind the
roles' compile).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
KINDS = {"manipulator": ["manipulator-sym"], "waypoints": ["pipe"], "tray": ["tray"]}


def _cold_env(cache: str) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache, BLFQUAD_BACKGROUND="0")
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src")] + [
        p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])
    return env


def _child_kind(kind: str) -> None:
    """(in a cold process) the warm-up of one kind: print its top-level compiles as JSON."""
    from blfquad.progress import CompileWatch, probe_seconds
    from blfquad.thesis.cli import warm_up

    probe = probe_seconds()
    with CompileWatch() as w:
        warm_up(KINDS[kind])
    probe = 0.5 * (probe + probe_seconds())
    print(json.dumps(dict(probe=probe, compiles=[[n, round(s, 3)] for n, s, _ in w.table()])))


def profile() -> None:
    from blfquad.progress import PROFILE

    kinds, probes = {}, []
    for kind in KINDS:
        with tempfile.TemporaryDirectory() as cache:
            out = subprocess.run([sys.executable, __file__, "_kind", kind], env=_cold_env(cache),
                                 capture_output=True, text=True, check=True)
        got = json.loads(out.stdout.strip().splitlines()[-1])
        kinds[kind] = got["compiles"]
        probes.append(got["probe"])
        print(f"{kind}: {len(kinds[kind])} compiles, {sum(s for _, s in kinds[kind]):.1f} s, "
              f"probe {got['probe']:.4f} s", flush=True)
    data = {"probe_s": round(sum(probes) / len(probes), 5), "load_1min": os.getloadavg()[0],
            "measured": time.strftime("%Y-%m-%d"), "kinds": kinds}
    PROFILE.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
    print(f"wrote {PROFILE}")


def _child_table(only: str | None, quick: bool) -> None:
    """(in a cold process) one reproduce, timed by phase."""
    t0 = time.perf_counter()
    import blfquad.studies  # noqa: F401  (the import a first command pays)
    from blfquad.progress import CompileWatch, load_profile, machine_factor, planned
    from blfquad.thesis.cli import study_kinds, warm_up
    from blfquad.thesis.reproduction import parse_only, reproduce

    t_import = time.perf_counter() - t0
    studies = parse_only(only)
    prof = load_profile()
    factor = machine_factor(prof)
    plan = planned(prof, study_kinds(studies))
    est = factor * sum(s for _, s in plan)
    t1 = time.perf_counter()
    with CompileWatch(plan, factor, file=sys.stderr) as w:
        warm_up(studies)
    t_warm = time.perf_counter() - t1
    t2 = time.perf_counter()
    with tempfile.TemporaryDirectory() as out, CompileWatch() as later:
        reproduce(only=studies, out=out, quick=quick, progress=False)
    t_rest = time.perf_counter() - t2
    print(json.dumps(dict(import_s=t_import, warm_s=t_warm, estimate_s=est, factor=factor,
                          warm=w.table(), rest_s=t_rest, later=later.table(),
                          load=os.getloadavg()[0])))


def table(only: str | None, quick: bool) -> None:
    with tempfile.TemporaryDirectory() as cache:
        t0 = time.perf_counter()
        cmd = [sys.executable, __file__, "_table", only or "", "1" if quick else "0"]
        out = subprocess.run(cmd, env=_cold_env(cache), capture_output=True, text=True)
        wall = time.perf_counter() - t0
    if out.returncode:
        sys.exit(out.stderr)
    Path("/tmp" if os.path.isdir("/tmp") else ".", "cold_reproduce_progress.txt").write_text(
        out.stderr, encoding="utf-8")  # what the user saw on stderr
    r = json.loads(out.stdout.strip().splitlines()[-1])
    compiled = sum(s for _, s, _ in r["warm"])
    later = sum(s for _, s, _ in r["later"])
    print(f"cold reproduce{' --quick' if quick else ''} {only or '(all studies)'}: "
          f"{wall:.1f} s wall, 1-min load at the end {r['load']:.2f}\n")
    print("| phase | s |\n|---|---:|")
    print(f"| Python start-up and `import blfquad.studies` | "
          f"{wall - r['import_s'] - r['warm_s'] - r['rest_s']:.1f} + {r['import_s']:.1f} |")
    print(f"| warm-up: {len(r['warm'])} top-level compiles | {compiled:.1f} |")
    print(f"| warm-up: the rest (flying 0.01 s each, Numba's start-up) | "
          f"{r['warm_s'] - compiled:.1f} |")
    print(f"| studies: {len(r['later'])} compiles after the warm-up | {later:.1f} |")
    print(f"| studies: flights, tables, figures, report | {r['rest_s'] - later:.1f} |")
    print(f"\nwarm-up estimate {r['estimate_s']:.1f} s (machine factor {r['factor']:.2f}) "
          f"against {r['warm_s']:.1f} s taken: ratio {r['warm_s'] / r['estimate_s']:.2f}\n")
    print("| top-level compile (warm-up) | s | callees compiled inside |\n|---|---:|---:|")
    for n, s, k in sorted(r["warm"], key=lambda x: -x[1]):
        print(f"| `{n}` | {s:.2f} | {k} |")
    if r["later"]:
        print("\n| compiled after the warm-up | s |\n|---|---:|")
        for n, s, _ in sorted(r["later"], key=lambda x: -x[1]):
            print(f"| `{n}` | {s:.2f} |")


COMMANDS = {"reproduce": ["reproduce"], "run-pipe": ["run", "pipe"]}


def first(command: str, runs: int, other: str | None) -> None:
    import statistics

    trees = [str(ROOT / "src")] + ([str(Path(other).resolve())] if other else [])
    walls: dict[str, list[float]] = {t: [] for t in trees}
    for _ in range(runs):
        for tree in trees:
            with tempfile.TemporaryDirectory() as d:
                os.mkdir(os.path.join(d, "kept"))
                env = dict(os.environ, NUMBA_CACHE_DIR=os.path.join(d, "numba"),
                           BLFQUAD_RESULT_CACHE=os.path.join(d, "kept"),
                           PYTHONPATH=os.pathsep.join([tree] + [
                               p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep)
                               if p]))
                env.pop("BLFQUAD_BACKGROUND", None)
                load = os.getloadavg()[0]
                t0 = time.perf_counter()
                subprocess.run([sys.executable, "-m", "blfquad", *COMMANDS[command], "--out",
                                os.path.join(d, "out")], env=env, cwd=d, check=True,
                               capture_output=True)
                walls[tree].append(time.perf_counter() - t0)
            print(f"{tree}: {walls[tree][-1]:.1f} s (1-min load at the start {load:.2f})",
                  flush=True)
    for tree, w in walls.items():
        print(f"first `blfquad {' '.join(COMMANDS[command])}` on {tree}: least {min(w):.1f} s, "
              f"median {statistics.median(w):.1f} s over {len(w)}")
    if other:
        mine, theirs = walls[trees[0]], walls[trees[1]]
        print(f"this tree against the other: {min(theirs) / min(mine):.2f}x (least), "
              f"{statistics.median(theirs) / statistics.median(mine):.2f}x (median)")


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "_kind":
        return _child_kind(sys.argv[2])
    if len(sys.argv) > 1 and sys.argv[1] == "_table":
        return _child_table(sys.argv[2] or None, sys.argv[3] == "1")
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("what", choices=("table", "profile", "first"))
    ap.add_argument("--only", default=None)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--command", choices=sorted(COMMANDS), default="reproduce")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--compare-with", default=None, metavar="OTHER/src")
    args = ap.parse_args()
    if args.what == "profile":
        profile()
    elif args.what == "first":
        first(args.command, args.runs, args.compare_with)
    else:
        table(args.only, args.quick)


if __name__ == "__main__":
    main()
