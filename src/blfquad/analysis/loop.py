"""The hover loop model's verdict on a robust law as flown on a mission (issue #23).

:func:`loop_margin` compares the outer gain a robust law flies with the boundary of the
discrete-time hover loop model (:func:`blfquad.controllers.design.loop_gain_boundary`, at the
mission's control and sensor rates and latency, :func:`mission_timing`) at every payload phase's
true mass; :func:`mission_payload_transitions` lists the mission's payload steps for the z loop's
payload model (:func:`blfquad.controllers.design.payload_responses`).  It lives in analysis so
that both the design rule (:mod:`blfquad.studies.design`) and the pre-flight check
(:mod:`blfquad.analysis.feasibility`) use the one definition.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..controllers.design import loop_gain_boundary, outer_gain
from ..controllers.robust import RobustLaw

#: the robust law's ``mode`` (an int in its gains) as the loop model names it
MODE_NAMES = {0: "smc", 1: "rsb", 2: "full_state"}


def mission_fast(mission) -> str:
    """Which channels the law of ``mission`` reads afresh at every control tick
    (:data:`~blfquad.controllers.design.FAST_CHANNELS`): ``"attitude"`` for the tray's
    ``onboard`` architecture (IMU + attitude filter at the law's rate), ``"rates"`` for its
    ``mocap`` architecture with the onboard gyro, ``"none"`` otherwise (one sampled sensor)."""
    mocap = getattr(mission.spec, "mocap", None)
    if mocap is None:
        return "none"
    if getattr(mission.spec, "architecture", "mocap") == "onboard":
        return "attitude"
    return "rates" if getattr(mocap, "gyro", False) else "none"


def mission_timing(mission) -> tuple[int, int, float, list[str]]:
    """``(control_rate, sensor_rate, latency, notes)`` the hover model flies for ``mission``."""
    spec = mission.spec
    notes = []
    mocap = getattr(spec, "mocap", None)
    if mocap is not None:  # a tray mission
        if getattr(spec, "architecture", "mocap") == "onboard":
            o = spec.onboard
            fs = int(o.output_rate or mocap.rate)
            notes.append(f"architecture 'onboard': the law at onboard.control_rate = "
                         f"{o.control_rate} Hz on the estimator's state held at {fs} Hz; the "
                         f"Kalman filter's re-propagation of the mocap latency is taken as "
                         f"exact (no latency modelled) and its lag is left out")
            return int(o.control_rate), fs, 0.0, notes
        lat = mocap.latency_samples / mocap.rate
        notes.append(f"architecture 'mocap': the whole state sampled at {mocap.rate} Hz, "
                     f"{mocap.latency_samples} capture(s) late ({lat * 1e3:.3g} ms); the gyro's "
                     f"rates at the control rate and the finite-difference velocity filter are "
                     f"not modelled (the model holds every state at the mocap rate)")
        return int(spec.rates.control), int(mocap.rate), lat, notes
    fc = int(mission.rates()["control_rate"])
    fs = int(spec.rates.sensor) if spec.rates.sensor is not None else fc
    return fc, fs, 0.0, notes


@dataclass(frozen=True)
class LoopMargin:
    """How far a robust law flown on a mission is from the hover model's loop-gain boundary, at
    the payload phase where it is closest.

    Attributes
    ----------
    G : float
        The outer gain flown, ``(m̄/m)(Λ1p + Λ2p + ρ_p(0)/ε_p)``, 1/s.
    G_star : float
        The model's boundary there, 1/s (``nan``: unstable even at ``ε_p → ∞``).
    mass : float
        The phase's true mass, kg.
    """

    G: float
    G_star: float
    mass: float

    @property
    def margin(self) -> float:
        """``G*/G``: below 1 the model predicts the loop unstable (``nan`` → 0)."""
        return 0.0 if math.isnan(self.G_star) else float(self.G_star / self.G)


def loop_margin(mission, controller) -> LoopMargin | None:
    """The :class:`LoopMargin` of ``controller`` (built for ``mission``) over the mission's
    payload phases; ``None`` for a controller that is not a robust law."""
    if not isinstance(controller, RobustLaw):
        return None
    g = controller.gains
    fc, fs, lat, _ = mission_timing(mission)
    worst = None
    for m in sorted({round(cfg.total_mass(), 9) for _, _, cfg in mission.payload_phases()}):
        b = loop_gain_boundary(mission.vehicle, g, MODE_NAMES[int(controller.mode)], m, fc,
                               sensor_rate=fs, latency=lat, robust=bool(controller.robust),
                               fast=mission_fast(mission))
        lm = LoopMargin(outer_gain(g, m, bool(controller.robust)), float(b.G_star), float(m))
        if worst is None or lm.margin < worst.margin:
            worst = lm
    return worst


def _scaled_mass(cfg, scale: float) -> float:
    """Total mass (kg) of ``cfg`` with every payload's mass × ``scale``."""
    return float(cfg.mass + scale * sum(p.mass for p in cfg.payloads))


def mission_payload_transitions(mission, scale: float = 1.0, times: bool = False) -> list:
    """The mission's payload steps as :class:`~blfquad.controllers.design.PayloadTransition`,
    every payload's mass × ``scale``.

    Between consecutive payload phases (:meth:`Mission.payload_phases`) the carried set changes
    by the payloads picked or dropped; the step's moment is ``g |Σ Δm_p (r_y, r_x)|`` over them
    (N·m, ``r`` the payload's centre of mass from ``O``, body axes), the holding moment of
    :class:`PayloadTransition`.  ``times=True`` returns ``(transition, t)`` pairs (t in s)."""
    from ..controllers.design import GRAVITY, PayloadTransition

    s = float(scale)
    if not np.isfinite(s) or s <= 0:
        raise ValueError(f"payload scale must be a finite number > 0, got {scale!r}")
    phases = mission.payload_phases()
    out = []
    for (_, t, a), (_, _, b) in zip(phases, phases[1:]):
        na, nb = {p.name: p for p in a.payloads}, {p.name: p for p in b.payloads}
        changed = ([p for n, p in na.items() if n not in nb]
                   + [p for n, p in nb.items() if n not in na])
        if not changed:
            continue
        m = s * GRAVITY * sum((p.mass * np.asarray(p.com, float) for p in changed), np.zeros(3))
        ma, mb = _scaled_mass(a, s), _scaled_mass(b, s)
        kind = "pick" if mb > ma else "drop"
        names = "+".join(p.name for p in changed)
        tr = PayloadTransition(kind, ma, mb, (abs(float(m[1])), abs(float(m[0]))),
                               f"{kind} {names}" + ("" if s == 1.0 else f" ×{s:g}"))
        out.append((tr, float(t)) if times else tr)
    return out
