"""The chapter-4 section's content: the thesis's chapter-4 claims answered on the chapter-4 map.

:func:`chapter4` flies (or resumes) the map of :mod:`blfquad.thesis.map_chapter4` and builds a
:class:`Chapter4`: the map's C/B/D/· tables, which architecture the tray mission flies by
default and what the map says of it, tables 4.1 and 4.2 for the *best cell of each controller*
beside the thesis's numbers (re-flown through ``load_mission`` + ``fly_mission``: the map's
cells fly the mission's own seed, so that flight is the map's row), the drop transient and the
tray landing of both controllers in every cell, and the claims decided on the map with counts.

Which cells decide what (the spans of the rows, ``flown_s`` as
:meth:`blfquad.sim.result.SimResult.flown_span` measures it):

* a flight that ended before the release (37 s) is **not reached**: its landing and transient
  are not shown and it decides no release claim;
* a flight that ended less than :data:`~blfquad.thesis.claims.RELEASE_WINDOW` s after the
  release shows its landing, but its transient is a partial window: shown as such, never
  compared;
* RMS orderings (tables 4.1/4.2) are compared only in cells where both controllers flew the
  whole horizon, and the thesis's table only beside a flight of the thesis's whole 76 s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from ..atomic import make_folder
from ..studies.outputs import Table
from .claims import FAILS, HOLDS, PARTLY, RELEASE_WINDOW, UNTESTED, Verdict, thesis_horizon
from .map_chapter4 import (
    ARCHITECTURES,
    FULL_TRAY_MAP,
    QUICK_TRAY_MAP,
    SYMBOLS,
    TrayMapResult,
    TrayMapSpec,
    best_cell,
    cell_command,
    cell_overrides,
    run_tray_map,
    symbol,
    symbol_tables,
)

PROPOSED = "fsblf"
SMC = "smc"
SOURCE = "ch. 4, experiment — decided on the chapter-4 map"
#: An SMC landing at least this share of the tray's half-size from its centre is "on its edge".
EDGE_SHARE = 0.5
_TOL = 1e-6


@dataclass(frozen=True)
class MapVerdict(Verdict):
    """A claim decided on the map, with where: the runs (cells, the ``run`` column of
    ``tray_map.parquet``) that decide it and those where it holds."""

    decided_in: tuple = ()
    holds_in: tuple = ()

    def as_dict(self) -> dict:
        return dict(super().as_dict(), decided_in=list(self.decided_in),
                    holds_in=list(self.holds_in))


def _grade(k: int, n: int) -> str:
    if n == 0:
        return UNTESTED
    return HOLDS if k == n else FAILS if k == 0 else PARTLY


def _cell_text(cell: dict) -> str:
    return (f"{cell['architecture']} {cell['rate']} Hz, {cell['noise'] * 1e3:g} mm, "
            f"latency {cell['latency']}, ε_p {cell['eps_p']:g}, {cell['saturation']}")


# ---------------------------------------------------------------------------------------------
# per-cell facts, from the rows alone
# ---------------------------------------------------------------------------------------------
def _payload(result: TrayMapResult) -> str:
    names = sorted({k.split(".")[1] for k in result.table.column_names
                    if k.startswith("drop.")})
    if not names:
        raise ValueError("tray map: its rows have no drop.* columns (not a tray campaign)")
    return names[0]


def release_state(row: dict, release: float, payload: str) -> str:
    """``"not reached"`` (ended before the release), ``"partial"`` (ended inside the window after
    it) or ``"window"`` (flew the whole window after the release)."""
    if not row["reached_release"] or row["flown_s"] < release - _TOL:
        return "not reached"
    if row[f"drop.{payload}.window_flown"] < RELEASE_WINDOW - 1e-3:
        return "partial"
    return "window"


def transient_rows(result: TrayMapResult) -> list[dict]:
    """Per cell, each controller's landing and drop transient, or why not: ``not reached`` (the
    flight ended before the release: no numbers at all) or a partial window (the landing, and
    the transient marked partial)."""
    payload = _payload(result)
    rows = {c: result.rows(c) for c in result.spec.controllers}
    out = []
    for i, cell in enumerate(result.cells):
        r: dict[str, Any] = dict(run=i, cell=_cell_text(cell))
        for c in result.spec.controllers:
            row = rows[c][i]
            state = release_state(row, result.release, payload)
            r[f"{c}_symbol"] = symbol(row, result.horizon, result.release)
            r[f"{c}_state"] = state
            if state == "not reached":
                r[f"{c}_note"] = f"not reached (ended at t = {row['flown_s']:.2f} s)"
                continue
            miss = row[f"miss_m.{payload}"]
            r[f"{c}_miss_m"] = miss  # NaN: released, but no landing (it came down on it)
            r[f"{c}_on_tray"] = bool(row[f"drop_hit.{payload}"])
            if state == "partial":
                cut = ("the horizon ends" if row["flown_s"] >= result.horizon - _TOL
                       else "ended")
                r[f"{c}_note"] = (f"{cut} {row['flown_s'] - result.release:.2f} s after the "
                                  f"release (partial window)")
                continue
            r[f"{c}_note"] = ""
            for k in ("before", "peak", "rise", "settle_time"):
                r[f"{c}_{k}"] = row[f"drop.{payload}.{k}"]
        out.append(r)
    return out


def _tray_half_size() -> float:
    from ..studies import load_mission

    return float(min(load_mission("tray").spec.tray.half_size))


def landing_claim(result: TrayMapResult) -> MapVerdict:
    """"The payload lands on the tray with the proposed law, on its edge with SMC", decided in
    the cells where both flights reach the release."""
    claim = "the payload lands on the tray with the proposed law, on its edge with SMC"
    edge = EDGE_SHARE * _tray_half_size()
    rows = transient_rows(result)
    both = [r for r in rows if r[f"{PROPOSED}_state"] != "not reached"
            and r[f"{SMC}_state"] != "not reached"]
    on = [r for r in both if r[f"{PROPOSED}_on_tray"]]
    # a release with no landing (the vehicle came down on it) is neither on the tray nor on
    # its edge: NaN miss
    edgy = [r for r in both if math.isfinite(r[f"{SMC}_miss_m"])
            and (not r[f"{SMC}_on_tray"] or r[f"{SMC}_miss_m"] >= edge)]
    where = [r["run"] for r in both if r in on and r in edgy]
    k = len(where)
    only = {c: sum(1 for r in rows if r[f"{c}_state"] != "not reached") for c in (PROPOSED, SMC)}
    misses = {c: [r[f"{c}_miss_m"] for r in both if math.isfinite(r[f"{c}_miss_m"])]
              for c in (PROPOSED, SMC)}
    rng = {c: (f"{100 * min(v):.1f}–{100 * max(v):.1f} cm" if v else "none")
           for c, v in misses.items()}
    ev = (f"in the {len(both)} of {len(rows)} cells where both reach the release: {PROPOSED} on "
          f"the tray in {len(on)} (misses {rng[PROPOSED]}), SMC on its edge (≥ {edge:g} m from "
          f"the centre, or off) in {len(edgy)} (misses {rng[SMC]}); both in {k}. Reached the "
          f"release: {PROPOSED} {only[PROPOSED]}, SMC {only[SMC]} cells; the others are not "
          f"reached and decide nothing")
    return MapVerdict(claim, _grade(k, len(both)), ev, SOURCE,
                      decided_in=tuple(r["run"] for r in both), holds_in=tuple(where))


def transient_claim(result: TrayMapResult) -> MapVerdict:
    """"SMC shoots up after the drop while the proposed law holds position", decided in the
    cells where both flights cover the whole window after the release: SMC's rise (largest
    ``e_z`` after the release minus the mean ``e_z`` over the 7 s before it) exceeds the
    proposed law's, and the proposed law is back inside ±0.05 m for good within the window."""
    claim = "SMC shoots up after the drop while the proposed law holds position"
    rows = transient_rows(result)
    both = [r for r in rows if r[f"{PROPOSED}_state"] == "window"
            and r[f"{SMC}_state"] == "window"]
    up = [r for r in both if r[f"{SMC}_rise"] > r[f"{PROPOSED}_rise"]]
    holds = [r for r in both if math.isfinite(r[f"{PROPOSED}_settle_time"])]
    where = [r["run"] for r in both if r in up and r in holds]
    k = len(where)
    partial = {c: sum(1 for r in rows if r[f"{c}_state"] == "partial") for c in (PROPOSED, SMC)}
    rises = {c: [r[f"{c}_rise"] for r in both] for c in (PROPOSED, SMC)}
    rng = {c: (f"{min(v):.3f}–{max(v):.3f} m" if v else "none") for c, v in rises.items()}
    ev = (f"in the {len(both)} cells where both fly the {RELEASE_WINDOW:g} s after the release: "
          f"SMC rises more than {PROPOSED} in {len(up)} (rise SMC {rng[SMC]}, {PROPOSED} "
          f"{rng[PROPOSED]}), {PROPOSED} back inside ±0.05 m in {len(holds)}; both in {k}. "
          f"The window not flown in full (the flight or the horizon ended inside it; not "
          f"compared): {PROPOSED} {partial[PROPOSED]}, SMC {partial[SMC]} cells")
    return MapVerdict(claim, _grade(k, len(both)), ev, SOURCE,
                      decided_in=tuple(r["run"] for r in both), holds_in=tuple(where))


def thesis_order() -> dict[str, list[str]]:
    """Per table (``"4.1"``, ``"4.2"``) the axes on which the thesis's proposed law has the lower
    RMS than SMC (its printed ordering)."""
    from ..analysis.missions import AXES, RATE_AXES, thesis_table

    t = thesis_table("experiment") or {}
    out = {}
    for key, rms, axes in (("4.1", "rms", AXES), ("4.2", "rate_rms", RATE_AXES)):
        if rms in t:
            out[key] = [a for a, p, s in zip(axes, t[rms]["proposed"], t[rms]["smc"]) if p < s]
    return out


def ordering_claim(result: TrayMapResult) -> MapVerdict:
    """Tables 4.1/4.2's ordering (the proposed law's RMS below SMC's on the axes where the
    thesis prints it so), decided in the cells where both fly the whole horizon."""
    order = thesis_order()
    axes = [("rms", a) for a in order.get("4.1", [])] + [("rate_rms", a)
                                                         for a in order.get("4.2", [])]
    claim = ("the proposed law's RMS errors are below SMC's on every axis of tables 4.1 and 4.2 "
             "where the thesis prints them so")

    from .claims import thesis_horizon  # looked up at call time (a test replaces it)

    thesis = thesis_horizon("tray")
    if thesis is not None and result.horizon < thesis - _TOL:
        return MapVerdict(claim, UNTESTED, f"the map's horizon ({result.horizon:g} s) is shorter "
                       f"than the thesis's {thesis:g} s: its RMS is not the mission's", SOURCE)
    p, s = result.rows(PROPOSED), result.rows(SMC)
    full = [i for i in range(len(p)) if p[i]["flown_s"] >= result.horizon - _TOL
            and s[i]["flown_s"] >= result.horizon - _TOL]
    per_axis = {f"{k}.{a}": sum(1 for i in full if p[i][f"{k}.{a}"] < s[i][f"{k}.{a}"])
                for k, a in axes}
    where = [p[i]["run"] for i in full
             if all(p[i][f"{k}.{a}"] < s[i][f"{k}.{a}"] for k, a in axes)]
    k_all = len(where)
    short = {"rms": "", "rate_rms": "rate "}
    ev = (f"in the {len(full)} cells where both fly the whole {result.horizon:g} s: lower on "
          f"all {len(axes)} axes in {k_all}; per axis " + ", ".join(
              f"{short[n.split('.')[0]]}{n.split('.')[1]} {v}" for n, v in per_axis.items()))
    return MapVerdict(claim, _grade(k_all, len(full)), ev, SOURCE,
                      decided_in=tuple(p[i]["run"] for i in full), holds_in=tuple(where))


def architecture_text(result: TrayMapResult) -> tuple[str, str]:
    """(the tray mission's default architecture, what the map says of each architecture)."""
    from ..studies import load_mission

    default = str(load_mission("tray").spec.architecture)
    counts = result.counts()
    parts = []
    for arch in ARCHITECTURES:
        n = {c: sum(counts[c].get(arch, {}).values()) for c in counts}
        if not any(n.values()):
            continue
        parts.append(f"{arch}: " + ", ".join(
            f"{c} completes {counts[c][arch]['C']} of {n[c]} cells, reaches the release in "
            f"{counts[c][arch]['C'] + counts[c][arch]['B'] + counts[c][arch]['D']}"
            for c in counts))
    why = ("; ".join(parts) + f". The mission flies {default!r} by default: a Pi-4 vehicle on "
           "60 fps motion capture flies with a flight controller's IMU for attitude and rates "
           "(docs/chapter4_findings.md); --set architecture=mocap flies the other.")
    return default, why


# ---------------------------------------------------------------------------------------------
# the best cell of each controller, re-flown for tables 4.1 and 4.2
# ---------------------------------------------------------------------------------------------
def best_reports(result: TrayMapResult) -> dict:
    """Controller -> (run, cell, MissionReport of that controller's flight in its best cell)."""
    from ..config import merge
    from ..studies import fly_mission, load_mission

    out = {}
    for c in result.spec.controllers:
        run = best_cell(result, c)
        if run is None:
            continue
        cell = result.cells[run]
        over = merge(cell_overrides(cell, result.spec.controllers),
                     {"seed": result.spec.seed, "duration": result.horizon})
        out[c] = (run, cell, fly_mission(load_mission("tray", over), [c]))
    return out


def best_tables(reports: dict, folder: Path) -> list[Table]:
    """Tables 4.1 and 4.2: each controller's best cell beside the thesis's rows (CSV in
    ``folder``)."""
    from ..analysis.columns import mission_columns, rate_columns
    from ..analysis.tables import write_csv

    if not reports:
        return []
    first = next(iter(reports.values()))[2]
    err_cols, _ = mission_columns(first)
    tables = []
    for key, title, rows_of, cols in (
            ("table_4_1", "Table 4.1 — tracking errors, each controller in its best cell",
             lambda r: r.error_rows(), err_cols),
            ("table_4_2", "Table 4.2 — velocity and attitude-rate errors, each controller in its "
             "best cell", lambda r: r.rate_rows(), rate_columns())):
        rows = [row for _, _, rep in reports.values() for row in rows_of(rep)
                if row.get("source") == "ours"]
        rows += [row for row in rows_of(first) if row.get("source") == "thesis"]
        t = Table(key, title, folder / f"{key}.csv", cols, rows, compare=True)
        write_csv(t.csv, t.rows, t.columns)
        tables.append(t)
    return tables


# ---------------------------------------------------------------------------------------------
# the section
# ---------------------------------------------------------------------------------------------
@dataclass
class Chapter4:
    """The chapter-4 section of the report (see the module docstring)."""

    map: TrayMapResult
    default_architecture: str
    architecture_reason: str
    claims: list[MapVerdict]
    transients: list[dict]
    best: dict = field(default_factory=dict)      # controller -> dict(run, cell, command)
    tables: list[Table] = field(default_factory=list)
    quick: bool = False
    thesis_horizon: float | None = None  # the thesis's tray horizon, s (tables 4.1/4.2)
    symbols: ClassVar[dict[str, str]] = SYMBOLS  # the map's symbols and what each means

    def lines(self) -> list[str]:
        """One line each: the default architecture and the claims (terminal, report front)."""
        out = [f"default architecture {self.default_architecture!r}; "
               + self.architecture_reason.split(". The mission")[0]]
        out += [v.line() for v in self.claims]
        for c, b in self.best.items():
            out.append(f"best cell of {c}: {b['text']}")
        return out

    def symbol_tables(self) -> list[dict]:
        """The map's C/B/D/· tables (:func:`~blfquad.thesis.map_chapter4.symbol_tables`)."""
        return symbol_tables(self.map)

    def summary(self) -> dict:
        return dict(map=self.map.summary(), default_architecture=self.default_architecture,
                    architecture_reason=self.architecture_reason,
                    claims=[v.as_dict() for v in self.claims], best=self.best,
                    tables={t.key: t.rows for t in self.tables}, transients=self.transients,
                    symbol_tables=symbol_tables(self.map))


def build_section(result: TrayMapResult, folder: Path | None = None,
                  fly_best: bool = True, quick: bool = False) -> Chapter4:
    """The section of a flown (or reloaded) map; ``fly_best`` re-flies each controller's best
    cell for tables 4.1/4.2 (CSV files in ``folder``)."""
    default, why = architecture_text(result)
    claims = [landing_claim(result), transient_claim(result), ordering_claim(result)]
    sec = Chapter4(result, default, why, claims, transient_rows(result), quick=quick,
                   thesis_horizon=thesis_horizon("tray"))
    if fly_best:
        reports = best_reports(result)
        for c, (run, cell, _) in reports.items():
            row = result.rows(c)[run]
            sec.best[c] = dict(run=run, cell=cell, text=_cell_text(cell),
                               symbol=symbol(row, result.horizon, result.release),
                               max_ratio=row["max_peak_ratio"],
                               command=cell_command(cell, (c,), None if not quick else
                                                    result.horizon))
        folder = Path(folder if folder is not None else result.out / "chapter4")
        make_folder(folder)
        sec.tables = best_tables(reports, folder)
    return sec


def chapter4(out: str | Path, spec: TrayMapSpec | None = None, *, quick: bool = False,
             executor=None, progress: bool = True) -> Chapter4:
    """Fly (or resume) the chapter-4 map into ``out`` (:data:`QUICK_TRAY_MAP` with ``quick``,
    else :data:`FULL_TRAY_MAP`) and build the section."""
    spec = spec or (QUICK_TRAY_MAP if quick else FULL_TRAY_MAP)
    result = run_tray_map(out, spec, executor=executor, progress=progress)
    return build_section(result, Path(out) / "chapter4", quick=quick)
