"""The chapter-4 map: which measurement architectures fly the thesis's chapter-4 gains.

The thesis does not say at what rate its chapter-4 law ran nor where attitude and velocity came
from (``docs/chapter4_findings.md``).  The map flies the tray mission's controllers (``fsblf``,
the proposed law, and ``smc``) over the architecture (``mocap``: the whole law on the held
motion-capture pose; ``onboard``: IMU + estimators, two-rate loop) × the law's rate (per
architecture, :attr:`TrayMapSpec.rates`) × the motion-capture position noise (attitude noise
:data:`ATTITUDE_PER_POSITION` × it) × its latency × ε_p × the saturation form, with the campaign
engine (:func:`~blfquad.campaigns.runner.run_campaign`: chunked, resumable, local processes or
Dask).

Design: a full factorial, every cell flown exactly once.  Run ``i`` is cell ``i`` of
:func:`cells` (architecture slowest, then rate, noise, latency, ε_p, saturation form), given to
the engine as a *design* table (``CampaignFile.design``) rather than drawn.  Every cell flies
with the same seed (``common_seed``: the mission's own seed, 0), so two cells differ only by
their parameters, and each cell's flight is the one ``blfquad run tray --set ...`` flies with the
same values (:func:`cell_command`).  Categories are level indices in the rows (``architecture``:
0 = mocap, 1 = onboard; ``gains.<c>.saturation``: 0 = vector, 1 = axis); their labels are in the
Parquet fields' metadata and in ``tray_map.json``.

Folder (``OUT`` = ``reproduce --out`` ``/map``)::

    tray/              the campaign's results folder (campaign.json, chunks/, runs.parquet):
                       rerunning resumes it and flies nothing twice
    tray_map.parquet   one row per (cell, controller), reloadable (:func:`load_tray_map`)
    tray_map.json      the design, the labels, the symbols' rule and counts

Symbols of a flight (:func:`symbol`): **C** completed the horizon inside every bound; **B**
flew the whole horizon but left a bound (SMC is not stopped by a violation); **D** reached the
release (37 s), then ended; **·** ended before the release.
"""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa

from ..atomic import atomic_write_text, make_folder
from ..campaigns.runner import read_saved, run_campaign, write_parquet
from ..campaigns.spec import Campaign, load_campaign

#: Motion-capture attitude noise per unit of position noise, rad/m (0.5 mm ↔ 2 mrad, the
#: mission's defaults).
ATTITUDE_PER_POSITION = 4.0
ARCHITECTURES = ("mocap", "onboard")   # level index = position (parameters.PARAMETERS' labels)
SATURATIONS = ("vector", "axis")        # controllers.robust.SATURATION_FORMS
CONTROLLERS = ("fsblf", "smc")
TABLE = "tray_map.parquet"
SUMMARY = "tray_map.json"
CAMPAIGN = "tray"
#: The symbols of :func:`symbol`, with their meaning.
SYMBOLS = {"C": "completed the horizon inside every bound",
           "B": "flew the whole horizon but left a bound",
           "D": "reached the release, then ended",
           "·": "ended before the release"}


@dataclass(frozen=True)
class TrayMapSpec:
    """What the chapter-4 map flies.

    Attributes
    ----------
    rates : dict
        Architecture -> the law's rates, Hz (mocap: ``rates.control``; onboard:
        ``onboard.control_rate``).
    noises : tuple of float
        Motion-capture position noise, m.
    latencies : tuple of int
        Motion-capture latency, captures.
    eps_p : tuple of float
        ε_p of both controllers, m/s.
    saturations : tuple of str
        Saturation forms of both controllers.
    horizon : float or None
        s; None flies the mission's whole duration (76 s).
    """

    rates: dict = field(default_factory=lambda: {"mocap": (60, 240), "onboard": (240, 600)})
    noises: tuple = (0.0, 1e-4, 5e-4)
    latencies: tuple = (0, 1, 2)
    eps_p: tuple = (0.1, 1.0)
    saturations: tuple = SATURATIONS
    controllers: tuple = CONTROLLERS
    horizon: float | None = None
    seed: int = 0
    chunk_size: int = 12
    record_rate: int = 60

    def as_dict(self) -> dict:
        return dict(rates={k: list(v) for k, v in self.rates.items()}, noises=list(self.noises),
                    latencies=list(self.latencies), eps_p=list(self.eps_p),
                    saturations=list(self.saturations), controllers=list(self.controllers),
                    horizon=self.horizon, seed=self.seed, chunk_size=self.chunk_size,
                    record_rate=self.record_rate)

    @classmethod
    def from_dict(cls, d: dict) -> TrayMapSpec:
        return cls(rates={k: tuple(int(x) for x in v) for k, v in d["rates"].items()},
                   noises=tuple(float(x) for x in d["noises"]),
                   latencies=tuple(int(x) for x in d["latencies"]),
                   eps_p=tuple(float(x) for x in d["eps_p"]),
                   saturations=tuple(d["saturations"]), controllers=tuple(d["controllers"]),
                   horizon=None if d["horizon"] is None else float(d["horizon"]),
                   seed=int(d["seed"]), chunk_size=int(d["chunk_size"]),
                   record_rate=int(d["record_rate"]))


#: ``reproduce --map``: the whole mission over the whole factorial (144 cells × 2 controllers);
#: about 2 minutes on 2 cores.
FULL_TRAY_MAP = TrayMapSpec()
#: ``reproduce --map --quick``: one cell per architecture and saturation form, noiseless, one
#: capture late, ε_p = 1, over 40 s (past the release at 37 s).
QUICK_TRAY_MAP = TrayMapSpec(rates={"mocap": (60,), "onboard": (600,)}, noises=(0.0,),
                             latencies=(1,), eps_p=(1.0,), horizon=40.0, chunk_size=4)


def cells(spec: TrayMapSpec) -> list[dict]:
    """The factorial's cells in run order: dicts of architecture, rate (Hz), noise (m), latency
    (captures), eps_p (m/s), saturation.

    Raises
    ------
    ValueError
        Naming an empty or unknown level.
    """
    for arch in spec.rates:
        if arch not in ARCHITECTURES:
            raise ValueError(f"tray map: rates: unknown architecture {arch!r} (known: "
                             f"{ARCHITECTURES})")
    for name in ("noises", "latencies", "eps_p", "saturations", "controllers"):
        if not getattr(spec, name):
            raise ValueError(f"tray map: {name} has no levels")
    bad = [s for s in spec.saturations if s not in SATURATIONS]
    if bad:
        raise ValueError(f"tray map: saturations: unknown {bad} (known: {SATURATIONS})")
    out = []
    for arch in ARCHITECTURES:
        if not spec.rates.get(arch):
            continue
        for rate, noise, lat, eps, sat in itertools.product(
                spec.rates[arch], spec.noises, spec.latencies, spec.eps_p, spec.saturations):
            out.append(dict(architecture=arch, rate=int(rate), noise=float(noise),
                            latency=int(lat), eps_p=float(eps), saturation=sat))
    if not out:
        raise ValueError("tray map: rates names no architecture with a rate")
    return out


def design(spec: TrayMapSpec) -> dict[str, list[float]]:
    """The campaign's design table (parameter -> value per run) of :func:`cells`."""
    cs = cells(spec)
    out: dict[str, list[float]] = {
        "architecture": [float(ARCHITECTURES.index(c["architecture"])) for c in cs],
        "law.rate": [float(c["rate"]) for c in cs],
        "mocap.std_position": [c["noise"] for c in cs],
        "mocap.std_attitude": [ATTITUDE_PER_POSITION * c["noise"] for c in cs],
        "mocap.latency_samples": [float(c["latency"]) for c in cs]}
    for ctrl in spec.controllers:
        out[f"gains.{ctrl}.eps_p"] = [c["eps_p"] for c in cs]
        out[f"gains.{ctrl}.saturation"] = [float(SATURATIONS.index(c["saturation"])) for c in cs]
    return out


def cell_overrides(cell: dict, controllers=CONTROLLERS) -> dict:
    """The mission overrides of one cell (what ``blfquad run tray --set`` would take)."""
    out: dict = {"architecture": cell["architecture"],
                 "mocap": {"std_position": cell["noise"],
                           "std_attitude": ATTITUDE_PER_POSITION * cell["noise"],
                           "latency_samples": cell["latency"]},
                 "gains": {c: {"eps_p": cell["eps_p"], "saturation": cell["saturation"]}
                           for c in controllers}}
    if cell["architecture"] == "onboard":
        out["onboard"] = {"control_rate": cell["rate"]}
    else:
        out["rates"] = {"control": cell["rate"]}
    return out


def cell_command(cell: dict, controllers=CONTROLLERS, horizon: float | None = None) -> str:
    """The ``blfquad run tray`` line that flies ``cell``'s flights."""
    rate = ("onboard.control_rate" if cell["architecture"] == "onboard" else "rates.control")
    sets = [f"architecture={cell['architecture']}", f"{rate}={cell['rate']}",
            f"mocap.std_position={cell['noise']:g}",
            f"mocap.std_attitude={ATTITUDE_PER_POSITION * cell['noise']:g}",
            f"mocap.latency_samples={cell['latency']}"]
    for c in controllers:
        sets += [f"gains.{c}.eps_p={cell['eps_p']:g}", f"gains.{c}.saturation={cell['saturation']}"]
    dur = "" if horizon is None else f" --duration {horizon:g}"
    return ("blfquad run tray" + dur + " --controllers " + ",".join(controllers) + " "
            + " ".join(f"--set {s}" for s in sets))


def tray_map_campaign(spec: TrayMapSpec) -> Campaign:
    """The campaign of ``spec`` (checked)."""
    from ..scenarios.mission import scenario_path

    d = design(spec)
    overrides = {} if spec.horizon is None else {"duration": float(spec.horizon)}
    return load_campaign(scenario_path("tray"), changes=dict(
        name="map-tray", runs=len(d["architecture"]), seed=spec.seed, common_seed=True,
        reading="thesis",  # the map varies the printed law's own flight stack and ε
        controllers=list(spec.controllers), chunk_size=spec.chunk_size,
        record_rate=spec.record_rate, design=d), overrides=overrides)


# ---------------------------------------------------------------------------------------------
# reading the rows
# ---------------------------------------------------------------------------------------------
def decode(table: pa.Table, name: str) -> list:
    """Column ``input.<name>`` of ``table``, categories as their labels (from the field's
    metadata) and numbers as floats."""
    f = table.schema.field(f"input.{name}")
    values = table.column(f"input.{name}").to_pylist()
    meta = f.metadata or {}
    if b"labels" in meta:
        labels = json.loads(meta[b"labels"])
        return [labels[int(v)] for v in values]
    return [float(v) for v in values]


def symbol(row: dict, horizon: float, release: float) -> str:
    """C, B, D or · of one flight (see the module docstring) from its row."""
    tol = 1e-6
    if row["outcome"] == "completed":
        return "C"
    if row["flown_s"] >= horizon - tol:
        return "B"
    if row["flown_s"] >= release - tol:
        return "D"
    return "·"


@dataclass
class TrayMapResult:
    """A flown (or reloaded) chapter-4 map: per cell its parameters and each controller's row."""

    out: Path
    spec: TrayMapSpec
    table: pa.Table
    horizon: float = math.nan
    release: float = math.nan
    elapsed: float = 0.0

    @property
    def cells(self) -> list[dict]:
        return cells(self.spec)

    def rows(self, controller: str) -> list[dict]:
        """The rows of ``controller`` in run (cell) order, as dicts."""
        t = self.table
        sel = [i for i, c in enumerate(t.column("controller").to_pylist()) if c == controller]
        rows = t.take(pa.array(sel, pa.int64())).to_pylist()
        return sorted(rows, key=lambda r: r["run"])

    def symbols(self, controller: str) -> list[str]:
        return [symbol(r, self.horizon, self.release) for r in self.rows(controller)]

    def counts(self) -> dict:
        """Controller -> architecture -> symbol -> cells."""
        out: dict = {}
        for ctrl in self.spec.controllers:
            d = out.setdefault(ctrl, {})
            for cell, s in zip(self.cells, self.symbols(ctrl)):
                a = d.setdefault(cell["architecture"], {k: 0 for k in SYMBOLS})
                a[s] += 1
        return out

    def summary(self) -> dict:
        return dict(spec=self.spec.as_dict(), design="full factorial, every cell once, common "
                    "seed (the mission's)", cells=len(self.cells), rows=int(self.table.num_rows),
                    labels={"architecture": list(ARCHITECTURES),
                            "gains.<controller>.saturation": list(SATURATIONS)},
                    symbols=SYMBOLS, horizon_s=self.horizon, release_s=self.release,
                    counts=self.counts(), elapsed_s=self.elapsed)


def _mission_times(spec: TrayMapSpec) -> tuple[float, float]:
    from ..studies import load_mission

    m = load_mission("tray")
    horizon = float(m.spec.duration if spec.horizon is None else spec.horizon)
    return horizon, float(m.spec.payload.drop_time)


def run_tray_map(out: str | Path, spec: TrayMapSpec = FULL_TRAY_MAP, *, executor=None,
                 progress: bool = True) -> TrayMapResult:
    """Fly (or resume) the map into ``out`` (campaign in ``out/tray``) and write
    ``tray_map.parquet`` and ``tray_map.json``.

    Raises
    ------
    CampaignError
        If the campaign did not finish (interrupted, or tasks that failed): what was flown is
        kept and a rerun resumes it.
    """
    import time

    t0 = time.perf_counter()
    out = Path(out)
    make_folder(out)
    rep = run_campaign(tray_map_campaign(spec), out / CAMPAIGN, executor=executor,
                       progress=progress)
    table = rep.finished("tray map")
    write_parquet(out / TABLE, table)
    horizon, release = _mission_times(spec)
    result = TrayMapResult(out, spec, table, horizon, release)
    result.elapsed = time.perf_counter() - t0
    atomic_write_text(out / SUMMARY, json.dumps(result.summary(), indent=1, default=str) + "\n")
    return result


def load_tray_map(out: str | Path) -> TrayMapResult:
    """The map in ``out`` (``tray_map.parquet`` + ``tray_map.json``) without flying."""
    out = Path(out)
    d, spec, table = read_saved(out, SUMMARY, TABLE, "tray map", TrayMapSpec)
    return TrayMapResult(out, spec, table, float(d["horizon_s"]), float(d["release_s"]),
                         float(d.get("elapsed_s", 0.0)))


def symbol_tables(result: TrayMapResult) -> list[dict]:
    """The map as the tables of ``docs/chapter4_findings.md``: per ε_p one table whose rows are
    (architecture, rate, saturation, controller) and whose columns are (noise, latency), each
    cell a symbol.  Returns ``[{eps_p, columns: [(noise, latency)], rows: [{architecture, rate,
    saturation, controller, symbols: [...]}]}]``."""
    sp = result.spec
    by_key = {}
    for ctrl in sp.controllers:
        for cell, s in zip(result.cells, result.symbols(ctrl)):
            by_key[(cell["eps_p"], cell["architecture"], cell["rate"], cell["saturation"], ctrl,
                    cell["noise"], cell["latency"])] = s
    cols = [(n, lat) for n in sp.noises for lat in sp.latencies]
    out = []
    for eps in sp.eps_p:
        rows = []
        for arch in ARCHITECTURES:
            for rate in sp.rates.get(arch, ()):
                for sat in sp.saturations:
                    for ctrl in sp.controllers:
                        rows.append(dict(architecture=arch, rate=int(rate), saturation=sat,
                                         controller=ctrl, symbols=[
                                             by_key[(eps, arch, int(rate), sat, ctrl, n, lat)]
                                             for n, lat in cols]))
        out.append(dict(eps_p=eps, columns=cols, rows=rows))
    return out


def best_cell(result: TrayMapResult, controller: str) -> int | None:
    """Run index of ``controller``'s best cell: completed inside every bound with the smallest
    largest |e|/bound; else (none completed) the longest flight, then the smallest ratio."""
    rows = result.rows(controller)
    if not rows:
        return None
    done = [r for r in rows if r["outcome"] == "completed"]
    pool = done or rows
    key = (lambda r: (r["max_peak_ratio"], r["run"])) if done else (
        lambda r: (-r["flown_s"], r["max_peak_ratio"], r["run"]))
    return int(min(pool, key=key)["run"])


def as_array(rows: list[dict], key: str) -> np.ndarray:
    """Column ``key`` of ``rows`` as floats (NaN where missing)."""
    return np.array([float(r.get(key, math.nan)) for r in rows], float)
