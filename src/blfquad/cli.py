"""Command-line interface: a thin layer over the library's studies.

``blfquad run <study> [--out DIR] [--duration S]`` flies a study, prints its table and writes
figures (PNG) and tables (CSV, JSON) into ``DIR`` (default ``results/<study>``).
``blfquad list`` names the studies.  Exit codes: 0 success, 2 bad input (one clean line on
stderr), 1 failure while running.

Adding a study: write ``def _run_x(args) -> list[str]`` (it prints the table and returns the
written paths) and register it in :data:`STUDIES` with a one-line description.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_BAD_INPUT = 2


class BadInput(ValueError):
    """A user error the CLI reports as one line with exit code 2."""


@dataclass(frozen=True)
class Study:
    """A runnable study: a description for ``--help`` and the function that runs it."""

    help: str
    run: Callable[[argparse.Namespace], list[str]]
    default_duration: float | None = 20.0


# --- the manipulator studies (chapter 2) -------------------------------------------------------
def _write_study(study, out: Path, stem: str, plot_runs=None, title=None) -> list[str]:
    from .analysis.columns import manipulator_columns
    from .analysis.plots import plot_errors
    from .analysis.tables import Column, format_table, write_csv, write_json
    from .scenarios.manipulator import ERROR_NAMES

    columns = manipulator_columns()
    rows = study.rows()
    print(format_table(rows, columns, title=title or study.description))
    # the CSV keeps numbers, not display strings: bounds as two columns
    csv_cols = [c for c in columns if c.key != "bounds"] + [
        Column(k, k) for k in ("lower", "upper", "left_bounds", "duration")]
    paths = [
        write_csv(out / f"{stem}.csv", rows, csv_cols),
        write_json(out / f"{stem}.json", {**study.summary(), "table": rows}),
    ]
    runs = plot_runs if plot_runs is not None else [(r.label, r.result) for r in study.runs]
    fig_path = out / f"{stem}.png"
    plot_errors(runs, names=ERROR_NAMES, unit="rad", bounds=(study.lower, study.upper),
                title=title or study.description, path=fig_path)
    paths.append(fig_path)
    for r in study.runs:
        print(f"  {r.label}: {r.result.outcome}")
    return [str(p) for p in paths]


def _run_manip_sym(args) -> list[str]:
    from .scenarios.manipulator import symmetric_study

    study = symmetric_study(duration=args.duration)
    return _write_study(study, args.out, "errors")


def _run_manip_asym(args) -> list[str]:
    from .scenarios.manipulator import asymmetric_study, gain_study

    study = asymmetric_study(duration=args.duration)
    paths = _write_study(study, args.out, "errors")
    print()
    gains = gain_study(duration=args.duration)
    blf_runs = [(r.label, r.result) for r in gains.runs if r.label.startswith("BLF")]
    # the figure: every BLF pair against the PID matched to the default gains (the study's PID)
    pid_default = [("PID matched to the default gains", r.result) for r in study.runs
                   if not r.label.startswith("BLF")]
    paths += _write_study(gains, args.out, "gain_study", plot_runs=blf_runs + pid_default,
                          title="gain study: " + gains.description)
    return paths


# --- quadrotor missions (chapter 3) ----------------------------------------------------------
def _parse_sets(items) -> dict:
    from .config import parse_assignments

    return parse_assignments(items)


def _run_mission(args) -> list[str]:
    from .analysis.columns import mission_columns, rate_columns
    from .analysis.mission_plots import write_mission_figures
    from .analysis.missions import fly_mission
    from .analysis.tables import format_table, write_csv, write_json
    from .controllers.registry import QUADROTOR_CONTROLLERS
    from .scenarios.mission import load_scenario
    from .scenarios.tray import load_tray

    overrides = _parse_sets(args.set)
    if args.duration is not None:
        overrides["duration"] = args.duration
    if args.study.endswith(".toml") and not Path(args.study).is_file():
        raise BadInput(f"scenario file {args.study} does not exist")
    is_tray = args.study == "tray" or (args.study.endswith(".toml") and
                                       "[robot]" in Path(args.study).read_text(encoding="utf-8"))
    mission = (load_tray if is_tray else load_scenario)(args.study, overrides)
    controllers = None
    if args.controllers:
        controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
        unknown = [c for c in controllers if c not in QUADROTOR_CONTROLLERS]
        if unknown:
            raise BadInput(f"--controllers: unknown {unknown} (known: {sorted(QUADROTOR_CONTROLLERS)})")
    print(f"{mission.name}: {mission.spec.description} ({mission.spec.duration:g} s, "
          f"controllers {', '.join(controllers or mission.spec.controllers)})")
    report = fly_mission(mission, controllers)
    err_cols, sum_cols = mission_columns(report)
    errors, summary = report.error_rows(), report.summary_rows()
    print(format_table(errors, err_cols, title="tracking errors: ours (this simulator) and the "
                       "thesis's published table (Gazebo/RotorS); 'proposed' = rsb"))
    print()
    rates = report.rate_rows()
    if is_tray:
        print()
        print(format_table(rates, rate_columns(), title="velocity and attitude-rate errors: ours "
                           "and the thesis's (real quadrotor); 'proposed' = fsblf"))
    print()
    print(format_table(summary, sum_cols, title="mission outcome per controller"))
    for f in report.flights:
        print(f"  {f.controller}: {f.result.outcome}")
        for d in f.drops:
            print(f"    {d.target} released at {d.release_time:g} s landed at "
                  f"({d.landing.point[0]:.2f}, {d.landing.point[1]:.2f}) m: miss "
                  f"{d.miss_distance:.3f} m from the {'moving tray' if is_tray else 'target'}'s "
                  f"centre ({'on' if d.hit else 'off'} target)")
        for name, tr in f.drop_transient.items():
            print(f"    after releasing {name}: largest altitude error {tr['max_excursion']:+.3f} m, "
                  f"back inside ±{tr['band']:g} m for good after {tr['settle_time']:.2f} s")
    print()
    for f in report.flights:
        for line in f.assumptions.lines():
            print(line)
    out = args.out
    paths = [write_csv(out / "errors.csv", errors, err_cols),
             write_csv(out / "rate_errors.csv", rates, rate_columns()),
             write_csv(out / "summary.csv", summary, sum_cols),
             write_json(out / "report.json", report.as_dict())]
    paths += write_mission_figures(report, out)
    return [str(p) for p in paths]


STUDIES: dict[str, Study] = {
    "pipe": Study("chapter 3, scenario 1: through two pipes with payloads B1, B2 and 2 m/s wind "
                  "(RSB vs SMC by default)", _run_mission, default_duration=None),
    "ring": Study("chapter 3, scenario 2: two laps through four rings with B1 then B2, wind at "
                  "45 deg (RSB vs SMC by default)", _run_mission, default_duration=None),
    "tray": Study("chapter 4 experiment: follow a ground robot under 60 Hz motion capture, drop "
                  "0.3 kg into its tray at t = 37 s (full-state BLF vs SMC by default)",
                  _run_mission, default_duration=None),
    "manipulator-sym": Study(
        "chapter 2, symmetric bounds: 2-DoF arm, q_d = sin t, |z| < 0.06 rad, BLF vs matched PID",
        _run_manip_sym),
    "manipulator-asym": Study(
        "chapter 2, asymmetric bounds: q_d = -0.02 + sin t, -0.06 < z < 0.1 rad, BLF vs matched "
        "PID, plus the (K1, K2) gain study (writes errors.* and gain_study.*)",
        _run_manip_asym),
}


# --- parser --------------------------------------------------------------------------------
class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse's own exit(2) keeps the usage line; we return instead
        raise BadInput(f"{self.prog}: {message}")


def _positive_seconds(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--duration must be a number of seconds, got {text!r}")
    if not (v > 0 and v < float("inf")):
        raise argparse.ArgumentTypeError(f"--duration must be > 0 s, got {text!r}")
    return v


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (``blfquad --help``)."""
    p = _Parser(prog="blfquad", description="Barrier-Lyapunov-function controllers: fly the "
                "thesis's studies and write tables and figures.",
                formatter_class=argparse.RawDescriptionHelpFormatter,
                epilog="exit codes: 0 success, 1 failure while running, 2 bad input")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    run = sub.add_parser("run", help="fly a study; print its table; write PNG, CSV and JSON",
                         description="Fly a study, print its table and write figures (PNG) and "
                         "tables (CSV, JSON) into --out.\n\nstudies:\n" + "\n".join(
                             f"  {k:18s} {v.help}" for k, v in STUDIES.items()),
                         formatter_class=argparse.RawDescriptionHelpFormatter)
    run.add_argument("study", metavar="STUDY",
                     help="one of: " + ", ".join(sorted(STUDIES)) + ", or a scenario .toml file")
    run.add_argument("--out", type=Path, default=None,
                     help="output folder (default results/<study>)")
    run.add_argument("--duration", type=_positive_seconds, default=None,
                     help="simulated time, s (default: 20 for the manipulator studies, the "
                     "scenario's own for missions)")
    run.add_argument("--controllers", default=None,
                     help="missions: comma-separated controllers (rsb, smc, geometric, fsblf); "
                     "default the scenario's list")
    run.add_argument("--set", action="append", metavar="KEY=VALUE",
                     help="missions: override a scenario value, e.g. --set gains.rsb.mass=1.33 "
                     "or --set wind.mean=[0,2,0] (repeatable; VALUE is a TOML literal)")
    sub.add_parser("list", help="list the studies")
    from .campaigns.cli import add_commands
    from .report.cli import add_reproduce

    add_commands(sub, _Parser)  # sweep, replay
    add_reproduce(sub, _Parser)  # reproduce
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``blfquad`` command; returns the exit code."""
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args = parser.parse_args(argv)
    except BadInput as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except SystemExit as ex:  # --help
        return int(ex.code or 0) if isinstance(ex.code, int) or ex.code is None else EXIT_BAD_INPUT
    if args.command is None:
        parser.print_help()
        return EXIT_BAD_INPUT
    if args.command == "list":
        for k, v in STUDIES.items():
            print(f"{k:18s} {v.help}")
        return EXIT_OK
    if getattr(args, "func", None) is not None:  # sweep, replay, reproduce
        return args.func(args)
    if args.study.endswith(".toml"):
        study = Study("a scenario file", _run_mission, default_duration=None)
        name = Path(args.study).stem
    elif args.study in STUDIES:
        study, name = STUDIES[args.study], args.study
    else:
        print(f"error: blfquad run: unknown study {args.study!r} (known: "
              f"{', '.join(sorted(STUDIES))}, or a .toml scenario file)", file=sys.stderr)
        return EXIT_BAD_INPUT
    if study.run is not _run_mission and (args.controllers or args.set):
        print(f"error: --controllers and --set apply to missions, not {args.study}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.duration is None:
        args.duration = study.default_duration
    if args.out is None:
        args.out = Path("results") / name
    try:
        if args.out.exists() and not args.out.is_dir():
            raise BadInput(f"--out {args.out} exists and is not a folder")
        paths = study.run(args)
    except (BadInput, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Exception as err:  # a failure while flying or writing: no traceback for users
        print(f"error: {args.study} failed: {type(err).__name__}: {err}", file=sys.stderr)
        return EXIT_FAILURE
    print("wrote " + ", ".join(paths))
    return EXIT_OK


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
