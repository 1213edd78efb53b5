"""Two readings of the thesis for every mission: its printed values, and a best honest chance.

The thesis prints its gains and nominal values but leaves open choices our measurements show to
be decisive (see ``docs/chapter3_findings.md``).  ``blfquad reproduce`` therefore flies each
mission twice:

``thesis``
    the mission file as packaged: the thesis's printed gains, nominal model and bounds;
``best``
    the same mission with the changes :func:`best_chance` derives by a stated rule, each listed.

The rule (:data:`BEST_RULE`) changes only what the thesis leaves to the designer, never the
bounds, the missions, the disturbances or the vehicle:

1. the nominal mass by the thesis's own remark on Assumption 2 ("one can design m̄ from (mass)"
   given the mission's mass range): the value that makes the largest ``|m̄/m − 1|`` over the
   mission's payload phases smallest, the harmonic mean of the lightest and heaviest mass;
2. the nominal inertia the same way, per axis, over the phases' inertias about the centre of mass;
3. the boundary layer ``ε_p`` (printed 0.1) set to :data:`BEST_EPS_P`: inside the layer the
   robust term is a velocity feedback ``ρ_p/ε_p``, and the outer loop's effective velocity gain
   ``(m̄/m)(Λ1p + Λ2p + ρ_p/ε_p)`` at the printed 0.1 (79 1/s at m̄ = 1.33) is faster than the
   attitude loop and the motors can follow (the hover-linearised boundary is 52.6 1/s); 0.5 is
   the smallest ε_p of the measured grid (``docs/chapter3_findings.md``) at which every nominal
   mass up to 1.75 kg flies both chapter-3 missions (gain ≤ 31 1/s).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..config import merge
from ..controllers import registry
from ..controllers.robust import RobustLaw

#: ε_p of the best-chance reading, m/s (see the module docstring, rule 3)
BEST_EPS_P = 0.5

BEST_RULE = ("m̄ and J̄ chosen by the thesis's Assumption-2 remark for the mission's payload "
             "range (harmonic mean of the lightest and heaviest phase), ε_p = "
             f"{BEST_EPS_P:g} m/s instead of the printed 0.1; gains, bounds, vehicle, missions and "
             "disturbances as printed")


@dataclass(frozen=True)
class Reading:
    """One configuration a study is flown with.

    Attributes
    ----------
    key : str
        ``"thesis"`` or ``"best"``.
    title : str
    overrides : dict
        Merged over the mission file (as ``--set`` would be).
    changes : list of str
        Every difference from the thesis's printed values, in words.
    """

    key: str
    title: str
    overrides: dict = field(default_factory=dict)
    changes: list[str] = field(default_factory=list)


def _harmonic(a: float, b: float) -> float:
    """The ``m̄`` minimising ``max(|m̄/a − 1|, |m̄/b − 1|)``."""
    return 2.0 * a * b / (a + b)


def assumption2_nominal(mission) -> tuple[float, tuple[float, float, float]]:
    """Nominal mass (kg) and diagonal inertia (kg·m²) by rules 1-2 of the module docstring."""
    phases = mission.payload_phases()
    masses = [cfg.total_mass() for _, _, cfg in phases]
    inertias = np.array([np.diag(cfg.inertia_about_com()) for _, _, cfg in phases])
    mass = _harmonic(min(masses), max(masses))
    lo, hi = inertias.min(0), inertias.max(0)
    ixx, iyy, izz = (round(float(_harmonic(lo[i], hi[i])), 5) for i in range(3))
    return round(mass, 4), (ixx, iyy, izz)


def best_chance(mission) -> Reading:
    """The best-chance reading of ``mission`` (rule in the module docstring)."""
    mass, inertia = assumption2_nominal(mission)
    nom = mission.nominal
    changes = []
    if abs(mass - nom.mass) > 1e-9:
        changes.append(f"nominal mass m̄ = {mass:g} kg (printed {nom.mass:g} kg)")
    if any(abs(a - b) > 1e-12 for a, b in zip(inertia, nom.inertia)):
        changes.append(f"nominal inertia J̄ = diag({', '.join(f'{v:g}' for v in inertia)}) "
                       f"kg·m² (printed diag({', '.join(f'{v:g}' for v in nom.inertia)}))")
    overrides: dict = {"nominal": {"mass": mass, "inertia": list(inertia)}, "gains": {}}
    for name, cls in registry.QUADROTOR_CONTROLLERS.items():
        if issubclass(cls, RobustLaw):
            overrides["gains"][name] = {"eps_p": BEST_EPS_P}
    changes.append(f"ε_p = {BEST_EPS_P:g} m/s for the robust laws (printed 0.1)")
    return Reading("best", "best honest chance", overrides, changes)


def outer_velocity_gain(controller, mass: float) -> float | None:
    """The outer loop's effective velocity gain at hover, 1/s, on a vehicle of ``mass`` kg:
    ``(m̄/m)(Λ1p + Λ2p + ρ_p/ε_p)`` along x (``ρ_p`` at ``ν̄ = 0``; no ``ρ_p`` term for a law
    without the robust input).  Inside the boundary layer the robust input is the velocity
    feedback ``ρ_p/ε_p`` and the tilt command scales it by ``m̄/m``; when this gain outruns the
    attitude loop and the motors the loop oscillates (``docs/chapter3_findings.md``).  ``None``
    for controllers that are not robust laws."""
    if not isinstance(controller, RobustLaw):
        return None
    g = controller.gains
    robust = g.rho_p(0.0) / g.eps_p if controller.robust else 0.0
    return float(g.mass / mass * (g.lambda1_p[0] + g.lambda2_p[0] + robust))


def readings(mission, user: dict | None = None) -> list[Reading]:
    """The thesis reading and the best-chance reading of ``mission``, each with the user's
    ``--set`` overrides merged over it (they apply to both)."""
    best = best_chance(mission)
    user = user or {}
    return [Reading("thesis", "thesis's printed values", dict(user), []),
            Reading(best.key, best.title, merge(best.overrides, user), best.changes)]
