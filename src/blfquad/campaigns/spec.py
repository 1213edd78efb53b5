"""Campaign files: what a Monte Carlo campaign varies, validated before any run starts.

This module holds the campaign file's schema (:class:`CampaignFile`), the validated
:class:`Campaign` and its checks, the seeds (:func:`run_seed`, :func:`parameter_rng`),
:func:`expected_ranges`, :func:`build_mission` and the loading (:func:`load_campaign`,
:func:`packaged_campaigns`); the distributions of ``[vary]`` are
:mod:`blfquad.campaigns.distributions`, the parameters and what a run's values become
:mod:`blfquad.campaigns.parameters`.

A campaign file (TOML) names a scenario, the number of runs, the controllers, one campaign seed
and the distributions of the varied parameters::

    name = "pipe-robustness"
    scenario = "pipe"             # packaged scenario, or a scenario .toml (relative to this file)
    runs = 2000                   # sampled conditions; each is flown by every controller
    seed = 20261214               # campaign seed: run i's seed comes from SeedSequence(seed, (i,))
    controllers = ["rsb", "smc", "geometric"]
    chunk_size = 25               # runs per task and per Parquet chunk
    record_rate = 10              # Hz, recorded trajectory (metrics are at control rate anyway)

    [overrides]                   # merged over the scenario, validated like it
    gains = { rsb = { mass = 1.33 } }

    [vary]                        # parameter = distribution
    payload.mass_scale = { dist = "uniform", low = 0.5, high = 1.5 }
    wind.speed = { dist = "uniform", low = 0.0, high = 3.0 }
    start.dx = { dist = "normal", mean = 0.0, std = 0.03, low = -0.1, high = 0.1 }

The varied parameters are listed in :data:`~blfquad.campaigns.parameters.PARAMETERS` (plus
``payload.<NAME>.<field>`` for one named payload and ``gains.<controller>.<keyword>`` for a
controller's constructor).  Distributions (:mod:`~blfquad.campaigns.distributions`) are
``fixed``, ``uniform``, ``loguniform``, ``normal`` (optionally truncated to ``[low, high]``) and
``choice``.  :func:`load_campaign` checks everything that can be checked without flying:
unknown fields and parameters, impossible distributions (``low > high``, a negative ``std``, a
truncation window with no probability mass), supports that leave a parameter's physical domain
(a payload mass that can be ``<= 0``) and initial errors that can start outside the mission's
bounds (attitude ones in the robust laws' own error coordinates, ``|2c sin Δ| < k``:
:func:`~blfquad.campaigns.parameters.attitude_start_limits`; a tray mission's at ``t = 0``
against every controller's bounds, :meth:`Campaign._check_tray_start`).  Every failure is a
:class:`~blfquad.config.ConfigError` naming the field.

Randomness: run ``i`` has the seed ``run_seed(seed, i)`` (63 bits, from
``SeedSequence(seed, spawn_key=(i,))``).  Each parameter is drawn from its own generator
``default_rng(SeedSequence(run_seed, spawn_key=(1, crc32(name))))``, so a parameter's value does
not change when other parameters are added to the campaign, and the sensor noise of the run is
drawn by :func:`blfquad.sim.simulate` from ``default_rng(run_seed)``.  A run is therefore
reproducible from the campaign file and its own seed alone (``blfquad replay``).
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import zlib
from dataclasses import dataclass, field
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import Field, model_validator

from ..adapters.crazyflie_firmware import register_if_configured
from ..config import (
    MAX_CAMPAIGN_STEPS,
    MAX_RUNS,
    ConfigError,
    StrictModel,
    loads_toml,
    merge,
    read_text,
    validate,
)
from .distributions import Distribution, Fixed
from .parameters import (
    CATEGORICAL_GAINS,
    FAULT_PARAMETERS,
    PARAMETERS,
    PAYLOAD_FIELDS,
    START_ANGLES,
    START_AXES,
    Parameter,
    attitude_start_limits,
    categorical,
    perturbed_start,
    run_overrides,
    start_bounds,
    start_errors,
    writes,
)

#: Version of the row format and of the sampling rules; part of every campaign's fingerprint.
FORMAT_VERSION = 1

_DATA = resources.files("blfquad.campaigns") / "data"


# ---------------------------------------------------------------------------------------------
# the campaign file
# ---------------------------------------------------------------------------------------------
class _Summary(StrictModel):
    worst_cases: int = Field(5, ge=0, description="worst runs listed per controller")
    bins: int = Field(6, ge=1, description="bins of the rate-against-parameter figures")


class CampaignFile(StrictModel):
    """Schema of a campaign file (see the module docstring and ``campaigns/data/pipe.toml``)."""

    name: str
    description: str = ""
    scenario: str
    runs: int = Field(gt=0)
    seed: int = Field(ge=0)
    controllers: list[str] = Field(min_length=1)
    chunk_size: int = Field(25, gt=0)
    record_rate: int = Field(10, gt=0)
    sensor_rate: int | None = Field(None, gt=0)
    reading: Literal["designed", "thesis"] = Field("designed", description=(
        "the gains flown (studies.readings): 'designed' by the rule of docs/design.md for the "
        "scenario with the campaign's overrides (which win over it), or the thesis's printed "
        "values"))
    compute_steps: int = Field(0, ge=0, le=100_000, description=(
        "> 0: each row also holds the compute per control step (columns compute_*_us), the "
        "controller stepped again on the first compute_steps recorded samples of its own "
        "flight (consecutive control steps when record_rate is the control rate)"))
    overrides: dict[str, Any] = {}
    vary: dict[str, Distribution] = {}
    # a designed experiment: parameter -> its value in run 0, 1, ..., runs - 1 (every column
    # `runs` long); run i flies row i of the table instead of a draw (see Campaign.sample)
    design: dict[str, list[float]] = {}
    # every run flies with `seed` itself instead of run_seed(seed, i): common random numbers,
    # so that the runs of a design differ only by their parameters
    common_seed: bool = False
    summary: _Summary = _Summary()

    @model_validator(mode="after")
    def _design(self):
        for name, col in self.design.items():
            if len(col) != self.runs:
                raise ValueError(f"design.{name} has {len(col)} values for runs = {self.runs} "
                                 f"(one per run)")
            if name in self.vary:
                raise ValueError(f"{name} is both in vary and in design; give it once")
        return self

    @model_validator(mode="after")
    def _name_and_size(self):
        if not _SAFE_NAME.fullmatch(self.name):
            raise ValueError(f"name = {self.name!r}: a campaign's name is its folder under "
                             f"results/campaigns, so it must be 1-100 letters, digits, '.', "
                             f"'_', '-' or '+', not starting with '.' or '-' (no '/'); use "
                             f"--out to write elsewhere")
        MAX_RUNS.check(self.runs, f"runs = {self.runs}")
        return self

    @model_validator(mode="after")
    def _controllers(self):
        from ..controllers import registry

        if any(n.startswith("cf-") for n in self.controllers):
            register_if_configured()  # the firmware's, named here (docs/crazyflie.md)
        for name in self.controllers:
            if name not in registry.QUADROTOR_CONTROLLERS:
                raise ValueError(f"unknown controller {name!r} (known: "
                                 f"{sorted(registry.QUADROTOR_CONTROLLERS)})")
        if len(set(self.controllers)) != len(self.controllers):
            raise ValueError(f"controllers must be unique, got {self.controllers}")
        return self


#: what a campaign name may be (it becomes a folder name)
_SAFE_NAME = re.compile(r"[A-Za-z0-9_+][A-Za-z0-9._+-]{0,99}")


def safe_name(text: str) -> str:
    """``text`` made into a campaign name (a safe folder name): other characters become ``_``."""
    out = re.sub(r"[^A-Za-z0-9._+-]", "_", text)[:100].lstrip(".-") or "campaign"
    return out


def run_seed(campaign_seed: int, run: int) -> int:
    """Seed of run ``run`` (a non-negative 63-bit integer) from the campaign seed.

    ``SeedSequence(campaign_seed, spawn_key=(run,))``: independent of the number of runs, the
    order they are flown in and the machine that flies them.
    """
    ss = np.random.SeedSequence(int(campaign_seed), spawn_key=(int(run),))
    return int(ss.generate_state(1, np.uint64)[0] >> np.uint64(1))


def parameter_rng(seed: int, name: str) -> np.random.Generator:
    """The generator of parameter ``name`` in the run with seed ``seed``."""
    key = zlib.crc32(name.encode("utf-8"))
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(1, key)))


@dataclass(frozen=True)
class Campaign:
    """A validated campaign, ready to fly (see :func:`load_campaign`).

    Attributes
    ----------
    spec : CampaignFile
    scenario_text : str
        The scenario file's content (so workers and replays need no access to the file).
    scenario_path : str
        Where it was read from (for messages).
    source : str
        The campaign file (or ``"<scenario NAME>"`` for a bare scenario).
    """

    spec: CampaignFile
    scenario_text: str
    scenario_path: str
    source: str = "<memory>"
    _cache: dict = field(default_factory=dict, compare=False, repr=False)

    # --- identity -------------------------------------------------------------------------
    def identity(self) -> dict:
        """What determines every row: not the number of runs, controllers or chunking."""
        from .. import __version__

        s = self.spec
        return dict(format=FORMAT_VERSION, blfquad=__version__, scenario=self.scenario_text,
                    overrides=s.overrides, seed=s.seed, record_rate=s.record_rate,
                    sensor_rate=s.sensor_rate,
                    vary={k: v.model_dump() for k, v in sorted(s.vary.items())},
                    # only when used, so that the fingerprints of earlier campaigns stay valid
                    **({"design": dict(sorted(s.design.items()))} if s.design else {}),
                    **({"common_seed": True} if s.common_seed else {}),
                    # the compute columns change the rows' schema (absent: as before them)
                    **({"compute_steps": s.compute_steps} if s.compute_steps else {}))

    @cached_property
    def fingerprint(self) -> str:
        """SHA-256 (hex) of :meth:`identity`: results with equal fingerprints can be merged."""
        text = json.dumps(self.identity(), sort_keys=True, default=str)
        return hashlib.sha256(text.encode("utf-8")).hexdigest()

    def to_payload(self) -> dict:
        """A plain, picklable dict that :meth:`from_payload` turns back into this campaign."""
        return dict(spec=self.spec.model_dump(), scenario_text=self.scenario_text,
                    scenario_path=self.scenario_path, source=self.source)

    @classmethod
    def from_payload(cls, payload: dict) -> Campaign:
        spec = validate(CampaignFile, payload["spec"], payload.get("source", "<payload>"))
        return cls(spec, payload["scenario_text"], payload["scenario_path"],
                   payload.get("source", "<payload>"))

    def with_changes(self, **changes) -> Campaign:
        """A copy with top-level fields changed (validated again)."""
        data = {**self.spec.model_dump(), **changes}
        return Campaign(validate(CampaignFile, data, self.source), self.scenario_text,
                        self.scenario_path, self.source)

    # --- the scenario --------------------------------------------------------------------
    @property
    def mission(self):
        """The scenario as a :class:`~blfquad.scenarios.mission.WaypointMission`, built once."""
        if "mission" not in self._cache:
            self._cache["mission"] = build_mission(self.scenario_text, self.spec.overrides,
                                                   self.scenario_path)
        return self._cache["mission"]

    def seed_of(self, run: int) -> int:
        """Seed of run ``run``: :func:`run_seed`, or the campaign's seed with ``common_seed``."""
        return int(self.spec.seed) if self.spec.common_seed else run_seed(self.spec.seed, run)

    def seeds(self, runs=None) -> np.ndarray:
        """Seeds of runs ``0 .. runs-1`` (default the campaign's ``runs``), shape (runs,)."""
        n = self.spec.runs if runs is None else int(runs)
        return np.array([self.seed_of(i) for i in range(n)], dtype=np.int64)

    @property
    def inputs(self) -> list[str]:
        """The parameters a run's row records (``input.<name>``): drawn, then designed."""
        return [*self.spec.vary, *self.spec.design]

    def sample(self, seed: int, run: int | None = None) -> dict[str, float]:
        """The varied parameters' values of run ``run`` with seed ``seed`` (file order): the
        drawn ones from ``seed``, the designed ones from row ``run`` of the design (which a
        campaign with a design needs)."""
        out = {name: dist.sample(parameter_rng(seed, name))
               for name, dist in self.spec.vary.items()}
        if self.spec.design:
            if run is None or not 0 <= int(run) < self.spec.runs:
                raise ValueError(f"campaign {self.spec.name}: a designed run is named by its "
                                 f"index 0..{self.spec.runs - 1} (--run), got {run}")
            out.update({name: float(col[int(run)]) for name, col in self.spec.design.items()})
        return out

    def labels(self) -> dict[str, list[str]]:
        """The categories of every categorical input (level index -> label), by parameter."""
        out = {}
        for name in self.inputs:
            p = self.parameter(name, name, [pl.payload.name for pl in self.mission.payloads])
            if p.labels:
                out[name] = list(p.labels)
        return out

    # --- checks ----------------------------------------------------------------------------
    def check(self) -> None:
        """Everything that can fail without flying (raises :class:`ConfigError`)."""
        m = self.mission
        s = self.spec
        physics = m.spec.rates.physics
        flights = s.runs * len(s.controllers)
        MAX_CAMPAIGN_STEPS.check(
            flights * m.spec.duration * physics,
            f"{self.source}: runs = {s.runs} x {len(s.controllers)} controller(s) x "
            f"duration = {m.spec.duration:g} s x rates.physics = {physics} Hz")
        for key in ("record_rate", "sensor_rate"):
            v = getattr(s, key)
            if v is not None and physics % v:
                raise ConfigError(f"{self.source}: {key} = {v} Hz does not divide the "
                                  f"scenario's physics rate {physics} Hz")
        payloads = [p.payload.name for p in m.payloads]
        supports = {name: (f"{self.source}: vary.{name}", dist) for name, dist in s.vary.items()}
        supports.update({name: (f"{self.source}: design.{name}", Fixed(dist="fixed", value=0.0))
                         for name in s.design})
        for name, (where, dist) in supports.items():
            param = self.parameter(name, where, payloads)
            if m.kind not in param.missions:
                raise ConfigError(f"{where}: {name} applies to {' and '.join(param.missions)} "
                                  f"missions, not to this {m.kind} mission")
            if name in s.design:
                col = s.design[name]
                lo, hi = (min(col), max(col)) if col else (0.0, 0.0)
                for v in col if param.labels or name == "mocap.latency_samples" else ():
                    if v != int(v):
                        raise ConfigError(f"{where}: {v:g} is not an integer "
                                          f"{'level index' if param.labels else 'count'}")
            else:
                lo, hi = dist.support()
            if not (math.isfinite(lo) and math.isfinite(hi)):
                if param.low == -math.inf and param.high == math.inf:
                    continue
                raise ConfigError(f"{where}: the distribution is unbounded ([{lo}, {hi}]); "
                                  f"truncate it with low/high inside the parameter's domain")
            bad_low = lo < param.low or (param.low_open and lo <= param.low)
            bad_high = hi > param.high or (param.high_open and hi >= param.high)
            if bad_low or bad_high:
                lb = "(" if param.low_open else "["
                hb = ")" if param.high_open else "]"
                rule = (f" ({self.start_rule(name)})" if name in START_AXES or name in START_ANGLES
                        else "")
                raise ConfigError(f"{where}: values in [{lo:g}, {hi:g}] {param.unit} are "
                                  f"possible, outside the domain {lb}{param.low:.6g}, "
                                  f"{param.high:.6g}{hb} {param.unit}{rule}")
            if name.startswith("fault.") and name.endswith("_time") and hi >= m.spec.duration:
                raise ConfigError(f"{where}: times up to {hi:g} s are possible, not before the "
                                  f"mission's end (duration = {m.spec.duration:g} s): the fault "
                                  f"would never happen in such a run")
            if name == "fault.stuck_speed":
                try:  # the vehicle's own rule for a stuck rotor's speed, at both ends
                    m.vehicle.with_rotor_stuck(0, lo).with_rotor_stuck(0, hi)
                except ValueError as err:
                    raise ConfigError(f"{where}: speeds in [{lo:g}, {hi:g}] rad/s are possible, "
                                      f"outside the vehicle's rotor range: {err}") from None
            if name.startswith("gains."):
                self._check_gain(name, lo, hi, where)
        self._check_conflicts()
        self._check_gusts()
        self._check_faults()
        self._check_tray_design()
        self._check_tray_start()

    def _check_tray_start(self) -> None:
        """A tray campaign's start errors at every corner of their supports: inside each flown
        controller's bounds at ``t = 0`` as the engine checks them, from a start at rest (the
        full-state law's ``z_2 = ż + Λ1 z`` too, against its ``k_2 = k̇ + Λ1 k``), in its own
        error coordinates."""
        from itertools import product

        from .. import layout as L
        from ..studies import build_controller

        m = self.mission
        names = [n for n in self.inputs if n in START_AXES or n in START_ANGLES]
        if m.kind != "tray" or not names:
            return
        sup = [self.spec.vary[n].support() if n in self.spec.vary
               else (min(self.spec.design[n]), max(self.spec.design[n])) for n in names]
        r0 = m.reference.evaluate(0.0)
        for name in self.spec.controllers:
            ctrl = build_controller(m, name)
            b = m.bounds_for(ctrl)
            lo, hi = b if not callable(b) else tuple(x[0] for x in b([0.0]))
            labels = getattr(ctrl, "error_names", ())
            for corner in product(*sup):
                values = dict(zip(names, corner))
                y = perturbed_start(m, values)[:L.QY_N]
                # with an engage the law flies from the measured state (sim.engage); its
                # position errors are judged against the mission's reference all the same
                r = r0 if m.engage is None else m.engage.at_engage(y, r0)
                ctrl.reset()
                e = ctrl.update(0.0, y, r).error.copy()
                ctrl.reset()
                e[L.QE_POS] += (r - r0)[L.QR_POS]
                bad = np.flatnonzero(~((e > lo) & (e < hi)))
                if bad.size:
                    j = int(bad[0])
                    label = labels[j] if j < len(labels) else f"e[{j}]"
                    raise ConfigError(
                        f"{self.source}: vary: the start {values} gives {name}'s error "
                        f"{label} = {e[j]:+.4g} at t = 0, outside its bound ({lo[j]:.4g}, "
                        f"{hi[j]:.4g}): infeasible from this start (narrow the start.* "
                        f"supports)")

    def _check_tray_design(self) -> None:
        """Every designed run of a tray mission gives a valid mission file (a rate that does not
        divide the physics rate fails here, naming the run, not after flying)."""
        if self.mission.kind != "tray" or not self.spec.design:
            return
        from ..scenarios.tray import TrayFile

        data = merge(loads_toml(self.scenario_text, self.scenario_path), self.spec.overrides)
        seen: set[str] = set()
        for i in range(self.spec.runs):
            where = f"{self.source}: design, run {i}"
            values = {n: float(c[i]) for n, c in self.spec.design.items()}
            try:
                over = run_overrides(values, self.spec.seed, self.mission)
            except ValueError as err:
                raise ConfigError(f"{where}: {err}") from None
            key = json.dumps(over, sort_keys=True)
            if key not in seen:
                seen.add(key)
                validate(TrayFile, merge(data, over), where)

    def parameter(self, name: str, where: str, payloads: list[str]) -> Parameter:
        """The :class:`~blfquad.campaigns.parameters.Parameter` ``name`` stands for (raises
        naming it if it is unknown)."""
        if name in PARAMETERS:
            p = PARAMETERS[name]
            if name in START_AXES or name in START_ANGLES:
                return self._start_domain(name, p)
            return p
        parts = name.split(".")
        if parts[0] == "payload" and len(parts) == 3:
            if parts[1] not in payloads:
                raise ConfigError(f"{where}: the scenario has no payload {parts[1]!r} "
                                  f"(payloads: {payloads})")
            if parts[2] in PAYLOAD_FIELDS:
                return PAYLOAD_FIELDS[parts[2]]
            raise ConfigError(f"{where}: unknown payload field {parts[2]!r} (known: "
                              f"{sorted(PAYLOAD_FIELDS)})")
        if parts[0] == "gains" and len(parts) == 3:
            if parts[2] in CATEGORICAL_GAINS:
                return categorical(CATEGORICAL_GAINS[parts[2]], "", f"{parts[1]}'s {parts[2]}",
                                   ("waypoints", "tray"))
            return Parameter("", "controller gain", missions=("waypoints", "tray"))
        raise ConfigError(f"{where}: unknown parameter {name!r} (known: "
                          f"{', '.join(PARAMETERS)}, payload.NAME.FIELD, gains.CTRL.KEYWORD)")

    def _start_domain(self, name: str, p: Parameter) -> Parameter:
        """Initial errors must start strictly inside the bounds (with the scenario's own; with
        a ``[bounds.schedule]``, inside its ``k σ(0)``:
        :func:`~blfquad.campaigns.parameters.start_bounds`), the attitude in the laws' own error
        coordinates (:func:`~blfquad.campaigns.parameters.attitude_start_limits`), counting the
        error the mission's own start already has."""
        m = self.mission
        ep, ea = start_errors(m, m.x0())
        if name in START_AXES:
            i = START_AXES[name]
            k, e0 = float(start_bounds(m)[0][i]), float(ep[i])
        else:
            i = START_ANGLES[name]
            k, e0 = float(self.attitude_limits()[0][i]), float(ea[i])
        return Parameter(p.unit, p.help, -k - e0, k - e0, True, True, missions=p.missions)

    def start_rule(self, name: str) -> str:
        """Why a start parameter's domain is what it is (for messages)."""
        if name in START_AXES:
            return "strictly inside the position bound, counting the mission's own start error"
        rule = self.attitude_limits()[1][START_ANGLES[name]]
        return f"{rule}, counting the mission's own start error"

    def attitude_limits(self) -> tuple[np.ndarray, list[str]]:
        """:func:`~blfquad.campaigns.parameters.attitude_start_limits` of the campaign's mission
        and controllers (cached)."""
        if "attitude_limits" not in self._cache:
            self._cache["attitude_limits"] = attitude_start_limits(self.mission,
                                                                   self.spec.controllers)
        return self._cache["attitude_limits"]

    def _check_gain(self, name: str, lo: float, hi: float, where: str) -> None:
        from ..controllers import registry
        from ..studies import build_controller

        _, ctrl, key = name.split(".")
        if ctrl not in registry.QUADROTOR_CONTROLLERS:
            raise ConfigError(f"{where}: unknown controller {ctrl!r} (known: "
                              f"{sorted(registry.QUADROTOR_CONTROLLERS)})")
        # a controller not flown now may be added later (its gains are sampled all the same,
        # so that adding it keeps every other row)
        base = dict(self.mission.spec.gains.get(ctrl, {}))
        labels = CATEGORICAL_GAINS.get(key)
        for value in sorted({lo, hi}):
            try:
                build_controller(self.mission, ctrl,
                                 {**base, key: labels[int(value)] if labels else value})
            except (TypeError, ValueError) as err:
                raise ConfigError(f"{where} = {value:g}: {err}") from None

    def _check_conflicts(self) -> None:
        names = set(self.spec.vary)
        has_mass = {n for n in names if n.split(".")[-1] == "mass" and n.startswith("payload.")}
        has_scale = {n for n in names if n.split(".")[-1] == "mass_scale"
                     and n.startswith("payload.")}
        if has_mass and has_scale:
            raise ConfigError(f"{self.source}: vary.{sorted(has_scale)[0]} and "
                              f"vary.{sorted(has_mass)[0]} both set payload masses; vary one")

    def _check_gusts(self) -> None:
        varied = [n for n in self.spec.vary if n.startswith("gust.")]
        if varied and not self.mission.gusts:
            missing = [n for n in ("gust.start", "gust.duration", "gust.speed", "gust.direction")
                       if n not in self.spec.vary]
            if missing:
                raise ConfigError(f"{self.source}: vary.{varied[0]}: the scenario has no gust to "
                                  f"take the other fields from; vary {', '.join(missing)} too")


    def _check_faults(self) -> None:
        kinds = {f.kind for f in self.mission.spec.faults}
        varies = set(self.spec.vary) | set(self.spec.design)
        for kind, prefix, _, vector, need in FAULT_PARAMETERS:
            varied = [n for n in varies if n.startswith(prefix)]
            if not varied or kind in kinds:
                continue
            missing = [prefix + f for f in need if prefix + f not in varies]
            if vector and not any(prefix + a in varies for a in "xyz"):
                missing.append(f"{prefix}x, y or z")
            if missing:
                raise ConfigError(f"{self.source}: vary.{varied[0]}: the scenario has no "
                                  f"{kind!r} fault to take the other fields from; vary "
                                  f"{', '.join(missing)} too (a fixed value: NAME=VALUE)")


def expected_ranges(vary: dict) -> dict:
    """What a campaign states before flying about its payloads and wind, for the designed
    reading's disturbance bounds (:func:`blfquad.studies.design.mission_disturbance`): the
    supports of ``payload.mass_scale`` (``payload_scale``), of ``payload.com_dx``/``com_dy``
    (``com_offset``, m) and the largest ``wind.speed`` plus ``gust.speed`` (``wind_speed``,
    m/s), where the campaign varies them."""
    out: dict = {}
    if "payload.mass_scale" in vary:
        out["payload_scale"] = tuple(float(v) for v in vary["payload.mass_scale"].support())
    if "payload.com_dx" in vary or "payload.com_dy" in vary:
        out["com_offset"] = tuple(tuple(float(v) for v in vary[n].support()) if n in vary
                                  else (0.0, 0.0) for n in ("payload.com_dx", "payload.com_dy"))
    speeds = [vary[n].support()[1] for n in ("wind.speed", "gust.speed") if n in vary]
    if speeds:
        out["wind_speed"] = float(sum(speeds))
    return out


def build_mission(scenario_text: str, overrides: dict, source: str):
    """Build a mission (waypoints or tray, :func:`blfquad.studies.mission_from_data`) from a
    scenario file's text, with the campaign's overrides merged over it."""
    from ..studies import mission_from_data

    data = loads_toml(scenario_text, source)
    return mission_from_data(merge(data, overrides), f"{source} (with the campaign's overrides)")


# ---------------------------------------------------------------------------------------------
# loading
# ---------------------------------------------------------------------------------------------
def packaged_campaigns() -> list[str]:
    """Names of the campaign files shipped with blfquad."""
    return sorted(p.name.removesuffix(".toml") for p in _DATA.iterdir() if p.name.endswith(".toml"))


def _read_toml(path: Path) -> dict:
    return loads_toml(read_text(path, "campaign or scenario file"), path)


def _flat_keys(data, prefix: str = "") -> list[str]:
    if not isinstance(data, dict):
        return [prefix]
    return [k for key, v in data.items()
            for k in _flat_keys(v, f"{prefix}.{key}" if prefix else str(key))]


def _flatten_vary(data: Any, prefix: str = "") -> dict:
    """``{payload: {mass: {dist: ...}}}`` -> ``{"payload.mass": {dist: ...}}``."""
    if not isinstance(data, dict):
        raise ConfigError(f"vary.{prefix}: expected a distribution table such as "
                          f"{{ dist = \"uniform\", low = 0, high = 1 }}, got {data!r}")
    out = {}
    for key, value in data.items():
        name = f"{prefix}.{key}" if prefix else str(key)
        if isinstance(value, dict) and "dist" not in value:
            out.update(_flatten_vary(value, name))
        else:
            out[name] = value
    return out


def _check_override_names(overrides, source: str) -> None:
    """Refuse a campaign parameter that is not a mission key given as a mission value
    (``[overrides]``, ``--set``): it has one name, and it is a ``[vary]`` name (a fixed value
    is ``--vary NAME=VALUE``); the message names the mission keys it writes."""
    if not isinstance(overrides, dict):
        return
    for key in _flat_keys(overrides):
        if key in PARAMETERS and writes(key) != key:
            raise ConfigError(
                f"{source}: overrides: {key} is a campaign parameter, not a key of the mission "
                f"file (it writes {writes(key)}): vary it, a fixed value as --vary {key}=VALUE "
                f"or {key} = {{ dist = \"fixed\", value = ... }} in [vary]")


def load_campaign(name_or_path: str | Path, changes: dict | None = None,
                  vary: dict | None = None, overrides: dict | None = None) -> Campaign:
    """Load, validate and check a campaign.

    Parameters
    ----------
    name_or_path : str or Path
        A packaged campaign (``"pipe"``, ``"ring"``), a campaign ``.toml`` file (it has a
        ``scenario`` key), or a scenario (packaged name or ``.toml``) to sweep with no
        variations but those in ``vary``.
    changes : dict, optional
        Top-level fields replaced before validation (``runs``, ``seed``, ``controllers``, ...).
    vary : dict, optional
        ``name -> distribution table`` merged over the file's ``[vary]``.
    overrides : dict, optional
        Scenario overrides merged over the file's ``[overrides]`` (e.g. ``{"duration": 5.0}``).

    Returns
    -------
    Campaign
        Checked: every failure raises :class:`~blfquad.config.ConfigError` naming the field.
    """
    from ..scenarios.mission import packaged_scenarios, scenario_path

    text = str(name_or_path)
    path = Path(text)
    if path.suffix == ".toml":
        data = _read_toml(path)
        source = str(path)
        if "scenario" not in data:
            if "waypoints" in data or "robot" in data:  # a mission file: sweep it bare
                data, source = {"scenario": str(path.resolve())}, f"<scenario {path}>"
            else:
                raise ConfigError(f"{path}: missing field 'scenario' (a campaign file names the "
                                  f"scenario it sweeps)")
        base_dir = path.parent
    elif text in packaged_campaigns():
        p = Path(str(_DATA / f"{text}.toml"))
        data, source, base_dir = _read_toml(p), str(p), p.parent
    elif text in packaged_scenarios():
        data, source, base_dir = {"scenario": text}, f"<scenario {text}>", Path(".")
    else:
        raise ConfigError(f"campaign {text!r} is neither packaged (campaigns: "
                          f"{packaged_campaigns()}, scenarios: {packaged_scenarios()}) nor a "
                          f".toml file")
    if "vary" in data:
        data["vary"] = _flatten_vary(data["vary"])
    if source.startswith("<scenario"):
        mission_defaults = {"name": safe_name(Path(data["scenario"]).stem), "runs": 100,
                            "seed": 0}
        data = {**mission_defaults, **data}
    data = {**data, **(changes or {})}
    if vary:
        data["vary"] = {**data.get("vary", {}), **_flatten_vary(vary)}
    if overrides:
        data["overrides"] = merge(data.get("overrides", {}), overrides)
    _check_override_names(data.get("overrides"), source)
    if "controllers" not in data and isinstance(data.get("scenario"), str):
        data["controllers"] = None  # filled from the scenario below
    scen = data.get("scenario")
    if not isinstance(scen, str):
        raise ConfigError(f"{source}: scenario = {scen!r}: expected a scenario name or path")
    if scen.endswith(".toml") and not Path(scen).is_absolute():
        scen = str((base_dir / scen).resolve())
    try:
        spath = scenario_path(scen)
    except ConfigError as err:
        raise ConfigError(f"{source}: scenario: {err}") from None
    try:
        scenario_text = read_text(spath, "scenario file")
    except ConfigError as err:
        raise ConfigError(f"{source}: scenario = {scen!r}: {err}") from None
    if data.get("controllers") is None:
        scen_data = loads_toml(scenario_text, spath)
        data["controllers"] = scen_data.get("controllers", ["rsb", "smc"])
    data["scenario"] = scen
    spec = validate(CampaignFile, data, source)
    if spec.reading == "designed":  # the design for the scenario as the campaign sets it
        from ..studies.readings import reading

        spec = spec.model_copy(update={"overrides": reading(
            spath, "designed", spec.overrides, expect=expected_ranges(spec.vary)).overrides})
    campaign = Campaign(spec, scenario_text, str(spath), source)
    campaign.check()
    return campaign
