"""The one place where a mission's controllers are built: by name, with the mission's bounds,
its nominal model and its per-controller gains.

Every model-based controller of a mission flies the mission's **nominal model**
(``[nominal]`` in the mission file: ``m̄`` and ``J̄``, the flight software's model of the vehicle),
so a comparison flies "the same nominal values" as the thesis asks; a controller's own setting in
``[gains.<name>]`` (e.g. ``gains.rsb.mass``) overrides it for that controller alone.  What each
controller flew with is reported by its
:meth:`~blfquad.controllers.base.Controller.nominal_model`.

How a controller takes a mission is its own classmethod
:meth:`~blfquad.controllers.base.Controller.for_mission` (the robust laws start from the
thesis's printed gains of the mission's chapter with the mission's bounds; geometric, CBF and MPC
fly the nominal model on the mission's vehicle): this module looks the name up in the registry,
merges the gains, asks the class, and names a bad gain.  ``docs/controllers.md`` walks through
adding a controller.
"""

from __future__ import annotations

import weakref
from collections.abc import Mapping, Sequence

from ..config import ConfigError
from ..controllers import registry
from ..controllers.base import Controller
from ..controllers.robust import renamed_hint

#: Controllers built with a mission's own gains, per mission (they hold no state between flights:
#: the engine hands each flight fresh memory), so loading validates them and flying reuses them.
_BUILT: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def build_controller(mission, name: str, overrides: Mapping | None = None) -> Controller:
    """Controller ``name`` for ``mission``: its bounds, nominal model and gains.

    Parameters
    ----------
    mission : Mission
        A loaded mission (:func:`blfquad.studies.load_mission`).
    name : str
        A key of :data:`blfquad.controllers.registry.QUADROTOR_CONTROLLERS`.
    overrides : mapping, optional
        Gains over the mission's ``[gains.<name>]`` (a campaign's sampled gains).

    Raises
    ------
    ConfigError
        Naming ``gains.<name>`` and the problem (unknown gain, bad value).
    """
    if not overrides and name in _BUILT.get(mission, {}):
        return _BUILT[mission][name]
    if name not in registry.QUADROTOR_CONTROLLERS:
        hint = ("; the Crazyflie firmware's controllers need a firmware tree: set "
                "CRAZYFLIE_FIRMWARE=PATH (docs/crazyflie.md)") if name.startswith("cf-") else ""
        raise ConfigError(f"unknown controller {name!r} (known: "
                          f"{sorted(registry.QUADROTOR_CONTROLLERS)}){hint}")
    cls = registry.QUADROTOR_CONTROLLERS[name]
    gains = {**mission.spec.gains.get(name, {}), **dict(overrides or {})}
    try:
        ctrl = cls.for_mission(mission, gains)  # each controller knows how it flies a mission
    except (TypeError, ValueError) as err:
        hint = "" if "is now" in str(err) else renamed_hint(gains)
        raise ConfigError(f"{mission.source}: gains.{name}: {err}{hint}") from None
    if not overrides:
        _BUILT.setdefault(mission, {})[name] = ctrl
    return ctrl


def build_controllers(mission, names: Sequence[str] | None = None) -> dict[str, Controller]:
    """The controllers ``names`` (default the mission's list), built once, by name."""
    names = list(mission.spec.controllers if names is None else names)
    if not names:
        raise ConfigError(f"{mission.source}: no controller to fly")
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ConfigError(f"{mission.source}: controllers named twice: {twice}")
    return {n: build_controller(mission, n) for n in names}
