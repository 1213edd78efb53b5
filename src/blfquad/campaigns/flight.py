"""One run of a campaign: from its seed to the inputs, the flight and one table row.

:class:`Flyer` holds what every run of a campaign shares and is built once per worker process:
the :class:`~blfquad.scenarios.mission.Mission` (validated, its minimum-snap reference solved,
its clearance checked), the world, the rotor allocation and the controllers whose gains are not
varied.  Per run it changes only what the run varies: the payloads carried (mass, centre of
mass) through new pick/drop events, the mean wind through the vehicle configuration, the first
gust through its events, the initial state, the sensor noise and the varied gains, then flies the
run with :func:`blfquad.sim.simulate` and measures it.

The row (see :func:`row_schema`) holds the run's identity (``run``, ``controller``, ``seed``),
its sampled inputs (``input.<parameter>``) and a few derived ones (heaviest payload, wind speed),
the outcome and every metric: per-axis peak ``|e|``/bound ratios and time outside the bounds
(engine counters at control rate), RMS errors (from the recorded samples), clearance to each
obstacle, the landing miss of every payload and rotor saturation; with the campaign's
``compute_steps > 0`` also the compute per control step (:func:`compute_row`).

A tray mission (chapter 4) is flown differently: its parameters (``architecture``,
``law.rate``, ``mocap.*``, ``gains.<controller>.<keyword>``; categorical ones as level indices,
:class:`~blfquad.campaigns.spec.Parameter`; and ``payload.*``, ``wind.*``, ``gust.*``,
``start.d*`` with their waypoint meaning) are merged over the mission file, with the run's seed
as the mission's ``seed``, and the mission is loaded and flown exactly as ``blfquad run tray
--set ...`` flies it (:func:`~blfquad.campaigns.spec.tray_overrides`,
:func:`~blfquad.studies.flight_kwargs`).  Its rows
add what the chapter-4 verdicts read (:data:`TRAY_COLUMNS`): whether the flight reached the
release, the drop transient of :func:`~blfquad.analysis.missions.drop_transient` and the RMS of
the velocity and attitude-rate errors.
"""

from __future__ import annotations

import dataclasses
import json
import math
import traceback
from collections.abc import Callable, Sequence

import numpy as np
import pyarrow as pa

from .. import layout as L
from ..disturbances.sensors import QuadrotorSensor
from ..models.quadrotor import Payload, QuadrotorPlant
from ..sim.result import ERROR_OUTCOME, OutcomeKind, SimResult
from ..analysis.metrics import error_metrics
from ..scenarios.mission import Fault, fault_events, mission_events, sensor_faults
from ..sim.simulate import simulate
from ..controllers import registry
from ..controllers.base import step_times_us
from ..controllers.geometric import GeometricController
from ..controllers.robust import RobustLaw
from ..config import merge
from ..studies import build_controller, flight_kwargs, measure_flight, mission_from_data
from .spec import (PARAMETERS, Campaign, check_start_errors, horizontal, perturbed_start, start_bounds,
                   tray_overrides, varied_gusts, varied_payload, varied_wind)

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


def _targets(mission):
    """Payloads with a target that are dropped during the mission (a shortened mission that
    ends before a drop does not count that drop; a flight that stops before it misses it)."""
    return [p for p in mission.payloads if mission.drop_target(p) is not None
            and p.drop_time is not None and p.drop_time <= mission.spec.duration]


@dataclasses.dataclass(frozen=True)
class RunSetup:
    """Everything one run flies with (the keyword arguments of :func:`simulate` and more).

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
        (:meth:`Flyer.build` adds both: a funnel law is monitored against its own ``k(t)``).
    mission : Mission, optional
        The run's own mission (tray missions: the file with the run's parameters merged in).
    """

    seed: int
    values: dict
    payloads: list
    wind_mean: tuple
    kwargs: dict
    mission: object = None


def varied_faults(faults: Sequence[Fault], v: dict) -> list[Fault]:
    """The scenario's ``faults`` with the sampled ``fault.*`` values of ``v``: the first rotor
    fault's (or a new one on rotor 0) index, efficiency and time; the first mocap dropout's (or a
    new one) time and duration."""
    out = list(faults)
    for kind, prefix, fields_ in (("rotor", "fault.rotor_", ("index", "efficiency", "time")),
                                  ("mocap_dropout", "fault.dropout_", ("time", "duration"))):
        given = {f: v[prefix + f] for f in fields_ if prefix + f in v}
        if not given:
            continue
        at = next((i for i, f in enumerate(out) if f.kind == kind), None)
        base = (out[at].model_dump(exclude_none=True) if at is not None
                else {"kind": kind, "index": 0} if kind == "rotor" else {"kind": kind})
        if "index" in given:
            if given["index"] != int(given["index"]):
                raise ValueError(f"fault.rotor_index = {given['index']:g} must be 0, 1, 2 or 3 "
                                 f"(vary it with choice:0,1,2,3)")
            given["index"] = int(given["index"])
        fault = Fault(**{**base, **given})
        if at is None:
            out.append(fault)
        else:
            out[at] = fault
    return out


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
        self.actuator = m.plant.default_actuator()
        self.world = m.world
        self.start_bounds = start_bounds(m)  # how far a sampled start may reach (spec.py)
        self.attitude_limits = campaign.attitude_limits()  # ... and turn, in the laws' errors
        self.targets = _targets(m)
        self.physics_rate = m.spec.rates.physics
        self.sensor_rate = campaign.spec.sensor_rate or m.spec.rates.sensor
        self._controllers: dict = {}
        vary = campaign.inputs
        self.gain_names = {c: {n.split(".", 2)[2]: n for n in vary if n.startswith(f"gains.{c}.")}
                           for c in campaign.spec.controllers}
        self.tray = m.kind == "tray"
        if self.tray:
            from ..config import loads_toml

            self._tray_data = merge(loads_toml(campaign.scenario_text, campaign.scenario_path),
                                    campaign.spec.overrides)

    # --- set-up ------------------------------------------------------------------------------
    def controller(self, name: str, values: dict):
        """The controller ``name`` with this run's gains (cached when none are varied)."""
        varied = self.gain_names.get(name) or {}
        model = self._model_gains(name, values)
        if not varied and not model:
            if name not in self._controllers:
                self._controllers[name] = build_controller(self.mission, name)
            return self._controllers[name]
        # the nominal model and the robust laws' boundary layers shared by every controller
        # first, then the controller's own gains.<name>.<keyword> over them
        return build_controller(self.mission, name,
                                {**model, **{k: values[n] for k, n in varied.items()}})

    def _model_gains(self, name: str, values: dict) -> dict:
        """``nominal.*`` and ``robust.*`` of this run as constructor keywords of ``name`` (none
        for a controller without a nominal model / without boundary layers)."""
        if not any(k.startswith(("nominal.", "robust.")) for k in values):
            return {}
        cls = registry.QUADROTOR_CONTROLLERS[name]
        out: dict = {}
        if issubclass(cls, RobustLaw) or cls is GeometricController:
            nom = self.mission.nominal
            if "nominal.mass" in values:
                out["mass"] = float(values["nominal.mass"])
            if "nominal.inertia_scale" in values:
                out["inertia"] = tuple(float(values["nominal.inertia_scale"]) * float(j)
                                       for j in nom.inertia)
        if issubclass(cls, RobustLaw):
            for k in ("eps_p", "eps_q"):
                if f"robust.{k}" in values:
                    out[k] = float(values[f"robust.{k}"])
        return out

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
        """
        m = self.mission
        v = self.campaign.sample(seed, run)
        if self.tray:
            return self._tray_setup(seed, v, record_rate)
        payloads = [varied_payload(plan.payload, v) for plan in m.payloads]
        mean = varied_wind(m.wind_mean, v)
        gusts = varied_gusts(m.gusts, v)
        events = mission_events([(plan.pick_time, plan.drop_time, pl)
                                 for plan, pl in zip(m.payloads, payloads)], mean, gusts)
        faults = varied_faults(m.spec.faults, v)
        events = sorted(events + fault_events(faults), key=lambda e: e.time)
        dropouts, _ = sensor_faults(faults, None)
        vehicle = m.vehicle if mean == tuple(m.vehicle.wind) else m.vehicle.with_wind(mean)
        if "motors.time_constant_scale" in v:
            tau = float(v["motors.time_constant_scale"])
            vehicle = dataclasses.replace(vehicle, time_constant_up=vehicle.time_constant_up * tau,
                                          time_constant_down=vehicle.time_constant_down * tau)
        if "allocation" in v:
            vehicle = dataclasses.replace(vehicle, allocation=PARAMETERS["allocation"].label(
                v["allocation"], "allocation"))
        plant = m.plant if vehicle is m.vehicle else QuadrotorPlant(vehicle)
        # initial state: the scenario's hover start plus the sampled errors; the campaign check
        # excludes a start outside the bounds, this one never flies it
        x0 = perturbed_start(m, v, plant)
        self._check_start(m, x0, v, seed)
        sensor = None
        stds = {f: v[f"sensor.{f}"] for f in ("std_position", "std_velocity", "std_attitude",
                                              "std_rate") if f"sensor.{f}" in v}
        if stds or self.sensor_rate is not None or dropouts:
            sensor = QuadrotorSensor(rate=self.sensor_rate, dropouts=dropouts, **stds)
        rates = m.rates()
        rates["record_rate"] = int(record_rate or self.campaign.spec.record_rate)
        if "rates.control" in v:
            control = v["rates.control"]
            if control != int(control) or self.physics_rate % int(control):
                raise ValueError(f"seed {seed}: rates.control = {control:g} Hz does not divide "
                                 f"the physics rate {self.physics_rate} Hz")
            rates["control_rate"] = int(control)
        kwargs = dict(plant=plant, reference=m.reference, x0=x0, duration=m.spec.duration,
                      sensor=sensor,
                      actuator=self.actuator if plant is m.plant else plant.default_actuator(),
                      events=events,
                      world=self.world, engage=m.engage, seed=int(seed), **rates)
        return RunSetup(int(seed), v, payloads, mean, kwargs)

    def _tray_setup(self, seed: int, v: dict, record_rate: int | None) -> RunSetup:
        source = f"{self.campaign.scenario_path} (with the campaign's and the run's values)"
        mission = mission_from_data(merge(self._tray_data, tray_overrides(v, seed, self.mission)),
                                    source)
        self._check_start(mission, mission.x0(), v, seed)
        # the rest of simulate's keywords depend on the controller (its bounds): Flyer.build
        kwargs = dict(record_rate=int(record_rate or self.campaign.spec.record_rate))
        wind = tuple(float(w) for w in mission.vehicle.wind)
        return RunSetup(int(seed), v, [p.payload for p in mission.payloads], wind, kwargs,
                        mission)

    def _check_start(self, mission, x0, values: dict, seed: int) -> None:
        """Refuse a sampled start outside the bounds (the position bounds, the attitude in the
        laws' own error coordinates: :func:`~blfquad.campaigns.spec.check_start_errors`)."""
        try:
            check_start_errors(mission, x0, values, self.start_bounds[0], *self.attitude_limits,
                               where=f"seed {seed}")
        except ValueError as err:
            raise RuntimeError(str(err)) from None

    def build(self, name: str, setup: RunSetup) -> tuple:
        """The controller ``name`` of ``setup``'s run and the keyword arguments of
        :func:`~blfquad.sim.simulate` that fly it."""
        if setup.mission is None:
            ctrl = self.controller(name, setup.values)
            # each controller against its own bounds, as `blfquad run` monitors it: the
            # mission's [bounds], or a funnel law's k(t) (Mission.bounds_for)
            return ctrl, dict(setup.kwargs, bounds=self.mission.bounds_for(ctrl))
        ctrl = build_controller(setup.mission, name)  # the run's gains are in its mission
        kw = flight_kwargs(setup.mission, ctrl)  # exactly as `blfquad run` flies the mission
        kw.pop("controller")
        kw.update(setup.kwargs)
        return ctrl, kw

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
        row = {"run": int(run), "controller": controller, "seed": int(seed)}
        try:
            setup = self.setup(seed, record_rate, run=run)
            ctrl, kwargs = self.build(controller, setup)
            res = simulate(controller=ctrl, **kwargs)
            row.update(self._measure(setup, controller, ctrl, res))
            return row, res
        except Exception as err:  # recorded, never lost: the summary counts and names them
            tb = traceback.format_exception_only(type(err), err)[-1].strip()
            row.update(self._error_row(tb))
            return row, None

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
        mission = setup.mission or self.mission
        flight = measure_flight(mission, name, ctrl, res, assumptions=False,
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
        for plan in self.targets:
            d = landed.get(plan.payload.name)  # none: released after the end, or below ground
            row[f"miss_m.{plan.payload.name}"] = math.nan if d is None else float(d.miss_distance)
            row[f"drop_hit.{plan.payload.name}"] = d is not None and bool(d.hit)
            missed = missed or d is None or not d.hit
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
        """Fly ``runs`` (run indices) with ``controller``; one row each, as an Arrow table."""
        rows = []
        for r in runs:
            row, _ = self.fly(r, self.campaign.seed_of(r), controller)
            rows.append(row)
            if tick is not None:
                tick()
        return pa.Table.from_pylist(rows, schema=self.schema)
