"""The one writer of a study's outputs and its terminal text.

A mission writes ``errors.csv``, ``rate_errors.csv`` (missions with rate bounds),
``summary.csv``, ``report.json`` and its figures; a manipulator study writes ``<stem>.csv``,
``<stem>.json`` and ``<stem>.png``.  ``blfquad run`` and ``blfquad reproduce`` both write through
here, so the two commands' folders hold the same files with the same numbers.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..analysis.columns import manipulator_columns, mission_columns, rate_columns
from ..analysis.feasibility import RotorLimits, saturation_near_bounds
from ..analysis.mission_plots import write_mission_figures
from ..analysis.plots import plot_errors
from ..analysis.tables import Column, write_csv, write_json


@dataclass
class Table:
    """One results table as printed, shown in the report and written to ``csv``.

    Attributes
    ----------
    key : str
        E.g. ``"errors"``.
    title : str
    csv : Path
        The file holding the same rows (full precision).
    columns : list of Column
    rows : list of dict
    compare : bool
        Rows with ``source == "thesis"`` are the thesis's numbers; ours are marked against them.
    """

    key: str
    title: str
    csv: Path
    columns: list
    rows: list
    compare: bool = False


@dataclass
class StudyFiles:
    """What a study wrote: its tables, its figures (caption, path) and every file."""

    tables: list[Table] = field(default_factory=list)
    figures: list[tuple[str, Path]] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)

    def add_figures(self, paths: list[Path], at: int | None = None) -> None:
        """Record a mission's figures written at ``paths``, captioned by their names, in
        :attr:`files` at index ``at`` (default: the end)."""
        self.figures += [(FIGURE_CAPTIONS.get(p.name, p.stem), p) for p in paths]
        at = len(self.files) if at is None else at
        self.files[at:at] = paths


FIGURE_CAPTIONS = {
    "path3d.png": "paths with the obstacles (x: where each payload landed)",
    "position_errors.png": "position errors with the bounds (dashed)",
    "attitude_errors.png": "attitude errors with the bounds (dashed)",
    "control_inputs.png": "control inputs (thrust and body moments)",
}


def write_mission_outputs(report, out: Path, figures: bool = True) -> StudyFiles:
    """Write a :class:`~blfquad.studies.MissionReport`'s tables, JSON and figures into ``out``."""
    out = Path(out)
    err_cols, sum_cols = mission_columns(report)
    done = StudyFiles()
    tables = [Table("errors", "tracking errors: ours (this simulator) beside the thesis's "
                    "published table (Gazebo/RotorS or the real vehicle); 'thesis "
                    f"{report.thesis_proposed}' is its proposed controller", out / "errors.csv",
                    err_cols, report.error_rows(), compare=True)]
    if report.mission.rate_bounds is not None:
        tables.append(Table("rate_errors", "velocity and attitude-rate errors: ours beside the "
                            "thesis's", out / "rate_errors.csv", rate_columns(),
                            report.rate_rows(), compare=True))
    tables.append(Table("summary", "mission outcome per controller (ours)", out / "summary.csv",
                        sum_cols, summary_rows(report)))
    for t in tables:
        done.files.append(write_csv(t.csv, t.rows, t.columns))
    done.tables = tables
    done.files.append(write_json(out / "report.json", report.as_dict()))
    if figures:
        done.add_figures(write_mission_figures(report, out))
    return done


def draw_mission_figures(name: str, overrides: dict, controllers: list[str],
                         results: list, out: Path, root: Path | None = None) -> list[Path]:
    """:func:`~blfquad.analysis.mission_plots.write_mission_figures` of the flights ``results``
    (one :class:`~blfquad.sim.result.SimResult` per name of ``controllers``) of the mission
    ``load_mission(name, overrides)``, its report built again here: a call for a second process
    (:class:`~blfquad.background.Beside`), whose arguments pickle (a mission's payload events
    hold closures, which do not).  Writes the figures (atomically, inside the results folder
    ``root`` when given, :func:`~blfquad.atomic.results_folder`) and returns their paths."""
    from ..atomic import results_folder
    from .controllers import build_controllers
    from .flights import mission_report
    from .missions import load_mission

    mission = load_mission(name, overrides)
    report = mission_report(mission, build_controllers(mission, controllers), results)
    with results_folder(root):
        return write_mission_figures(report, out)


def summary_rows(report) -> list[dict]:
    """The summary rows of a mission report, with the time each flight's rotors were saturated
    while an error was within 10 % of its bound (:func:`saturation_near_bounds`)."""
    rows = report.summary_rows()
    limits = RotorLimits.of(report.mission.vehicle)
    for row, f in zip(rows, report.flights):
        row["saturation_near_bound_s"] = saturation_near_bounds(f.result, limits)
    return rows


#: Columns a narrow terminal keeps first (every column stays in the CSV files).
TERMINAL_PRIORITY = ("source", "controller", "outcome", "rms_x", "rms_y", "rms_z", "max_ratio",
                     "peak_x", "peak_y", "peak_z", "rms_vx", "rms_vy", "rms_vz", "ended",
                     "flown_s", "min_clearance_m", "hit")


def mission_text(report, tables: list[Table], width: int | None = None) -> str:
    """The terminal text of a mission: its tables, each flight's outcome, landings and the
    assumption checks, no line longer than ``width`` (default: the terminal's; tables leave
    out the columns of lowest priority, which their CSV files keep)."""
    from ..analysis.tables import render_table, terminal_width, wrap_text

    w = width or terminal_width()
    parts = []
    for t in tables:
        parts += [render_table(t.rows, t.columns, w, title=t.title, priority=TERMINAL_PRIORITY,
                               where=str(t.csv)), ""]
    lines = []
    turb = getattr(report.mission, "turbulence", None)
    if turb is not None:  # say that the wind was turbulent, and how (docs/world.md)
        lines.append((2, f"wind: mean {list(report.mission.wind_mean)} m/s plus Dryden "
                         f"turbulence, W20 {turb.w20:.3g} m/s, sigma u/v/w "
                         f"{'/'.join(f'{s:.2f}' for s in turb.sigma)} m/s, V {turb.speed:.2f} "
                         f"m/s, from seed {report.mission.seed} (docs/world.md)"))
    moving = report.mission.kind == "tray"
    for f in report.flights:
        lines.append((2, f"{f.controller}: {f.result.outcome}"))
        for d in f.drops:
            lines.append((4, f"{d.target} released at {d.release_time:g} s landed at "
                         f"({d.landing.point[0]:.2f}, {d.landing.point[1]:.2f}) m: miss "
                         f"{d.miss_distance:.3f} m from the "
                         f"{'moving tray' if moving else 'target'}'s centre "
                         f"({'on' if d.hit else 'off'} target)"))
        for name, sw in f.swing.items():
            lines.append((4, f"{name} on its cable: swing from the vertical max "
                             f"{sw['max_deg']:.1f}°, rms {sw['rms_deg']:.1f}° over "
                             f"{sw['carried_s']:.1f} s carried"))
        for name, tr in f.drop_transient.items():
            settle = (f"back inside ±{tr['band']:g} m for good after {tr['settle_time']:.2f} s"
                      if tr["settle_time"] == tr["settle_time"] else
                      f"not back inside ±{tr['band']:g} m for good within the window")
            lines.append((4, f"after releasing {name}: largest altitude error "
                             f"{tr['max_excursion']:+.3f} m, {settle}"))
    lines.append((0, ""))
    for f in report.flights:
        for ln in f.assumptions.lines():
            stripped = ln.lstrip(" ")
            lines.append((len(ln) - len(stripped), stripped))
    parts += [wrap_text(text, w, indent=ind, hang=4) if text else "" for ind, text in lines]
    return "\n".join(parts)


# --- chapter 2 -------------------------------------------------------------------------------
def manipulator_table(study, out: Path, stem: str, title: str) -> tuple[Table, list[Path]]:
    """A manipulator study's table (``<stem>.csv`` keeps numbers, with the bounds as two
    columns) and its JSON file."""
    cols = [c for c in manipulator_columns() if c.key != "bounds"] + [
        Column("lower", "lower bound [rad]", "g"), Column("upper", "upper bound [rad]", "g"),
        Column("left_bounds", "left bounds"), Column("duration", "flown [s]", "g")]
    rows = study.rows()
    paths = [write_csv(out / f"{stem}.csv", rows, cols),
             write_json(out / f"{stem}.json", {**study.summary(), "table": rows})]
    return Table(stem, title, paths[0], cols, rows), paths


def write_manipulator_outputs(study, out: Path, gains=None) -> StudyFiles:
    """Write a chapter-2 study (and its gain study, if given): tables, JSON and error figures.

    The gain study's figure shows every BLF gain pair and every PID it is compared with — the
    matched PID of the study's default gains and the PID matched to each soft pair, which is the
    run that leaves its bounds (chapter 2's point)."""
    from .manipulator import ERROR_NAMES

    out = Path(out)
    done = StudyFiles()
    table, paths = manipulator_table(study, out, "errors", study.description)
    done.tables.append(table)
    done.files += paths
    fig = out / "errors.png"
    plot_errors([(r.label, r.result) for r in study.runs], names=ERROR_NAMES, unit="rad",
                bounds=(study.lower, study.upper), title=study.description, path=fig)
    done.figures.append(("joint tracking errors with the bounds (dashed)", fig))
    if gains is not None:
        table, paths = manipulator_table(gains, out, "gain_study",
                                         "gain study: " + gains.description)
        done.tables.append(table)
        done.files += paths
        pid_default = [("PID matched to the default gains", r.result) for r in study.runs
                       if not r.label.startswith("BLF")]
        fig = out / "gain_study.png"
        runs = [(r.label, r.result) for r in gains.runs] + pid_default
        plot_errors(runs, names=ERROR_NAMES, unit="rad", bounds=(gains.lower, gains.upper),
                    title="gain study: " + gains.description, path=fig,
                    styles=gain_study_styles([label for label, _ in runs]))
        done.figures.append(("gain study: BLF with each (K1, K2) pair, the PID matched to each "
                             "pair and to the default gains", fig))
    done.files += [p for _, p in done.figures]
    return done


def gain_study_styles(labels: list[str]) -> list[tuple[str, object]]:
    """(colour, line style) of each run of the gain study: one colour per (K1, K2) pair (the
    text after ``BLF `` / ``PID matched to ``), the BLF solid and its matched PID dashed, so
    that no two runs share both and each pair reads together."""
    from ..analysis.plots import STYLES

    pairs: dict[str, int] = {}
    out: list[tuple[str, object]] = []
    for label in labels:
        blf = label.startswith("BLF ")
        key = label[len("BLF "):] if blf else label.removeprefix("PID matched to ")
        k = pairs.setdefault(key, len(pairs))
        out.append((STYLES[k % len(STYLES)][0], "-" if blf else (0, (5, 2))))
    return out


def manipulator_text(study, files: StudyFiles, width: int | None = None) -> str:
    """The terminal text of a chapter-2 study: its tables and each run's outcome, no line longer
    than ``width`` (default: the terminal's)."""
    from ..analysis.tables import render_table, terminal_width, wrap_text

    w = width or terminal_width()
    prio = ("controller", "joint", "rms", "peak", "peak_ratio", "outcome", "gains")
    parts = [render_table(t.rows, manipulator_columns(), w, title=t.title, priority=prio,
                          where=str(t.csv)) for t in files.tables[:1]]
    parts += [wrap_text(f"{r.label}: {r.result.outcome}", w) for r in study.runs]
    for t in files.tables[1:]:
        parts += ["", render_table(t.rows, manipulator_columns(), w, title=t.title,
                                   priority=prio, where=str(t.csv))]
    return "\n".join(parts)
