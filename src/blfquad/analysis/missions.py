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
    return out + cable_drops(mission, result)


def cable_drops(mission, result: SimResult) -> list:
    """Where every cable payload released during ``result`` came to rest, against its target,
    from the simulated payload's own state (:mod:`blfquad.models.slung`).

    The release state is the payload's at the release event; the landing is the first recorded
    row after it at which the payload rests on the ground (its point is where it rests: the
    plant holds a landed payload still; its time is that row's, so it is late by less than one
    recording interval; its velocity the payload's at the last recorded row before).  A payload
    released while resting on the ground (lowered onto the target) lands where it rests, at the
    release.  A payload still in the air when the record ends has no landing and is left out.

    Returns a list of :class:`~blfquad.scenarios.payload_drop.DropOutcome` (target named after
    the payload).
    """
    from ..scenarios.payload_drop import DropOutcome, Landing

    out: list = []
    plans = getattr(mission, "cable_payloads", [])
    if not plans or result.n == 0 or result.event_states is None:
        return out
    from ..models.slung import SX_GROUNDED, SX_LOAD_POS, SX_LOAD_VEL

    for plan in plans:
        target = mission.drop_target(plan)
        if target is None or plan.release_time is None or plan.release_time > result.t[-1]:
            continue
        hits = [i for i, e in enumerate(result.events) if e.kind == "drop"
                and e.payload == plan.name]
        if len(hits) != 1:
            continue
        i = hits[0]
        x = np.array(result.event_states[i], dtype=float)
        if not np.all(np.isfinite(x)):
            continue
        t_rel = float(result.events[i].time)
        p0, v0 = x[SX_LOAD_POS].copy(), x[SX_LOAD_VEL].copy()
        if x[SX_GROUNDED] != 0.0:
            landing = Landing(t_rel, 0.0, p0, np.zeros(3))
        else:
            rows = np.flatnonzero((result.t > t_rel) & (result.x[:, SX_GROUNDED] != 0.0))
            if rows.size == 0:
                continue
            k = int(rows[0])
            vel = result.x[k - 1, SX_LOAD_VEL] if result.t[k - 1] > t_rel else v0
            landing = Landing(float(result.t[k]), float(result.t[k]) - t_rel,
                              result.x[k, SX_LOAD_POS].copy(), np.array(vel, float))
        center = np.asarray(target.center, float)
        out.append(DropOutcome(
            target=target.name, release_time=t_rel, release_position=p0, release_velocity=v0,
            landing=landing, surface_center=center, surface_velocity=np.zeros(3),
            relative_point=landing.point - center, relative_velocity=landing.velocity,
            miss_distance=target.miss_distance(landing.point, center),
            hit=target.hit(landing.point, center)))
    return out


def swing_metrics(mission, result: SimResult) -> dict:
    """The swing of each cable payload during its carry: the cable's angle from the downward
    vertical (:func:`blfquad.models.slung.swing_angle`), degrees, over the recorded rows from its
    pick-up to its release (or the record's end) at which the cable is taut and the payload in
    the air.

    Returns ``{name: {max_deg, rms_deg, carried_s}}`` (``carried_s``: the rows' span, s, at the
    recording rate; NaN angles for a payload never lifted); empty for a mission without one.
    """
    plans = getattr(mission, "cable_payloads", [])
    if not plans:
        return {}
    from ..models.slung import swing_angle

    out = {}
    dt = float(result.t[1] - result.t[0]) if result.n > 1 else 0.0
    for plan in plans:
        end = np.inf if plan.release_time is None else plan.release_time
        sel = (result.t >= plan.pick_time) & (result.t < end)
        ang = swing_angle(result.x[sel], plan.cable.attach) if np.any(sel) else np.zeros(0)
        ang = ang[np.isfinite(ang)] * DEG
        out[plan.name] = dict(max_deg=float(np.max(ang)) if ang.size else float("nan"),
                              rms_deg=float(np.sqrt(np.mean(ang ** 2))) if ang.size
                              else float("nan"),
                              carried_s=float(ang.size * dt))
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
    releases = [(p.payload.name, p.drop_time) for p in mission.payloads]
    releases += [(p.name, p.release_time) for p in getattr(mission, "cable_payloads", [])]
    for name, td in releases:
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
        out[name] = dict(max_excursion=float(ez[k]) if ez.size else float("nan"),
                                      settle_time=settle, band=band, before=base, peak=peak,
                                      peak_time=float(ts[j] - td) if ez.size else float("nan"),
                                      rise=peak - base,
                                      window_flown=float(min(result.t[-1] - td, window)))
    return out

