"""Fly a mission with several controllers and measure everything a comparison needs.

:func:`fly_mission` flies the controllers as one batch (threads over the compiled engine) and
returns a :class:`MissionReport`: per controller the run, RMS/peak errors (m and degrees), time
outside each bound and the largest |error|/bound, the clearance to every obstacle and whether it
was hit, where each dropped payload landed against its target, rotor saturation time and the
assumption check; plus the thesis's published table for the same scenario, for side-by-side
printing (never for asserting).
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from importlib import resources

import numpy as np

from .. import layout as L
from ..scenarios.mission import Mission
from ..sim.result import SimResult
from ..sim.simulate import simulate_many
from .assumptions import AssumptionReport, check_assumptions
from .metrics import ComponentMetrics, error_metrics

DEG = float(np.degrees(1.0))
AXES = ("x", "y", "z", "phi", "theta", "psi")
UNITS = ("m", "m", "m", "deg", "deg", "deg")
SCALES = (1.0, 1.0, 1.0, DEG, DEG, DEG)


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
    rate_metrics: list = field(default_factory=list)
    drop_transient: dict = field(default_factory=dict)

    @property
    def max_ratio(self) -> float:
        """Largest |error| / bound over the six components."""
        return float(np.max(self.result.peak_ratio))

    def summary_row(self) -> dict:
        row = dict(controller=self.controller, outcome=self.result.outcome.kind.value,
                   flown_s=float(self.result.t[-1]) if self.result.n else 0.0,
                   max_ratio=self.max_ratio,
                   time_outside_s=float(np.max(self.result.time_outside)),
                   min_clearance_m=min(self.min_clearance.values(), default=float("nan")),
                   hit=", ".join(self.hit_obstacles) or "none",
                   saturation_s=self.saturation_time,
                   assumptions=("n/a" if not self.assumptions.items
                                else "hold" if self.assumptions.holds else "fail"))
        for d in self.drops:
            row[f"miss_{d.target}_m"] = d.miss_distance
        if self.rate_metrics and np.isfinite(self.rate_metrics[0]["time_outside"]):
            row["rate_time_outside_s"] = max(m["time_outside"] for m in self.rate_metrics)
        return row


@dataclass
class MissionReport:
    """All controllers' flights of one mission, and the thesis's table for it (if any)."""

    mission: Mission
    flights: list[ControllerFlight]
    thesis: dict | None = None
    thesis_proposed: str = "rsb"

    def error_rows(self) -> list[dict]:
        """RMS and peak of each axis, ours then the thesis's, one row per (source, controller)."""
        rows = []
        for f in self.flights:
            row = dict(source="ours", controller=f.controller)
            for m in f.metrics:
                row[f"rms_{m.name}"] = m.rms
            for m in f.metrics:
                row[f"peak_{m.name}"] = m.peak
            rows.append(row)
        if self.thesis:
            for ctrl, label in (("smc", "smc"), ("proposed", self.thesis_proposed)):
                row = dict(source="thesis", controller=label)
                for i, ax in enumerate(AXES):
                    row[f"rms_{ax}"] = self.thesis["rms"][ctrl][i]
                for i, ax in enumerate(AXES):
                    row[f"peak_{ax}"] = self.thesis["peak"][ctrl][i]
                rows.append(row)
        return rows

    def rate_rows(self) -> list[dict]:
        """RMS and peak of velocity and attitude-rate errors, ours then the thesis's (if any)."""
        rows = []
        for f in self.flights:
            row = dict(source="ours", controller=f.controller)
            row.update({f"rms_{m['name']}": m["rms"] for m in f.rate_metrics})
            row.update({f"peak_{m['name']}": m["peak"] for m in f.rate_metrics})
            rows.append(row)
        if self.thesis and "rate_rms" in self.thesis:
            for ctrl, label in (("smc", "smc"), ("proposed", self.thesis_proposed)):
                row = dict(source="thesis", controller=label)
                row.update({f"rms_{a}": self.thesis["rate_rms"][ctrl][i] for i, a in enumerate(RATE_AXES)})
                row.update({f"peak_{a}": self.thesis["rate_peak"][ctrl][i] for i, a in enumerate(RATE_AXES)})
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
        )


def thesis_table(scenario: str) -> dict | None:
    """The thesis's published RMS/peak table for ``scenario`` (``pipe``, ``ring``, ...)."""
    data = tomllib.loads((resources.files("blfquad.analysis") / "data" /
                          "thesis_results.toml").read_text(encoding="utf-8"))
    return data.get(scenario)


def payload_drops(mission: Mission, result: SimResult) -> list:
    """Where every payload released during ``result`` landed, against its target.

    Returns a list of :class:`~blfquad.scenarios.payload_drop.DropOutcome` (target named after
    the payload); a payload released below its landing surface (the vehicle had sunk into the
    ground) or after the run ended has no landing and is left out.
    """
    from ..scenarios.payload_drop import drop_outcome

    out = []
    labels = [label for _, label in result.events]
    for plan in mission.payloads:
        label = f"drop {plan.payload.name}"
        if label not in labels or result.n == 0 or plan.drop_time > result.t[-1]:
            continue
        target = mission.drop_target(plan)
        if target is None:
            continue
        try:
            out.append(drop_outcome(result, plan.payload, target, event=label,
                                    gravity=mission.vehicle.gravity,
                                    com_above_base=mission.com_above_base))
        except ValueError:  # released below the surface: no ballistic landing to report
            continue
    return out


def fly_mission(mission: Mission, controllers: list[str] | None = None,
                workers: int | None = None) -> MissionReport:
    """Fly ``mission`` with each controller (default: the scenario's list) and measure it.

    All controllers are monitored against the mission's bounds (the BLF laws also stop at a
    violation, since they are undefined beyond it); contacts with obstacles are recorded and the
    flight goes on (the plant models no contact forces), so every controller's table covers the
    same mission.
    """
    names = list(controllers or mission.spec.controllers)
    ctrls = [mission.controller(n) for n in names]
    seed = getattr(mission.spec, "seed", 0)
    runs = [dict(plant=mission.plant, controller=c, reference=mission.reference, x0=mission.x0(),
                 duration=mission.spec.duration, events=mission.events, world=mission.world,
                 bounds=mission.bounds_for(c), sensor=mission.sensor(), seed=seed,
                 **mission.rates()) for c in ctrls]
    flights = []
    for name, ctrl, res in zip(names, ctrls, simulate_many(runs, workers=workers)):
        metrics = error_metrics(res, names=AXES, units=UNITS, scale=SCALES,
                                components=range(6))
        clearance = dict(res.clearance)
        flights.append(ControllerFlight(
            controller=name, result=res, metrics=metrics, min_clearance=clearance,
            hit_obstacles=[k for k, v in clearance.items() if v <= 0.0],
            drops=payload_drops(mission, res),
            saturation_time=res.saturation.fraction * (float(res.t[-1]) if res.n else 0.0),
            assumptions=check_assumptions(mission, ctrl, res),
            rate_metrics=rate_metrics(mission, res),
            drop_transient=drop_transient(mission, res),
        ))
    return MissionReport(mission, flights, thesis_table(THESIS_KEYS.get(mission.name, mission.name)),
                         thesis_proposed=PROPOSED.get(mission.name, "rsb"))


def rate_metrics(mission, result: SimResult) -> list[dict]:
    """RMS and peak of the velocity error (true ``v − v_d``, m/s) and of the attitude-error rate
    (finite differences of the recorded attitude error, deg/s), the same definition for every
    controller (the thesis's second chapter-4 table); where the mission states rate bounds
    ``k̇`` (the tray), also the time spent beyond them (s, at the recording rate)."""
    out = []
    if result.n < 3:
        return [dict(name=n, rms=float("nan"), peak=float("nan"), time_outside=float("nan"))
                for n in RATE_AXES]
    ev = result.x[:, L.QX_VEL] - result.r[:, L.QR_VEL]
    eq = np.gradient(result.e[:, 3:6], result.t, axis=0)
    kdot = getattr(mission, "rate_bounds", None)
    dt = float(result.t[1] - result.t[0])
    for i, (name, col) in enumerate(zip(RATE_AXES, np.c_[ev, eq].T)):
        scale = 1.0 if i < 3 else DEG
        outside = float(np.sum(np.abs(col) >= kdot[i]) * dt) if kdot is not None else float("nan")
        out.append(dict(name=name, rms=float(np.sqrt(np.mean(col**2))) * scale,
                        peak=float(np.max(np.abs(col))) * scale, time_outside=outside))
    return out


def drop_transient(mission, result: SimResult, band: float = 0.05, window: float = 10.0) -> dict:
    """Altitude excursion after each release: the largest ``|z − z_d|`` (m) in ``window`` s
    after it and the time (s) until the error stays inside ``±band`` m for good (NaN if never
    within the window)."""
    out = {}
    for plan in mission.payloads:
        td = plan.drop_time
        if td is None or result.n == 0 or td > result.t[-1]:
            continue
        sel = (result.t >= td) & (result.t <= td + window)
        ez = result.e[sel, 2]
        ts = result.t[sel]
        outside = np.nonzero(np.abs(ez) > band)[0]
        settle = 0.0 if outside.size == 0 else (
            float(ts[outside[-1] + 1] - td) if outside[-1] + 1 < ts.size else float("nan"))
        k = int(np.argmax(np.abs(ez))) if ez.size else 0
        out[plan.payload.name] = dict(max_excursion=float(ez[k]) if ez.size else float("nan"),
                                      settle_time=settle, band=band)
    return out


THESIS_KEYS = {"pipe": "pipe", "ring": "ring", "tray": "experiment"}
PROPOSED = {"pipe": "rsb", "ring": "rsb", "tray": "fsblf"}
RATE_AXES = ("vx", "vy", "vz", "phi_rate", "theta_rate", "psi_rate")
