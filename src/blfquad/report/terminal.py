"""The terminal text of a reproduction: each study's tables and verdicts as it finishes, the
front lines (one per study and reading, also the report's "at a glance" and ``summary.json``'s
``front``) and the closing summary block.  It renders a :class:`~blfquad.report.content.
Reproduction`; it flies nothing.
"""

from __future__ import annotations

from pathlib import Path

from .content import Reproduction, StudyOutput, glance_text, tally


def _reading_line(s: StudyOutput) -> str:
    """Each claim by its short name under its verdict, with its deciding number; then the
    reason (missions) or which flights ended early."""
    ended = [f"{f['controller']} {f['ended']}" for f in s.flights if f["ended"]
             and not s.reason.startswith(f["controller"] + " ")]
    parts = [glance_text(s.claims) or "no claims"] + ([s.reason] if s.reason else []) + ended
    return "; ".join(parts)


def front_lines(rep: Reproduction) -> list[str]:
    """One line per study and reading: each claim with its verdict and deciding number, and
    which flights ended early."""
    lines = []
    for s in rep.studies:
        label = "thesis values" if s.reading == "thesis" else "designed"
        lines.append(f"{s.name} [{label}]: {_reading_line(s)}")
    if rep.map is not None:
        lines += [f"map: {line}" for line in rep.map.lines()]
    if rep.chapter4 is not None:
        lines += [f"chapter-4 map: {line}" for line in rep.chapter4.lines()]
    return lines


#: Columns a narrow terminal keeps first (the rest stay in the CSV files).
TABLE_PRIORITY = ("source", "controller", "joint", "rms_x", "rms_y", "rms_z", "rms", "peak",
                  "peak_ratio", "outcome", "peak_x", "peak_y", "peak_z", "rms_vx", "rms_vy",
                  "rms_vz", "ended", "rms_phi", "rms_theta", "rms_psi", "peak_phi",
                  "peak_theta", "peak_psi")
_VERDICT_STYLE = {"holds": "bold green", "does not hold": "bold red", "partly": "bold yellow",
                  "not tested": "dim"}


def _verdict_line(v, width: int, colour: bool) -> str:
    from ..analysis.tables import wrap_text

    return wrap_text(f" {v.claim}: {v.evidence}", width, indent=2, hang=4,
                     lead=f"[{v.status}]", lead_style=_VERDICT_STYLE.get(v.status),
                     colour=colour)


def study_text(s: StudyOutput, quick: bool = False, width: int | None = None,
               colour: bool = False) -> str:
    """One study's side-by-side tables (thesis vs ours), what its reading changed and its
    claims, as printed when the study finishes — no line longer than ``width`` (default: the
    terminal's).  Tables keep the columns of :data:`TABLE_PRIORITY` first; every column is in
    the study's CSV files.  ``colour``: ANSI colours (verdicts, rows that ended early)."""
    from ..analysis.tables import render_table, terminal_width, wrap_text

    w = width or terminal_width()
    parts = [wrap_text(f"== {s.title} ({s.duration:g} s{', quick' if quick else ''})", w,
                       indent=0, hang=3, style="bold blue" if colour else None, colour=colour)]
    parts += [wrap_text(f"changed from the thesis: {c}", w, indent=3, hang=2, colour=colour)
              for c in s.changes]
    # the results folder: OUT/study for chapter 2, OUT/study/reading for the missions
    root = s.folder.parent if s.name.startswith("manipulator") else s.folder.parent.parent
    for t in s.tables:
        if t.key in ("errors", "rate_errors"):
            try:
                where = Path(t.csv).relative_to(root).as_posix()
            except ValueError:
                where = str(t.csv)
            parts.append(render_table(
                t.rows, t.columns, w, title=t.title, priority=TABLE_PRIORITY, where=where,
                colour=colour, row_style=lambda r: ("dim" if r.get("source") == "thesis" else
                                                    "red" if r.get("ended") else None)))
    parts += [_verdict_line(v, w, colour) for v in s.claims]
    return "\n".join(parts + [""])


def terminal_summary(rep: Reproduction, tables: bool = True, width: int | None = None,
                     colour: bool = False) -> str:
    """Every study's text (unless ``tables`` is False: already printed as each finished), then
    the summary block: one line per study and reading (wrapped at ``width``), the claims'
    tally, where the report and the results folder are."""
    from ..analysis.tables import terminal_width, wrap_text

    w = width or terminal_width()
    parts = [study_text(s, rep.quick, w, colour) for s in rep.studies] if tables else []
    parts.append(wrap_text("== summary", w, indent=0, style="bold blue" if colour else None,
                           colour=colour))
    for line in front_lines(rep):
        head, sep, rest = line.partition(": ")
        parts.append(wrap_text(rest if sep else head, w, indent=2, hang=4,
                               lead=head + ": " if sep else "",
                               lead_style="bold" if colour else None, colour=colour))
    counts: dict[str, int] = {}
    for s in rep.studies:
        for k, n in s.verdict_counts().items():
            counts[k] = counts.get(k, 0) + n
    if counts:
        parts.append(wrap_text(tally(counts), w, indent=2,
                               hang=4, lead="claims: ", colour=colour))
    if rep.report is not None:
        parts.append(wrap_text(str(rep.report), w, indent=0, hang=2, lead="report: ",
                               colour=colour))
    parts.append(wrap_text(f"{rep.out} ({rep.elapsed:.1f} s)", w, indent=0, hang=2,
                           lead="results folder: ", colour=colour))
    return "\n".join(parts)
