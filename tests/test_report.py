"""``blfquad reproduce`` and its report: files, claims, an offline page whose tables hold the
results files' numbers, and (with Chromium) a page that renders without script errors."""

from __future__ import annotations

import csv
import json
import math
import re
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
from browser import needs_chromium, run_chromium, selfcheck

from blfquad.thesis import claims as C
from blfquad.thesis.cli import add_reproduce, main
from blfquad.thesis.reproduction import parse_only, reproduce

ONLY = "manipulator-sym,pipe"


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    """One ``blfquad reproduce --quick --only manipulator-sym,pipe`` for the whole module."""
    out = tmp_path_factory.mktemp("reproduce")
    code = main(["reproduce", "--quick", "--only", ONLY, "--out", str(out), "--no-progress"])
    assert code == 0
    return out


# --- the results folder ------------------------------------------------------------------------
def test_writes_one_results_folder(quick_run):
    out = quick_run
    assert (out / "report.html").is_file()
    for f in ("errors.csv", "errors.json", "errors.png", "torques.png", "claims.json"):
        assert (out / "manipulator-sym" / f).is_file(), f
    for reading in ("thesis", "designed"):
        for f in ("errors.csv", "summary.csv", "report.json", "path3d.png",
                  "position_errors.png", "attitude_errors.png", "control_inputs.png",
                  "claims.json"):
            assert (out / "pipe" / reading / f).is_file(), (reading, f)
    assert not (out / "ring").exists()  # --only
    summary = json.loads((out / "summary.json").read_text())
    assert [s["study"] for s in summary["studies"]] == ["manipulator-sym", "pipe"]
    assert summary["quick"] is True
    for s in summary["studies"]:
        assert set(s["configurations"]) == {"thesis", "designed"}
        for c in s["configurations"].values():
            for f in c["files"]:
                assert (out / f).is_file(), f
            assert {v["status"] for v in c["claims"]} <= {C.HOLDS, C.FAILS, C.PARTLY,
                                                            C.UNTESTED}


def test_summary_gives_both_readings_with_their_horizons_and_changes(quick_run):
    pipe = next(s for s in json.loads((quick_run / "summary.json").read_text())["studies"]
                if s["study"] == "pipe")["configurations"]
    assert pipe["thesis"]["changes"] == []
    assert any("nominal mass" in c for c in pipe["designed"]["changes"])
    for c in pipe.values():
        assert c["horizon_s"] == 20.0  # --quick
        for f in c["flights"]:
            assert 0.0 <= f["flown_s"] <= f["horizon_s"]
            assert (f["ended"] == "") == (f["flown_s"] >= f["horizon_s"])


def test_claims_have_verdicts_with_numbers(quick_run):
    for study in ("manipulator-sym", "pipe/thesis", "pipe/designed"):
        verdicts = json.loads((quick_run / study / "claims.json").read_text())
        assert len(verdicts) >= 2
        for v in verdicts:
            assert v["status"] in (C.HOLDS, C.FAILS, C.PARTLY, C.UNTESTED)
            assert v["claim"] and v["evidence"]
            if v["status"] != C.UNTESTED:
                assert re.search(r"\d", v["evidence"]), v
    claims = json.loads((quick_run / "pipe" / "thesis" / "claims.json").read_text())
    pipe = {v["claim"]: v for v in claims}
    drop = next(v for k, v in pipe.items() if k.startswith("B1 lands"))
    assert drop["status"] == C.UNTESTED  # the 20 s quick horizon ends before the 34.5 s release
    assert "34.5" in drop["evidence"]


def test_manipulator_claims_follow_the_numbers():
    from blfquad.studies.manipulator import symmetric_study

    study = symmetric_study(duration=1.0)
    v = C.manipulator_claims(study)
    blf = next(r for r in study.runs if r.label.startswith("BLF"))
    assert v[0].status == (C.HOLDS if blf.stayed_inside else C.FAILS)
    worst = max(m.peak_ratio for m in blf.metrics)
    assert f"{worst:.3f}" in v[0].evidence


def test_bad_input_is_exit_2(tmp_path, capsys):
    assert main(["reproduce", "--only", "pipe,moon", "--out", str(tmp_path)]) == 2
    assert "moon" in capsys.readouterr().err
    assert main(["reproduce", "--only", "pipe", "--controllers", "nope", "--out",
                 str(tmp_path / "x"), "--no-progress"]) == 2
    (tmp_path / "file").write_text("x")
    assert main(["reproduce", "--out", str(tmp_path / "file")]) == 2
    with pytest.raises(ValueError):
        parse_only("tray,,ring,foo")
    assert parse_only("tray, pipe") == ["pipe", "tray"]  # the thesis's order


def test_add_reproduce_registers_func():
    import argparse

    p = argparse.ArgumentParser()
    add_reproduce(p.add_subparsers(dest="command"), argparse.ArgumentParser)
    args = p.parse_args(["reproduce", "--quick", "--only", "ring"])
    assert callable(args.func) and args.quick and args.only == "ring"


def test_controllers_select_what_runs(tmp_path):
    rep = reproduce(only=["pipe"], out=tmp_path, controllers=["smc"], durations={"pipe": 2.0},
                    progress=False, html=False)
    assert [s.reading for s in rep.studies] == ["thesis", "designed"]
    for s in rep.studies:
        assert [lbl for lbl, _ in s.outcomes] == ["smc"]
        assert any(v.status == C.UNTESTED and "rsb" in v.evidence for v in s.claims)
    assert not (tmp_path / "report.html").exists()



def _written(study, out):
    """A study's files (relative to ``out``), its figures' captions and every file's bytes."""
    files = [p.relative_to(out) for p in study.files]
    return files, [c for c, _ in study.figures], {str(f): (out / f).read_bytes() for f in files}


def test_designed_readings_and_figures_made_beside_are_the_ones_made_here(tmp_path, monkeypatch):
    """With a second process, the designed reading is computed there and the mission's figures
    (queued behind it, begun there long before they are asked for) are drawn there: the same
    changes, tables, figures (to the byte) and list of files, in the same order, as when
    everything is done in this process."""
    from blfquad import background
    from blfquad.studies import outputs

    def not_here(*args):
        raise AssertionError("the figures were drawn in this process")

    monkeypatch.setattr(background, "idle_core", lambda: True)
    got = {}
    for beside in (True, False):
        out = tmp_path / str(beside)
        with monkeypatch.context() as m:
            if beside:  # the second process imports its own, unpatched
                m.setattr(outputs, "write_mission_figures", not_here)
            rep = reproduce(only=["ring"], out=out, controllers=["rsb"],
                            durations={"ring": 1.0}, progress=False, html=False,
                            reading_keys=["designed"], design_beside=beside)
        (study,) = rep.studies
        got[beside] = (study.changes, *_written(study, out))
    assert got[True][2] and any(str(f).endswith(".png") for f in got[True][1])
    assert got[True] == got[False] and got[True][0]  # the same, and changes were designed


def test_chapter2_studies_made_beside_are_the_ones_made_here(tmp_path, monkeypatch):
    """With a second process, chapter 2's studies are flown and drawn there while this one
    flies the missions, and are recorded first all the same: the same outputs, files (to the
    byte) and order as when everything is done in this process."""
    import importlib

    from blfquad import background

    R = importlib.import_module("blfquad.thesis.reproduction")

    def not_here(*args):
        raise AssertionError("the manipulator study was flown in this process")

    monkeypatch.setattr(background, "idle_core", lambda: True)
    got = {}
    for there in (True, False):
        out = tmp_path / str(there)
        beside = background.Beside(enabled=there)
        if there:  # started and idle: the study is sent at once, never taken back
            beside.submit(background.import_modules, "blfquad.thesis.reproduction")()
        seen: list[str] = []
        with monkeypatch.context() as m:
            if there:  # the second process imports its own, unpatched
                m.setattr(R, "_run_manipulator", not_here)
            rep = reproduce(only=["manipulator-sym", "ring"], out=out, controllers=["rsb"],
                            durations={"manipulator-sym": 1.0, "ring": 1.0}, progress=False,
                            html=False, reading_keys=["thesis"], design_beside=beside,
                            on_study=lambda st: seen.append(st.name))
        assert seen == [st.name for st in rep.studies] == ["manipulator-sym", "ring"]
        manip = rep.studies[0]
        got[there] = (*_written(manip, out), manip.outcomes, [v.as_dict() for v in manip.claims])
    assert any(str(f).endswith(".png") for f in got[True][0])
    assert got[True] == got[False]


# --- the page ----------------------------------------------------------------------------------
class _Page(HTMLParser):
    """Collects external references and the report's table cells."""

    def __init__(self):
        super().__init__()
        self.refs, self.cells, self.tables = [], [], {}
        self.imgs, self.canvases, self.views = [], [], []
        self._csv = self._row = self._cell = None
        self._in_v = False

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        for k in ("src", "href", "action", "poster", "data"):
            if a.get(k):
                self.refs.append(a[k])
        if tag == "link":
            self.refs.append(a.get("href", ""))
        if tag == "img":
            self.imgs.append(a)
        if tag == "canvas":
            self.canvases.append(a)
        if tag == "div" and "view3d" in (a.get("class") or "").split():
            self.views.append(a)
        if tag == "table" and "data-csv" in a:
            self._csv = a["data-csv"]
            self.tables[self._csv] = set()
        elif tag == "tr" and self._csv and "data-csv-row" in a:
            self._row = int(a["data-csv-row"])
            self.tables[self._csv].add(self._row)
        elif tag == "td" and self._row is not None:
            self._cell = dict(csv=self._csv, row=self._row, col=a["data-col"],
                              value=a.get("data-value"), text="")
        elif tag == "span" and self._cell is not None and a.get("class") == "v":
            self._in_v = True

    def handle_endtag(self, tag):
        if tag == "span":
            self._in_v = False
        elif tag == "td" and self._cell is not None:
            self.cells.append(self._cell)
            self._cell = None
        elif tag == "tr":
            self._row = None
        elif tag == "table":
            self._csv = None

    def handle_data(self, data):
        if self._in_v and self._cell is not None:
            self._cell["text"] += data


_BUNDLE = re.compile(r'<script id="plotly-bundle">(.*?)</script>', re.DOTALL)


def _parse(out: Path) -> tuple[str, _Page]:
    """The page without its plotly.js bundle (checked on its own), and the page parsed."""
    text = (out / "report.html").read_text(encoding="utf-8")
    text = _BUNDLE.sub('<script id="plotly-bundle"></script>', text)
    page = _Page()
    page.feed(text)
    return text, page


def test_page_embeds_plotly_once_as_the_package_ships_it(quick_run):
    from plotly.offline import get_plotlyjs

    text = (quick_run / "report.html").read_text(encoding="utf-8")
    bundles = _BUNDLE.findall(text)
    assert len(bundles) == 1 and bundles[0] == get_plotlyjs()
    assert text.count("plotly.js v") == get_plotlyjs().count("plotly.js v")  # not twice
    # the rest of the page (tables, figures, scenes) stays small beside the bundle
    assert len(text) - len(bundles[0]) < 4_000_000


def test_page_is_self_contained(quick_run):
    # The plotly.js bundle (the other test) names XML namespaces and help links in strings it
    # never loads; everything else on the page is checked here, and the browser test checks
    # that the page loads nothing from the network.
    text, page = _parse(quick_run)
    assert not re.search(r"https?://", text), "the report must not reference the network"
    assert not re.search(r"\bimport\s*\(|@import|url\(\s*['\"]?(?!data:)", text)
    for ref in page.refs:
        assert ref.startswith(("data:", "#")), ref
    assert len(page.imgs) == 2 + 2 * 4  # manipulator: errors, torques; pipe: four per reading
    assert all(i["src"].startswith("data:image/png;base64,") for i in page.imgs)
    assert page.canvases == []  # the 3D views are Plotly's
    assert [v.get("data-scene") for v in page.views] == ["scene-1", "scene-2"]  # pipe, readings


def test_tables_hold_the_results_files_numbers(quick_run):
    _, page = _parse(quick_run)
    assert set(page.tables) == {"manipulator-sym/errors.csv", "pipe/thesis/errors.csv",
                                "pipe/thesis/summary.csv", "pipe/designed/errors.csv",
                                "pipe/designed/summary.csv"}
    by = {}
    for c in page.cells:
        by.setdefault((c["csv"], c["row"]), {})[c["col"]] = c
    n_numbers = 0
    for rel, rows_seen in page.tables.items():
        with open(quick_run / rel, newline="", encoding="utf-8") as fh:
            rows = list(csv.DictReader(fh))
        assert rows_seen == set(range(len(rows))), rel  # every row of the file, once
        for i, row in enumerate(rows):
            cells = by[(rel, i)]
            assert set(cells) == set(row), (rel, i)
            for col, raw in row.items():
                cell = cells[col]
                if cell["value"] is None:  # text cell
                    shown = {"True": "yes", "False": "no"}.get(raw, raw)
                    assert cell["text"] == shown, (rel, i, col)
                    continue
                n_numbers += 1
                want = float(raw)
                got = float(cell["value"])
                if math.isnan(want):
                    assert math.isnan(got) and cell["text"] == "-"
                    continue
                assert got == want, (rel, i, col)  # full precision, same number
                shown = float(cell["text"])
                decimals = len(cell["text"].partition(".")[2])
                assert abs(shown - want) <= 0.5 * 10.0 ** -decimals + 1e-12, (rel, col, cell)
    assert n_numbers > 50


def test_thesis_rows_sit_beside_ours_but_a_quick_run_is_not_compared(quick_run):
    # The quick pipe run flies 20 s of the thesis's 64 s: its numbers are shown uncoloured, each
    # of our rows with the reason (tests/test_verdicts.py checks the marking of whole flights).
    text, _ = _parse(quick_run)
    table = text[text.index('data-csv="pipe/thesis/errors.csv"'):]
    table = table[:table.index("</table>")]
    sources = re.findall(r'<tr data-csv-row="\d+" class="(\w+)"', table)
    # each controller the thesis flew: its row, then ours; blf-nominal (not in the thesis) last
    assert sources == ["thesis", "ours", "thesis", "ours", "ours"]
    assert not re.search(r'class="num (worse|better|close)"', table)
    assert "×" not in table
    notes = re.findall(r'<tr data-csv-row="\d+" class="ours" data-compared="no" '
                       r'data-note="([^"]*)"', table)
    assert len(notes) == 3  # rsb, smc and blf-nominal
    assert all(n.startswith("ended at t = ") or n == "over 20 s of the thesis&#x27;s 64 s"
               for n in notes), notes


# --- the page in a browser ----------------------------------------------------------------------
@needs_chromium
def test_page_renders_in_headless_chromium(quick_run, tmp_path):
    url = (quick_run / "report.html").resolve().as_uri()
    run = run_chromium(["--virtual-time-budget=15000", "--dump-dom", url], tmp_path / "profile1")
    check = selfcheck(run)
    assert check["errors"] == [], check["errors"]
    assert check["figures"] == 10 and check["figures_ok"] == 10, check
    assert check["views"] == 2 and check["views_ok"] == 2, check  # Plotly drew each 3D view
    assert check["network"] == [], check["network"]  # every resource came from the page
    console = [ln for ln in run.stderr.splitlines() if "CONSOLE" in ln and
               re.search(r"Uncaught|Error", ln)]
    assert not console, console
    # a screenshot of the top of the page is not blank
    from PIL import Image

    shot = tmp_path / "shot.png"
    run = run_chromium(["--virtual-time-budget=15000", "--window-size=1280,1600",
                    f"--screenshot={shot}", url], tmp_path / "profile2")
    assert run.returncode == 0 and shot.is_file(), run.stderr[-2000:]
    img = np.asarray(Image.open(shot).convert("L"), float)
    assert img.std() > 10.0
    assert np.mean(img < 200) > 0.01  # text, tables, badges: not an empty page


def test_the_page_opens_with_one_line_per_study_and_reading(quick_run):
    text = (quick_run / "report.html").read_text(encoding="utf-8")
    glance = text[text.index('<section id="glance">'):]
    glance = glance[:glance.index("</section>")]
    lines = re.findall(r"<li>(.*?)</li>", glance)
    front = json.loads((quick_run / "summary.json").read_text())["front"]
    assert len(lines) == len(front) == 3  # manipulator-sym, pipe thesis, pipe designed
    assert lines[1].startswith("pipe [thesis values]") and lines[2].startswith("pipe [designed]")
    assert text.index('id="glance"') < text.index('id="manipulator-sym"')


def test_each_study_folds_its_detail_and_wide_tables_scroll(quick_run):
    text, _ = _parse(quick_run)
    sections = re.findall(r'<section id="([\w-]+)">(.*?)</section>', text, re.DOTALL)
    studies = [(k, body) for k, body in sections if k not in ("glance", "map")]
    assert [k for k, _ in studies] == ["manipulator-sym", "pipe", "pipe-designed"]
    for k, body in studies:
        claims = body.index('<ul class="claims">')
        fold = body.index('<details class="detail">')  # closed: no "open" attribute
        assert claims < fold, k  # the verdicts stay visible, the detail folds
        assert body.rstrip().endswith("</details>"), k
        detail = body[fold:]
        assert detail.count("<table") == body.count("<table") > 0, k  # every table folded
        assert detail.count('<div class="scroll"><table') == detail.count("<table"), k
    assert "td:first-child{position:sticky;left:0" in text  # the first column stays in view
