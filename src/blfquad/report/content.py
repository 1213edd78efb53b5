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
    short : str
        The claim in a few words, for the front page ("rsb inside its position bounds");
        ``""``: the claim itself.
    number : str
        The deciding number in a few words ("largest |e|/bound 1.06, θ"); for
        :data:`UNTESTED`, why not; ``""``: the evidence.
    """

    claim: str
    status: str
    evidence: str
    source: str = ""
    short: str = ""
    number: str = ""

    @property
    def name(self) -> str:
        """:attr:`short`, or the claim when it has none."""
        return self.short or self.claim

    def deciding(self) -> str:
        """:attr:`number`, or the evidence when it has none."""
        return self.number or self.evidence

    def line(self) -> str:
        """``[holds] claim — evidence`` for the terminal."""
        return f"[{self.status}] {self.claim}: {self.evidence}"

    def as_dict(self) -> dict:
        return dict(claim=self.claim, status=self.status, evidence=self.evidence,
                    source=self.source, short=self.name, number=self.deciding())


#: The order verdicts are listed in, and each one's verb for one claim and for several.
ORDER = (HOLDS, PARTLY, FAILS, UNTESTED)
_VERBS = {HOLDS: ("holds", "hold"), PARTLY: ("holds partly", "hold partly"),
          FAILS: ("does not hold", "do not hold"), UNTESTED: ("not tested", "not tested")}


def tally(counts: dict[str, int]) -> str:
    """``"1 holds, 2 do not hold, 4 not tested"``: the counts of each verdict in
    :data:`ORDER`, with the verb agreeing with its number (``""`` when there are none)."""
    return ", ".join(f"{counts[k]} {_VERBS[k][counts[k] != 1]}" for k in ORDER
                     if counts.get(k)) + "".join(
        f", {n} {k}" for k, n in counts.items() if k not in ORDER and n)


def glance(claims: list[Verdict]) -> list[tuple[str, list[tuple[str, str]], str]]:
    """The claims grouped by verdict in :data:`ORDER`: ``[(status, [(name, number)], why)]``.

    A decided claim carries its deciding number; the not-tested ones carry none, and their
    group's ``why`` lists the reasons once each (the first clause of each claim's reason), so
    that a quick run does not repeat "the run covers 20 s of the thesis's 64 s" on every
    claim.  ``why`` is ``""`` for the other groups."""
    out = []
    for k in ORDER + tuple(sorted({v.status for v in claims} - set(ORDER))):
        group = [v for v in claims if v.status == k]
        if not group:
            continue
        if k == UNTESTED:
            why = "; ".join(dict.fromkeys(v.deciding().split("; ")[0] for v in group))
            out.append((k, [(v.name, "") for v in group], why))
        else:
            out.append((k, [(v.name, v.deciding()) for v in group], ""))
    return out


def glance_text(claims: list[Verdict]) -> str:
    """:func:`glance` as one line: ``"holds: SMC leaves its x/y/z bounds (|e|/bound x 8.85);
    not tested: rsb lower RMS than SMC, ... [why: the run covers 20 s of the thesis's 64 s]"``."""
    return "; ".join(f"{k}: " + ", ".join(name + (f" ({num})" if num else "")
                                          for name, num in items)
                     + (f" [why: {why}]" if why else "")
                     for k, items, why in glance(claims))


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
