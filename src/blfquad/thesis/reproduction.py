"""Run the thesis's studies end to end and collect what the report shows.

:func:`reproduce` flies every study (or those named in ``only``) on the embedded defaults, writes
one results folder::

    OUT/
      report.html            self-contained report (open offline)
      summary.json           per study: files, outcomes, claim verdicts
      manipulator-sym/       errors.csv/.json, errors.png, torques.png, claims.json
      manipulator-asym/      ... plus gain_study.csv/.json/.png
      pipe/ ring/ tray/      errors.csv, [rate_errors.csv,] summary.csv, report.json,
                             path3d.png, position_errors.png, attitude_errors.png,
                             control_inputs.png, claims.json
      map/                   with ``map=True``: map.parquet, map.json, figures/, the campaigns
                             (:mod:`blfquad.thesis.map_chapter3`); with the tray study also
                             tray_map.parquet, tray_map.json, tray/, chapter4/ (the chapter-4
                             map, :mod:`blfquad.thesis.chapter4`)

and returns a :class:`~blfquad.report.content.Reproduction` (the same content, in memory) that
:mod:`blfquad.report` renders (``report.html``, the terminal text).  The tables and figures are
the ones ``blfquad run <study>`` writes.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Sequence
from functools import partial
from pathlib import Path
from typing import Any

from ..atomic import results_root
from ..background import Beside
from ..report.content import Reproduction, StudyOutput
from ..report.terminal import front_lines
from .claims import manipulator_claims, mission_claims, thesis_horizon

#: Studies in the thesis's order.
STUDY_ORDER = ("manipulator-sym", "manipulator-asym", "pipe", "ring", "tray")
#: ``--quick`` horizons, s (the tray's payload is released at 37 s, so 40 s still covers it).
QUICK_DURATIONS = {"manipulator-sym": 5.0, "manipulator-asym": 5.0, "pipe": 20.0, "ring": 30.0,
                   "tray": 40.0}
TITLES = {
    "manipulator-sym": "Chapter 2 — 2-DoF manipulator, symmetric bounds",
    "manipulator-asym": "Chapter 2 — 2-DoF manipulator, asymmetric bounds and gain study",
    "pipe": "Chapter 3, scenario 1 — through two pipes with payloads B1, B2",
    "ring": "Chapter 3, scenario 2 — two laps through four rings",
    "tray": "Chapter 4 — payload drop into a moving ground robot's tray",
}
_STEPS = {"manipulator-sym": 2, "manipulator-asym": 3, "pipe": 3, "ring": 3, "tray": 3}


def parse_only(text: str | None) -> list[str]:
    """``"pipe,ring"`` -> ``["pipe", "ring"]`` in the thesis's order; ``ValueError`` if unknown."""
    if not text:
        return list(STUDY_ORDER)
    names = [s.strip() for s in text.split(",") if s.strip()]
    unknown = [s for s in names if s not in STUDY_ORDER]
    if unknown or not names:
        raise ValueError(f"--only: unknown {unknown or text!r} (known: {', '.join(STUDY_ORDER)})")
    return [s for s in STUDY_ORDER if s in names]


class _Progress:
    """A tqdm bar over study steps on stderr, plain lines when stderr is not a terminal
    (silent when disabled)."""

    def __init__(self, total: int, enabled: bool):
        from ..progress import bar

        # a log (not a terminal) gets one plain line per step instead of tqdm's \r frames
        self.bar = bar(total, disable=not enabled, file=sys.stderr, unit="step", every=math.inf,
                       bar_format=("{l_bar}{bar}| {n_fmt}/{total_fmt} steps "
                                   "[{elapsed}<{remaining}]"),
                       dynamic_ncols=True)

    def doing(self, text: str):
        self.bar.set_description_str(text, refresh=True)

    def step(self):
        self.bar.update(1)

    def close(self):
        self.bar.close()


# --- chapter 2 -------------------------------------------------------------------------------
def _run_manipulator(name: str, duration: float, folder: Path, prog: _Progress) -> StudyOutput:
    from ..report.figures import plot_joint_torques
    from ..studies import manipulator as M
    from ..studies.outputs import write_manipulator_outputs

    prog.doing(f"{name}: flying BLF and PID")
    study = (M.symmetric_study if name == "manipulator-sym" else M.asymmetric_study)(
        duration=duration)
    prog.step()
    gains = None
    if name == "manipulator-asym":
        prog.doing(f"{name}: gain study")
        gains = M.gain_study(duration=duration)
        prog.step()
    prog.doing(f"{name}: tables and figures")
    out = StudyOutput(name, TITLES[name], study.description, folder, duration,
                      thesis_horizon=thesis_horizon(name))
    files = write_manipulator_outputs(study, folder, gains)
    fig = folder / "torques.png"
    plot_joint_torques([(r.label, r.result) for r in study.runs],
                       title=f"{name}: control inputs", path=fig)
    out.tables = files.tables
    out.figures = files.figures[:1] + [("control inputs (joint torques)", fig)] + files.figures[1:]
    out.files = files.files + [fig]
    out.claims = manipulator_claims(study, gains)
    out.outcomes = [(r.label, str(r.result.outcome)) for r in study.runs]
    if gains is not None:
        out.outcomes += [(f"gain study {r.label}", str(r.result.outcome)) for r in gains.runs]
    out.assumptions = [(r.label, _manip_assumptions(study, r)) for r in study.runs
                       if r.label.startswith("BLF")]
    prog.step()
    return out


def manipulator_beside(name: str, duration: float, folder: Path,
                       root: Path | None = None) -> StudyOutput:
    """:func:`_run_manipulator` as a call for the second process (:class:`~.background.Beside`):
    no progress bar, the files written inside the results folder ``root`` when given, the
    study's own time in its ``elapsed``."""
    from ..atomic import results_folder

    t0 = time.perf_counter()
    with results_folder(root):
        out = _run_manipulator(name, duration, folder, _Progress(0, False))
    out.elapsed = time.perf_counter() - t0
    return out


def _manip_assumptions(study, run) -> list[str]:
    """The feasibility condition of the BLF theorem (chapter 2) in plain words."""
    import numpy as np

    z0 = np.asarray(study.initial_error[0], float)
    lo, hi = np.asarray(study.lower, float), np.asarray(study.upper, float)
    ratio = float(np.max(np.where(z0 >= 0, z0 / hi, z0 / lo)))
    ok = ratio < 1.0
    z0_text = ", ".join(f"{v:.4g}" for v in z0)
    return [f"{run.label}: the initial-error condition of the theorem {'holds' if ok else 'FAILS'}",
            (f"  [{'ok' if ok else 'FAILS'}] initial errors z1(0) = ({z0_text}) rad: largest "
             f"|z1(0)|/bound = {ratio:.3f} < 1 is required"),
            ("  [n/a] the disturbance and friction bounds of the theorem are not checked for "
             "the manipulator")]


# --- chapters 3 and 4 ------------------------------------------------------------------------
def _run_mission(name: str, get_reading: Callable[[], Any], controllers, folder: Path,
                 prog: _Progress, beside: Beside, pending: list) -> StudyOutput:
    """Fly one mission in one reading and write its outputs.  Where ``beside``'s second process
    has started (for the designed readings), the figures are queued there while this one goes
    on (about a third of a warm reproduce's CPU is matplotlib's), else drawn here; ``pending``
    then gets the call that records them in the study's output (drawing them here if that
    process has not begun them)."""
    from ..atomic import results_root
    from ..report.html import mission_scene
    from ..studies import fly_mission, load_mission, write_mission_outputs
    from ..studies.outputs import draw_mission_figures

    reading = get_reading()
    mission = load_mission(name, reading.overrides)
    names = list(controllers or mission.spec.controllers)
    prog.doing(f"{name} ({reading.key}): flying {', '.join(names)} for "
               f"{mission.spec.duration:g} s")
    report = fly_mission(mission, names)
    prog.step()
    prog.doing(f"{name} ({reading.key}): tables and figures")
    out = StudyOutput(name, f"{TITLES[name]} — {reading.title}", mission.spec.description,
                      folder, float(mission.spec.duration), reading=reading.key,
                      changes=list(reading.changes), thesis_horizon=thesis_horizon(name))
    out.flights = [dict(controller=f.controller, outcome=f.result.outcome.kind.value,
                        outcome_time_s=f.result.outcome.time, message=f.result.outcome.message,
                        flown_s=f.flown_s, horizon_s=f.horizon_s, ended=f.ended,
                        max_ratio=f.max_ratio, nominal=f.nominal) for f in report.flights]
    there = beside.started
    files = write_mission_outputs(report, folder, figures=not there)
    out.tables, out.figures, out.files = files.tables, files.figures, files.files
    if there:
        drawn = beside.submit(draw_mission_figures, name, reading.overrides, names,
                              [f.result for f in report.flights], folder, results_root(folder))
        at = len(files.files)  # where they stand when drawn here (before the claims' files)
        pending.append(lambda: files.add_figures(drawn(), at))  # out's lists are files'
    prog.step()
    prog.doing(f"{name}: claims")
    out.claims = mission_claims(report)
    out.outcomes = [(f.controller, str(f.result.outcome)) for f in report.flights]
    out.assumptions = [(f.controller, f.assumptions.lines()) for f in report.flights
                       if f.assumptions.items]  # a law without a theorem has nothing checked
    for f in report.flights:
        for d in f.drops:
            out.drops.append(f"{f.controller}: {d.target} released at {d.release_time:g} s "
                             f"landed {d.miss_distance:.3f} m from the target's centre "
                             f"({'on' if d.hit else 'off'} target)")
        for pname, tr in f.drop_transient.items():
            out.drops.append(f"{f.controller}: after releasing {pname} the largest altitude "
                             f"error is {tr['max_excursion']:+.3f} m")
    out.scene = mission_scene(report)
    out.reason = _reason(mission, report)
    prog.step()
    return out


def _fly_studies(names, keys, users, durs, controllers, out: Path, prog: _Progress,
                 beside: Beside, pending: list, record: Callable[[StudyOutput], None]) -> None:
    """Fly and write each study of ``names`` in turn, ``record`` each output in that order.

    Beside them, on an idle core (``beside``): chapter 2's studies (flown and drawn there while
    this process flies the missions), then the designed readings (the design rule: SciPy and
    the loop models), each made here instead if not begun there when it is needed."""
    from ..studies.manipulator import HORIZON
    from ..studies.readings import reading

    manip = {n: HORIZON if durs[n] is None else durs[n] for n in names
             if n.startswith("manipulator")}
    there = {n: beside.submit(manipulator_beside, n, d, out / n, results_root(out / n))
             for n, d in manip.items()} if beside.active else {}
    ahead = {(n, k): beside.submit(reading, n, k, u) for n, u in users.items()
             for k in keys if k != "thesis"}
    # the outputs in the order of names, each recorded once it and those before it are there:
    # this process flies on while the second one finishes the ones it took
    order: list[tuple[str, Any]] = []  # (name, output or the call made there)

    def record_ready(wait: bool) -> None:
        while order and (wait or isinstance(order[0][1], StudyOutput) or order[0][1].done()):
            name, made = order.pop(0)
            if isinstance(made, StudyOutput):
                record(made)
                continue
            record(made())
            for _ in range(_STEPS[name]):
                prog.step()

    for name in names:
        if name in there:
            order.append((name, there[name]))
            continue
        if name in manip:
            runs = [partial(_run_manipulator, name, manip[name], out / name, prog)]
        else:
            runs = [partial(_run_mission, name,
                            ahead.get((name, k), partial(reading, name, k, users[name])),
                            controllers, out / name / k, prog, beside, pending)
                    for k in keys]
        for run in runs:
            t0 = time.perf_counter()
            s = run()
            s.elapsed = time.perf_counter() - t0
            order.append((name, s))
            record_ready(wait=False)
    record_ready(wait=True)


def _reason(mission, report) -> str:
    """The proposed controller's outcome and the number our measurements found decisive: its
    outer-loop gain ``G`` against the hover model's boundary ``G*``
    (:func:`blfquad.analysis.loop.loop_margin`, docs/design.md), in plain words: the rate (1/s)
    at which the position loop corrects a velocity error, and the rate beyond which the model
    predicts the loop oscillates with a growing amplitude.  Both numbers come from the model
    (the flown grid of docs/chapter3_findings.md was measured before it)."""
    from ..analysis.loop import loop_margin
    from ..studies import build_controller

    f = next((f for f in report.flights if f.controller == mission.proposed), None)
    if f is None:
        return f"{mission.proposed} not flown"
    what = (f"{f.controller} {f.ended}" if f.ended else
            f"{f.controller} flew the whole {f.horizon_s:g} s, largest |e|/bound "
            f"{f.max_ratio:.2f}")
    lm = loop_margin(mission, build_controller(mission, f.controller))
    if lm is None:
        return what
    gain = (f"its position loop corrects a velocity error at {lm.G:.0f} 1/s (at "
            f"{lm.mass:.3g} kg)")
    if not math.isfinite(lm.G_star):
        return f"{what}; {gain}: the hover model (docs/design.md) finds it unstable at any gain"
    side = "above" if lm.G > lm.G_star else "below"
    return (f"{what}; {gain}, {side} the {lm.G_star:.0f} 1/s beyond which the hover model "
            f"(docs/design.md) predicts a growing oscillation")


def _write_claims(study: StudyOutput):
    from ..analysis.tables import write_json

    p = write_json(study.folder / "claims.json", [v.as_dict() for v in study.claims])
    study.files.append(p)


def _fly_comparisons(rep: Reproduction, out: Path, quick: bool, baselines: bool,
                     baselines_spec: Any, future_work: bool, executor: Any, progress: bool,
                     prog: _Progress, crazyflie: bool = False, world: bool = False) -> None:
    """The campaign comparisons of :func:`reproduce` (``--baselines``, ``--future-work``,
    ``--crazyflie``, ``--world``), each its own report section; their lines go to the front
    page."""
    if baselines:  # the controller comparison (thesis.baselines), its own section
        from .baselines import (
            FULL_COMPARISON,
            QUICK_COMPARISON,
            QUICK_TRAY_COMPARISON,
            TRAY_COMPARISON,
            run_comparison,
        )

        cspec = baselines_spec or (QUICK_COMPARISON if quick else FULL_COMPARISON)
        prog.doing(f"baselines: {cspec.runs} runs × {', '.join(cspec.controllers)} in "
                   f"{', '.join(cspec.missions)} at {cspec.rate} Hz")
        rep.baselines = run_comparison(out / "baselines", cspec, executor=executor,
                                       progress=progress)
        rep.front += [f"baselines: {line}" for line in rep.baselines.lines()]
        if baselines_spec is None:  # and chapter 4's law beside them on the tray
            tspec = QUICK_TRAY_COMPARISON if quick else TRAY_COMPARISON
            rep.baselines_tray = run_comparison(out / "baselines" / "tray", tspec,
                                                executor=executor, progress=progress)
            rep.front += [f"baselines: {line}" for line in rep.baselines_tray.lines()]
        prog.step()
    if future_work:  # the thesis's future work, compared (thesis.future_work)
        from .future_work import run_future_work

        prog.doing("future work: rsb/fsblf, funnel, adaptive, aw, smc, geometric")
        rep.future_work = run_future_work(out / "future_work", quick, executor=executor,
                                          progress=progress)
        rep.front += [f"future work: {line}" for line in rep.future_work.lines()]
        prog.step()
    if crazyflie:  # the BLF laws beside the Crazyflie firmware's controllers (thesis.crazyflie)
        from .crazyflie import crazyflie_spec, run_crazyflie

        prog.doing(f"crazyflie: {', '.join(crazyflie_spec(quick).controllers)}")
        rep.crazyflie = run_crazyflie(out / "crazyflie", quick, executor=executor,
                                      progress=progress)
        rep.front += [f"crazyflie: {line}" for line in rep.crazyflie.lines()]
        prog.step()
    if world:  # a load on a cable in Dryden turbulence (thesis.world)
        from .world import run_world, world_spec

        prog.doing(f"world: slung load in turbulence, {', '.join(world_spec(quick).controllers)}")
        rep.world = run_world(out / "world", quick, executor=executor, progress=progress)
        rep.front += [f"world: {line}" for line in rep.world.lines()]
        prog.step()


def _sections_summary(rep: Reproduction) -> dict:
    """``summary.json``'s entries of the optional sections (maps, comparisons) that were flown."""
    out: dict = {}
    if rep.map is not None:
        out["map"] = dict(rep.map.summary(), folder="map", table="map/map.parquet")
    if rep.chapter4 is not None:
        out["chapter4"] = dict(rep.chapter4.summary(), table="map/tray_map.parquet")
    if rep.baselines is not None:
        out["baselines"] = dict(rep.baselines.summary(), folder="baselines")
        if rep.baselines_tray is not None:
            out["baselines"]["tray"] = dict(rep.baselines_tray.summary(),
                                            folder="baselines/tray")
    if rep.future_work is not None:
        out["future_work"] = dict(rep.future_work.summary(), folder="future_work")
    if rep.crazyflie is not None:
        out["crazyflie"] = dict(rep.crazyflie.summary(), folder="crazyflie")
    if rep.world is not None:
        out["world"] = dict(rep.world.summary(), folder="world", bins=rep.world.bins,
                            load=rep.world.load)
    return out


def reproduce(only: Sequence[str] | None = None, out: str | Path = "results/reproduce",
              quick: bool = False, controllers: Sequence[str] | None = None,
              durations: dict | None = None, progress: bool = True,
              html: bool = True, overrides: dict | None = None,
              on_study: Callable[[StudyOutput], None] | None = None,
              map: bool = False, map_spec: Any = None, executor: Any = None,
              tray_map_spec: Any = None, baselines: bool = False,
              baselines_spec: Any = None, future_work: bool = False,
              reading_keys: Sequence[str] | None = None,
              crazyflie: bool = False, world: bool = False,
              design_beside: bool | Beside = False) -> Reproduction:
    """Run the thesis's studies and write the results folder and ``report.html``.

    Parameters
    ----------
    only : sequence of str, optional
        Studies to run (default all of :data:`STUDY_ORDER`).
    out : str or Path
        Results folder (created); each study writes into ``out/<study>``.
    quick : bool
        Use :data:`QUICK_DURATIONS` (a first look; the verdicts cover the shortened runs).
    controllers : sequence of str, optional
        Quadrotor controllers for the missions (default each scenario's list); the manipulator
        studies always compare the BLF with its matched PID.
    durations : dict, optional
        Horizon per study, s, overriding the defaults and ``quick``.
    progress : bool
        Show a progress bar on stderr.
    html : bool
        Write ``out/report.html``.
    overrides : dict, optional
        Values merged over every mission's file (``--set``), in both readings.
    reading_keys : sequence of str, optional
        The readings each mission is flown in (default both: ``thesis``, ``designed``;
        :mod:`blfquad.studies.readings`).
    on_study : callable, optional
        Called with each study's output as soon as it is written (the CLI prints it).
    map : bool
        Also fly the reproducibility map (:mod:`blfquad.thesis.map_chapter3`) into ``out/map``:
        :data:`~blfquad.thesis.map_chapter3.QUICK_MAP` with ``quick``, else
        :data:`~blfquad.thesis.map_chapter3.FULL_MAP`; rerunning resumes it.
    map_spec : MapSpec, optional
        The map to fly instead.
    tray_map_spec : TrayMapSpec, optional
        With ``map`` and the tray study: the chapter-4 map to fly instead of
        :data:`~blfquad.thesis.map_chapter4.QUICK_TRAY_MAP` (``quick``) or
        :data:`~blfquad.thesis.map_chapter4.FULL_TRAY_MAP` (:mod:`blfquad.thesis.chapter4`,
        into ``out/map``).
    executor : optional
        The map's campaign executor (default local processes on every core; a
        :class:`~blfquad.campaigns.dask_runner.DaskExecutor` for a cluster).
    baselines : bool
        Also fly the controller comparison (:mod:`blfquad.thesis.baselines`) into
        ``out/baselines``: :data:`~blfquad.thesis.baselines.QUICK_COMPARISON` with ``quick``,
        else :data:`~blfquad.thesis.baselines.FULL_COMPARISON`; rerunning resumes it.
    baselines_spec : ComparisonSpec, optional
        The comparison to fly instead.
    future_work : bool
        Also fly the comparison of the thesis's future-work variants
        (:mod:`blfquad.thesis.future_work`) into ``out/future_work``; rerunning resumes it.
    crazyflie : bool
        Also fly the BLF laws beside the Crazyflie firmware's controllers on the crazyflie
        campaign (:mod:`blfquad.thesis.crazyflie`) into ``out/crazyflie``.
    world : bool
        Also fly every waypoint-mission controller on the slung-payload campaign in Dryden
        turbulence (:mod:`blfquad.thesis.world`) into ``out/world``.
    design_beside : bool or Beside
        Fly chapter 2's studies and compute the designed readings in a second process while
        the missions fly, where a core is idle (:class:`~blfquad.background.Beside`), and queue
        there the figures of each mission flown while this process flies the next; at the end
        this process draws those that process has not begun, as it makes any call not begun
        there when it needs it (the results are the same, to the byte).  The process is
        started with ``spawn``: a script that passes True needs the ``if __name__ ==
        "__main__":`` guard.  A :class:`~blfquad.background.Beside` given is used (and
        closed when this returns): ``blfquad reproduce`` passes the one it started before its
        own imports (``cli.early_beside``), only once the design's compiled kernel is in
        Numba's cache (on a first run both processes would compile it at once).

    Returns
    -------
    Reproduction
    """
    from ..analysis.tables import write_json

    names = list(only) if only else list(STUDY_ORDER)
    for n in names:
        if n not in STUDY_ORDER:
            raise ValueError(f"unknown study {n!r} (known: {', '.join(STUDY_ORDER)})")
    if controllers:
        from ..controllers.registry import QUADROTOR_CONTROLLERS

        unknown = [c for c in controllers if c not in QUADROTOR_CONTROLLERS]
        if unknown:
            raise ValueError(f"--controllers: unknown {unknown} (known: "
                             f"{sorted(QUADROTOR_CONTROLLERS)})")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} exists and is not a folder")
    t_start = time.perf_counter()
    from ..config import merge
    from ..studies.readings import DESIGN_RULE, READINGS

    keys = list(READINGS if reading_keys is None else reading_keys)
    for k in keys:
        if k not in READINGS:
            raise ValueError(f"unknown reading {k!r} (known: {', '.join(READINGS)})")

    n_steps = sum(_STEPS[n] * (1 if n.startswith("manipulator") else len(keys)) for n in names)
    prog = _Progress(n_steps + int(html) + int(map) + int(map and "tray" in names)
                     + int(baselines) + int(future_work) + int(crazyflie) + int(world),
                     progress)
    studies: list[StudyOutput] = []
    durs = {n: (durations or {}).get(n, QUICK_DURATIONS[n] if quick else None) for n in names}
    users = {n: merge(overrides or {}, {} if d is None else {"duration": float(d)})
             for n, d in durs.items() if not n.startswith("manipulator")}
    beside = (design_beside if isinstance(design_beside, Beside)
              else Beside(enabled=design_beside))
    pending: list[Callable[[], None]] = []

    def record(s: StudyOutput) -> None:
        _write_claims(s)
        studies.append(s)
        if on_study is not None:
            on_study(s)

    try:
        _fly_studies(names, keys, users, durs, controllers, out, prog, beside, pending, record)
        # the missions' figures: the second process draws them in order, this one takes the
        # ones it has not begun from the last back
        for draw in reversed(pending):
            draw()
        rep = Reproduction(out, studies, quick, design_rule=DESIGN_RULE)
        rep.front = front_lines(rep)
        if map:
            from .map_chapter3 import FULL_MAP, QUICK_MAP, run_map

            spec = map_spec or (QUICK_MAP if quick else FULL_MAP)
            prog.doing(f"map: {spec.runs} configurations × {', '.join(spec.controllers)} in "
                       f"{', '.join(spec.missions)}")
            rep.map = run_map(out / "map", spec, executor=executor, progress=progress)
            prog.step()
        if map and "tray" in names:  # chapter 4 on its own map (thesis/chapter4.py)
            from .chapter4 import chapter4

            prog.doing("chapter-4 map: architecture × rate × noise × latency × ε_p × form")
            rep.chapter4 = chapter4(out / "map", tray_map_spec, quick=quick, executor=executor,
                                    progress=progress)
        _fly_comparisons(rep, out, quick, baselines, baselines_spec, future_work, executor,
                         progress, prog, crazyflie, world)
        by_study: dict[str, dict] = {}
        for s in studies:
            configs = by_study.setdefault(s.name, {})
            configs[s.reading] = s.as_dict(out)
        for configs in by_study.values():
            if "designed" not in configs:  # chapter 2: nothing the thesis leaves open is decisive
                configs["designed"] = dict(configs["thesis"], reading="designed", same_as="thesis",
                                       changes=[])
        summary: dict[str, Any] = dict(
            quick=quick, design_rule=DESIGN_RULE, front=rep.front,
            studies=[dict(study=n, configurations=c) for n, c in by_study.items()])
        summary.update(_sections_summary(rep))
        write_json(out / "summary.json", summary)
        if html:
            from ..report.html import write_report

            prog.doing("writing report.html")
            rep.elapsed = time.perf_counter() - t_start
            rep.report = write_report(rep, out / "report.html")
            prog.step()
        prog.doing("done")
    finally:
        beside.close()
        prog.close()
    rep.elapsed = time.perf_counter() - t_start
    return rep


