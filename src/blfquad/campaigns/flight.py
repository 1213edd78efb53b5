"""One run of a campaign: from its seed to the inputs, the flight and one table row.

:class:`Flyer` holds what every run of a campaign shares and is built once per worker process: the
campaign's :class:`~blfquad.scenarios.mission.WaypointMission` (validated, its minimum-snap
reference solved, its clearance checked) and the mission file's data with the campaign's overrides.
Every run, of either mission kind, is flown one way: its sampled values become mission overrides
(:func:`~blfquad.campaigns.parameters.run_overrides`, with the run's seed as the mission's
``seed``), merged over the campaign's mission file, loaded
(:func:`~blfquad.studies.missions.derive_mission`, which keeps the campaign mission's solved
reference and world where the run leaves them) and flown as ``blfquad run MISSION --set ...``
flies it: each controller built for the run's mission (:func:`~blfquad.studies.build_controller`,
so it flies the run's nominal model and gains) and flown with
:func:`~blfquad.studies.flight_kwargs`.

The row (see :func:`row_schema`) holds the run's identity (``run``, ``controller``, ``seed``),
its sampled inputs (``input.<parameter>``) and a few derived ones (heaviest payload, wind speed),
the outcome and every metric: per-axis peak ``|e|``/bound ratios and time outside the bounds
(engine counters at control rate), RMS errors (from the recorded samples), clearance to each
obstacle, the landing miss of every payload and rotor saturation; with the campaign's
``compute_steps > 0`` also the compute per control step (:func:`compute_row`).

A tray mission's rows add what the chapter-4 verdicts read (:data:`TRAY_COLUMNS`): whether the
flight reached the release, the drop transient of :func:`~blfquad.analysis.missions.drop_transient`
and the RMS of the velocity and attitude-rate errors.
"""

from __future__ import annotations

import dataclasses
import json
import math
import traceback
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numpy as np
import pyarrow as pa

from .. import layout as L
from ..adapters.crazyflie_firmware import register_if_configured
from ..analysis.metrics import error_metrics
from ..config import loads_toml, merge
from ..controllers.base import step_times_us
from ..models.quadrotor import Payload
from ..sim.result import ERROR_OUTCOME, OutcomeKind, SimResult
from ..sim.simulate import RunSpec, simulate_many
from ..studies import build_controller, measure_flight
from ..studies.flights import mission_kwargs
from ..studies.missions import derive_mission
from .parameters import check_start_errors, horizontal, run_overrides, start_bounds
from .spec import Campaign

AXES = L.QE_NAMES  # x, y, z (m), phi, theta, psi (rad)


def row_schema(campaign: Campaign) -> pa.Schema:
    """The Arrow schema of a campaign's rows (fixed by the campaign, the same on every worker)."""
    m = campaign.mission
    f64, b, s, i64 = pa.float64(), pa.bool_(), pa.string(), pa.int64()
    cols = [("run", i64), ("controller", s), ("seed", i64)]
    labels = campaign.labels()
    # a categorical input is its level index; its labels travel in the field's metadata
    cols += [pa.field(f"input.{name}", f64, metadata=(
        {"labels": json.dumps(labels[name])} if name in labels else None))
        for name in campaign.inputs]
    cols += [("payload_mass_max_kg", f64), ("payload_mass_total_kg", f64),
             ("wind_speed_mps", f64), ("wind_direction_rad", f64)]
    cols += [("outcome", s), ("outcome_time_s", f64), ("message", s),
             ("bound_violated", b), ("collided", b), ("crashed", b), ("drop_missed", b),
             ("failed", b),
             ("infeasible_start", b), ("flown_s", f64), ("physics_steps", i64),
             ("max_peak_ratio", f64)]
    cols += [(f"peak_ratio.{a}", f64) for a in AXES]
    cols += [(f"time_outside_s.{a}", f64) for a in AXES]
    cols += [(f"rms.{a}", f64) for a in AXES]
    cols += [("min_clearance_m", f64), ("hit", s)]
    cols += [(f"clearance_m.{n}", f64) for n in m.world.obstacle_names()]
    for p in _targets(m):
        cols += [(f"miss_m.{p.payload.name}", f64), (f"drop_hit.{p.payload.name}", b)]
    for c in _cable_targets(m):
        cols += [(f"miss_m.{c.name}", f64), (f"drop_hit.{c.name}", b)]
    for c in getattr(m, "cable_payloads", ()):  # the swing during the carry (degrees)
        cols += [(f"swing_max_deg.{c.name}", f64), (f"swing_rms_deg.{c.name}", f64)]
    cols += [("saturation_fraction", f64), ("saturation_max_thrust_excess_N", f64)]
    if m.kind == "tray":
        cols += [(c, b if c == "reached_release" else f64) for c in tray_columns(m)]
    if campaign.spec.compute_steps:
        cols += [(c, f64) for c in COMPUTE_COLUMNS[:2]] + [(COMPUTE_COLUMNS[2], i64)]
    return pa.schema(cols)


#: Per released payload, the chapter-4 columns ``drop.<payload>.<key>`` (keys of
#: :func:`~blfquad.analysis.missions.drop_transient`; m and s).
TRAY_COLUMNS = ("before", "peak", "peak_time", "rise", "max_excursion", "settle_time",
                "window_flown")


def tray_columns(mission) -> list[str]:
    """The extra row columns of a tray mission (see :data:`TRAY_COLUMNS`)."""
    from ..analysis.missions import RATE_AXES

    cols = ["reached_release"]
    for p in _targets(mission):
        cols += [f"drop.{p.payload.name}.{k}" for k in TRAY_COLUMNS]
    return cols + [f"rate_rms.{a}" for a in RATE_AXES]


#: Compute columns of a campaign with ``compute_steps > 0``: median and 99th percentile of the
#: step times (µs) and the number of steps timed.
COMPUTE_COLUMNS = ("compute_median_us", "compute_p99_us", "compute_steps")


def compute_row(ctrl, res: SimResult, steps: int) -> dict:
    """The compute columns of one flight: ``ctrl`` stepped again, in this process, on the first
    ``steps`` recorded samples of its own flight (true states as measurements, the references
    it held), each step timed by :func:`~blfquad.controllers.base.step_times_us`."""
    n = min(int(steps), res.n)
    us = step_times_us(ctrl, res.t[:n], res.x[:n, :L.QY_N], res.r[:n]) if n else np.empty(0)
    return {COMPUTE_COLUMNS[0]: float(np.median(us)) if us.size else math.nan,
            COMPUTE_COLUMNS[1]: float(np.percentile(us, 99)) if us.size else math.nan,
            COMPUTE_COLUMNS[2]: int(us.size)}


def _cable_targets(mission):
    """Cable payloads with a target released during the mission (as :func:`_targets`)."""
    return [c for c in getattr(mission, "cable_payloads", ()) if c.target_center is not None
            and c.release_time is not None and c.release_time <= mission.spec.duration]


def _targets(mission):
    """Payloads with a target that are dropped during the mission (a shortened mission that
    ends before a drop does not count that drop; a flight that stops before it misses it)."""
    return [p for p in mission.payloads if mission.drop_target(p) is not None
            and p.drop_time is not None and p.drop_time <= mission.spec.duration]


@dataclasses.dataclass(frozen=True)
class RunSetup:
    """Everything one run flies with.

    Attributes
    ----------
    seed : int
    values : dict
        Sampled parameter values, by parameter name.
    payloads : list of Payload
        The payloads as carried in this run (scenario order).
    wind_mean : tuple of 3 float
        Mean wind, world frame, m/s.
    kwargs : dict
        For :func:`blfquad.sim.simulate`, without the controller and its bounds
        (:func:`~blfquad.studies.flights.mission_kwargs` of ``mission``; :meth:`Flyer.build`
        adds both: a funnel law is monitored against its own ``k(t)``).
    mission : Mission
        The run's own mission: the campaign's with the run's values merged in.
    """

    seed: int
    values: dict
    payloads: list
    wind_mean: tuple
    kwargs: dict
    mission: Any


class Flyer:
    """Builds and flies the runs of one campaign (one per worker process; see module docs).

    Parameters
    ----------
    campaign : Campaign
        A checked campaign (:func:`~blfquad.campaigns.spec.load_campaign`).
    """

    def __init__(self, campaign: Campaign):
        self.campaign = campaign
        m = self.mission = campaign.mission
        # build every lazily computed part now: a Dask worker's threads share this object
        _ = (m.vehicle, m.plant, m.reference, m.world, m.payloads, m.events)
        self.schema = row_schema(campaign)
        self.start_bounds = start_bounds(m)  # how far a sampled start may reach (parameters.py)
        self.attitude_limits = campaign.attitude_limits()  # ... and turn, in the laws' errors
        self.targets = _targets(m)
        self.cable_targets = _cable_targets(m)
        self.physics_rate = m.spec.rates.physics
        self.tray = m.kind == "tray"
        # the mission file as the campaign flies it (its [overrides], the designed reading's
        # gains): every run merges its own values over it
        self._data = merge(loads_toml(campaign.scenario_text, campaign.scenario_path),
                           campaign.spec.overrides)
        self._source = f"{campaign.scenario_path} (with the campaign's and the run's values)"

    # --- set-up ------------------------------------------------------------------------------
    def controller(self, name: str, setup: RunSetup):
        """The controller ``name`` of ``setup``'s run: built for the run's mission, so with its
        nominal model and gains (:func:`~blfquad.studies.build_controller`); a firmware
        controller (``cf-...``) is registered in this worker first."""
        if name.startswith("cf-"):
            register_if_configured()
        return build_controller(setup.mission, name)

    def overrides(self, seed: int, values: dict, record_rate: int | None = None) -> dict:
        """The mission overrides of the run with seed ``seed`` and values ``values``: its
        parameters (:func:`~blfquad.campaigns.parameters.run_overrides`) and the campaign's record
        rate and (waypoint missions) sensor rate as ``rates.record`` / ``rates.sensor``."""
        over = run_overrides(values, seed, self.mission)
        rates = over.setdefault("rates", {})
        rates["record"] = int(record_rate or self.campaign.spec.record_rate)
        if not self.tray and self.campaign.spec.sensor_rate is not None:
            rates["sensor"] = int(self.campaign.spec.sensor_rate)
        return over

    def setup(self, seed: int, record_rate: int | None = None,
              run: int | None = None) -> RunSetup:
        """Sample the run with seed ``seed`` and build what it flies with.

        Parameters
        ----------
        seed : int
            The run's seed (:meth:`~blfquad.campaigns.spec.Campaign.seed_of`).
        record_rate : int, optional
            Hz; default the campaign's (only the recorded trajectory depends on it).
        run : int, optional
            The run's index (a campaign with a design needs it).

        Raises
        ------
        RuntimeError
            For a sampled start outside the bounds (never flown).
        """
        v = self.campaign.sample(seed, run)
        over = self.overrides(seed, v, record_rate)
        mission = derive_mission(self.mission, merge(self._data, over), self._source)
        self._check_start(mission, mission.x0(), v, seed)
        wind = tuple(float(w) for w in mission.vehicle.wind)
        return RunSetup(int(seed), v, [p.payload for p in mission.payloads], wind,
                        mission_kwargs(mission), mission)

    def _check_start(self, mission, x0, values: dict, seed: int) -> None:
        """Refuse a sampled start outside the bounds (the position bounds, the attitude in the
        laws' own error coordinates: :func:`~blfquad.campaigns.parameters.check_start_errors`)."""
        try:
            check_start_errors(mission, x0, values, self.start_bounds[0], *self.attitude_limits,
                               where=f"seed {seed}")
        except ValueError as err:
            raise RuntimeError(str(err)) from None

    def build(self, name: str, setup: RunSetup) -> tuple:
        """The controller ``name`` of ``setup``'s run and the keyword arguments of
        :func:`~blfquad.sim.simulate` that fly it, exactly as :func:`~blfquad.studies.flight_kwargs`
        (``blfquad run``) gives them: each controller against its own bounds, the mission's
        ``[bounds]`` or a funnel law's ``k(t)`` (``Mission.bounds_for``)."""
        ctrl = self.controller(name, setup)
        return ctrl, dict(setup.kwargs, bounds=setup.mission.bounds_for(ctrl))

    # --- flying and measuring ----------------------------------------------------------------
    def fly(self, run: int, seed: int, controller: str,
            record_rate: int | None = None) -> tuple[dict, SimResult | None]:
        """Fly one run with one controller.

        Returns
        -------
        (dict, SimResult or None)
            The table row and the result.  A set-up or measuring error (a bug, not a flight
            outcome) gives a row with outcome ``"error"`` and the message, and no result.
        """
        row, flight = self._set_up(run, seed, controller, record_rate)
        return (row, None) if flight is None else self._flown(row, flight)

    def _set_up(self, run: int, seed: int, controller: str, record_rate: int | None = None):
        """The run's row so far and ``(setup, controller, RunSpec)``; on an error the error
        row and None."""
        row = {"run": int(run), "controller": controller, "seed": int(seed)}
        try:
            setup = self.setup(seed, record_rate, run=run)
            ctrl, kwargs = self.build(controller, setup)
            return row, (setup, ctrl, RunSpec.of(dict(kwargs, controller=ctrl)))
        except Exception as err:  # recorded, never lost: the summary counts and names them
            return self._failed(row, err), None

    def _flown(self, row: dict, flight: tuple, res: SimResult | None = None):
        """``row`` completed with the measures of ``flight``'s result ``res`` (None: flown
        here); an error while flying or measuring gives the error row."""
        setup, ctrl, spec = flight
        try:
            if res is None:
                (res,) = simulate_many([spec], workers=1)  # as simulate() flies it
            row.update(self._measure(setup, row["controller"], ctrl, res))
            return row, res
        except Exception as err:
            return self._failed(row, err), None

    def _failed(self, row: dict, err: Exception) -> dict:
        tb = traceback.format_exception_only(type(err), err)[-1].strip()
        row.update(self._error_row(tb))
        return row

    def _inputs(self, values: dict, payloads: Sequence[Payload], mean) -> dict:
        out = {f"input.{name}": float(values[name]) for name in self.campaign.inputs}
        masses = [p.mass for p in payloads]
        speed, direc = horizontal(mean)
        out.update(payload_mass_max_kg=max(masses, default=0.0),
                   payload_mass_total_kg=float(sum(masses)), wind_speed_mps=speed,
                   wind_direction_rad=direc)
        return out

    def _measure(self, setup: RunSetup, name: str, ctrl, res: SimResult) -> dict:
        row = self._inputs(setup.values, setup.payloads, setup.wind_mean)
        flight = measure_flight(setup.mission, name, ctrl, res, assumptions=False,
                                payloads={p.name: p for p in setup.payloads})
        oc = res.outcome
        infeasible = oc.kind is OutcomeKind.INFEASIBLE_START
        row.update(
            outcome=oc.kind.value, outcome_time_s=math.nan if oc.time is None else float(oc.time),
            message=oc.message,
            bound_violated=bool(np.any(res.time_outside > 0) or np.any(res.peak_ratio >= 1.0))
            and not infeasible,
            collided=bool(flight.hit_obstacles), crashed=oc.kind is OutcomeKind.CRASHED,
            failed=oc.kind.fails_numerically,
            infeasible_start=infeasible, flown_s=flight.flown_s,
            physics_steps=int(round(flight.flown_s * self.physics_rate)),
            max_peak_ratio=float(np.max(res.peak_ratio)),
        )
        rms = error_metrics(res, components=range(len(AXES))) if res.n else None
        for j, a in enumerate(AXES):
            row[f"peak_ratio.{a}"] = float(res.peak_ratio[j])
            row[f"time_outside_s.{a}"] = float(res.time_outside[j])
            row[f"rms.{a}"] = rms[j].rms if rms else math.nan
        row["min_clearance_m"] = float(min(flight.min_clearance.values(), default=math.inf))
        row["hit"] = ", ".join(flight.hit_obstacles)
        for obstacle, c in flight.min_clearance.items():
            row[f"clearance_m.{obstacle}"] = float(c)
        landed = {d.target: d for d in flight.drops}
        missed = False
        for name in [p.payload.name for p in self.targets] + [c.name for c in self.cable_targets]:
            d = landed.get(name)  # none: released after the end, below ground, still falling
            row[f"miss_m.{name}"] = math.nan if d is None else float(d.miss_distance)
            row[f"drop_hit.{name}"] = d is not None and bool(d.hit)
            missed = missed or d is None or not d.hit
        for name, sw in flight.swing.items():
            row[f"swing_max_deg.{name}"] = float(sw["max_deg"])
            row[f"swing_rms_deg.{name}"] = float(sw["rms_deg"])
        row["drop_missed"] = missed
        row["saturation_fraction"] = float(res.saturation.fraction)
        row["saturation_max_thrust_excess_N"] = float(res.saturation.max_thrust_excess)
        if self.tray:
            release = min((p.drop_time for p in self.targets), default=math.inf)
            row["reached_release"] = bool(flight.flown_s >= release - 1e-9)
            for plan in self.targets:
                tr = flight.drop_transient.get(plan.payload.name, {})
                for k in TRAY_COLUMNS:
                    row[f"drop.{plan.payload.name}.{k}"] = float(tr.get(k, math.nan))
            for m in flight.rate_metrics:
                row[f"rate_rms.{m['name']}"] = float(m["rms"])
        if self.campaign.spec.compute_steps:
            row.update(compute_row(ctrl, res, self.campaign.spec.compute_steps))
        return row

    def _error_row(self, message: str) -> dict:
        row: dict[str, float | bool | int | str] = {}
        for f in self.schema:
            if f.name in ("run", "controller", "seed"):
                continue
            if pa.types.is_floating(f.type):
                row[f.name] = math.nan
            elif pa.types.is_boolean(f.type):
                row[f.name] = False
            elif pa.types.is_integer(f.type):
                row[f.name] = 0
            else:
                row[f.name] = ""
        row.update(outcome=ERROR_OUTCOME, message=message,
                   failed=OutcomeKind.of(ERROR_OUTCOME).fails_numerically)
        return row

    def fly_chunk(self, controller: str, runs: Sequence[int],
                  tick: Callable[[], None] | None = None) -> pa.Table:
        """Fly ``runs`` (run indices) with ``controller``; one row each, as an Arrow table.

        The runs fly together, one batch-kernel call where they can
        (:func:`~blfquad.sim.simulate.simulate_many` on one thread: structure-of-arrays
        blocks), with the rows :meth:`fly` gives each one alone, bit for bit; if that call
        raises, each run is flown alone, so that only a failing run's row says so."""
        set_up = [self._set_up(r, self.campaign.seed_of(r), controller) for r in runs]
        specs = [f[2] for _, f in set_up if f is not None]
        together: Iterator[SimResult | None]
        try:
            together = iter(simulate_many(specs, workers=1))
        except Exception:  # (a set-up error raised in the call: each run alone, below)
            together = iter([None] * len(specs))
        rows = []
        for row, flight in set_up:
            if flight is not None:
                row, _ = self._flown(row, flight, next(together))
            rows.append(row)
            if tick is not None:
                tick()
        return pa.Table.from_pylist(rows, schema=self.schema)
