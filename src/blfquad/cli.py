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
import gc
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
def _run_manipulator(args) -> list[str]:
    from .studies import manipulator as M
    from .studies.outputs import manipulator_text, write_manipulator_outputs

    if args.study == "manipulator-sym":
        study, gains = M.symmetric_study(duration=args.duration), None
    else:
        study = M.asymmetric_study(duration=args.duration)
        gains = M.gain_study(duration=args.duration)
    files = write_manipulator_outputs(study, args.out, gains)
    print(manipulator_text(study, files))
    return [str(p) for p in files.files]


# --- quadrotor missions (chapters 3 and 4) -----------------------------------------------------
def _controller_list(text: str | None) -> list[str] | None:
    """``--controllers a,b`` as a list (None: the mission's own); unknown or empty is bad input."""
    from .controllers.registry import QUADROTOR_CONTROLLERS

    if text is None:
        return None
    names = [c.strip() for c in text.split(",")]
    if not all(names):
        raise BadInput(f"--controllers: empty name in {text!r} (known: "
                       f"{sorted(QUADROTOR_CONTROLLERS)})")
    unknown = [c for c in names if c not in QUADROTOR_CONTROLLERS]
    if unknown:
        raise BadInput(f"--controllers: unknown {unknown} (known: {sorted(QUADROTOR_CONTROLLERS)})")
    return names


def _load(args):
    """The mission ``args.study`` in reading ``args.reading`` with the user's ``--overrides``
    files and ``--set`` values over it: ``(mission, reading)`` (a problem with a ``--set``
    value names the option)."""
    from .config import ConfigError, user_overrides
    from .studies.readings import load_reading

    overrides = user_overrides(args.overrides, args.set)
    if getattr(args, "duration", None) is not None:
        overrides["duration"] = args.duration
    if args.study.endswith(".toml"):
        path = Path(args.study)
        if not path.exists():
            raise BadInput(f"scenario file {args.study} does not exist")
        if path.is_dir():
            raise BadInput(f"scenario file {args.study} is a folder, not a scenario file")
        if not path.is_file():
            raise BadInput(f"scenario file {args.study} is not a regular file (a FIFO, socket "
                           f"or device)")
    try:
        return load_reading(args.study, args.reading or "designed", overrides)
    except ConfigError as err:
        raise ConfigError(_name_the_set_option(str(err), args.set or [])) from None


def _run_mission(args) -> list[str]:
    from .analysis.tables import terminal_width, wrap_text
    from .studies import fly_mission, mission_text, write_mission_outputs

    animate = getattr(args, "animate", None)
    if animate is not None:  # refused before flying: a suffix, ffmpeg, the target
        from .analysis.animation import check_animation_target

        check_animation_target(animate)
    mission, reading = _load(args)
    controllers = _controller_list(args.controllers)
    width = terminal_width()
    print(wrap_text(f"{mission.name}: {mission.spec.description} ({mission.spec.duration:g} s, "
                    f"controllers {', '.join(controllers or mission.spec.controllers)})",
                    width, indent=0, hang=2))
    print(wrap_text(f"reading: {reading.key} ({reading.title})"
                    + (": " + "; ".join(reading.changes) if reading.changes else ""),
                    width, indent=0, hang=2))
    with _flight_progress(mission.name, controllers):
        report = fly_mission(mission, controllers)
    files = write_mission_outputs(report, args.out)
    print(mission_text(report, files.tables))
    written = [str(p) for p in files.files]
    if animate is not None:
        from .analysis.animation import MAX_FRAMES, animate_mission

        print(f"animating the flight (at most {MAX_FRAMES} frames) ...", flush=True)
        written.append(str(animate_mission(report, animate)))
    return written


def _flight_progress(name: str, controllers):
    """Progress on stderr while a mission flies: each compile on a first run (with an estimate
    for the packaged missions flown with their own controllers) and, for flights that take more
    than a few seconds, the simulated time flown (:mod:`blfquad.progress`)."""
    import contextlib

    from .background import idle_core
    from .progress import CompileWatch, FlightLine, load_profile, machine_factor, planned
    from .sim.engine import compiled_beside
    from .sim.simulate import watch_flights
    from .thesis.cli import compiled_cache_present

    stack = contextlib.ExitStack()
    if not compiled_cache_present():
        profile = load_profile()
        kind = {"pipe": "waypoints", "ring": "waypoints", "tray": "tray"}.get(name)
        plan = planned(profile, [kind]) if kind and controllers is None else []
        print("compiling (first run only) ...", file=sys.stderr, flush=True)
        stack.enter_context(CompileWatch(plan, machine_factor(profile), file=sys.stderr,
                                         beside=compiled_beside, share=2 if idle_core() else 1))
    stack.enter_context(watch_flights(FlightLine(sys.stderr), every=1.0))
    return stack


def _run_design(args) -> int:
    """``blfquad design``: the designed reading of a mission (its gains, with their margins) and
    (``--write``) the overrides file that ``run``, ``sweep`` and ``reproduce`` take."""
    from .analysis.tables import terminal_width, wrap_text
    from .config import ConfigError, user_overrides
    from .studies.design import write_toml
    from .studies.readings import designed

    try:
        overrides = user_overrides(args.overrides, args.set)
        try:
            r = designed(args.study, overrides, _robust_names(args.controllers))
        except ConfigError as err:
            raise ConfigError(_name_the_set_option(str(err), args.set or [])) from None
        width = terminal_width()
        if r.design is not None:
            print("\n".join(wrap_lines(r.design.text(), width)))
        for c in r.changes:
            print(wrap_text(c, width, indent=0, hang=2, lead="changed: "))
        if args.write:
            path = write_toml(args.write, r.overrides)
            print(f"wrote {path} (fly it: blfquad run {args.study} --reading thesis "
                  f"--overrides {path})")
    except (BadInput, ConfigError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return EXIT_OK


def _robust_names(text: str | None) -> list[str] | None:
    """``--controllers`` of ``blfquad design``: robust laws only (the others have no ε)."""
    from .controllers import registry
    from .controllers.robust import RobustLaw

    names = _controller_list(text)
    if names is None:
        return None
    other = [n for n in names if not issubclass(registry.QUADROTOR_CONTROLLERS[n], RobustLaw)]
    if other:
        laws = [n for n, c in registry.QUADROTOR_CONTROLLERS.items() if issubclass(c, RobustLaw)]
        raise BadInput(f"--controllers: {other} are not robust laws: nothing to design (robust "
                       f"laws: {laws})")
    return names


def _run_feasibility(args) -> int:
    """``blfquad feasibility``: the pre-flight rotor-limit check of a mission's controllers."""
    import json

    from .analysis.feasibility import FeasibilityError, check_feasibility, feasibility_text
    from .atomic import atomic_write_text, check_writable
    from .config import ConfigError
    from .studies import build_controller

    if args.campaign:
        return _run_preflight(args)
    if args.results is not None or args.runs is not None:
        print("error: --results and --runs need --campaign (MISSION is then a campaign)",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        if args.json is not None:  # an unwritable or non-file target: refused before the work
            check_writable(args.json, "--json")
        mission, _ = _load(args)
        names = _controller_list(args.controllers) or list(mission.spec.controllers)
        reports = []
        for name in names:
            rep = check_feasibility(mission, build_controller(mission, name), rate=args.rate,
                                    name=name)
            print(feasibility_text(rep) + "\n")
            reports.append(rep.as_dict())
        if args.json is not None:
            path = atomic_write_text(args.json, json.dumps(reports, indent=2, default=float))
            print(f"wrote {path}")
    except (BadInput, ConfigError, FeasibilityError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as err:  # the machine, not the input (a disk filled meanwhile)
        print(f"error: cannot write {err.filename or args.json}: {err.strerror or err}",
              file=sys.stderr)
        return EXIT_FAILURE
    return EXIT_OK


def _run_crazyflie_app(args) -> int:
    """``blfquad crazyflie-app``: write a mission's robust law as a Crazyflie out-of-tree app;
    with ``--check``, first fly the mission through the app's ``controllerOutOfTree``."""
    from . import __version__
    from .adapters import crazyflie_app as A
    from .atomic import results_folder
    from .config import ConfigError
    from .controllers import c_law
    from .controllers.robust import RobustLaw
    from .studies import build_controller

    try:
        mission, reading = _load(args)
        law = build_controller(mission, args.controller)
        if not isinstance(law, RobustLaw):
            raise BadInput(f"--controller {args.controller}: not a robust law (the app flies "
                           f"rsb, fsblf, smc or the nominal laws)")
        provenance = (f"Mission {mission.spec.name} ({args.reading or 'designed'} reading), "
                      f"controller {args.controller}, blfquad {__version__}.")
        if args.check:
            print(A.check_text(A.check_app(mission, law, provenance, args.firmware)))
        with results_folder(args.out, "FOLDER"):  # nothing in it written through a link
            paths = A.write_app(Path(args.out), law, provenance)
    except (BadInput, ConfigError, ValueError, A.FirmwareError, c_law.CLawError) as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(f"wrote the app ({len(paths)} files) to {args.out}: {args.out}/README.md says how to "
          f"build and flash it")
    return EXIT_OK


def _run_preflight(args) -> int:
    """``blfquad feasibility CAMPAIGN --campaign``: the pre-flight check of each run of a
    campaign, and with ``--results`` its agreement with the flights."""
    import json

    from .analysis.feasibility import FeasibilityError
    from .atomic import atomic_write_text, check_writable
    from .campaigns.preflight import confusion, confusion_text, preflight
    from .campaigns.spec import load_campaign
    from .config import ConfigError, user_overrides

    try:
        if args.json is not None:
            check_writable(args.json, "--json")
        changes: dict = {}
        names = _controller_list(args.controllers)
        if names:
            changes["controllers"] = names
        if args.reading is not None:
            changes["reading"] = args.reading
        overrides = user_overrides(args.overrides, args.set)
        try:
            campaign = load_campaign(args.study, changes=changes, overrides=overrides)
        except ConfigError as err:
            raise ConfigError(_name_the_set_option(str(err), args.set or [])) from None
        rows = preflight(campaign, runs=args.runs, rate=args.rate)
        out: dict = {"runs": rows}
        if args.results is not None:
            mats = confusion(rows, args.results)
            print(confusion_text(mats))
            out["confusion"] = [m.as_dict() for m in mats]
        else:
            for r in rows:
                print(f"run {r['run']:4d} {r['controller']}: "
                      f"{'; '.join(r['reasons']) if r['flagged'] else 'no flag'}")
        if args.json is not None:
            path = atomic_write_text(args.json, json.dumps(out, indent=2, default=float))
            print(f"wrote {path}")
    except (BadInput, ConfigError, FeasibilityError, ValueError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as err:
        print(f"error: cannot write {err.filename or args.json}: {err.strerror or err}",
              file=sys.stderr)
        return EXIT_FAILURE
    return EXIT_OK


def _name_the_set_option(message: str, sets: list[str]) -> str:
    """A problem with a value given by ``--set KEY=VALUE`` names the option, not the file."""
    out = []
    for line in message.splitlines():
        source, sep, rest = line.partition(": ")
        for item in sets:
            key = item.partition("=")[0]
            field = rest.partition(" ")[0].rstrip(":")
            if sep and (field == key or key.startswith(field + ".") or
                        field.startswith(key + ".")):
                line = f"--set {item}: {rest} (in {source})"
                break
        out.append(line)
    return "\n".join(out)


STUDIES: dict[str, Study] = {
    "pipe": Study("chapter 3, scenario 1: through two pipes with payloads B1, B2 and 2 m/s wind "
                  "(RSB vs SMC by default)", _run_mission, default_duration=None),
    "ring": Study("chapter 3, scenario 2: two laps through four rings with B1 then B2, wind at "
                  "45 deg (RSB vs SMC by default)", _run_mission, default_duration=None),
    "tray": Study("chapter 4 experiment: follow a ground robot under 60 Hz motion capture, drop "
                  "0.3 kg into its tray at t = 37 s (full-state BLF vs SMC by default)",
                  _run_mission, default_duration=None),
    "slung": Study("a 0.2 kg load on a 0.5 m cable: picked from the ground, carried through a "
                   "ring, lowered onto a target (issue #26; RSB, geometric, SMC)", _run_mission,
                   default_duration=None),
    "manipulator-sym": Study(
        "chapter 2, symmetric bounds: 2-DoF arm, q_d = sin t, |z| < 0.06 rad, BLF vs matched PID",
        _run_manipulator),
    "manipulator-asym": Study(
        "chapter 2, asymmetric bounds: q_d = -0.02 + sin t, -0.06 < z < 0.1 rad, BLF vs matched "
        "PID, plus the (K1, K2) gain study (writes errors.* and gain_study.*)",
        _run_manipulator),
}


# --- parser --------------------------------------------------------------------------------
class LineFormatter(argparse.RawDescriptionHelpFormatter):
    """argparse's help layout at the terminal's width (``COLUMNS``, 80 when not a terminal),
    descriptions and epilogs kept line by line as written but each line longer than the width
    wrapped, its continuation lines under its text (a ``name   text`` line: under the text)."""

    def __init__(self, prog, **kwargs):
        from .analysis.tables import terminal_width

        kwargs.setdefault("width", terminal_width(80) - 2)
        super().__init__(prog, **kwargs)

    def _fill_text(self, text, width, indent):
        return "\n".join(wrap_lines(text, width, indent))


def wrap_lines(text: str, width: int, indent: str = "") -> list[str]:
    """``text``'s lines, each longer than ``width`` wrapped at spaces; a continuation is
    indented to where the line's text starts (after its leading spaces and, in a
    ``name   text`` line, after the first run of two or more spaces; an indented line's
    continuation two spaces deeper)."""
    import re
    import textwrap

    out = []
    for line in text.splitlines():
        line = indent + line
        if len(line) <= width:
            out.append(line.rstrip())
            continue
        m = re.match(r"(\s*\S+\s{2,})", line)
        lead = len(line) - len(line.lstrip())
        hang = len(m.group(1)) if m and len(m.group(1)) < width // 2 else lead + 2 * (lead > 0)
        out += textwrap.wrap(line, width, subsequent_indent=" " * hang,
                             break_on_hyphens=False) or [""]
    return out


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        if kwargs.get("formatter_class") in (None, argparse.HelpFormatter,
                                             argparse.RawDescriptionHelpFormatter):
            kwargs["formatter_class"] = LineFormatter
        super().__init__(*args, **kwargs)

    def error(self, message):  # argparse's own exit(2) keeps the usage line; we return instead
        raise BadInput(f"{self.prog}: {message}")


def _positive(flag: str, quantity: str, unit: str):
    """An argparse ``type``: a finite number > 0 for ``flag``, else an error naming the flag."""
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{flag} must be a number of {quantity}, got "
                                             f"{text!r}") from None
        if not (v > 0 and v < float("inf")):
            raise argparse.ArgumentTypeError(f"{flag} must be > 0 {unit}, got {text!r}")
        return v

    return parse


def _positive_int(flag: str):
    """An argparse ``type``: an integer >= 1 for ``flag``, else an error naming the flag."""
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{flag} must be an integer, got {text!r}") from None
        if v < 1:
            raise argparse.ArgumentTypeError(f"{flag} must be >= 1, got {text!r}")
        return v

    return parse


#: why ``run`` flies the designed reading unless told otherwise (its --help says it)
READING_HELP = ("which gains to fly: 'designed' (default: chosen before flying by the rule of "
                "docs/design.md, the reading in which the laws keep their bounds) or 'thesis' "
                "(the thesis's printed values, exactly as printed: on our vehicle they leave "
                "their bounds within a second, docs/chapter3_findings.md)")


def _reading_options(p) -> None:
    """``--reading`` and ``--overrides`` of the mission commands."""
    p.add_argument("--reading", choices=("designed", "thesis"), default=None,
                   help=READING_HELP)
    p.add_argument("--overrides", action="append", metavar="FILE", default=[],
                   help="a TOML file of mission values (e.g. from `blfquad design --write`) "
                   "merged over the reading, before --set (repeatable)")


def build_parser(only: str | None = "*") -> argparse.ArgumentParser:
    """The argument parser (``blfquad --help``).

    ``only``: build the options of that command alone, and of none for None; every command is
    listed with its one-line help either way.  ``main`` builds only the command it runs, so a
    command (and ``--help``) imports what its own options name (the controllers, the campaigns,
    the thesis's studies) and not the others'.  Default every command's."""
    p = _Parser(prog="blfquad", description="Barrier-Lyapunov-function controllers: fly the "
                "thesis's studies and write tables and figures.",
                formatter_class=argparse.RawDescriptionHelpFormatter,
                epilog="exit codes: 0 success, 1 failure while running, 2 bad input")
    from . import __version__

    p.add_argument("--version", action="version", version=f"blfquad {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, (help_line, fill) in _commands().items():
        parser = sub.add_parser(name, help=help_line)
        if fill is not None and only in ("*", name):
            fill(parser)
    return p


def _commands() -> dict[str, tuple[str, Callable[[argparse.ArgumentParser], None] | None]]:
    """Each command: its one-line help and what adds its options (in ``--help``'s order)."""
    from .campaigns.cli import REPLAY_HELP, SWEEP_HELP, fill_replay, fill_sweep
    from .thesis.cli import REPRODUCE_HELP, fill_reproduce

    return {
        "run": ("fly a study; print its table; write PNG, CSV and JSON", _fill_run),
        "list": ("list the studies", None),
        "feasibility": ("pre-flight check of a mission against the rotor limits: margins and "
                        "each bound's feasible fraction (no flight)", _fill_feasibility),
        "design": ("the designed reading's gains of a mission and their margins, chosen before "
                   "any flight; --write saves them as overrides", _fill_design),
        "crazyflie-app": ("write a mission's robust law as a Crazyflie out-of-tree controller "
                          "app (docs/crazyflie.md)", _fill_crazyflie_app),
        "sweep": (SWEEP_HELP, fill_sweep),
        "replay": (REPLAY_HELP, fill_replay),
        "reproduce": (REPRODUCE_HELP, fill_reproduce),
    }


def _command_word(argv: Sequence[str]) -> str | None:
    """The command ``argv`` names (its first word that is not an option: ``blfquad``'s own
    options take no value), None if none or not a command."""
    word = next((a for a in argv if not a.startswith("-")), None)
    return word if word in _commands() else None


def _fill_run(run: argparse.ArgumentParser) -> None:
    run.description = ("Fly a study, print its table and write figures (PNG) and tables (CSV, "
                       "JSON) into --out.\n\nstudies:\n" + "\n".join(
                           f"  {k:18s} {v.help}" for k, v in STUDIES.items()))
    run.add_argument("study", metavar="STUDY",
                     help="one of: " + ", ".join(sorted(STUDIES)) + ", or a scenario .toml file")
    run.add_argument("--out", default=None,
                     help="output folder (default results/<study>)")
    run.add_argument("--duration", type=_positive("--duration", "seconds", "s"), default=None,
                     help="simulated time, s (default: 20 for the manipulator studies, the "
                     "scenario's own for missions)")
    from .controllers.registry import QUADROTOR_CONTROLLERS

    run.add_argument("--controllers", default=None,
                     help="missions: comma-separated controllers (" +
                     ", ".join(QUADROTOR_CONTROLLERS) + "); default the scenario's list")
    run.add_argument("--set", action="append", metavar="KEY=VALUE",
                     help="missions: override a scenario value, e.g. --set gains.rsb.mass=1.33 "
                     "or --set wind.mean=[0,2,0] (repeatable; VALUE is a TOML literal)")
    _reading_options(run)
    from .analysis.animation import FPS, MAX_FRAMES

    run.add_argument("--animate", metavar="FILE", default=None,
                     help=f"missions: also write the 3D flight (paths, the position bounds "
                     f"around the reference, obstacles, payload events) as an animation: .gif, "
                     f"or .mp4 with ffmpeg on PATH; at most {MAX_FRAMES} frames at {FPS} per "
                     f"second")


def _fill_feasibility(feas: argparse.ArgumentParser) -> None:
    feas.description = ("Evaluate each controller's law along the mission's reference and at its "
                        "error bounds, map the demand to rotor speeds and print the margins and "
                        "the share of each bound usable before the rotors saturate, the start "
                        "transient under the vehicle's allocation and the loop-gain margin "
                        "(blfquad.analysis.feasibility says what it covers). With --campaign, "
                        "each run of a campaign is checked (no flight) and --results compares "
                        "the flags with its flights.")
    feas.add_argument("study", metavar="MISSION", help="pipe, ring, tray or a scenario .toml file "
                      "(with --campaign: a packaged campaign or a campaign .toml)")
    feas.add_argument("--campaign", action="store_true",
                      help="MISSION is a campaign: check each of its runs with the run's own "
                      "start, payloads, wind and gains (blfquad.campaigns.preflight)")
    feas.add_argument("--results", default=None, metavar="DIR",
                      help="with --campaign: a finished sweep's --out folder (runs.parquet); "
                      "print the flagged/not x failed/flew matrix per controller and the "
                      "reasons the flags name")
    feas.add_argument("--runs", type=_positive_int("--runs"), default=None,
                      help="with --campaign: check the first N runs (default the campaign's)")
    feas.add_argument("--controllers", default=None,
                      help="comma-separated wrench-level controllers (default the mission's list)")
    feas.add_argument("--set", action="append", metavar="KEY=VALUE",
                      help="override a mission value, as for `blfquad run`")
    _reading_options(feas)
    feas.add_argument("--rate", type=_positive("--rate", "Hz", "Hz"), default=2.0,
                      help="reference samples per second, Hz (default 2)")
    feas.add_argument("--json", default=None, metavar="PATH", help="also write the reports here")
    feas.set_defaults(func=_run_feasibility)


def _fill_design(des: argparse.ArgumentParser) -> None:
    des.description = ("Choose the robust laws' boundary layers (and the nominal model and "
                       "attitude error) of a mission from what is known before flying: the "
                       "vehicle, its mass range over the payload phases, the control and sensor "
                       "rates, the latency, the bounds and the disturbance bounds, by the "
                       "discrete-time loop model and the margin of docs/design.md. Nothing is "
                       "flown.")
    des.add_argument("study", metavar="MISSION", help="pipe, ring, tray or a scenario .toml file")
    des.add_argument("--controllers", default=None,
                     help="comma-separated controllers to design (default the mission's list)")
    des.add_argument("--set", action="append", metavar="KEY=VALUE",
                     help="override a mission value first (e.g. --set rates.control=100)")
    des.add_argument("--overrides", action="append", metavar="FILE", default=[],
                     help="a TOML file of mission values merged first (repeatable)")
    des.add_argument("--write", default=None, metavar="FILE",
                     help="write the designed values as an overrides file (TOML) that run, "
                     "sweep and reproduce take with --overrides")
    des.set_defaults(func=_run_design)


def _fill_crazyflie_app(app: argparse.ArgumentParser) -> None:
    app.description = ("Write the folder of a Crazyflie firmware out-of-tree controller app "
                       "flying a mission's robust BLF law in C (float32) with the gains of the "
                       "reading: copy it into a firmware checkout, build and flash it (its "
                       "README.md). --check first builds the app against a firmware tree's "
                       "headers and flies the mission through the app's controllerOutOfTree "
                       "beside the C law.")
    app.add_argument("out", metavar="FOLDER", help="the app folder to write (new or empty, or "
                     "an app written before)")
    app.add_argument("--mission", dest="study", default="crazyflie",
                     help="the mission whose law to write (default crazyflie)")
    app.add_argument("--controller", default="rsb",
                     help="the robust law: rsb (default), fsblf, smc, blf-nominal, ...")
    _reading_options(app)
    app.add_argument("--set", action="append", metavar="KEY=VALUE",
                     help="override a mission value first (e.g. --set rates.control=1000)")
    app.add_argument("--check", action="store_true",
                     help="fly the mission through the app first (needs a firmware tree)")
    app.add_argument("--firmware", default=None, metavar="PATH",
                     help="the firmware tree for --check (default $CRAZYFLIE_FIRMWARE)")
    app.set_defaults(func=_run_crazyflie_app)


EXIT_INTERRUPTED = 130


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``blfquad`` command; returns the exit code.

    Ctrl-C anywhere ends with one line and exit code 130 (a sweep keeps its finished chunks).
    As the command (``argv`` None: reading ``sys.argv``), a Ctrl-C once the work has ended
    (while the process exits: worker pools, caches) is ignored: the exit code is the work's,
    not a death by SIGINT with no message.
    """
    import signal

    _one_blas_thread()
    # Ctrl-C raises KeyboardInterrupt as Python's own handler does, and is remembered: a library
    # that turns it into an error of its own (pydantic building a schema while the command
    # imports wraps it in a SchemaError) still ends the command as an interrupt
    hits: list[int] = []

    def on_sigint(signum, frame):
        hits.append(signum)
        raise KeyboardInterrupt

    ours = _in_main_thread() and signal.getsignal(signal.SIGINT) is signal.default_int_handler
    if ours:
        signal.signal(signal.SIGINT, on_sigint)
    try:
        code = _main(argv)
    except Exception:
        if not hits:
            raise
        code = _interrupted()
    except KeyboardInterrupt:
        code = _interrupted()
    finally:
        if ours:
            signal.signal(signal.SIGINT, signal.default_int_handler)
    if argv is None and _in_main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        # the process ends now: Python's last collections at exit would walk the whole heap
        # (the compiled laws, a reproduce's figures) for 0.7-0.9 s; the command's files are
        # written and closed, and what holds a resource is released by reference counts
        gc.freeze()
    return code


def _interrupted() -> int:
    print("interrupted (Ctrl-C)", file=sys.stderr)
    return EXIT_INTERRUPTED


def _one_blas_thread() -> None:
    """Give OpenBLAS one thread in this command (and in the campaign workers it starts, which
    inherit it), unless the user set ``OPENBLAS_NUM_THREADS`` or NumPy is already loaded.

    The command's linear algebra is small matrices (the design rule's 4×4 to 6×6 matrix
    exponentials and solves), where OpenBLAS's threads only add hand-overs; on a busy machine
    the hand-over waits for a descheduled thread: on this 2-core machine at load 5, one 6×6
    ``scipy.linalg.solve`` took 5.4 ms with the default threads and 18 µs with one, and
    designing the pipe mission (``blfquad sweep pipe``'s first step) 17.6 s against 4.0 s.
    Campaign workers are one process per core already.
    """
    import os

    if "numpy" not in sys.modules:  # OpenBLAS reads it when it is loaded
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def _in_main_thread() -> bool:
    """True in the main thread (the only one that may set a signal handler)."""
    import threading

    return threading.current_thread() is threading.main_thread()


def early_beside(argv: Sequence[str]):
    """For ``blfquad reproduce``: its second process (:class:`~blfquad.background.Beside`),
    started before this process imports the laws, SciPy and matplotlib (about 1.7 s here), so
    that it imports them meanwhile on the idle core; its first calls are the designed readings.

    None for another command, ``--help``, ``--reading thesis`` (nothing to design), no idle
    core, or where the design's compiled kernel has no index in Numba's cache (a first run:
    both processes would compile it; ``run_reproduce`` checks the index against the source once
    imported and stops the process if it is stale)."""
    from ._cache import PACKAGE, index_present

    words = set(argv)
    if (argv[:1] != ["reproduce"] or words & {"-h", "--help", "--reading=thesis"}
            or any(a == "--reading" and b == "thesis" for a, b in zip(argv, argv[1:]))
            or not index_present(PACKAGE / "controllers" / "design.py", "_payload_kernel")):
        return None
    from .background import Beside, import_modules

    beside = Beside()
    if not beside.active:
        return None
    beside.submit(import_modules, "blfquad.studies.readings", "blfquad.studies.outputs")
    return beside


def _main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    beside = early_beside(argv)  # before the imports: its process imports them meanwhile
    try:
        return _command(argv, beside)
    finally:
        if beside is not None:
            beside.close()


def _command(argv: list[str], beside) -> int:
    command = _command_word(argv)
    if command not in (None, "list"):  # (its module imports every law: not for --help)
        from .adapters.crazyflie_firmware import register_if_configured

        register_if_configured()  # cf-pid, ... with a firmware tree (docs/crazyflie.md)
    parser = build_parser(command)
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
        from .analysis.tables import terminal_width

        for line in wrap_lines("\n".join(f"{k:18s} {v.help}" for k, v in STUDIES.items()),
                               terminal_width(80)):
            print(line)
        return EXIT_OK
    if getattr(args, "func", None) is not None:  # sweep, replay, reproduce
        args.beside = beside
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
    if study.run is not _run_mission and (args.controllers or args.set or args.overrides
                                          or args.reading or args.animate):
        print(f"error: --controllers, --set, --overrides, --reading and --animate apply to "
              f"missions, not {args.study}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.duration is None:
        args.duration = study.default_duration
    if args.out is None:
        args.out = Path("results") / name
    elif not args.out.strip():
        print("error: --out: empty path (give a folder, e.g. --out results/mine)",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    else:
        args.out = Path(args.out)
    from .atomic import results_folder

    try:
        with results_folder(args.out):  # checked first; nothing under it written via a link
            paths = study.run(args)
    except (BadInput, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as err:
        from .campaigns.cli import environment_error

        print(f"error: {environment_error(err)}", file=sys.stderr)
        return EXIT_FAILURE
    except Exception as err:  # a failure while flying or writing: no traceback for users
        print(f"error: {args.study} failed: {type(err).__name__}: {err}", file=sys.stderr)
        return EXIT_FAILURE
    from .analysis.tables import terminal_width, wrap_text

    print(wrap_text(", ".join(paths), terminal_width(), indent=0, hang=2, lead="wrote "))
    return EXIT_OK


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
