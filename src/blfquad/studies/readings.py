"""Two readings of every mission: the thesis's printed values, and the gains a stated design rule
chooses before any flight.

``thesis``
    the mission file as packaged: the thesis's printed gains, nominal model, bounds and its
    printed attitude error (no ½), exactly as the thesis states them;
``designed``
    the same mission with what :func:`blfquad.studies.design.design_mission` chooses from what
    a user knows before flying (the vehicle and its mass range over the payload phases, the
    rates, the latency, the bounds, the payloads and the winds; ``docs/design.md``): the nominal
    model by the thesis's own Assumption-2 remark, Mellinger's ½ attitude error (the form the
    thesis's own reported peaks fit: ``docs/robust_law.md``), the disturbance bounds raised to
    the mission's stated payload moments and winds, the boundary layers ``ε_p``, ``ε_q`` from the
    discrete-time loop model and the vertical gains from the payload-step model, each with its
    stated margin.  Nothing in it is read off flights; every change from the printed values is
    listed.

The two differ only in what the thesis leaves to the designer, never in the bounds, the missions,
the disturbances or the vehicle.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from .._cache import kept
from ..config import merge
from ..controllers import registry
from ..controllers.robust import RobustLaw
from ..scenarios.mission import scenario_path
from ..sim.simulate import compile_ahead
from .controllers import build_controller, build_controllers
from .design import MissionDesign, design_mission, mission_disturbance
from .flights import flight_kwargs
from .missions import load_mission

#: the readings by key, in the order they are flown
READINGS = ("thesis", "designed")

DESIGN_RULE = ("m̄ and J̄ by the thesis's Assumption-2 remark for the mission's payload range "
               "(harmonic mean of the lightest and heaviest phase); Mellinger's ½ attitude "
               "error; the disturbance bounds raised to the mission's stated payload moments and "
               "winds; ε_q, ε_p and the vertical gains from the discrete-time loop model and the "
               "payload-step model of docs/design.md with their stated 6 dB margins; bounds, "
               "vehicle, missions and disturbances as printed")


@dataclass(frozen=True)
class Reading:
    """One configuration a study is flown with.

    Attributes
    ----------
    key : str
        ``"thesis"`` or ``"designed"``.
    title : str
    overrides : dict
        Merged over the mission file (as ``--set`` would be).
    changes : list of str
        Every difference from the thesis's printed values, in words.
    design : MissionDesign, optional
        The :class:`~blfquad.studies.design.MissionDesign` behind a designed reading.
    """

    key: str
    title: str
    overrides: dict = field(default_factory=dict)
    changes: list[str] = field(default_factory=list)
    design: MissionDesign | None = None


def _forms() -> dict:
    """The designed reading's attitude error, for every robust law: Mellinger's ½."""
    return {"gains": {name: {"attitude_error_half": True}
                      for name, cls in registry.QUADROTOR_CONTROLLERS.items()
                      if issubclass(cls, RobustLaw)}}


def _changes(mission, design) -> list[str]:
    """Every difference of the designed values from the mission's printed ones, in words."""
    nom = mission.nominal
    out = []
    if abs(design.nominal["mass"] - nom.mass) > 1e-9:
        out.append(f"nominal mass m̄ = {design.nominal['mass']:g} kg (printed {nom.mass:g} kg)")
    if any(abs(a - b) > 1e-12 for a, b in zip(design.nominal["inertia"], nom.inertia)):
        out.append("nominal inertia J̄ = diag(" + ", ".join(f"{v:g}" for v in
                   design.nominal["inertia"]) + ") kg·m² (printed diag(" +
                   ", ".join(f"{v:g}" for v in nom.inertia) + "))")
    out.append("attitude error z_q = ½(R_dᵀR − RᵀR_d)^∨ for the robust laws (printed without ½)")
    for name in mission.spec.controllers:
        res = design.results.get(name)
        law = build_controller(mission, name)
        if res is None or not isinstance(law, RobustLaw):
            continue
        printed = law.gains
        moved = [f"{k} = {_fmt(v)} (printed {_fmt(getattr(printed, k))})"
                 for k, v in res.gains.items() if k not in ("mass", "inertia")
                 and not np.allclose(np.asarray(v, float), np.asarray(getattr(printed, k), float))]
        if moved:
            out.append(f"{name}: " + ", ".join(moved) + f" (G_max {res.G_max:.1f} 1/s against "
                       f"the model's boundary G* {res.G_star:.1f} 1/s)")
    return out


def _fmt(v) -> str:
    return (f"{v:.3g}" if isinstance(v, float) else
            "(" + ", ".join(f"{x:.3g}" for x in v) + ")" if isinstance(v, (tuple, list)) else
            str(v))


def designed(name_or_path, user: dict | None = None, controllers=None,
             expect: dict | None = None) -> Reading:
    """The designed reading of mission ``name_or_path`` (module docstring): designed for the
    mission as the user set it, the user's own values merged over the design's.

    The design takes about a second per mission and depends only on these arguments, the
    working folder, blfquad's code and the files it reads: it is kept across runs and read back
    while all of them are the same (:func:`blfquad._cache.kept`; ``BLFQUAD_RESULT_CACHE=0``
    computes it every time).

    Parameters
    ----------
    name_or_path : str or Path
    user : dict, optional
        The user's overrides (``--set``, ``--overrides``).
    controllers : sequence of str, optional
        The robust laws to design (default every one).
    expect : dict, optional
        What the user expects beyond the mission file, for the disturbance bounds of the rule's
        step 0 (:func:`~blfquad.studies.design.mission_disturbance`: ``payload_scale``,
        ``com_offset``, ``wind_speed``); default the mission's own payloads and winds.
    """
    user = user or {}
    source = str(scenario_path(name_or_path))
    # the working folder too: the files a mission names are found from it
    inputs = dict(mission=os.path.abspath(source), folder=os.getcwd(), user=user, expect=expect,
                  controllers=None if controllers is None else list(controllers))
    return kept("designs", inputs, lambda: _designed(source, user, controllers, expect))


def _designed(source: str, user: dict, controllers, expect: dict | None) -> Reading:
    forms = _forms()
    mission = load_mission(source, merge(forms, user))
    # on a first run the second process compiles what the mission's flights fly (the same
    # functions in every reading) while this one designs
    compile_ahead([flight_kwargs(mission, c) for c in build_controllers(mission).values()])
    d = design_mission(mission, controllers,
                       disturbance=mission_disturbance(mission, **(expect or {})))
    # the forms touch only the attitude error, which the design does not set: this mission's
    # gains are the printed ones for every value the changes compare
    return Reading("designed", "designed by the rule", merge(merge(forms, d.overrides()), user),
                   _changes(mission, d), d)


def reading(name_or_path, key: str, user: dict | None = None,
            expect: dict | None = None) -> Reading:
    """Reading ``key`` of mission ``name_or_path``, the user's overrides merged over it (they
    win: ``--set gains.rsb.eps_p=...`` still sets what it says); ``expect`` as
    :func:`designed`."""
    if key not in READINGS:
        raise ValueError(f"reading must be one of {', '.join(READINGS)}, got {key!r}")
    if key == "thesis":
        return Reading("thesis", "thesis's printed values", dict(user or {}), [])
    return designed(name_or_path, user, expect=expect)


def readings(name_or_path, user: dict | None = None) -> list[Reading]:
    """Every reading of mission ``name_or_path`` (:data:`READINGS`)."""
    return [reading(name_or_path, k, user) for k in READINGS]


def load_reading(name_or_path, key: str, user: dict | None = None):
    """The mission ``name_or_path`` flown in reading ``key``: ``(mission, reading)``."""
    r = reading(name_or_path, key, user)
    return load_mission(name_or_path, r.overrides), r
