"""The report's optional sections, rendered from what the thesis package hands over: the
chapter-3 reproducibility map (:class:`~blfquad.thesis.map_chapter3.MapResult`), the chapter-4
map (:class:`~blfquad.thesis.chapter4.Chapter4`), a controller comparison
(:class:`~blfquad.thesis.baselines.ComparisonResult`) and the future-work comparison
(:class:`~blfquad.thesis.future_work.FutureWork`), as HTML (built with
:mod:`blfquad.report.markup`) and, for the comparisons, as Markdown tables.  Nothing here flies
or decides: every number, rule and command comes with the object rendered.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

from ..analysis.tables import format_cell
from .markup import el, esc, figure, section, table, td, tr, verdict_item
from .results_table import table_html


def _relative(path: Path, out: Path) -> str:
    """``path`` relative to the report's folder ``out`` (as it is, when it lies elsewhere)."""
    try:
        return Path(path).relative_to(out).as_posix()
    except ValueError:
        return str(path)


def rate_text(r: dict) -> str:
    """A rate (``count``, ``flights``, ``rate``, ``low``, ``high``; the comparisons'
    ``rate_stats``) as ``"40 % [22, 61] (8/20)"`` (``"n/a"`` without flights)."""
    if not r["flights"]:
        return "n/a"
    return (f"{100 * r['rate']:.0f} % [{100 * r['low']:.0f}, {100 * r['high']:.0f}] "
            f"({r['count']}/{r['flights']})")


def _num(v: float, fmt: str) -> str:
    return format(v, fmt) if isinstance(v, (int, float)) and math.isfinite(v) else "—"


# --- chapter 3: the reproducibility map ------------------------------------------------------
def map_html(m, out: Path, png_uri: Callable[[Path], str]) -> str:
    """The reproducibility map's section (a :class:`~blfquad.thesis.map_chapter3.MapResult`:
    its ``labels`` and claim ``rules`` come with it)."""
    sp = m.spec
    table_rel = _relative(Path(m.out) / "map.parquet", out)
    horizon = ", ".join(f"{k} {v:g} s" for k, v in sp.horizon.items()) or "the whole missions"
    intro = el("p", cls="meta", html=(
        f'{sp.runs} configurations per mission, each flown by '
        f'{esc(", ".join(c.upper() for c in sp.controllers))} (paired: the same draw and seed) '
        f'in {esc(", ".join(sp.missions))} over {esc(horizon)}; campaign seed {sp.seed}. Every '
        "configuration draws each parameter uniformly from its levels (a random sample of the "
        "level grid with replacement), so the share of runs where a claim holds estimates the "
        "share of the grid where it holds, with a 95 % Wilson interval. The rows are kept in "
        f"<code>{esc(table_rel)}</code> (one per flight, column <code>mission</code> first; "
        "<code>blfquad.thesis.map_chapter3.load_map</code> reloads them without flying)."))
    missions = list(m.references)
    header = ["parameter", "levels"]
    for mis in missions:
        header += [f"thesis ({mis})", f"designed reading ({mis})"]
    levels_rows = []
    for name, levels in sp.levels.items():
        cells = [td(html=f"{esc(m.labels.get(name, name))} <code>{esc(name)}</code>"),
                 td(", ".join(f"{v:g}" for v in levels))]
        for mis in missions:
            ref = m.references[mis]
            cells += [td(f'{ref["thesis"][name]:.4g}', num=True),
                      td(f'{ref["designed"][name]:.4g}', num=True)]
        levels_rows.append(tr(cells))
    claim_rows = []
    for mis, fr in m.fractions.items():
        for key, f in fr.items():
            c = m.rules[key]
            claim_rows.append(tr([td(mis), td(c.text), td(f.text()), td(c.rule)],
                                 data_claim=key, data_mission=mis, data_k=f.k, data_n=f.n))
        for ctrl, f in m.completion.get(mis, {}).items():
            claim_rows.append(tr([td(mis), td(f"{ctrl.upper()} completes the horizon"),
                                  td(f.text()), td("outcome 'completed'")]))
    heat = el("p", cls="meta", html=(
        "Heatmaps: the runs projected onto two parameters (the others "
        "marginalised). Colour: the median largest |e|/bound of the cell's runs (green "
        "below 1, red above; capped at 2) or, for a claim, the share of the cell's runs "
        "where it holds; text: completed (or holding) runs / runs; hatched //: no run of "
        "the cell completed; dotted: no run drawn there. <b>T</b> (black): the thesis's "
        "printed values; <b>D</b> (blue, dashed): the designed reading's (nearest "
        "levels); ★: the cell with the most successes, then the smallest ratio."))
    figs = "".join(figure(cap, png_uri(fig), Path(fig).name) for cap, fig in m.figures)
    return section("map", "Reproducibility map: where each claim holds", intro
                   + table(header, levels_rows)
                   + table(["mission", "claim", "holds in (share of the grid)",
                            "rule (from the rows)"], claim_rows, data_table="map-claims")
                   + heat + figs)


# --- chapter 4: the tray map -----------------------------------------------------------------
_SYMBOL_CLASS = {"C": "sym-c", "B": "sym-b", "D": "sym-d", "·": "sym-x"}
CHAPTER4_CSS = (".sym-c{background:#dff3e4}.sym-b{background:#fffbe6}.sym-d{background:#fde2e1}"
                ".sym-x{color:#999}table.symbols td{text-align:center;font-family:monospace}")


def chapter4_html(sec, out: Path) -> str:
    """The chapter-4 section (``<section id="chapter4">``) of a
    :class:`~blfquad.thesis.chapter4.Chapter4`."""
    m = sec.map
    sp = m.spec
    where = _relative(Path(m.out) / "tray_map.parquet", out)
    h = [el("p", cls="meta", html=(
            f'A full factorial of {len(m.cells)} cells, each flown once by '
            f'{esc(", ".join(sp.controllers))} over {m.horizon:g} s with the mission\'s seed '
            f"{sp.seed} (every cell the same noise draws: cells differ only by their parameters): "
            "architecture × law rate × motion-capture noise (attitude 4 rad/m × position) × "
            "latency × ε_p × saturation form, through the campaign engine. Rows in "
            f"<code>{esc(where)}</code> (categories as level indices, labels in the field "
            "metadata).")),
         el("p", html=f"<b>Default architecture: {esc(sec.default_architecture)}.</b> "
                      f"{esc(sec.architecture_reason)}"),
         el("h3", "The thesis's chapter-4 claims, decided on the map")]
    items = []
    for v in sec.claims:
        decided = getattr(v, "decided_in", None)
        extra = (el("span", cls="meta", data_holds_in=len(v.holds_in), html=(
                    f'holds in runs {esc(", ".join(map(str, v.holds_in)) or "none")} of the '
                    f'{len(decided)} that decide it (the run column below)'))
                 if decided else "")
        items.append(verdict_item(v, source=v.source, extra="<br>" + extra if extra else "",
                                  data_claim=v.claim))
    h.append(el("ul", html="".join(items), cls="claims"))
    h.append(el("h3", "The map") + el("p", cls="meta", html=(
        "; ".join(f"<b>{esc(k)}</b> {esc(v)}" for k, v in sec.symbols.items())
        + ". Columns: motion-capture noise (mm) / latency (captures).")))
    for tab in sec.symbol_tables():
        rows = [tr([td(r["architecture"]), td(r["rate"]), td(r["saturation"]),
                    td(r["controller"])]
                   + [td(s, cls=_SYMBOL_CLASS[s], data_symbol=s) for s in r["symbols"]])
                for r in tab["rows"]]
        h.append(el("h4", f"ε_p = {tab['eps_p']:g}") + table(
            ["architecture", "law rate [Hz]", "saturation", "controller"]
            + [f"{n * 1e3:g}/{lat}" for n, lat in tab["columns"]], rows,
            cls="results symbols", data_table="tray-map", data_eps=f"{tab['eps_p']:g}"))
    if sec.best:
        h.append(el("h3", "Tables 4.1 and 4.2: each controller in its best cell"))
        h.append(el("ul", html="".join(
            el("li", html=f"<b>{esc(c)}</b>: {esc(b['text'])} ({esc(b['symbol'])}, largest "
                          f"|e|/bound {b['max_ratio']:.3f}) — <code>{esc(b['command'])}</code>")
            for c, b in sec.best.items())))
        h.append(el("p", cls="meta", text="Best cell: completed inside every bound with the "
                    "smallest largest |e|/bound; if none completed, the longest flight."))
        for t in sec.tables:
            h.append(el("h4", t.title))
            h.append(table_html(t, out, thesis=sec.thesis_horizon, horizon=m.horizon))
    cols = [("run", "run"), ("cell", "cell")]
    for c in sp.controllers:
        cols += [(f"{c}_symbol", c), (f"{c}_miss_m", "miss [m]"), (f"{c}_rise", "rise [m]"),
                 (f"{c}_peak", "peak e_z [m]"), (f"{c}_settle_time", "settle [s]"),
                 (f"{c}_note", "")]
    rows = []
    for r in sec.transients:
        cells = []
        for k, _ in cols:
            val = r.get(k)
            if isinstance(val, float) and not math.isfinite(val):
                val = None
            text = ("" if val is None else format_cell(val, ".3f") if isinstance(val, float)
                    else str(val))
            cells.append(td(text, data_col=k))
        rows.append(tr(cells, **{f"data_{c}": r[f"{c}_state"] for c in sp.controllers}))
    h.append(el("details", cls="detail", html=(
        el("summary", "Drop transient and tray landing in every cell (a flight that ended "
                      "before the release: not reached, no numbers)")
        + el("p", cls="meta", text="rise: largest e_z in the 10 s after the release minus the "
             "mean e_z over the 7 s before it; settle: until |e_z| stays inside ±0.05 m (blank: "
             "not within the window).")
        + table([hd for _, hd in cols], rows, data_table="tray-transients"))))
    return section("chapter4", "Chapter 4 on the map: which architecture flies the thesis's "
                   "gains", "".join(h), head=el("style", html=CHAPTER4_CSS))


# --- controller comparisons ------------------------------------------------------------------
def nested_html(result, out: Path, png_uri: Callable[[Path], str] | None = None, *,
                section_id: str, made_by: str | None = None) -> str:
    """A comparison's tables and figure as a block inside another comparison's section (its
    ``extra``): :func:`baselines_html` without a heading of its own."""
    return el("div", html=_comparison_body(result, out, png_uri, section_id, made_by))


def baselines_html(result, out: Path, png_uri: Callable[[Path], str] | None = None, *,
                   section_id: str = "baselines",
                   title: str = "Controller comparison: bound-keeping and compute per step on "
                                "the same runs",
                   made_by: str | None = None, extra: str = "") -> str:
    """The report section of a comparison: the table per mission and the figure.

    Parameters
    ----------
    result : ComparisonResult
        :class:`~blfquad.thesis.baselines.ComparisonResult` (its spec, statistics, figure and
        the command that made it).
    out : Path
        The report's folder (paths are shown relative to it).
    png_uri : callable, optional
        Path -> ``src`` of an embedded image (the report's own); without it the figure is
        linked by its relative path.
    section_id, title : str
        The section's anchor and heading (another comparison's section, e.g. the future work).
    made_by : str, optional
        The command shown (default the result's own, ``result.made_by()``).
    extra : str
        HTML placed after the tables (another comparison's own tables).
    """
    return section(section_id, title, _comparison_body(result, out, png_uri, section_id,
                                                       made_by, extra))


def _comparison_body(result, out: Path, png_uri, section_id: str, made_by: str | None,
                     extra: str = "") -> str:
    sp = result.spec
    folder = _relative(Path(result.out), out)
    horizon = ", ".join(f"{m} {h:g} s" for m, h in result.horizons.items())
    seeds = ", ".join(f"{m} {s}" for m, s in result.seeds.items())
    rates = ", ".join(f"{m} {sp.rate_of(m)} Hz" for m in result.horizons)
    h = [el("p", cls="meta", html=(
        f'{sp.runs} runs per mission, each flown by '
        f'{esc(", ".join(sp.controllers))} on the same sampled conditions (the same run seeds: '
        "payload mass and COM, wind, gust, start errors, sensor noise of the packaged "
        f"campaign) at one control rate per mission ({esc(rates)}) for every controller; "
        f"horizons {esc(horizon)}; campaign seeds {esc(seeds)}; also varied: "
        f"{esc(', '.join(sp.vary) or 'nothing')}. {esc(sp.tuning)} <i>Completed</i>: flew the "
        "whole horizon and did not crash, diverge or "
        "stop; <i>kept bounds</i>: completed inside every position and attitude bound. Rates "
        "with 95 % Wilson intervals; RMS, peak and saturation: medians over the completed "
        "flights only (— none completed; a run that ended early is never compared with a "
        "full one). Compute per control step: each flight's controller stepped again, in the "
        f"flying process, on the first {sp.compute_steps} control steps of its own flight "
        "(medians over flights of each flight's median and 99th percentile; compiled laws "
        "through their Numba dispatcher, which adds ≈0.3–1 µs, Python-level ones through "
        "their session). Made by <code>"
        f"{esc(made_by or result.made_by())}</code>; rows in "
        f"<code>{esc(folder)}/{esc(result.table_name)}</code>."))]
    header = ["controller", "kept bounds", "completed", "collided", "RMS position [m]",
              "peak |e|/bound", "saturated [s]", "compute median [µs]", "compute p99 [µs]",
              "outcomes"]
    for mission, per in result.stats.items():
        rows = [tr([td(ctrl), td(rate_text(s["kept"])), td(rate_text(s["completed"])),
                    td(s["collided"], num=True),
                    td(_num(s["rms_position_m"], ".3f"), num=True),
                    td(_num(s["peak_ratio"], ".2f"), num=True),
                    td(_num(s["saturation_s"], ".2f"), num=True),
                    td(_num(s["compute_median_us"], ".3g"), num=True),
                    td(_num(s["compute_p99_us"], ".3g"), num=True),
                    td(", ".join(f"{k} {v}" for k, v in s["outcomes"].items()))],
                   data_controller=ctrl, data_kept=s["kept"]["count"], data_n=s["flights"])
                for ctrl, s in per.items()]
        h.append(el("h3", mission) + table(header, rows,
                                           data_table=f"{section_id}-{mission}"))
    h.append(extra)
    if result.figure is not None:
        src = png_uri(result.figure) if png_uri else f"{folder}/{result.figure_name}"
        cap = ("Bound-keeping rate (95 % Wilson interval) against compute per control step "
               "(log axis: median marker, line to the 99th percentile)")
        h.append(figure(cap, src, result.figure_name))
    return "".join(h)


def world_tables_html(result, out: Path, png_uri: Callable[[Path], str] | None = None) -> str:
    """The slung-payload comparison's own tables: bound-keeping per bin of each binned input
    (``result.bins``), the load's swing and landing per controller (``result.load``), then the
    turbulence comparison (``result.turbulence``) nested with its rates per level."""
    h = _bin_tables(result)
    if result.load:
        h.append(el("h3", "The load: swing during the carry and landing"))
        body = [tr([td(c), td(_num(s["swing_max_deg"], ".1f"), num=True),
                    td(_num(s["miss_m"], ".3f"), num=True),
                    td(f"{s['landed']}/{s['flights']}", num=True),
                    td(f"{s['on_target']}/{s['flights']}", num=True)])
                for c, s in result.load.items()]
        h.append(table(["controller", "largest swing [deg] (median)",
                        "landing miss [m] (median)", "landed", "on target"], body))
        h.append(el("p", cls="meta", text=(
            "Swing: the cable's angle from the downward vertical while the load hangs taut in "
            "the air between pick-up and release, at the record rate; medians over the "
            "completed flights. A load still in the air when the flight ended has no landing.")))
    t = getattr(result, "turbulence", None)
    if t is not None:
        h.append(el("h3", "The thesis's pipe mission in Dryden turbulence"))
        h.append(nested_html(t, out, png_uri, section_id="world-turbulence"))
        h += _bin_tables(t)
    return "".join(h)


def _bin_tables(result) -> list[str]:
    h = []
    for label, rows in result.bins.items():
        ctrls = list(rows[0]["rates"]) if rows else []
        body = [tr([td(r.get("label") or f"{r['low']:g}–{r['high']:g}")]
                   + [td(rate_text(r["rates"][c])) for c in ctrls]) for r in rows]
        h.append(el("h3", f"Kept every bound, by {label} (95 % Wilson)"))
        h.append(table([label, *ctrls], body))
    return h


def comparison_markdown(result) -> str:
    """A comparison's tables as Markdown (for the README)."""
    lines = []
    for mission, per in result.stats.items():
        lines += [f"**{mission}** ({result.spec.runs} runs, {result.spec.rate_of(mission)} Hz, "
                  f"{result.horizons[mission]:g} s)", "",
                  "| controller | kept bounds | completed | RMS pos. [m] | peak \\|e\\|/k | "
                  "saturated [s] | compute median / p99 [µs] |", "|---|---|---|---|---|---|---|"]
        for ctrl, s in per.items():
            lines.append(f"| {ctrl} | {rate_text(s['kept'])} | {rate_text(s['completed'])} | "
                         f"{_num(s['rms_position_m'], '.3f')} | {_num(s['peak_ratio'], '.2f')} |"
                         f" {_num(s['saturation_s'], '.2f')} | "
                         f"{_num(s['compute_median_us'], '.3g')} / "
                         f"{_num(s['compute_p99_us'], '.3g')} |")
        lines.append("")
    return "\n".join(lines)


# --- the future work -------------------------------------------------------------------------
def _feasibility_html(fs: dict, mission: str) -> str:
    def rng(v, fmt):
        return "—" if not v else f"{v[1]:{fmt}} ({v[0]:{fmt}}–{v[2]:{fmt}})"

    rows = [("runs", str(fs["runs"])),
            (f"refused as infeasible start by {fs['static']}", rate_text(fs["infeasible"])),
            ("of those: |e_z(0)|/k_z, median (range)", rng(fs["start_ratio_z"], ".2f")),
            (f"of those: started by {fs['funnel']}", rate_text(fs["started"])),
            (f"of those: completed by {fs['funnel']}", rate_text(fs["completed"])),
            (f"of those: kept k(t) throughout ({fs['funnel']})", rate_text(fs["kept"])),
            (f"of those: {fs['funnel']} flew [s], median (range)", rng(fs["flown_s"], ".2f")),
            (f"of those: {fs['funnel']}'s largest |e|/k(t)", rng(fs["peak_ratio"], ".2f"))]
    for name, r in fs["feasible"].items():
        rows.append((f"feasible starts: {name} kept bounds", rate_text(r["kept"])))
    return (el("h3", f"Infeasible starts the funnel makes feasible ({mission})")
            + el("p", cls="meta", text="The same runs flown by the static law and its funnel "
                 "form: starts whose altitude error lies beyond the steady bound k_z (drawn up "
                 "to 1.5 k_z, lateral and yaw start errors 0) are refused by the engine for "
                 "every static law; the funnel law starts inside its k(0) = 2 k. Its rows are "
                 "monitored against its own k(t).")
            + el("table", cls="results", data_table="future-feasibility",
                 html="".join(tr([td(a), td(b)]) for a, b in rows)))


def future_work_html(fw, out: Path, png_uri: Callable[[Path], str] | None = None) -> str:
    """The report's section "The thesis's future work, compared" of a
    :class:`~blfquad.thesis.future_work.FutureWork`."""
    extra = ""
    if fw.tray is not None:
        # the tray comparison's tables inside this section (its own figure follows them)
        extra += nested_html(fw.tray, out, png_uri, section_id="future-tray",
                             made_by=fw.made_by)
    if fw.feasibility:
        extra += _feasibility_html(fw.feasibility, fw.infeasible)
    return baselines_html(fw.main, out, png_uri, section_id="future-work",
                          title="The thesis's future work, compared", made_by=fw.made_by,
                          extra=extra)


def future_work_markdown(fw) -> str:
    """The future work's tables and its feasibility sentence as Markdown (docs/future_work.md)."""
    text = comparison_markdown(fw.main)
    if fw.tray is not None:
        text += "\n" + comparison_markdown(fw.tray)
    if fw.feasibility:
        text += "\n" + fw.feasibility_text() + "\n"
    return text
