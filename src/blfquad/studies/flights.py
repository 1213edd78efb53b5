"""Fly a mission with several controllers and measure everything a comparison needs.

:func:`fly_mission` flies the controllers as one batch (threads over the compiled engine) and
returns a :class:`MissionReport`; :func:`measure_flight` turns one flight into a
:class:`ControllerFlight` — RMS/peak errors (m and degrees), time outside each bound and the
largest |error|/bound, the clearance to every obstacle and whether it was hit, where each dropped
payload landed against its target, rotor saturation time and (optionally) the assumption check.
``blfquad run``, ``blfquad reproduce`` and the campaigns all measure through it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..analysis.assumptions import AssumptionReport, check_assumptions
from ..analysis.metrics import ComponentMetrics, error_metrics
from ..analysis.missions import (
    AXES,
    RATE_AXES,
    SCALES,
    UNITS,
    drop_transient,
    payload_drops,
    rate_metrics,
    swing_metrics,
    thesis_table,
)
from ..controllers.base import Controller
from ..sim.result import SimResult
from ..sim.simulate import simulate_many
from .controllers import build_controllers


@dataclass
class ControllerFlight:
    """One controller's flight of a mission and its measurements."""

    controller: str
    result: SimResult
    metrics: list[ComponentMetrics]
    min_clearance: dict[str, float]
    hit_obstacles: list[str]
    drops: list  # DropOutcome per released payload (target named after the payload)
    saturation_time: float
    assumptions: AssumptionReport
    flown_s: float
    horizon_s: float
    nominal: dict | None = None
    attitude_error_form: str = ""
    rate_metrics: list = field(default_factory=list)
    drop_transient: dict = field(default_factory=dict)
    adaptation: dict | None = None  # an adaptive law's adapted gains (Controller.adaptation)
    #: per cable payload: the swing during its carry (analysis.missions.swing_metrics)
    swing: dict = field(default_factory=dict)

    @property
    def max_ratio(self) -> float:
        """Largest |error| / bound over the six components."""
        return float(np.max(self.result.peak_ratio))

    @property
    def ended(self) -> str:
        """``""`` if the flight covered the whole horizon, else when and why it ended."""
        if self.flown_s >= self.horizon_s - 1e-9:
            return ""
        oc = self.result.outcome
        return f"ended at t = {self.flown_s:.2f} s ({oc.kind.value.replace('_', ' ')})"

    def summary_row(self) -> dict[str, Any]:
        row: dict[str, Any] = dict(controller=self.controller,
                   outcome=self.result.outcome.kind.value,
                   flown_s=self.flown_s,
                   max_ratio=self.max_ratio,
                   time_outside_s=float(np.max(self.result.time_outside)),
                   min_clearance_m=min(self.min_clearance.values(), default=float("nan")),
                   hit=", ".join(self.hit_obstacles) or "none",
                   saturation_s=self.saturation_time,
                   assumptions=("n/a" if not self.assumptions.items
                                else "hold" if self.assumptions.holds else "fail"),
                   attitude_error=self.attitude_error_form,
                   nominal=("" if self.nominal is None else
                            f"{self.nominal['mass']:g} kg, "
                            f"({', '.join(f'{v:g}' for v in self.nominal['inertia'])}) kg m²"))
        for d in self.drops:
            row[f"miss_{d.target}_m"] = d.miss_distance
        for name, sw in self.swing.items():
            row[f"swing_max_{name}_deg"] = sw["max_deg"]
            row[f"swing_rms_{name}_deg"] = sw["rms_deg"]
        if self.adaptation is not None:
            (a, b), (c, d) = self.adaptation["rho_p_range"], self.adaptation["rho_q_range"]
            row["adapted_rho"] = f"ρ_p {a:.3g}–{b:.3g} m/s², ρ_q {c:.3g}–{d:.3g} rad/s²"
        if self.rate_metrics and np.isfinite(self.rate_metrics[0]["time_outside"]):
            row["rate_time_outside_s"] = max(m["time_outside"] for m in self.rate_metrics)
        return row


def measure_flight(mission, name: str, controller: Controller, result: SimResult, *,
                   payloads: Mapping | None = None, assumptions: bool = True) -> ControllerFlight:
    """Measure one flight of ``mission`` (see the module docstring).

    Parameters
    ----------
    mission : Mission
    name : str
        The controller's name in the tables.
    controller : Controller
        The controller that flew.
    result : SimResult
    payloads : mapping of str to Payload, optional
        The payloads as carried, where they differ from the mission's (campaigns).
    assumptions : bool
        Run the assumption check along the flight (the campaigns skip it).
    """
    metrics = error_metrics(result, names=AXES, units=UNITS, scale=SCALES, components=range(6))
    clearance = dict(result.clearance)
    flown = float(result.t[-1]) if result.n else 0.0
    return ControllerFlight(
        controller=name, result=result, metrics=metrics, min_clearance=clearance,
        hit_obstacles=[k for k, v in clearance.items() if v <= 0.0],
        drops=payload_drops(mission, result, payloads),
        saturation_time=result.saturation.fraction * flown,
        assumptions=(check_assumptions(mission, controller, result) if assumptions
                     else AssumptionReport(name)),
        flown_s=result.flown_span(mission.spec.duration),
        horizon_s=float(mission.spec.duration), nominal=controller.nominal_model(),
        attitude_error_form=controller.attitude_error_form,
        rate_metrics=rate_metrics(mission, result),
        drop_transient=drop_transient(mission, result),
        adaptation=(None if result.controller_memory is None
                    else controller.adaptation(result.controller_memory)),
        swing=swing_metrics(mission, result),
    )


def mission_kwargs(mission) -> dict:
    """The keyword arguments of :func:`blfquad.sim.simulate` that fly ``mission``, without the
    controller and its bounds (:func:`flight_kwargs` adds both)."""
    return dict(plant=mission.plant, reference=mission.reference, x0=mission.x0(),
                duration=mission.spec.duration, events=mission.events, world=mission.world,
                sensor=mission.sensor(), engage=mission.engage, seed=mission.seed,
                **mission.rates())


def flight_kwargs(mission, controller: Controller) -> dict:
    """The keyword arguments of :func:`blfquad.sim.simulate` that fly ``mission``."""
    return dict(mission_kwargs(mission), controller=controller,
                bounds=mission.bounds_for(controller))


@dataclass
class MissionReport:
    """All controllers' flights of one mission, and the thesis's table for it (if any)."""

    mission: Any  # a blfquad.studies.Mission
    flights: list[ControllerFlight]
    thesis: dict | None = None
    thesis_proposed: str = "rsb"

    def error_rows(self) -> list[dict]:
        """RMS and peak of each axis, ours then the thesis's, one row per (source, controller).

        Our rows also say how long each flight lasted (``flown_s``, ``horizon_s``) and, for one
        that ended early, when and why (``ended``): such a row is not a result to compare with
        the thesis's full flight."""
        rows = []
        for f in self.flights:
            row: dict[str, Any] = dict(source="ours", controller=f.controller)
            for m in f.metrics:
                row[f"rms_{m.name}"] = m.rms
            for m in f.metrics:
                row[f"peak_{m.name}"] = m.peak
            row.update(flown_s=f.flown_s, horizon_s=f.horizon_s, ended=f.ended)
            rows.append(row)
        return rows + self._thesis_rows("rms", "peak", AXES)

    def rate_rows(self) -> list[dict]:
        """RMS and peak of velocity and attitude-rate errors, ours then the thesis's (if any)."""
        rows = []
        for f in self.flights:
            row: dict[str, Any] = dict(source="ours", controller=f.controller)
            row.update({f"rms_{m['name']}": m["rms"] for m in f.rate_metrics})
            row.update({f"peak_{m['name']}": m["peak"] for m in f.rate_metrics})
            row.update(flown_s=f.flown_s, horizon_s=f.horizon_s, ended=f.ended)
            rows.append(row)
        if self.thesis and "rate_rms" in self.thesis:
            rows += self._thesis_rows("rate_rms", "rate_peak", RATE_AXES)
        return rows

    def _thesis_rows(self, rms_key: str, peak_key: str, axes) -> list[dict]:
        if not self.thesis:
            return []
        rows = []
        for ctrl, label in (("smc", "smc"), ("proposed", self.thesis_proposed)):
            row: dict[str, Any] = dict(source="thesis", controller=label)
            row.update({f"rms_{a}": self.thesis[rms_key][ctrl][i] for i, a in enumerate(axes)})
            row.update({f"peak_{a}": self.thesis[peak_key][ctrl][i] for i, a in enumerate(axes)})
            rows.append(row)
        return rows

    def summary_rows(self) -> list[dict]:
        return [f.summary_row() for f in self.flights]

    def as_dict(self) -> dict:
        return dict(
            scenario=self.mission.name, source=self.mission.source,
            errors=self.error_rows(), rates=self.rate_rows(), summary=self.summary_rows(),
            drop_transients={f.controller: f.drop_transient for f in self.flights},
            assumptions=[f.assumptions.as_dict() for f in self.flights],
            drops=[dict(controller=f.controller, payload=d.target, release_time=d.release_time,
                        landing_point=d.landing.point.tolist(), miss=d.miss_distance, hit=d.hit)
                   for f in self.flights for d in f.drops],
            clearance={f.controller: f.min_clearance for f in self.flights},
            outcomes={f.controller: str(f.result.outcome) for f in self.flights},
            **({"swing": {f.controller: f.swing for f in self.flights}}
               if any(f.swing for f in self.flights) else {}),
            nominal={f.controller: f.nominal for f in self.flights},
        )


def fly_mission(mission, controllers: Sequence[str] | None = None,
                workers: int | None = None) -> MissionReport:
    """Fly ``mission`` with each controller (default: the mission's list) and measure it.

    All controllers are monitored against the mission's bounds (the BLF laws also stop at a
    violation, since they are undefined beyond it); contacts with obstacles are recorded and the
    flight goes on (the plant models no contact forces), so every controller's table covers the
    same mission.
    """
    built = build_controllers(mission, controllers)
    runs = [flight_kwargs(mission, c) for c in built.values()]
    return mission_report(mission, built, simulate_many(runs, workers=workers))


def mission_report(mission, built: Mapping[str, Controller],
                   results: Sequence[SimResult]) -> MissionReport:
    """The report of ``mission``'s flights: ``results[i]`` flown by the ``i``-th controller of
    ``built`` (:func:`build_controllers`), each measured (:func:`measure_flight`)."""
    flights = [measure_flight(mission, name, ctrl, res) for (name, ctrl), res in
               zip(built.items(), results)]
    return MissionReport(mission, flights, thesis_table(mission.thesis_key),
                         thesis_proposed=mission.proposed)
