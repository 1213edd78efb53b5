"""The pre-flight check per run of a campaign, and how it agrees with the flights (issue #23).

:func:`preflight` runs :func:`blfquad.analysis.feasibility.check_feasibility` (without the
costly feasible-fraction scan, which never decides the verdict) on each run of a campaign with
the run's own conditions, exactly as :class:`~blfquad.campaigns.flight.Flyer` sets them up: its
start ``x0`` (the start transient, under the mission's ``[engage]``), its payloads (masses and
centres of mass: each phase's thrust, operating fraction and Assumption-2 mass ratio, and the
loop-gain margin at each phase's mass), its mean wind and gust (the phases' required wrench), its
allocation and its varied gains.  Nothing is flown.

:func:`confusion` joins those rows with a finished campaign's ``runs.parquet`` (by run and
controller) into the 2×2 matrix flagged/not × failed/flew per controller, and counts the reasons
the flags name.  A flight *failed* when any of the outcome columns ``bound_violated``,
``collided``, ``crashed``, ``failed`` is true (the summary's "any of the first four" without the
missed drop, which follows from those); a run whose start the campaign refused
(``infeasible_start``) is left out.
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis.feasibility import check_feasibility
from .flight import Flyer
from .spec import Campaign

#: the outcome columns of a row (campaigns.flight) whose truth makes a flight "failed"
FAILURE_COLUMNS = ("bound_violated", "collided", "crashed", "failed")


def run_mission(mission, setup):
    """The mission run ``setup`` (a :class:`~blfquad.campaigns.flight.RunSetup`) flies: the
    campaign's ``mission`` with the run's values (vehicle, events, payloads, start)."""
    return setup.mission


def preflight(campaign: Campaign, runs: int | None = None,
              controllers: Sequence[str] | None = None, rate: float = 2.0) -> list[dict]:
    """The pre-flight check of each run of ``campaign``.

    Parameters
    ----------
    campaign : Campaign
        From :func:`~blfquad.campaigns.spec.load_campaign`.
    runs : int, optional
        Check the first ``runs`` runs (default the campaign's number of runs).
    controllers : sequence of str, optional
        Default the campaign's; each must be a quadrotor wrench-level law.
    rate : float
        Reference samples per second, Hz.

    Returns
    -------
    list of dict
        One row per run and controller: ``run``, ``controller``, ``seed``, ``flagged`` (bool),
        ``reasons`` (list of str, :meth:`~blfquad.analysis.feasibility.FeasibilityReport.flags`),
        ``start_ratio`` (the start demand's largest ratio), ``loop_margin`` (``G*/G``, NaN for
        a law without a loop model), ``operating`` (the largest ``|e_z|/k_z`` operating point),
        ``mass_ratio`` (the largest Assumption-2 ``|m̄/m − 1|``), ``thrust_weight`` (the smallest
        ``T_max/(m g)`` over the phases) and ``mass_max`` (kg).
    """
    n = campaign.spec.runs if runs is None else int(runs)
    if n < 1:
        raise ValueError(f"runs must be >= 1, got {runs!r}")
    names = list(campaign.spec.controllers if controllers is None else controllers)
    flyer = Flyer(campaign)
    out = []
    for i in range(n):
        seed = campaign.seed_of(i)
        try:
            setup = flyer.setup(seed, run=i)
        except RuntimeError as err:  # a start the campaign refuses: never flown
            out += [dict(run=i, controller=name, seed=int(seed), flagged=True,
                         reasons=[f"start refused: {err}"]) for name in names]
            continue
        mission = run_mission(flyer.mission, setup)
        x0 = mission.x0()
        for name in names:
            ctrl, _ = flyer.build(name, setup)
            rep = check_feasibility(mission, ctrl, rate=rate, name=name, x0=x0, fractions=False)
            rows = rep.phase_rows()
            flags = rep.flags()
            out.append(dict(
                run=i, controller=name, seed=int(seed), flagged=bool(flags), reasons=flags,
                start_ratio=float(rep.start.ratio) if rep.start is not None else float("nan"),
                loop_margin=float(rep.loop.margin) if rep.loop is not None else float("nan"),
                operating=float(max((abs(r["operating"]) for r in rows), default=np.nan)),
                mass_ratio=float(max((r["mass_ratio"] for r in rows), default=np.nan)),
                thrust_weight=float(min((r["thrust_weight"] for r in rows), default=np.nan)),
                payload_peak=float(max((r.peak for r in rep.payload_steps), default=np.nan)),
                warnings=rep.warnings(),
                mass_max=float(max((r["mass"] for r in rows), default=np.nan))))
    return out


def reason_kind(reason: str) -> str:
    """The check a flag's reason names: ``start transient``, ``loop gain``, ``thrust``,
    ``operating point``, ``payload step``, ``law on the reference`` (or ``Assumption 2 mass``,
    a warning since, in rows saved when it was a flag)."""
    for kind in ("start transient", "loop gain", "law on the reference", "thrust",
                 "operating point", "payload step", "Assumption 2 mass"):
        if reason.startswith(kind):
            return kind
    return reason


@dataclasses.dataclass(frozen=True)
class Confusion:
    """The 2×2 agreement of the pre-flight flags with one controller's flights.

    Attributes
    ----------
    controller : str
    flagged_failed, flagged_flew, passed_failed, passed_flew : int
        Runs flagged and failed, flagged but flew, not flagged but failed, neither.
    reasons_failed, reasons_flew : dict
        Per check (:func:`reason_kind`), how many flagged runs that failed / flew it flagged.
    missed : tuple of int
        The runs that failed without a flag.
    false_alarms : tuple of int
        The runs flagged that flew.
    """

    controller: str
    flagged_failed: int
    flagged_flew: int
    passed_failed: int
    passed_flew: int
    reasons_failed: dict
    reasons_flew: dict
    missed: tuple
    false_alarms: tuple

    @property
    def failed(self) -> int:
        return self.flagged_failed + self.passed_failed

    @property
    def flew(self) -> int:
        return self.flagged_flew + self.passed_flew

    @property
    def sensitivity(self) -> float:
        """Share of the failed runs flagged (NaN with none failed)."""
        return self.flagged_failed / self.failed if self.failed else float("nan")

    @property
    def false_alarm_rate(self) -> float:
        """Share of the runs that flew flagged (NaN with none flown)."""
        return self.flagged_flew / self.flew if self.flew else float("nan")

    def as_dict(self) -> dict[str, Any]:
        return dict(controller=self.controller, flagged_failed=self.flagged_failed,
                    flagged_flew=self.flagged_flew, passed_failed=self.passed_failed,
                    passed_flew=self.passed_flew, sensitivity=self.sensitivity,
                    false_alarm_rate=self.false_alarm_rate,
                    reasons_failed=dict(self.reasons_failed),
                    reasons_flew=dict(self.reasons_flew), missed=list(self.missed),
                    false_alarms=list(self.false_alarms))


def _flight_rows(results) -> list[dict]:
    """The rows of a finished campaign: a folder holding ``runs.parquet``, the file, or rows."""
    if isinstance(results, (str, Path)):
        path = Path(results)
        if path.is_dir():
            path = path / "runs.parquet"
        if not path.is_file():
            raise FileNotFoundError(f"results: no runs.parquet at {path} (give a sweep's --out "
                                    f"folder)")
        import pyarrow.parquet as pq

        cols = ["run", "controller", "seed", "infeasible_start", *FAILURE_COLUMNS]
        return pq.read_table(path, columns=cols).to_pylist()
    return list(results)


def confusion(preflight_rows: Sequence[dict], results) -> list[Confusion]:
    """Join the pre-flight rows (:func:`preflight`) with a finished campaign's flights.

    Parameters
    ----------
    preflight_rows : sequence of dict
        Each with ``run``, ``controller``, ``flagged`` and ``reasons``.
    results : str, Path or sequence of dict
        A sweep's ``--out`` folder (or its ``runs.parquet``), or rows with ``run``,
        ``controller`` and the :data:`FAILURE_COLUMNS` (``infeasible_start`` optional).

    Returns
    -------
    list of Confusion
        One per controller, in the order of ``preflight_rows``; only runs present on both sides
        count.

    Raises
    ------
    ValueError
        When no run is on both sides, or a flight row lacks an outcome column.
    """
    flights: dict[tuple[int, str], bool] = {}
    seeds: dict[tuple[int, str], int] = {}
    for row in _flight_rows(results):
        missing = [c for c in ("run", "controller", *FAILURE_COLUMNS) if c not in row]
        if missing:
            raise ValueError(f"results: a flight row lacks {missing} (run "
                             f"{row.get('run')!r})")
        if row.get("infeasible_start"):
            continue
        if row.get("seed") is not None:
            seeds[(int(row["run"]), str(row["controller"]))] = int(row["seed"])
        flights[(int(row["run"]), str(row["controller"]))] = any(
            bool(row[c]) for c in FAILURE_COLUMNS)
    cells: dict[str, dict] = {}
    for p in preflight_rows:
        key = (int(p["run"]), str(p["controller"]))
        if key not in flights:
            continue
        if key in seeds and p.get("seed") is not None and int(p["seed"]) != seeds[key]:
            raise ValueError(f"confusion: run {key[0]} ({key[1]}) was flown with seed "
                             f"{seeds[key]} but checked with seed {p['seed']}: the results are "
                             f"of another campaign (its seed or runs differ)")
        c = cells.setdefault(key[1], dict(ff=0, fo=0, pf=0, po=0, rf=Counter(), ro=Counter(),
                                          missed=[], alarms=[]))
        failed, flagged = flights[key], bool(p["flagged"])
        kinds = sorted({reason_kind(r) for r in p.get("reasons", ())})
        if flagged and failed:
            c["ff"] += 1
            c["rf"].update(kinds)
        elif flagged:
            c["fo"] += 1
            c["ro"].update(kinds)
            c["alarms"].append(key[0])
        elif failed:
            c["pf"] += 1
            c["missed"].append(key[0])
        else:
            c["po"] += 1
    if not cells:
        raise ValueError("confusion: no run is both in the pre-flight rows and among the "
                         "flights (same campaign, same runs?)")
    return [Confusion(name, c["ff"], c["fo"], c["pf"], c["po"], dict(c["rf"]), dict(c["ro"]),
                      tuple(c["missed"]), tuple(c["alarms"])) for name, c in cells.items()]


def confusion_text(matrices: Sequence[Confusion]) -> str:
    """The matrices and the reasons, as terminal text."""
    lines = []
    for m in matrices:
        lines += [f"{m.controller}: {m.failed + m.flew} runs, {m.failed} failed, {m.flew} flew",
                  "                 failed  flew",
                  f"  flagged       {m.flagged_failed:7d} {m.flagged_flew:5d}",
                  f"  not flagged   {m.passed_failed:7d} {m.passed_flew:5d}",
                  "  flagged " + ", ".join(
                      "no run " + what if np.isnan(v) else f"{100 * v:.0f} % of the runs {what}"
                      for v, what in ((m.sensitivity, "that failed"),
                                      (m.false_alarm_rate, "that flew")))]
        for label, reasons in (("failed", m.reasons_failed), ("flew", m.reasons_flew)):
            if reasons:
                lines.append(f"  reasons (flagged, {label}): " + ", ".join(
                    f"{k} {v}" for k, v in sorted(reasons.items(), key=lambda kv: -kv[1])))
        if m.missed:
            lines.append(f"  failed without a flag: runs {', '.join(map(str, m.missed))}")
        lines.append("")
    return "\n".join(lines)
