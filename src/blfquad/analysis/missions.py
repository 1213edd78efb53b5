"""Measurements of a mission's flight, as pure functions of its result.

Where each released payload landed (:func:`payload_drops`), the velocity and attitude-rate errors
(:func:`rate_metrics`), the altitude transient after a release (:func:`drop_transient`) and the
thesis's published table for a mission (:func:`thesis_table`, for side-by-side printing, never for
asserting).  :mod:`blfquad.studies` flies missions and calls these.
"""

from __future__ import annotations

import tomllib
from importlib import resources

import numpy as np

from .. import layout as L
from ..sim.result import SimResult

DEG = float(np.degrees(1.0))
AXES = L.QE_NAMES
RATE_AXES = L.QE_RATE_NAMES
UNITS = ("m", "m", "m", "deg", "deg", "deg")
SCALES = (1.0, 1.0, 1.0, DEG, DEG, DEG)


def thesis_table(scenario: str) -> dict | None:
    """The thesis's published RMS/peak table for ``scenario`` (``pipe``, ``ring``, ...)."""
    data = tomllib.loads((resources.files("blfquad.analysis") / "data" /
                          "thesis_results.toml").read_text(encoding="utf-8"))
    return data.get(scenario)


def payload_drops(mission, result: SimResult, payloads=None) -> list:
    """Where every payload released during ``result`` landed, against its target.

    Parameters
    ----------
    mission : Mission
    result : SimResult
    payloads : mapping of str to Payload, optional
        The payloads as carried in this flight, by name, where they differ from the mission's
        (a campaign's sampled masses).

    Returns a list of :class:`~blfquad.scenarios.payload_drop.DropOutcome` (target named after
    the payload); a payload released below its landing surface (the vehicle had sunk into the
    ground) or after the run ended has no landing and is left out.
    """
    from ..scenarios.payload_drop import drop_outcome

    out = []
    drops = {e.payload: e.label for e in result.events if e.kind == "drop"}
    for plan in mission.payloads:
        label = drops.get(plan.payload.name)
        if label is None or result.n == 0 or plan.drop_time > result.t[-1]:
            continue
        target = mission.drop_target(plan)
        if target is None:
            continue
        carried = (payloads or {}).get(plan.payload.name, plan.payload)
        try:
            out.append(drop_outcome(result, carried, target, event=label,
                                    gravity=mission.vehicle.gravity,
                                    com_above_base=mission.com_above_base))
        except ValueError:  # released below the surface: no ballistic landing to report
            continue
    return out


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
    eq = np.gradient(result.e[:, L.QE_ATT], result.t, axis=0)
    kdot = mission.rate_bounds
    dt = float(result.t[1] - result.t[0])
    for i, (name, col) in enumerate(zip(RATE_AXES, np.c_[ev, eq].T)):
        scale = 1.0 if i < 3 else DEG
        outside = float(np.sum(np.abs(col) >= kdot[i]) * dt) if kdot is not None else float("nan")
        out.append(dict(name=name, rms=float(np.sqrt(np.mean(col**2))) * scale,
                        peak=float(np.max(np.abs(col))) * scale, time_outside=outside))
    return out


def drop_transient(mission, result: SimResult, band: float = 0.05, window: float = 10.0,
                   before: float = 7.0) -> dict:
    """Altitude transient after each release, from the recorded error ``e_z = z − z_d`` (m).

    Per released payload (by name): ``max_excursion`` — the signed ``e_z`` of largest ``|e_z|``
    in ``window`` s after the release; ``settle_time`` — s until ``|e_z|`` stays inside
    ``±band`` m for good (NaN if never within the flown window); ``before`` — mean ``e_z`` over
    the ``before`` s up to the release (the sag carried into it); ``peak`` and ``peak_time`` —
    the largest ``e_z`` (upwards) after the release and when (s after it); ``rise`` —
    ``peak − before``, how far the vehicle shot up; ``window_flown`` — s of the window the
    record covers (less than ``window`` for a flight that ended inside it: its numbers are
    those of a partial window).  A release after the record's end gives no entry."""
    out = {}
    for plan in mission.payloads:
        td = plan.drop_time
        if td is None or result.n == 0 or td > result.t[-1]:
            continue
        sel = (result.t >= td) & (result.t <= td + window)
        ez = result.e[sel, L.QE_POS.start + 2]  # the z error
        ts = result.t[sel]
        outside = np.nonzero(np.abs(ez) > band)[0]
        settle = 0.0 if outside.size == 0 else (
            float(ts[outside[-1] + 1] - td) if outside[-1] + 1 < ts.size else float("nan"))
        k = int(np.argmax(np.abs(ez))) if ez.size else 0
        pre = result.e[(result.t >= td - before) & (result.t < td), L.QE_POS.start + 2]
        base = float(np.mean(pre)) if pre.size else float("nan")
        j = int(np.argmax(ez)) if ez.size else 0
        peak = float(ez[j]) if ez.size else float("nan")
        out[plan.payload.name] = dict(max_excursion=float(ez[k]) if ez.size else float("nan"),
                                      settle_time=settle, band=band, before=base, peak=peak,
                                      peak_time=float(ts[j] - td) if ez.size else float("nan"),
                                      rise=peak - base,
                                      window_flown=float(min(result.t[-1] - td, window)))
    return out

