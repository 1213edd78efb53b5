"""``blfquad reproduce``: every study of the thesis, end to end, into one results folder.

Registered on the main parser by :func:`add_reproduce` (or its options by :func:`fill_reproduce`
on a parser the main CLI made); ``args.func(args)`` returns the exit code
(0 success, 2 bad input, 1 failure while running).
"""

from __future__ import annotations

import argparse
import sys

EXIT_OK, EXIT_FAILURE, EXIT_BAD_INPUT = 0, 1, 2


#: The command's one-line help, listed by ``blfquad --help`` without building its options.
REPRODUCE_HELP = ("run every study of the thesis; write logs, figures, tables and a "
                  "self-contained report.html")


def add_reproduce(subparsers, parser_class=None) -> argparse.ArgumentParser:
    """Register ``reproduce`` on ``subparsers`` (from ``add_subparsers``); returns its parser.

    The parser sets ``func=run_reproduce`` (``args.func(args) -> exit code``).  ``parser_class``
    is accepted for symmetry with the main CLI; the subparsers action made by
    ``add_subparsers(parser_class=...)`` already builds parsers of that class.
    """
    p = subparsers.add_parser("reproduce", help=REPRODUCE_HELP,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    fill_reproduce(p)
    return p


def fill_reproduce(p: argparse.ArgumentParser) -> None:
    """The options of ``reproduce`` on its parser ``p`` (``func=run_reproduce``)."""
    from .reproduction import QUICK_DURATIONS, STUDY_ORDER

    p.description = (
        "Run the thesis's studies on the embedded defaults (manipulator symmetric and "
        "asymmetric, pipe, ring, tray; every controller of each study) and write one results "
        "folder: tables (CSV/JSON), figures (PNG), the claims checked on our run and a "
        "self-contained report.html that opens offline.")
    p.epilog = "--quick horizons: " + ", ".join(f"{k} {v:g} s" for k, v in
                                                QUICK_DURATIONS.items())
    p.add_argument("--only", default=None, metavar="STUDIES",
                   help="comma-separated studies (default all: " + ",".join(STUDY_ORDER) + ")")
    p.add_argument("--out", default="results/reproduce",
                   help="results folder (default results/reproduce)")
    p.add_argument("--quick", action="store_true",
                   help="shorter horizons, for a first look")
    from ..controllers.registry import QUADROTOR_CONTROLLERS

    p.add_argument("--controllers", default=None,
                   help="missions: comma-separated quadrotor controllers (" +
                   ", ".join(QUADROTOR_CONTROLLERS) + "); default each scenario's list. The "
                   "manipulator studies always compare the BLF with its matched PID")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a value of every mission's file in both readings, e.g. --set "
                   "nominal.mass=1.33 or --set rates.control=100 (repeatable; VALUE is a TOML "
                   "literal; the chapter-2 studies have no file and are unaffected)")
    p.add_argument("--overrides", action="append", metavar="FILE", default=[],
                   help="a TOML file of mission values (e.g. from `blfquad design --write`) "
                   "merged over every mission in each reading, before --set (repeatable)")
    p.add_argument("--reading", choices=("both", "thesis", "designed"), default="both",
                   help="the readings each mission is flown in: the thesis's printed values, "
                   "the gains the design rule chooses before flying (docs/design.md), or both "
                   "(default)")
    p.add_argument("--map", action="store_true",
                   help="also fly the reproducibility map: RSB and SMC in pipe and ring over "
                   "m̄, J̄ scale, ε_p, ε_q, control rate, motor τ and mean wind (a campaign per "
                   "mission into OUT/map, resumable; --quick: a coarse map); the report shows "
                   "where each claim holds. With the tray study also the chapter-4 map: fsblf "
                   "and SMC over architecture × law rate × mocap noise × latency × ε_p × "
                   "saturation form, a full factorial of 144 cells (--quick: 4 cells over "
                   "40 s), and the report's chapter-4 section decided on it")
    p.add_argument("--baselines", action="store_true",
                   help="also fly the controller comparison: rsb, cbf, mpc, smc and geometric "
                   "on the same sampled pipe and ring campaign runs at one control rate "
                   "(250 Hz, 10 runs each, with a rotor fault), and fsblf with the same "
                   "baselines on 10 tray runs at its own 600 Hz (--quick: 2 runs of 2 s) into "
                   "OUT/baselines; the report shows the tables and bound-keeping against "
                   "compute per step")
    p.add_argument("--future-work", action="store_true",
                   help="also fly the thesis's future work, compared: rsb, rsb-funnel, "
                   "rsb-adaptive, rsb-aw, smc and geometric on the same pipe and ring runs and "
                   "on starts beyond the steady z bound, the fsblf forms on the tray (50 runs "
                   "each; --quick: 2 runs of 2 s) into OUT/future_work; the report's section "
                   "'The thesis's future work, compared'")
    p.add_argument("--crazyflie", action="store_true",
                   help="also fly the BLF laws (rsb, and rsb-c: the C law of the Crazyflie app) "
                   "beside geometric and, with CRAZYFLIE_FIRMWARE set, the Crazyflie firmware's "
                   "PID, Mellinger, Lee and Brescianini on 20 runs of the crazyflie campaign at "
                   "1 kHz (--quick: 2 runs of 4 s) into OUT/crazyflie (docs/crazyflie.md)")
    p.add_argument("--world", action="store_true",
                   help="also fly every controller of the Pelican on 20 runs of the slung "
                   "campaign: a load picked from the ground on a cable, carried through a ring "
                   "in Dryden turbulence (none to moderate) and lowered onto a target (--quick: "
                   "2 runs of 6 s) into OUT/world (docs/world.md)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", default=None,
                   help="fly the map (and the comparison) on this Dask scheduler instead of "
                   "local processes")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=run_reproduce)


def run_reproduce(args) -> int:
    """Run ``blfquad reproduce`` for parsed ``args``; returns the exit code."""
    from ..atomic import check_results_folder, results_folder
    from ..config import user_overrides
    from ..report.terminal import study_text, terminal_summary
    from .reproduction import parse_only, reproduce

    try:
        overrides = user_overrides(args.overrides, args.set)
        only = parse_only(args.only)
        ctrls = ([c.strip() for c in args.controllers.split(",") if c.strip()]
                 if args.controllers else None)
        # before any work: an empty, unwritable or linked path, or a link inside the folder
        args.out = check_results_folder(args.out)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    from ..analysis.tables import terminal_width

    width, colour = terminal_width(), _colour(sys.stdout)
    try:
        def show(study):  # each study's tables as soon as it finishes
            from tqdm import tqdm

            tqdm.write(study_text(study, args.quick, width, colour), file=sys.stdout)

        executor = None
        if args.scheduler:
            from ..campaigns.dask_runner import DaskExecutor

            executor = DaskExecutor(args.scheduler)
        elif args.map or args.baselines or args.future_work or args.crazyflie or args.world:
            from ..campaigns.runner import start_workers

            # the campaigns' local workers import while the studies fly, and then serve
            # every campaign of the reproduction
            start_workers()

        from ..controllers.design import kernel_cached

        if not args.no_progress:  # (on a first run it also compiles the design's kernel)
            warm_up(only, ctrls, file=sys.stderr, design=args.reading != "thesis")
        # the designs (and the missions' figures) beside the studies only once the design's
        # kernel is cached: else both processes would compile (and write to Numba's cache)
        # the same functions at once; in the process the command started before its imports
        # where there is one (cli.early_beside)
        early = getattr(args, "beside", None)
        beside = (early or True) if kernel_cached() else False
        with results_folder(args.out):  # nothing under it is written through a link
            rep = reproduce(only=only, out=args.out, quick=args.quick, controllers=ctrls,
                            progress=not args.no_progress, overrides=overrides, on_study=show,
                            map=args.map, executor=executor, baselines=args.baselines,
                            future_work=args.future_work, crazyflie=args.crazyflie,
                            world=args.world, design_beside=beside,
                            reading_keys=None if args.reading == "both" else [args.reading])
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Exception as err:  # a failure while flying or writing: one line, no traceback
        print(f"error: reproduce failed: {type(err).__name__}: {err}", file=sys.stderr)
        return EXIT_FAILURE
    print(terminal_summary(rep, tables=False, width=width, colour=colour))
    return EXIT_OK


def _colour(stream) -> bool:
    """ANSI colours on a terminal, unless ``NO_COLOR`` is set."""
    import os

    if os.environ.get("NO_COLOR"):
        return False
    return bool(getattr(stream, "isatty", lambda: False)()) or bool(os.environ.get("FORCE_COLOR"))


def compiled_cache_present() -> bool:
    """Whether Numba's on-disk cache already holds the compiled closed loop."""
    from .._cache import PACKAGE, index_present

    return index_present(PACKAGE / "sim" / "engine.py", "run_loop")


def study_kinds(studies) -> list[str]:
    """The warm-up kinds ``studies`` need (the keys of the compile profile), in warm-up order:
    ``manipulator``, ``waypoints`` (pipe, ring), ``tray``."""
    kinds = {"manipulator" if s.startswith("manipulator") else
             "tray" if s == "tray" else "waypoints" for s in studies}
    return [k for k in ("manipulator", "waypoints", "tray") if k in kinds]


def warm_up(studies, controllers=None, file=None, design: bool = False) -> float:
    """Compile (or load from Numba's cache) what ``studies`` fly, by flying each for a few
    steps, so a progress bar does not sit at 0 while Numba compiles.  When nothing is cached
    yet, report each compile on ``file`` with an estimate of the time left
    (:mod:`blfquad.progress`: the profile measured on one machine, scaled to this one
    and, once compiles have finished, to their measured pace).  With ``design`` and a mission
    among ``studies``, the design's kernel too
    (:func:`~blfquad.controllers.design.compile_kernels`).  Returns the seconds it took."""
    import contextlib
    import time

    from ..background import idle_core
    from ..progress import CompileWatch, load_profile, machine_factor, planned
    from ..sim.engine import compiled_beside, finish_background
    from ..sim.simulate import compile_ahead
    from ..studies import build_controllers, flight_kwargs, fly_mission, load_mission

    kinds = study_kinds(studies)
    t0 = time.perf_counter()
    cold = not compiled_cache_present()
    watch: contextlib.AbstractContextManager = contextlib.nullcontext()
    if cold and file is not None:
        profile = load_profile()
        plan = planned(profile, kinds) if controllers is None else []
        factor = machine_factor(profile)
        share = 2 if idle_core() else 1  # the profile was timed in one process
        est = factor * sum(s for _, s in plan) / share
        print("compiling (first run only" + (f", about {est:.0f} s on this machine now" if plan
                                              else "") + ") ...", file=file, flush=True)
        watch = CompileWatch(plan, factor, file=file, beside=compiled_beside, share=share)
    with watch as w:
        missions = [load_mission(name, {"duration": 0.01}) for kind, name in (
            ("waypoints", "pipe" if "pipe" in studies else "ring"), ("tray", "tray"))
            if kind in kinds]
        # on a first run the engine's second process compiles the missions' flights while this
        # process flies the manipulator and the missions' reports (nothing when all is cached)
        compile_ahead([flight_kwargs(m, c) for m in missions
                       for c in build_controllers(m, controllers).values()])
        if "manipulator" in kinds:
            from ..studies.manipulator import symmetric_study

            symmetric_study(duration=0.01)
        for mission in missions:
            fly_mission(mission, controllers)
        if design and missions:
            from ..controllers.design import compile_kernels

            compile_kernels()
    finish_background()  # nothing more for it: it leaves now
    took = time.perf_counter() - t0
    if cold and file is not None:
        n = len(w.top) + len(w.elsewhere) if w is not None else 0  # here and beside
        print(f"compiled {n} functions in {took:.0f} s (cached for the next runs)", file=file,
              flush=True)
    return took


def main(argv=None) -> int:
    """Stand-alone entry (``python -m blfquad.thesis.cli ...``) until the main CLI dispatches."""
    parser = argparse.ArgumentParser(prog="blfquad")
    sub = parser.add_subparsers(dest="command", required=True)
    add_reproduce(sub)
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
