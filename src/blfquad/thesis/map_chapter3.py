"""The reproducibility map: where, over what the thesis leaves open, each chapter-3 claim holds.

The thesis leaves open (or our measurements show decisive, ``docs/chapter3_findings.md``) the
nominal mass ``m̄``, the scale of the nominal inertia ``J̄``, the boundary layers ``ε_p`` and
``ε_q``, the control rate, the motor time constants and the mean wind.  The map flies RSB and SMC
in pipe and ring over the product of the levels of :data:`MAP_LEVELS` with the existing campaign
engine (:func:`~blfquad.campaigns.runner.run_campaign`: seeded, resumable, local processes or
Dask), one campaign per mission.

Design: every run draws each parameter independently and uniformly from its levels (``choice``
distributions, from the campaign seed), a random sample of the level grid's cells with
replacement.  The fraction of runs in which a claim holds is therefore an unbiased estimate of the
fraction of the grid (every cell weighted alike) where it holds, and its Wilson interval is an
honest binomial interval; a full factorial of the seven parameters (4·3·4·3·4·3·4 = 6912 cells)
would not fit in minutes.  ``FULL_MAP`` flies 400 configurations per mission, ``QUICK_MAP`` 12
over 4 s (CI).  Both controllers fly every run (paired: the same draw, the same seed), and both
missions use the same seed, so run ``i`` is the same configuration in pipe and ring.  The heatmaps
project the runs onto two parameters at a time (the others marginalised).

Folder (``OUT`` = ``reproduce --out`` ``/map``)::

    map.parquet       every row of both missions (column ``mission`` first), reloadable
    map.json          the design, the claims' rules, fractions and Wilson intervals
    pipe/ ring/       the campaigns' results folders (campaign.json, chunks/, runs.parquet):
                      rerunning resumes them
    figures/*.png     the heatmaps

:func:`load_map` rebuilds the :class:`MapResult` from ``map.parquet`` and ``map.json`` without
flying anything.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from ..analysis.plots import new_figure, save_figure
from ..atomic import atomic_write_text, make_folder
from ..campaigns.runner import CampaignError, run_campaign, write_parquet
from ..campaigns.spec import Campaign, load_campaign
from ..campaigns.summary import wilson_interval

#: Levels of every mapped parameter (the thesis's printed value among them where it prints one).
MAP_LEVELS: dict[str, tuple[float, ...]] = {
    "nominal.mass": (1.055, 1.33, 1.6, 2.0),           # kg: bare Pelican .. thesis's 2.0
    "nominal.inertia_scale": (0.5, 1.0, 2.0),           # × the printed J̄ = diag(0.02, 0.02, 0.04)
    "robust.eps_p": (0.1, 0.25, 0.5, 1.0),              # m/s: printed 0.1
    "robust.eps_q": (0.3, 1.0, 3.0),                    # printed 1.0
    "rates.control": (100.0, 250.0, 500.0, 1000.0),     # Hz: RotorS odometry .. physics rate
    "motors.time_constant_scale": (0.5, 1.0, 2.0),      # × Pelican's 12.5 ms up / 25 ms down
    "wind.speed": (0.0, 1.0, 2.0, 3.0),                 # m/s, the mission's direction
}

#: Labels of the parameters in figures and tables.
LABELS = {
    "nominal.mass": "m̄ [kg]", "nominal.inertia_scale": "J̄ scale", "robust.eps_p": "ε_p [m/s]",
    "robust.eps_q": "ε_q", "rates.control": "control rate [Hz]",
    "motors.time_constant_scale": "motor τ scale", "wind.speed": "mean wind [m/s]",
}

#: The two-parameter projections drawn (x, y).
PAIRS: tuple[tuple[str, str], ...] = (
    ("robust.eps_p", "rates.control"),
    ("nominal.mass", "nominal.inertia_scale"),
    ("robust.eps_p", "nominal.mass"),
    ("motors.time_constant_scale", "wind.speed"),
)

MISSIONS = ("pipe", "ring")
CONTROLLERS = ("rsb", "smc")
#: Campaign seed of the map (both missions).
MAP_SEED = 20261216
TABLE = "map.parquet"
SUMMARY = "map.json"


@dataclass(frozen=True)
class MapSpec:
    """What a map flies.

    Attributes
    ----------
    runs : int
        Sampled configurations per mission (each flown by every controller).
    horizon : dict
        Mission -> horizon, s (a mission not named flies its whole duration).
    levels : dict
        Parameter -> levels (default :data:`MAP_LEVELS`).
    """

    runs: int
    horizon: dict = field(default_factory=dict)
    levels: dict = field(default_factory=lambda: dict(MAP_LEVELS))
    missions: tuple = MISSIONS
    controllers: tuple = CONTROLLERS
    seed: int = MAP_SEED
    chunk_size: int = 25
    record_rate: int = 50

    def as_dict(self) -> dict:
        return dict(runs=self.runs, horizon=dict(self.horizon),
                    levels={k: list(v) for k, v in self.levels.items()},
                    missions=list(self.missions), controllers=list(self.controllers),
                    seed=self.seed, chunk_size=self.chunk_size, record_rate=self.record_rate)

    @classmethod
    def from_dict(cls, d: dict) -> MapSpec:
        return cls(runs=int(d["runs"]), horizon=dict(d["horizon"]),
                   levels={k: tuple(float(x) for x in v) for k, v in d["levels"].items()},
                   missions=tuple(d["missions"]), controllers=tuple(d["controllers"]),
                   seed=int(d["seed"]), chunk_size=int(d["chunk_size"]),
                   record_rate=int(d["record_rate"]))


#: ``reproduce --map``: the whole missions (pipe 64 s, ring 120 s); about 3 minutes on 2 cores.
FULL_MAP = MapSpec(runs=400, chunk_size=25)
#: ``reproduce --map --quick`` and CI: a coarse look, 4 s into each mission.
QUICK_MAP = MapSpec(runs=12, horizon={"pipe": 4.0, "ring": 4.0}, chunk_size=6)


def map_campaign(mission: str, spec: MapSpec) -> Campaign:
    """The campaign of ``mission`` (a packaged scenario) in ``spec`` (checked)."""
    from ..scenarios.mission import scenario_path

    for name, levels in spec.levels.items():
        if not levels:
            raise ValueError(f"map: {name} has no levels")
    physics = _physics_rate(mission)
    bad = [r for r in spec.levels.get("rates.control", ()) if r != int(r) or physics % int(r)]
    if bad:
        raise ValueError(f"map: rates.control levels {bad} do not divide the physics rate "
                         f"{physics} Hz")
    overrides = {} if mission not in spec.horizon else {"duration": float(spec.horizon[mission])}
    vary = {name: {"dist": "choice", "values": [float(x) for x in levels]}
            for name, levels in spec.levels.items()}
    return load_campaign(scenario_path(mission), changes=dict(
        name=f"map-{mission}", runs=spec.runs, seed=spec.seed,
        reading="thesis",  # the map's axes are the printed values' (m̄, J̄, ε, rate, ...)
        controllers=list(spec.controllers), chunk_size=spec.chunk_size,
        record_rate=spec.record_rate), vary=vary, overrides=overrides)


def _physics_rate(mission: str) -> int:
    from ..studies import load_mission

    return int(load_mission(mission).spec.rates.physics)


# ---------------------------------------------------------------------------------------------
# claims
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class MapClaim:
    """A thesis claim decided per run from the map's rows (``rule`` says how)."""

    key: str
    text: str
    rule: str
    decide: Callable[[dict[str, dict[str, np.ndarray]]], np.ndarray]
    needs: tuple = ()


def _position_rms(c: dict[str, np.ndarray]) -> np.ndarray:
    return np.sqrt(c["rms.x"] ** 2 + c["rms.y"] ** 2 + c["rms.z"] ** 2)


def _rsb_inside(cols):
    return cols["rsb"]["outcome"] == "completed"


def _smc_position(cols):
    c = cols["smc"]
    peak = np.maximum.reduce([c["peak_ratio.x"], c["peak_ratio.y"], c["peak_ratio.z"]])
    return np.nan_to_num(peak, nan=0.0) >= 1.0


def _rms_lower(cols):
    r, s = cols["rsb"], cols["smc"]
    full = r["outcome"] == "completed"
    smc_short = s["flown_s"] < r["flown_s"] - 1e-9
    lower = _position_rms(r) < _position_rms(s)
    return full & (smc_short | lower)


def _drop_b1(cols):
    return cols["rsb"]["drop_hit.B1"].astype(bool)


CLAIMS: tuple[MapClaim, ...] = (
    MapClaim("rsb-inside", "RSB keeps every error inside its bound",
             "RSB's row has outcome 'completed': flown the whole horizon with every |e_i| < k_i, "
             "no collision, no crash", _rsb_inside, ("rsb",)),
    MapClaim("smc-position", "SMC violates a position bound",
             "SMC's largest |e|/k over x, y, z is ≥ 1 (at any time, also before a crash)",
             _smc_position, ("smc",)),
    MapClaim("rms-lower", "RSB has a lower position RMS error than SMC",
             "paired run: RSB completed and either SMC's flight ended earlier or RSB's "
             "√(rms_x² + rms_y² + rms_z²) is smaller", _rms_lower, ("rsb", "smc")),
    MapClaim("drop-b1", "RSB lands B1 on its target",
             "RSB's drop_hit.B1 (only when the horizon covers B1's drop)", _drop_b1, ("rsb",)),
)


def _columns(table: pa.Table, mission: str, controller: str) -> dict[str, np.ndarray]:
    """The rows of one mission and controller, by run, as arrays (numbers and strings)."""
    d = table.filter(pc.and_(pc.equal(table["mission"], mission),
                                     pc.equal(table["controller"], controller)))
    d = d.sort_by("run")
    out: dict[str, np.ndarray] = {}
    for name in d.column_names:
        arr = d.column(name).to_numpy(zero_copy_only=False)
        out[name] = np.asarray(arr)
    return out


def claim_rows(table: pa.Table, mission: str, claim: MapClaim) -> dict | None:
    """Per run: the run's inputs and whether ``claim`` holds (None if the table cannot say)."""
    cols = {c: _columns(table, mission, c) for c in claim.needs}
    if any(not c or len(c["run"]) == 0 for c in cols.values()):
        return None
    if claim.key == "drop-b1" and "drop_hit.B1" not in cols["rsb"]:
        return None
    runs = [set(c["run"].tolist()) for c in cols.values()]
    if any(r != runs[0] for r in runs):  # paired claims need both controllers' runs
        return None
    first = next(iter(cols.values()))
    return dict(run=first["run"], inputs={k.removeprefix("input."): first[k] for k in first
                                          if k.startswith("input.")},
                holds=np.asarray(claim.decide(cols), bool))


@dataclass(frozen=True)
class Fraction:
    """``k`` of ``n`` runs, with the Wilson interval ``(low, high)``."""

    k: int
    n: int
    low: float
    high: float

    @property
    def rate(self) -> float:
        return self.k / self.n if self.n else math.nan

    def text(self) -> str:
        return (f"{self.rate:.0%} ({self.k}/{self.n}; 95 % Wilson {self.low:.0%}–{self.high:.0%})"
                if self.n else "no runs")

    def as_dict(self) -> dict:
        return dict(k=self.k, n=self.n, rate=self.rate, low=self.low, high=self.high)


def fraction(holds: np.ndarray, confidence: float = 0.95) -> Fraction:
    k, n = int(np.sum(holds)), int(np.size(holds))
    lo, hi = wilson_interval(k, n, confidence)
    return Fraction(k, n, lo, hi)


# ---------------------------------------------------------------------------------------------
# reference configurations
# ---------------------------------------------------------------------------------------------
def reference_points(mission_name: str) -> dict[str, dict[str, float]]:
    """The thesis's printed configuration and the designed reading's
    (:mod:`blfquad.studies.readings`) in the map's parameters (the RSB's ε)."""
    from ..controllers.robust import RobustGains
    from ..studies import load_mission
    from ..studies.readings import reading

    m = load_mission(mission_name)
    gains = {**RobustGains.thesis_chapter3().__dict__, **m.spec.gains.get("rsb", {})}
    wind = np.asarray(m.spec.wind.mean, float)
    thesis = {"nominal.mass": float(m.nominal.mass), "nominal.inertia_scale": 1.0,
              "robust.eps_p": float(gains["eps_p"]), "robust.eps_q": float(gains["eps_q"]),
              "rates.control": float(m.spec.rates.control), "motors.time_constant_scale": 1.0,
              "wind.speed": float(math.hypot(wind[0], wind[1]))}
    over = reading(mission_name, "designed").overrides
    nominal, rsb = over["nominal"], over["gains"].get("rsb", {})
    scale = float(np.mean(np.asarray(nominal["inertia"]) / np.asarray(m.nominal.inertia)))
    designed = dict(thesis, **{"nominal.mass": float(nominal["mass"]),
                               "nominal.inertia_scale": scale,
                               "robust.eps_p": float(rsb.get("eps_p", thesis["robust.eps_p"])),
                               "robust.eps_q": float(rsb.get("eps_q", thesis["robust.eps_q"]))})
    return {"thesis": thesis, "designed": designed}


def nearest_level(levels: Sequence[float], value: float) -> int:
    """Index of the level closest to ``value`` (in log scale for positive levels)."""
    lv = np.asarray(levels, float)
    if np.all(lv > 0) and value > 0:
        return int(np.argmin(np.abs(np.log(lv) - math.log(value))))
    return int(np.argmin(np.abs(lv - value)))


# ---------------------------------------------------------------------------------------------
# cells
# ---------------------------------------------------------------------------------------------
@dataclass
class Cells:
    """A two-parameter projection: per cell the runs, how many ``ok``, the median ``value``."""

    x: str
    y: str
    xs: tuple
    ys: tuple
    n: np.ndarray        # (len(ys), len(xs)) runs
    ok: np.ndarray       # runs that count as a success (completed / claim holds)
    value: np.ndarray    # median of the value, nan where empty

    def best(self) -> tuple[int, int] | None:
        """(row, column) of the cell with the largest success fraction, then smallest value."""
        frac = np.where(self.n > 0, self.ok / np.maximum(self.n, 1), -1.0)
        if frac.max() < 0:
            return None
        val = np.where(np.isfinite(self.value), self.value, np.inf)
        order = np.lexsort((val.ravel(), -frac.ravel()))
        return divmod(int(order[0]), frac.shape[1])


def cells(inputs: dict[str, np.ndarray], ok: np.ndarray, value: np.ndarray, x: str, y: str,
          levels: dict) -> Cells:
    """Project runs onto (``x``, ``y``) over their levels."""
    xs, ys = tuple(levels[x]), tuple(levels[y])
    ix = np.array([nearest_level(xs, v) for v in inputs[x]], int)
    iy = np.array([nearest_level(ys, v) for v in inputs[y]], int)
    n = np.zeros((len(ys), len(xs)), int)
    k = np.zeros_like(n)
    med = np.full(n.shape, np.nan)
    for r in range(len(ys)):
        for c in range(len(xs)):
            sel = (ix == c) & (iy == r)
            n[r, c] = int(sel.sum())
            k[r, c] = int(np.sum(ok[sel]))
            vals = value[sel][np.isfinite(value[sel])]
            if vals.size:
                med[r, c] = float(np.median(vals))
    return Cells(x, y, xs, ys, n, k, med)


# ---------------------------------------------------------------------------------------------
# running and reloading
# ---------------------------------------------------------------------------------------------
@dataclass
class MapResult:
    """A flown (or reloaded) map."""

    out: Path
    spec: MapSpec
    table: pa.Table
    fractions: dict = field(default_factory=dict)   # mission -> claim key -> Fraction
    completion: dict = field(default_factory=dict)  # mission -> controller -> Fraction
    references: dict = field(default_factory=dict)  # mission -> thesis/designed -> point
    figures: list = field(default_factory=list)     # (caption, path)
    elapsed: float = 0.0
    labels: ClassVar[dict[str, str]] = LABELS  # parameter -> words, for the report

    @property
    def rules(self) -> dict[str, MapClaim]:
        """Each claim by its key (its words and its rule, for the report)."""
        return {c.key: c for c in CLAIMS}

    def summary(self) -> dict:
        claims = {c.key: dict(text=c.text, rule=c.rule) for c in CLAIMS}
        return dict(spec=self.spec.as_dict(), claims=claims, references=self.references,
                    fractions={m: {k: f.as_dict() for k, f in d.items()}
                               for m, d in self.fractions.items()},
                    completion={m: {k: f.as_dict() for k, f in d.items()}
                                for m, d in self.completion.items()},
                    rows=int(self.table.num_rows), elapsed_s=self.elapsed,
                    design="each run draws every parameter uniformly from its levels "
                           "(random sample of the level grid's cells, paired controllers)")

    def lines(self) -> list[str]:
        """One line per mission and claim."""
        out = []
        for m, d in self.fractions.items():
            for c in CLAIMS:
                if c.key in d:
                    out.append(f"{m}: {c.text}: holds in {d[c.key].text()}")
        return out


def evaluate(result: MapResult) -> MapResult:
    """Fill the fractions, completions and reference points from the table."""
    missions = sorted(set(result.table.column("mission").to_pylist()),
                      key=lambda m: (MISSIONS.index(m) if m in MISSIONS else 99, m))
    for m in missions:
        result.references[m] = reference_points(m)
        result.fractions[m] = {}
        for c in CLAIMS:
            rows = claim_rows(result.table, m, c)
            if rows is not None:
                result.fractions[m][c.key] = fraction(rows["holds"])
        result.completion[m] = {}
        for ctrl in result.spec.controllers:
            cols = _columns(result.table, m, ctrl)
            if cols:
                result.completion[m][ctrl] = fraction(cols["outcome"] == "completed")
    return result


def run_map(out: str | Path, spec: MapSpec, *, executor=None, progress: bool = True,
            figures: bool = True) -> MapResult:
    """Fly (or resume) the map into ``out`` and write ``map.parquet``, ``map.json`` and the
    figures.

    Raises
    ------
    CampaignError
        If a mission's campaign did not finish (interrupted, or tasks that failed): what was
        flown is kept and a rerun resumes it.
    """
    import time

    t0 = time.perf_counter()
    out = Path(out)
    make_folder(out)
    tables = []
    for mission in spec.missions:
        campaign = map_campaign(mission, spec)
        rep = run_campaign(campaign, out / mission, executor=executor, progress=progress)
        t = rep.finished(f"map {mission}")
        tables.append(t.add_column(0, "mission", pa.array([mission] * t.num_rows, pa.string())))
    table = pa.concat_tables(tables, promote_options="default")
    write_parquet(out / TABLE, table)
    result = evaluate(MapResult(out, spec, table))
    result.elapsed = time.perf_counter() - t0
    if figures:
        result.figures = write_map_figures(result)
    atomic_write_text(out / SUMMARY, json.dumps(result.summary(), indent=1, default=str) + "\n")
    return result


def load_map(out: str | Path, figures: bool = False) -> MapResult:
    """The map in ``out`` (``map.parquet`` + ``map.json``) without flying; ``figures`` draws
    the heatmaps again."""
    out = Path(out)
    try:
        spec = MapSpec.from_dict(json.loads((out / SUMMARY).read_text(encoding="utf-8"))["spec"])
        table = pq.read_table(out / TABLE)
    except (OSError, ValueError, KeyError) as err:
        raise CampaignError(f"{out}: no readable map ({err})") from None
    result = evaluate(MapResult(out, spec, table))
    if figures:
        result.figures = write_map_figures(result)
    return result


# ---------------------------------------------------------------------------------------------
# figures
# ---------------------------------------------------------------------------------------------
def _fmt(v: float) -> str:
    return f"{v:g}"


def _panel(ax, cl: Cells, refs: dict, kind: str, star: bool):
    from matplotlib.colors import LinearSegmentedColormap, TwoSlopeNorm
    from matplotlib.patches import Rectangle

    if kind == "ratio":
        cmap = LinearSegmentedColormap.from_list("ratio", ["#1a9850", "#fee08b", "#d73027"])
        norm = TwoSlopeNorm(vmin=0.0, vcenter=1.0, vmax=2.0)
        img = ax.imshow(np.clip(cl.value, 0, 2), origin="lower", cmap=cmap, norm=norm,
                        aspect="auto")
    else:
        frac = np.where(cl.n > 0, cl.ok / np.maximum(cl.n, 1), np.nan)
        img = ax.imshow(frac, origin="lower", cmap="RdYlGn", vmin=0, vmax=1, aspect="auto")
    for r in range(len(cl.ys)):
        for c in range(len(cl.xs)):
            if cl.n[r, c] == 0:
                ax.add_patch(Rectangle((c - .5, r - .5), 1, 1, fill=False, hatch="..",
                                       edgecolor="#bbb", lw=0))
                continue
            if kind == "ratio" and cl.ok[r, c] == 0:
                ax.add_patch(Rectangle((c - .5, r - .5), 1, 1, fill=False, hatch="//",
                                       edgecolor="#333", lw=0))
            ax.text(c, r, f"{cl.ok[r, c]}/{cl.n[r, c]}", ha="center", va="center", fontsize=7)
    for key, colour, ls, lw in (("thesis", "black", "-", 2.2), ("designed", "#1f4e9c", "--", 2.0)):
        p = refs.get(key)
        if p is None:
            continue
        c, r = nearest_level(cl.xs, p[cl.x]), nearest_level(cl.ys, p[cl.y])
        ax.add_patch(Rectangle((c - .46, r - .46), .92, .92, fill=False, ec=colour, ls=ls,
                               lw=lw))
        ax.text(c - .42, r + .40, "T" if key == "thesis" else "D", fontsize=7, va="top",
                color=colour, fontweight="bold")
    if star:
        b = cl.best()
        if b is not None:
            ax.plot(b[1] + .36, b[0] + .32, marker="*", color="#5b2c83", ms=9)
    ax.set_xticks(range(len(cl.xs)), [_fmt(v) for v in cl.xs], fontsize=7)
    ax.set_yticks(range(len(cl.ys)), [_fmt(v) for v in cl.ys], fontsize=7)
    ax.set_xlabel(LABELS.get(cl.x, cl.x), fontsize=8)
    ax.set_ylabel(LABELS.get(cl.y, cl.y), fontsize=8)
    return img


def _figure(path: Path, title: str, projections: list[Cells], refs: dict, kind: str,
            colorbar: str) -> Path:
    fig = new_figure(3.6 * len(projections), 3.2, layout=None)
    axes = fig.subplots(1, len(projections), squeeze=False)
    fig.subplots_adjust(wspace=0.45)
    img = None
    for ax, cl in zip(axes[0], projections):
        img = _panel(ax, cl, refs, kind, star=True)
    if img is not None:
        fig.colorbar(img, ax=list(axes[0]), shrink=0.85, label=colorbar)
    fig.suptitle(title, fontsize=9)
    return save_figure(fig, path, 90, bbox_inches="tight")


def write_map_figures(result: MapResult) -> list[tuple[str, Path]]:
    """Per mission: one heatmap figure per controller (colour = median largest |e|/bound of the
    cell's runs, text = completed/runs, hatched = none completed) and one per claim (colour =
    fraction of the cell's runs where it holds); T = the thesis's cell, D = the designed
    reading's, ★ = the cell with the most successes (then the smallest ratio)."""
    figdir = result.out / "figures"
    out = []
    levels = result.spec.levels
    pairs = [p for p in PAIRS if p[0] in levels and p[1] in levels]
    for m in result.fractions:
        refs = result.references.get(m, {})
        for ctrl in result.spec.controllers:
            cols = _columns(result.table, m, ctrl)
            if not cols:
                continue
            inputs = {k.removeprefix("input."): cols[k] for k in cols if k.startswith("input.")}
            ok = cols["outcome"] == "completed"
            ratio = cols["max_peak_ratio"].astype(float)
            proj = [cells(inputs, ok, ratio, x, y, levels) for x, y in pairs]
            cap = (f"{m}, {ctrl.upper()}: median largest |e|/bound per cell (green < 1 < red), "
                   f"completed/runs, hatched = none completed")
            out.append((cap, _figure(figdir / f"{m}_{ctrl}_ratio.png", cap, proj, refs, "ratio",
                                     "median largest |e|/bound")))
        for c in CLAIMS:
            rows = claim_rows(result.table, m, c)
            if rows is None:
                continue
            nan = np.full(rows["holds"].shape, np.nan)
            proj = [cells(rows["inputs"], rows["holds"], nan, x, y, levels) for x, y in pairs]
            cap = f"{m}: where “{c.text}” holds (fraction of the cell's runs; holds/runs)"
            out.append((cap, _figure(figdir / f"{m}_{c.key}.png", cap, proj, refs, "claim",
                                     "fraction where the claim holds")))
    return out
