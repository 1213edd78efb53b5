"""Cold first flights of two source trees, interleaved (issue #29, cold start).

Each run is a fresh process with an empty Numba cache flying ``bench_realtime.py``'s 60 s circle
(wall time from the first import), for each law, each mode and each tree in turn, so that the
load of the shared machine falls on both trees alike.  Modes: ``two`` (the engine's compile in a
second process, with the idle-core test forced on: on a machine whose other core is busy the
default would fall back to one process), ``one`` (``BLFQUAD_BACKGROUND=0``), ``default`` (as a
user gets it).  Prints every run with its CPU time (both processes) and the 1-minute load,
then min / median per law, mode, tree.

With ``--against-issue`` the first tree is the one issue #29 measured (commit
:data:`ISSUE_COMMIT`, taken out of this checkout's git history) and the second this checkout's
``src``, and each empty-cache run is followed by three warm starts in its cache (``--warm``);
each law's times are then also printed as ratios to the issue tree's in the same round, against
the ratio the target asks for (5 s over the issue's own first flight, 7.44 s geometric and
13.28 s RSB; 0.8 s over its warm 0.89 s), so the verdict does not depend on how fast the shared
machine is this hour (it moves by up to 1.8 times within a day).  With ``rsb-c`` among the laws
(this tree only: the RSB stepping its law's C port built in double precision, the same numbers
to the bit, so its first flight compiles everything but the law), it also prints what the RSB's
first flight costs without its law's Numba compile, over the issue tree's RSB, and so does the
geometric flight (a law compiled in about a second of CPU): ``docs/compile_time.md``, eighth
part.

Usage: ``python bench/cold_starts.py --trees OLD/src NEW/src [--repeats 4] [--modes two one]
[--laws geometric rsb rsb-c pipe]`` (``pipe``: the pipe mission loaded and checked, then its rsb
flight), or ``python bench/cold_starts.py --against-issue [--repeats 3] [--laws geometric rsb
rsb-c]``
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(__file__))
import bench_realtime as B  # noqa: E402

#: The checkout this bench is in.
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# the issue #29 tree's engine had no finish_background (it awaited its one compile child this
# way), so the flight says it in words both trees understand
_FINISH = "engine.finish_background()"
_OLD_FINISH = "(getattr(engine, 'finish_background', None) or engine._await_background)()"
assert _FINISH in B.FLIGHT
FLIGHT = B.FLIGHT.replace(_FINISH, _OLD_FINISH)
_HEAD = "import sys, time, numpy as np\nt0 = time.perf_counter()\n"
# the idle-core test forced on (the engine module's own name for it)
FORCED = FLIGHT.replace(_HEAD, _HEAD + "import blfquad.sim.engine as _E\n"
                        "_E.idle_core = lambda: True\n")
assert FORCED != FLIGHT

# "rsb-c": the RSB controller stepping the law's C port built in double precision (the same
# numbers to the bit, tests/test_c_law.py) through an uncached Numba shim, so that its first
# flight compiles everything but the law (this tree only; the C build's cache is the run's own)
_FLY = "    fly = lambda: simulate(plant, law, ref, x0, 60.0)\n"
_C_STEP = """    if sys.argv[1] == "rsb-c":
        from blfquad.controllers import c_law
        law = type("RSBStepInC", (RSBController,), {"step_fn": property(
            lambda self: c_law.c_step(double=True))})(mass=cfg.total_mass(), inertia=cfg.inertia,
                                                       E_p=0.1, E_q=0.1)
        law.step_helpers = ()
"""
assert _FLY in FLIGHT

#: The tree issue #29's "now" column was measured on (the commit before its first change).
ISSUE_COMMIT = "4f926625eeacc79b0fc4d927ae1ee6637de2bece"
#: The issue's targets for a first flight with an empty and with a warm cache (s).
TARGET_S, TARGET_WARM_S = 5.0, 0.8


def issue_tree(into: str) -> str:
    """The ``src`` folder of :data:`ISSUE_COMMIT`, written under ``into`` by ``git archive``
    from the checkout this bench is in (``SystemExit`` with the reason where there is none)."""
    try:
        tar = subprocess.run(["git", "-C", REPO, "archive", ISSUE_COMMIT, "src"], check=True,
                             capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", into], input=tar, check=True, capture_output=True)
    except (OSError, subprocess.CalledProcessError) as exc:
        err = getattr(exc, "stderr", b"") or b""
        raise SystemExit(f"--against-issue needs the git history with commit {ISSUE_COMMIT[:7]} "
                         f"in {REPO}: {err.decode().strip() or exc}") from None
    return os.path.join(into, "src")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--trees", nargs="+", help="src folders (PYTHONPATH)")
    ap.add_argument("--against-issue", action="store_true",
                    help="the issue #29 tree against this checkout's, ratios to the target's")
    ap.add_argument("--repeats", type=int, default=4)
    ap.add_argument("--warm", action="store_true",
                    help="after each empty-cache run, three warm starts in its cache (least)")
    ap.add_argument("--modes", nargs="+", default=["two", "one"],
                    choices=["two", "one", "default"])
    ap.add_argument("--laws", nargs="+", default=["geometric", "rsb"],
                    choices=["geometric", "rsb", "rsb-c", "pipe"],
                    help="the 60 s circle with each law ('rsb-c': the RSB stepping its C port "
                         "in double, the same numbers without the law's Numba compile; this "
                         "tree only), or 'pipe': the pipe mission's checks before flight and its "
                         "rsb flight")
    args = ap.parse_args(argv)
    if args.against_issue:
        with tempfile.TemporaryDirectory() as old:
            args.issue = issue_tree(old)
            args.trees = [args.issue, os.path.join(REPO, "src")]
            args.modes, args.warm = ["two"], True
            ratios(args.laws, args.trees, run(args))
        return
    if not args.trees:
        ap.error("--trees or --against-issue is required")
    run(args)


def run(args) -> dict:
    """Every run of ``args``' laws, modes and trees, in turn; ``{(law, mode, tree): [(s, load,
    CPU s)]}``, printed run by run and then summed up."""
    res: dict = {}
    for i in range(args.repeats):
        for law in args.laws:
            for mode in args.modes:
                for tree in args.trees:
                    if law == "rsb-c" and tree == getattr(args, "issue", None):
                        continue  # that tree has no double-precision C step
                    env = dict(PYTHONPATH=tree)
                    if mode == "one":
                        env["BLFQUAD_BACKGROUND"] = "0"
                    load = os.getloadavg()[0]
                    with tempfile.TemporaryDirectory() as cache:
                        script = FORCED if mode == "two" else FLIGHT
                        if law == "rsb-c":
                            env["XDG_CACHE_HOME"] = cache  # the C law built afresh too
                            script = script.replace(_FLY, _C_STEP + _FLY)
                        sec = B._fresh_process(cache, law, script, **env)
                        # CPU seconds of the flight's process and of the second one (if it ran)
                        cpu = sum(float(v) for v in B._fresh_process.lines[-2].split()[:2])
                        said = B._fresh_process.said
                        # warm: the same cache, least of three (the first may write bytecode)
                        warm = [B._fresh_process(cache, law, FLIGHT, bytecode=True,
                                                 PYTHONPATH=tree)
                                for _ in range(3 if args.warm and law != "rsb-c" else 0)]
                    res.setdefault((law, mode, tree), []).append((sec, load, cpu))
                    print(f"{i} {law:9s} {mode:7s} {tree}: {sec:.2f} s, CPU {cpu:.2f} s "
                          f"({said}, load {load:.2f})", flush=True)
                    if warm:
                        res.setdefault((law, "warm", tree), []).append((min(warm), load, 0.0))
                        print(f"{i} {law:9s} warm    {tree}: {min(warm):.2f} s (least of 3)",
                              flush=True)
    for (law, mode, tree), runs in res.items():
        secs = [s for s, _, _ in runs]
        loads = [ld for _, ld, _ in runs]
        cpus = [c for _, _, c in runs]
        cpu = ("" if mode == "warm" else f"; CPU of both processes min {min(cpus):.2f} "
               f"median {statistics.median(cpus):.2f} s")
        print(f"{law:9s} {mode:7s} {tree}: min {min(secs):.2f} median "
              f"{statistics.median(secs):.2f} s{cpu} (loads {min(loads):.1f}-{max(loads):.1f})")
    return res


def ratios(laws, trees, res: dict) -> None:
    """Each law's first flight on ``trees[1]`` over ``trees[0]``'s (the issue's) of the same
    round, against the ratio the target is: the target's seconds over the issue's own figure
    (``bench_realtime.ISSUE_STARTS``, the least of its three runs)."""
    old, new = trees
    print(f"\nagainst the issue's tree ({ISSUE_COMMIT[:7]}), round by round (this tree / "
          "the issue's):")
    for law in laws:
        if law not in B.ISSUE_STARTS:
            continue
        for mode, target, then in (("two", TARGET_S, B.ISSUE_STARTS[law][0]),
                                   ("warm", TARGET_WARM_S, B.ISSUE_STARTS[law][1])):
            pairs = [(a[0], b[0]) for a, b in zip(res[(law, mode, old)], res[(law, mode, new)])]
            r = [b / a for a, b in pairs]
            want, med = target / then, statistics.median(r)
            what = "empty cache" if mode == "two" else "warm cache "
            print(f"  {law:9s} {what}: {' '.join(f'{b:.2f}/{a:.2f}' for a, b in pairs)} s = "
                  f"{' '.join(f'{x:.3f}' for x in r)} (median {med:.3f}); the target "
                  f"{target:g} s over the issue's {then:g} s is {want:.3f}: "
                  f"{'met' if med <= want else 'NOT met'} (at the issue's machine speed, "
                  f"{med * then:.2f} s)")
    if "rsb" not in laws:
        return
    # what the RSB's first flight costs without its law's Numba compile: the same flight with
    # the law's C step (rsb-c), and the geometric flight (a law compiled in about 1 s of CPU)
    want = TARGET_S / B.ISSUE_STARTS["rsb"][0]
    for law, what in (("rsb-c", "the RSB stepping its C port (no Numba compile of the law)"),
                      ("geometric", "the geometric flight (its law compiles in about 1 s)")):
        if law not in laws:
            continue
        r = [g[0] / a[0] for g, a in zip(res[(law, "two", new)], res[("rsb", "two", old)])]
        med = statistics.median(r)
        print(f"  over the issue tree's RSB, {what}: {' '.join(f'{x:.3f}' for x in r)} "
              f"(median {med:.3f}) against the RSB's {want:.3f}: "
              + ("above it even so" if med > want else "within it"))


if __name__ == "__main__":
    main()
