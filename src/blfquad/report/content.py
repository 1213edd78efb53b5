"""What the report renders: verdicts, one study's output, a whole reproduction.

The thesis package (:mod:`blfquad.thesis`) flies the studies and decides the claims; it hands
the report these plain records, and :mod:`blfquad.report.html` / :mod:`blfquad.report.terminal`
render them.  Nothing here flies or decides.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..studies.outputs import Table

#: A claim's verdicts (:attr:`Verdict.status`).
HOLDS = "holds"
FAILS = "does not hold"
PARTLY = "partly"
UNTESTED = "not tested"


@dataclass(frozen=True)
class Verdict:
    """One thesis claim and what our run says about it.

    Attributes
    ----------
    claim : str
        The thesis's claim in one line.
    status : str
        :data:`HOLDS`, :data:`FAILS`, :data:`PARTLY` or :data:`UNTESTED`.
    evidence : str
        The number(s) that decide it, in plain words (for :data:`UNTESTED`: why not).
    source : str
        Where the thesis says it (chapter / section).
    """

    claim: str
    status: str
    evidence: str
    source: str = ""

    def line(self) -> str:
        """``[holds] claim — evidence`` for the terminal."""
        return f"[{self.status}] {self.claim}: {self.evidence}"

    def as_dict(self) -> dict:
        return dict(claim=self.claim, status=self.status, evidence=self.evidence,
                    source=self.source)



@dataclass
class StudyOutput:
    """Everything one study contributes to the report."""

    name: str
    title: str
    description: str
    folder: Path
    duration: float
    tables: list[Table] = field(default_factory=list)
    figures: list[tuple[str, Path]] = field(default_factory=list)
    claims: list[Verdict] = field(default_factory=list)
    assumptions: list[tuple[str, list[str]]] = field(default_factory=list)
    outcomes: list[tuple[str, str]] = field(default_factory=list)
    drops: list[str] = field(default_factory=list)
    scene: dict | None = None
    files: list[Path] = field(default_factory=list)
    elapsed: float = 0.0
    reading: str = "thesis"
    changes: list[str] = field(default_factory=list)
    flights: list[dict] = field(default_factory=list)
    reason: str = ""
    thesis_horizon: float | None = None  # the horizon the thesis flew, s (None: unknown)

    @property
    def key(self) -> str:
        """``study`` for the thesis's reading, ``study (designed)`` for the designed one."""
        return self.name if self.reading == "thesis" else f"{self.name} ({self.reading})"

    def verdict_counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for v in self.claims:
            out[v.status] = out.get(v.status, 0) + 1
        return out

    def as_dict(self, root: Path) -> dict:
        return dict(reading=self.reading, title=self.title, changes=self.changes,
                    reason=self.reason,
                    horizon_s=self.duration, elapsed_s=self.elapsed, flights=self.flights,
                    outcomes=dict(self.outcomes), claims=[v.as_dict() for v in self.claims],
                    files=[str(p.relative_to(root)) for p in self.files])


@dataclass
class Reproduction:
    """The result of :func:`blfquad.thesis.reproduce`: every study and the optional sections."""

    out: Path
    studies: list[StudyOutput]
    quick: bool
    elapsed: float = 0.0
    report: Path | None = None
    front: list[str] = field(default_factory=list)
    design_rule: str = ""
    map: Any = None  # thesis.map_chapter3.MapResult with ``map=True``
    chapter4: Any = None  # thesis.chapter4.Chapter4, with --map and the tray study
    baselines: Any = None  # thesis.baselines.ComparisonResult with ``baselines=True``
    baselines_tray: Any = None  # the same on the tray mission (chapter 4)
    future_work: Any = None  # thesis.future_work.FutureWork with ``future_work=True``
    crazyflie: Any = None  # thesis.baselines.ComparisonResult with ``crazyflie=True``
    world: Any = None  # thesis.world.WorldResult with ``world=True``
