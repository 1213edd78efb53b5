"""What a mission offers the studies, and the one loader that reads any mission file.

Two kinds of mission ship with blfquad: waypoint missions through obstacles (chapter 3's pipe and
ring, :class:`blfquad.scenarios.mission.WaypointMission`) and the chapter-4 experiment following a
ground robot (:class:`blfquad.scenarios.tray.TrayMission`).  Both implement :class:`Mission`; a
user's own mission kind does too, and everything above (``run``, ``reproduce``, campaigns) flies it.
:func:`load_mission` chooses the kind from the *parsed* file (a ``[robot]`` table makes it a tray
mission), never from the file's text.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ..config import ConfigError, read_toml, validate
from ..scenarios.mission import ScenarioFile, WaypointMission, scenario_path
from ..scenarios.tray import TrayFile, TrayMission


@runtime_checkable
class Mission(Protocol):
    """A mission as data: everything a flight, its measurement and its tables need.

    Attributes
    ----------
    name, source : str
        The mission's name and the file it came from.
    kind : str
        ``"waypoints"`` or ``"tray"`` (chooses the chapter's printed gains).
    spec
        The validated file (``duration`` s, ``rates``, ``bounds``, ``controllers``, ``gains``, ...).
    proposed, thesis_key : str
        The thesis's proposed controller for this mission and the key of its published table.
    rate_bounds : ndarray of shape (6,) or None
        Velocity (m/s) and Euler-rate (rad/s) bounds ``k̇``, where the mission states them.
    """

    name: str
    source: str
    kind: str
    spec: Any
    proposed: str
    thesis_key: str
    rate_bounds: np.ndarray | None

    @property
    def seed(self) -> int: ...
    @property
    def nominal(self): ...
    @property
    def engage(self): ...  # sim.engage.Engage or None: how every controller takes over
    @property
    def vehicle(self): ...
    @property
    def plant(self): ...
    @property
    def reference(self): ...
    @property
    def world(self): ...
    @property
    def events(self) -> list: ...
    @property
    def payloads(self) -> list: ...
    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]: ...
    @property
    def com_above_base(self) -> float: ...

    def bounds_for(self, controller) -> Any: ...  # (lower, upper), or t -> (lower, upper)
    def sensor(self): ...
    def drop_target(self, plan): ...
    def x0(self) -> np.ndarray: ...
    def rates(self) -> dict: ...
    def payload_phases(self) -> list: ...
    def check(self) -> None: ...


def _kind_of(data: dict) -> tuple[type, type]:
    return (TrayFile, TrayMission) if "robot" in data else (ScenarioFile, WaypointMission)


def mission_from_data(data: dict, source: str) -> Mission:
    """Validate and check a parsed mission file (see :func:`load_mission`)."""
    from .controllers import build_controller

    schema, cls = _kind_of(data)
    mission = cls(validate(schema, data, source), source)
    mission.check()
    for name in {*mission.spec.controllers, *mission.spec.gains}:
        build_controller(mission, name)  # validates the gains; kept for the flights
    return mission


def derive_mission(base, data: dict, source: str) -> Mission:
    """A mission that differs from the loaded mission ``base`` by a few values (a campaign's run):
    ``data`` (``base``'s file with the run's overrides merged in) validated and checked as
    :func:`mission_from_data` does, without building every controller of the file again (the
    controller flown validates its gains as it is built).  Where the run leaves the waypoints,
    the obstacles and the vehicle as they are, it shares ``base``'s solved reference and world
    (cached per worker: no minimum-snap solve per run) and its clearance check (the same for the
    same reference, world and footprint).

    Parameters
    ----------
    base : Mission
        The campaign's mission, loaded and checked.
    data : dict
        The parsed mission file with the run's overrides.
    source : str
        For messages.
    """
    schema, cls = _kind_of(data)
    mission = cls(validate(schema, data, source), source)
    share = getattr(mission, "share_parts", None)
    if share is not None and share(base):
        mission.check(clearance=False)
    else:
        mission.check()
    return mission


def load_mission(name_or_path: str | Path, overrides: dict | None = None) -> Mission:
    """Load, validate and check a mission: a packaged name (``pipe``, ``ring``, ``tray``) or a
    TOML file of either kind.

    Parameters
    ----------
    name_or_path : str or Path
    overrides : dict, optional
        Values merged over the file (nested tables merge key by key), validated like the file,
        e.g. ``{"duration": 20.0, "nominal": {"mass": 1.33}}``.

    Raises
    ------
    ConfigError
        One line per problem, naming the field and the value.
    """
    path = scenario_path(name_or_path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such file" if not path.exists() else
                          f"{path}: not a file")
    return mission_from_data(read_toml(path, overrides), str(path))
