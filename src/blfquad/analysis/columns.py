"""Column definitions of the study tables, shared by ``blfquad run``, ``blfquad reproduce``
and the report so every output shows the same numbers under the same headings."""

from __future__ import annotations

from .. import layout as L
from .tables import Column


def manipulator_columns():
    return [
        Column("controller", "controller"), Column("gains", "gains"), Column("joint", "joint"),
        Column("rms", "RMS [rad]", ".4f"), Column("peak", "peak |e| [rad]", ".4f"),
        Column("bounds", "bounds [rad]"), Column("peak_ratio", "peak/bound", ".3f"),
        Column("time_outside", "time outside [s]", ".3f"), Column("outcome", "outcome"),
    ]


def mission_columns(report):
    err_cols = [Column("source", "source"), Column("controller", "controller")]
    for kind in ("rms", "peak"):
        for ax, unit in zip(L.QE_NAMES, ("m",) * 3 + ("deg",) * 3):
            err_cols.append(Column(f"{kind}_{ax}", f"{kind} {ax} [{unit}]",
                                   ".3f" if unit == "m" else ".2f"))
    err_cols += [Column("flown_s", "flown [s]", ".2f"), Column("ended", "ended early")]
    sum_cols = [Column("controller", "controller"), Column("outcome", "outcome"),
                Column("flown_s", "flown [s]", ".1f"), Column("max_ratio", "max |e|/bound", ".3f"),
                Column("time_outside_s", "max time outside [s]", ".2f"),
                Column("min_clearance_m", "min clearance [m]", ".3f"), Column("hit", "hit"),
                Column("saturation_s", "rotor saturation [s]", ".2f"),
                Column("saturation_near_bound_s", "saturated within 10 % of a bound [s]", ".2f"),
                Column("assumptions", "assumptions"), Column("nominal", "nominal m̄, J̄"),
                Column("attitude_error", "attitude error z_q")]
    payloads = [p.payload.name for p in report.mission.payloads
                if report.mission.drop_target(p) is not None]
    cables = getattr(report.mission, "cable_payloads", [])
    payloads += [p.name for p in cables if report.mission.drop_target(p) is not None]
    sum_cols += [Column(f"miss_{n}_m", f"miss {n} [m]", ".3f") for n in payloads]
    for p in cables:
        sum_cols += [Column(f"swing_max_{p.name}_deg", f"max swing {p.name} [deg]", ".1f"),
                     Column(f"swing_rms_{p.name}_deg", f"rms swing {p.name} [deg]", ".1f")]
    if report.mission.rate_bounds is not None:
        sum_cols.append(Column("rate_time_outside_s", "max time beyond k̇ [s]", ".2f"))
    if any(getattr(f, "adaptation", None) for f in report.flights):  # adaptive laws flown
        sum_cols.append(Column("adapted_rho", "adapted switching gain range"))
    return err_cols, sum_cols


def rate_columns():
    cols = [Column("source", "source"), Column("controller", "controller")]
    for kind in ("rms", "peak"):
        for ax, unit in zip(L.QE_RATE_NAMES, ("m/s",) * 3 + ("deg/s",) * 3):
            cols.append(Column(f"{kind}_{ax}", f"{kind} {ax} [{unit}]",
                               ".3f" if unit == "m/s" else ".2f"))
    return cols + [Column("flown_s", "flown [s]", ".2f"), Column("ended", "ended early")]
