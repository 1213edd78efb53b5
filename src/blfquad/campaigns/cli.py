"""Command-line layer of campaigns: ``blfquad sweep`` and ``blfquad replay``.

``blfquad sweep CAMPAIGN`` flies a Monte Carlo campaign (a packaged campaign such as ``pipe``, a
campaign ``.toml`` file, or a scenario to sweep with ``--vary``), on every local core or on a
Dask cluster (``--scheduler tcp://HOST:PORT``), writes one Parquet row per flight into ``--out``
(resuming what is there), prints the per-controller rates with Wilson intervals and the worst
cases, and writes ``summary.json`` and figures.  ``blfquad replay OUT --seed S --controller C``
flies one run of it again, checks it against its row and draws it.

Exit codes: 0 success, 1 failure while running (a task that kept failing, a run that raised, a
replay that does not match its row), 2 bad input (one line naming the field), 130 interrupted by
Ctrl-C (finished chunks are kept; rerun the same command to resume).

Wiring into the main parser: ``add_commands(subparsers, parser_class)`` registers both
subcommands with a ``func`` default; ``args.func(args)`` returns the exit code.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

EXIT_OK, EXIT_FAILURE, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


class _BadInput(ValueError):
    pass


def _err(msg: str) -> int:
    print(f"error: {msg}", file=sys.stderr)
    return EXIT_BAD_INPUT


def _first_line(err: Exception) -> str:
    text = str(err).strip()
    lines = text.splitlines()
    more = f" (and {len(lines) - 1} more problem(s))" if len(lines) > 1 else ""
    return (lines[0] if lines else type(err).__name__) + more


def _parse_vary(items) -> dict:
    from .distributions import parse_distribution_text

    out = {}
    for item in items or ():
        name, sep, text = item.partition("=")
        if not sep or not name:
            raise _BadInput(f"--vary expects NAME=DISTRIBUTION, got {item!r}")
        try:
            out[name.strip()] = parse_distribution_text(text)
        except ValueError as err:
            raise _BadInput(f"--vary {name.strip()}: {err}") from None
    return out


def _controllers(text, option: str = "--controllers"):
    if text is None:
        return None
    names = [c.strip() for c in text.split(",")]
    if not any(names):
        raise _BadInput(f"{option}: give at least one controller, e.g. rsb,smc")
    if not all(names):
        raise _BadInput(f"{option}: empty name in {text!r}")
    if len(set(names)) != len(names):
        raise _BadInput(f"{option}: {text!r} names a controller twice")
    return names


_SCHEMES = ("tcp", "tls", "ucx", "inproc", "ws", "wss")


def _scheduler(text: str) -> str:
    import re

    m = re.fullmatch(r"([a-z]+)://([^\s/]+)/?", text.strip())
    if not m or m.group(1) not in _SCHEMES:
        raise _BadInput(f"--scheduler {text!r}: expected a Dask scheduler address such as "
                        f"tcp://HOST:8786 (schemes: {', '.join(_SCHEMES)})")
    return text.strip()


def _out_folder(text) -> Path | None:
    if text is None:
        return None
    if not str(text).strip():
        raise _BadInput("--out: empty path (give a folder, e.g. --out results/mine)")
    out = Path(text)
    if out.exists() and not out.is_dir():
        raise _BadInput(f"--out {out} exists and is not a folder")
    return out


def environment_error(err: OSError) -> str:
    """One line for a failure of the machine (not of the input): which path, what to do."""
    import errno

    path = err.filename or "the results folder"
    if err.errno == errno.ENOSPC:
        return (f"no space left on the device writing {path}; free some space and rerun the "
                f"same command to resume (finished chunks are kept)")
    if err.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        return (f"cannot write {path} ({err.strerror}); make its folder writable or choose "
                f"another --out, then rerun to resume (finished chunks are kept)")
    return f"{path}: {err.strerror or err}"


# --- sweep -------------------------------------------------------------------------------------
def _campaign_from_args(args):
    from .spec import load_campaign

    changes = {}
    for key in ("runs", "seed", "chunk_size", "record_rate"):
        v = getattr(args, key, None)
        if v is not None:
            changes[key] = v
    ctrls = _controllers(getattr(args, "controllers", None))
    if ctrls is not None:
        changes["controllers"] = ctrls
    from ..config import user_overrides

    if getattr(args, "reading", None) is not None:
        changes["reading"] = args.reading
    overrides = user_overrides(getattr(args, "overrides", None), getattr(args, "set", None))
    if getattr(args, "duration", None) is not None:
        overrides["duration"] = args.duration
    return load_campaign(args.campaign, changes=changes, vary=_parse_vary(args.vary),
                         overrides=overrides)


def run_sweep(args) -> int:
    """``blfquad sweep``: returns the exit code."""
    from ..atomic import check_results_folder, results_folder
    from ..background import fork_safe
    from ..config import ConfigError
    from .runner import CampaignError, LocalExecutor, run_campaign, start_workers

    try:
        if args.workers is not None and args.workers < 1:
            raise _BadInput(f"--workers must be >= 1, got {args.workers}")
        if args.retries < 0:
            raise _BadInput(f"--retries must be >= 0, got {args.retries}")
        scheduler = _scheduler(args.scheduler) if args.scheduler is not None else None
        # where the workers cannot be forks started after the warm-up (with its imports and
        # compiled code), their imports (1.5 s each) overlap loading and designing the mission
        if not scheduler and not fork_safe():
            start_workers(args.workers)
        out = _out_folder(args.out)
        campaign = _campaign_from_args(args)
        out = check_results_folder(out or Path("results") / "campaigns" / campaign.spec.name)
        executor: LocalExecutor | DaskExecutor
        if scheduler:
            from .dask_runner import DaskExecutor

            executor = DaskExecutor(scheduler, retries=args.retries)
        else:
            executor = LocalExecutor(args.workers, retries=args.retries)
        s = campaign.spec
        m = campaign.mission
        print(f"campaign {s.name}: scenario {m.name} ({m.spec.duration:g} s), {s.runs} runs x "
              f"{len(s.controllers)} controller(s) ({', '.join(s.controllers)}) = "
              f"{s.runs * len(s.controllers)} flights, seed {s.seed}, "
              f"{len(s.vary)} varied parameter(s)")
        print(f"on {executor.description}; results in {out}")
        with results_folder(out):  # checked first; nothing under it written via a link
            report = run_campaign(campaign, out, executor=executor,
                                  progress=not args.no_progress, restart=args.restart)
    except (_BadInput, ConfigError, ValueError) as err:
        return _err(_first_line(err))
    except CampaignError as err:
        print(f"error: {_first_line(err)}", file=sys.stderr)
        return EXIT_FAILURE
    except OSError as err:
        print(f"error: {environment_error(err)}", file=sys.stderr)
        return EXIT_FAILURE
    except KeyboardInterrupt:  # before any flight (while validating)
        print("interrupted before any flight", file=sys.stderr)
        return EXIT_INTERRUPTED
    rate = report.steps_per_second
    if report.flown:
        print(f"flew {report.flown} flight(s) in {report.wall_s:.1f} s "
              f"({report.flown / report.wall_s:.1f} flights/s, {rate:,.0f} vehicle-steps/s; "
              f"the first flight ended {report.first_s:.1f} s in)"
              + (f"; reused {report.reused} already in {out}" if report.reused else ""))
    elif report.reused:
        print(f"all {report.reused} flights were already in {out}")
    for r in report.retries:
        print(f"retried: {r}", file=sys.stderr)
    if report.interrupted:
        print(f"interrupted: kept {report.flights - report.missing} of {report.flights} flights in "
              f"{out}; rerun the same command to resume", file=sys.stderr)
        return EXIT_INTERRUPTED
    if report.failures:
        for f in report.failures:
            print(f"failed: {f}", file=sys.stderr)
        print(f"error: {report.missing} flight(s) missing after retries; rerun the same "
              f"command to retry them", file=sys.stderr)
        return EXIT_FAILURE
    try:
        with results_folder(out):
            return _write_summary(campaign, report.table, out, args)
    except KeyboardInterrupt:
        print(f"interrupted while writing the summary: every flight is in {out}; rerun the same "
              f"command to write it", file=sys.stderr)
        return EXIT_INTERRUPTED
    except OSError as err:
        print(f"error: {environment_error(err)}", file=sys.stderr)
        return EXIT_FAILURE


def _write_summary(campaign, table, out: Path, args) -> int:
    from ..analysis.tables import write_json
    from .summary import format_summary, summarize, write_figures

    s = campaign.spec
    summary = summarize(table, s.controllers, worst_cases=s.summary.worst_cases,
                        replay_source=str(out))
    print()
    print(format_summary(summary))
    paths = [out / "runs.parquet", write_json(out / "summary.json", summary)]
    if not getattr(args, "no_figures", False):
        paths += write_figures(table, out / "figures", s.controllers, bins=s.summary.bins)
    print("\nwrote " + ", ".join(str(p) for p in paths))
    errors = sum(e["outcomes"].get("error", 0) for e in summary["controllers"].values())
    if errors:
        print(f"error: {errors} flight(s) raised instead of flying (outcome 'error' in the "
              f"table, with the message)", file=sys.stderr)
        return EXIT_FAILURE
    return EXIT_OK


# --- replay ------------------------------------------------------------------------------------
#: Columns a replay must reproduce exactly (engine counters; RMS depends on the record rate).
EXACT = ("outcome", "outcome_time_s", "bound_violated", "collided", "drop_missed", "failed",
         "max_peak_ratio", "min_clearance_m")


def run_replay(args) -> int:
    """``blfquad replay``: fly one run of a campaign again; returns the exit code."""
    import numpy as np

    from ..atomic import TargetError, check_results_folder, results_folder
    from ..config import ConfigError
    from .flight import Flyer
    from .runner import MANIFEST, CampaignError, read_results
    from .spec import load_campaign

    try:
        source = Path(args.source)
        _replay_options(args)
        table = None
        if source.is_dir() and (source / MANIFEST).is_file():
            campaign, table = read_results(source)
        else:
            campaign = load_campaign(args.source)
        if (args.seed is None) == (args.run is None):
            raise _BadInput("give exactly one of --seed and --run")
        s = campaign.spec
        ctrls = _controllers(args.controller, "--controller") or s.controllers
        for c in ctrls:
            if c not in s.controllers:
                raise _BadInput(f"--controller: {c!r} is not in the campaign "
                                f"(controllers: {s.controllers})")
        if args.run is not None:
            if args.run < 0:
                raise _BadInput(f"--run must be >= 0, got {args.run}")
            run, seed = args.run, campaign.seed_of(args.run)
        else:
            if args.seed < 0:
                raise _BadInput(f"--seed must be >= 0, got {args.seed}")
            seed, run = args.seed, -1
            if table is not None:
                hits = np.flatnonzero(table.column("seed").to_numpy() == seed)
                if hits.size:
                    run = int(table.column("run")[int(hits[0])].as_py())
        record = args.record_rate or campaign.mission.spec.rates.record
        physics = campaign.mission.spec.rates.physics
        if physics % record:
            raise _BadInput(f"--record-rate {record} Hz does not divide the scenario's "
                            f"rates.physics = {physics} Hz")
        flyer = Flyer(campaign)
    except (_BadInput, ConfigError, ValueError) as err:
        return _err(_first_line(err))
    except CampaignError as err:
        print(f"error: {_first_line(err)}", file=sys.stderr)
        return EXIT_FAILURE
    out = Path(args.out) if args.out else (
        (source if table is not None else Path("results") / "campaigns" / s.name)
        / "replay" / f"seed-{seed}")
    try:
        check_results_folder(out)  # before flying; nothing under it written via a link
    except TargetError as err:
        return _err(_first_line(err))
    with results_folder(out):
        return _replay_flights(flyer, table, source, s.name, seed, run, ctrls, record, out)


def _replay_flights(flyer, table, source, campaign: str, seed: int, run: int, ctrls, record,
                    out: Path) -> int:
    """Fly and draw ``replay``'s flights into ``out`` (a checked results folder)."""
    import numpy as np

    from ..analysis.plots import plot_errors
    from ..analysis.tables import write_json
    from .flight import AXES

    setup = flyer.setup(seed, run=run if run >= 0 else None)
    print(f"replay of campaign {campaign}, run {run if run >= 0 else '?'} (seed {seed}):")
    for name, value in setup.values.items():
        print(f"  {name} = {value:.6g}")
    status = EXIT_OK
    written = []
    for ctrl in ctrls:
        row, res = flyer.fly(run, seed, ctrl, record_rate=record)
        print(f"{ctrl}: {row['outcome']}: {row['message']}")
        print("  peak |e|/bound " + ", ".join(f"{a} {row[f'peak_ratio.{a}']:.3f}" for a in AXES)
              + f"; min clearance {row['min_clearance_m']:.3f} m"
              + "".join(f"; miss {k.split('.', 1)[1]} {v:.3f} m" for k, v in row.items()
                        if k.startswith("miss_m.") and v == v))
        if table is not None:
            stored = _stored_row(table, seed, ctrl)
            if stored is None:
                print(f"  (no row of {ctrl} with seed {seed} in {source})")
            else:
                bad = [k for k in EXACT if not _same(stored[k], row[k])]
                if bad:
                    status = EXIT_FAILURE
                    print(f"  MISMATCH with the campaign's row in {', '.join(bad)}: " + "; ".join(
                        f"{k} stored {stored[k]!r}, replayed {row[k]!r}" for k in bad))
                else:
                    print("  matches the campaign's row (outcome, peak ratios, clearance, drops)")
        if res is not None and res.n:
            deg = float(np.degrees(1.0))
            for comps, unit, scale, tag in (((0, 1, 2), "m", 1.0, "position"),
                                            ((3, 4, 5), "deg", deg, "attitude")):
                p = out / f"{ctrl}-{tag}-errors.png"
                plot_errors([(ctrl, res)], names=list(AXES), unit=unit, scale=scale,
                            components=comps, path=p,
                            title=f"{campaign} seed {seed}, {ctrl}: {row['outcome']}")
                written.append(p)
        written.append(write_json(out / f"{ctrl}-row.json", row))
    print("wrote " + ", ".join(str(p) for p in written))
    return status


def _replay_options(args) -> None:
    if args.record_rate is not None and args.record_rate <= 0:
        raise _BadInput(f"--record-rate must be > 0 Hz, got {args.record_rate}")
    if args.out is not None:
        _out_folder(args.out)


def _stored_row(table, seed: int, ctrl: str):
    import numpy as np

    seeds = table.column("seed").to_numpy()
    ctrls = np.asarray(table.column("controller").to_pylist())
    hits = np.flatnonzero((seeds == seed) & (ctrls == ctrl))
    if not hits.size:
        return None
    i = int(hits[0])
    return {c: table.column(c)[i].as_py() for c in table.column_names}


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and a != a and b != b:
        return True
    return a == b


# --- parsers -----------------------------------------------------------------------------------
def _positive_seconds(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--duration must be a number of seconds, got {text!r}") from None
    if not 0 < v < float("inf"):
        raise argparse.ArgumentTypeError(f"--duration must be > 0 s, got {text!r}")
    return v


#: The commands' one-line help, listed by ``blfquad --help`` without building their options.
SWEEP_HELP = ("Monte Carlo campaign: rates of bound violations, collisions and missed drops per "
              "controller")
REPLAY_HELP = "fly one run of a campaign again (by its seed) and draw it"


def add_commands(subparsers, parser_class=argparse.ArgumentParser) -> None:
    """Register ``sweep`` and ``replay`` on ``subparsers`` (each with a ``func`` default)."""
    raw = argparse.RawDescriptionHelpFormatter  # (the main CLI's parsers wrap it to the width)
    fill_sweep(subparsers.add_parser("sweep", help=SWEEP_HELP, formatter_class=raw))
    fill_replay(subparsers.add_parser("replay", help=REPLAY_HELP, formatter_class=raw))


def fill_sweep(sw: argparse.ArgumentParser) -> None:
    """The options of ``sweep`` on its parser ``sw`` (``func=run_sweep``)."""
    from .parameters import parameter_help
    from .spec import packaged_campaigns

    sw.description = (
        "Fly a Monte Carlo campaign: a packaged campaign ("
        + ", ".join(packaged_campaigns()) + "), a campaign "
        ".toml file, or a scenario to sweep with --vary. Every sampled run is flown by every "
        "controller, on every local core or on a Dask cluster (--scheduler); one Parquet row per "
        "flight goes into --out (rerun to resume), then the per-controller rates with Wilson "
        "intervals, the worst cases (with the seed to replay) and figures."
        "\n\nvaried parameters (--vary NAME=DIST, DIST "
        "one of 0.5, uniform:LOW,HIGH, loguniform:LOW,HIGH, normal:MEAN,STD[,LOW,HIGH], "
        "choice:A,B,...):\n" + parameter_help())
    sw.epilog = "exit codes: 0 success, 1 failure while running, 2 bad input, 130 interrupted"
    sw.add_argument("campaign", metavar="CAMPAIGN",
                    help="packaged campaign (e.g. pipe, ring, tray), campaign .toml, or a "
                    "scenario to sweep")
    sw.add_argument("--runs", type=int, help="sampled conditions (each flown by every controller)")
    sw.add_argument("--controllers", help="comma-separated, e.g. rsb,smc,geometric")
    sw.add_argument("--seed", type=int, help="campaign seed")
    sw.add_argument("--vary", action="append", metavar="NAME=DIST",
                    help="add or replace a varied parameter (repeatable)")
    sw.add_argument("--set", action="append", metavar="KEY=VALUE",
                    help="override a scenario value (TOML literal), e.g. --set gains.rsb.mass=1.4")
    sw.add_argument("--overrides", action="append", metavar="FILE", default=[],
                    help="a TOML file of scenario values (e.g. from `blfquad design --write`) "
                    "merged over the campaign's, before --set (repeatable)")
    sw.add_argument("--reading", choices=("designed", "thesis"), default=None,
                    help="the gains flown: 'designed' by the rule of docs/design.md for the "
                    "campaign's scenario (the packaged campaigns' default) or 'thesis', the "
                    "printed values (default: the campaign file's `reading`)")
    sw.add_argument("--duration", type=_positive_seconds, help="mission duration override, s")
    sw.add_argument("--chunk-size", type=int, dest="chunk_size",
                    help="runs per task and per Parquet chunk")
    sw.add_argument("--record-rate", type=int, dest="record_rate",
                    help="Hz of the recorded trajectory (metrics are at control rate anyway)")
    sw.add_argument("--workers", type=int, help="local worker processes (default: every core)")
    sw.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                    help="run on this Dask distributed scheduler instead (pip install "
                    "'blfquad[dask]')")
    sw.add_argument("--retries", type=int, default=2,
                    help="extra attempts of a task whose worker died (default 2)")
    sw.add_argument("--out", help="results folder (default results/campaigns/<name>); rerun "
                    "to resume")
    sw.add_argument("--restart", action="store_true",
                    help="discard the results already in --out")
    sw.add_argument("--no-progress", action="store_true", dest="no_progress",
                    help="no progress bar")
    sw.add_argument("--no-figures", action="store_true", dest="no_figures",
                    help="write the table and the summary only, no PNG figures")
    sw.set_defaults(func=run_sweep)


def fill_replay(rp: argparse.ArgumentParser) -> None:
    """The options of ``replay`` on its parser ``rp`` (``func=run_replay``)."""
    rp.description = ("Fly one run of a campaign again from its seed, print its inputs and "
                      "outcome, check them against the campaign's row and write error figures.")
    rp.add_argument("source", metavar="SOURCE",
                    help="a campaign results folder (preferred), or a campaign name / .toml")
    rp.add_argument("--seed", type=int, help="the run's seed (from the table or the summary)")
    rp.add_argument("--run", type=int, help="or the run's index")
    rp.add_argument("--controller", help="comma-separated (default: the campaign's)")
    rp.add_argument("--record-rate", type=int, dest="record_rate",
                    help="Hz of the figures' trajectory (default: the scenario's)")
    rp.add_argument("--out", help="folder of the figures (default SOURCE/replay/seed-S)")
    rp.set_defaults(func=run_replay)


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise _BadInput(f"{self.prog}: {message}")


def main(argv: Sequence[str] | None = None) -> int:
    """Stand-alone entry point (``python -m blfquad.campaigns.cli sweep ...``)."""
    p = _Parser(prog="blfquad")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    add_commands(sub, _Parser)
    try:
        args = p.parse_args(list(sys.argv[1:] if argv is None else argv))
    except _BadInput as err:
        return _err(str(err))
    except SystemExit as ex:  # --help
        return int(ex.code or 0) if isinstance(ex.code, int) or ex.code is None else EXIT_BAD_INPUT
    if getattr(args, "func", None) is None:
        p.print_help()
        return EXIT_BAD_INPUT
    return args.func(args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
