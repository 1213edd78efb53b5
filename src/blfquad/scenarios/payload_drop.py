"""Where a released payload lands: ballistic fall, drop targets, static and moving trays.

A released payload is a free rigid body; only its centre of mass (COM) matters for where it
lands.  The fall is **ballistic without drag** (constant gravity ``g`` along −z, world frame
ENU, SI units): from release position ``p0`` and velocity ``v0`` at time ``t0``::

    p(t) = p0 + v0 τ − ½ g τ² e3,   v(t) = v0 − g τ e3,   τ = t − t0.

On a surface at height ``z_s`` (fixed) the landing happens at the later root of
``z(τ) = z_s``::

    τ_land = (v0_z + √(v0_z² + 2 g (z0 − z_s))) / g.

Drag is neglected.  For the thesis's payloads (0.4 kg and 0.8 kg boxes, about 20 cm across)
falling 1.5 m with 1 m/s of forward speed, quadratic drag (c_d ≈ 1) would land them 6–12 mm
shorter and 5–10 ms later, so the miss distances are for comparing controllers under equal
release conditions, not for predicting to the millimetre.

The release state comes from the vehicle's state at the release event (``SimResult.
event_states``): with the payload COM at ``c_p`` from O in body axes, rotation ``R`` (body →
world), body rate ``ω``::

    p0 = p_O + R c_p,   v0 = v_O + R (ω × c_p).

A moving landing surface (a tray on a ground robot) is a function of time giving its centre and
velocity; the landing time is the first time after release at which the COM meets the surface
height, found by scanning and bisection, and the landing point is reported relative to the
surface centre at that time.

Heights.  ``DropTarget.center[2]`` (and the moving surface's centre height) is the height of the
surface the payload lands on; pass ``com_above_base`` (the payload COM's height above its
bottom) so that the COM meets ``surface + com_above_base``.  Miss distances are horizontal.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import cast

import numpy as np

from .. import layout as L
from ..models.quadrotor import GRAVITY
from ..rotations import quat_to_rot_np

SurfaceFn = Callable[[float], tuple]
"""``t -> (center (3,), velocity (3,))`` of a moving landing surface, world frame, m and m/s."""


def _vec(value, n: int, what: str) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{what} must be {n} finite numbers, got {value!r}")
    return a


def _gravity(g) -> float:
    g = float(g)
    if not math.isfinite(g) or g <= 0:
        raise ValueError(f"gravity must be > 0 m/s^2, got {g!r}")
    return g


# ---------------------------------------------------------------------------------------------
# ballistic fall
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Landing:
    """A payload's touchdown.

    Attributes
    ----------
    time : float
        Absolute landing time, s.
    flight_time : float
        Time from release to landing, s.
    point : ndarray, shape (3,)
        COM position at touchdown, world frame, m.
    velocity : ndarray, shape (3,)
        COM velocity at touchdown, world frame, m/s.
    """

    time: float
    flight_time: float
    point: np.ndarray
    velocity: np.ndarray


def ballistic_state(position, velocity, tau, gravity: float = GRAVITY):
    """Position (m) and velocity (m/s) of a drag-free projectile ``tau`` s after release.

    Parameters
    ----------
    position, velocity : array_like, shape (3,)
        Release state, world frame.
    tau : float
        Time since release, s.
    gravity : float
        m/s², along −z.

    Returns
    -------
    (ndarray, ndarray)
        Each shape (3,).
    """
    return _fall(_vec(position, 3, "position"), _vec(velocity, 3, "velocity"),
                 _gravity(gravity), float(tau))


def _fall(p0: np.ndarray, v0: np.ndarray, g: float, tau: float):
    """The drag-free fall of the module docstring (the one place it is written)."""
    e3 = np.array([0.0, 0.0, 1.0])
    return p0 + v0 * tau - 0.5 * g * tau * tau * e3, v0 - g * tau * e3


def ballistic_landing(position, velocity, surface_z: float, *, gravity: float = GRAVITY,
                      t0: float = 0.0) -> Landing:
    """Closed-form landing of a drag-free projectile on the horizontal plane ``z = surface_z``.

    Parameters
    ----------
    position, velocity : array_like, shape (3,)
        COM position (m) and velocity (m/s) at release, world frame.
    surface_z : float
        Height the COM lands at, m.
    gravity : float, default 9.81
        m/s².
    t0 : float, default 0
        Release time, s.

    Returns
    -------
    Landing

    Raises
    ------
    ValueError
        If the release is below the surface.

    Examples
    --------
    >>> land = ballistic_landing((0, 0, 1.0), (1.0, 0, 0), 0.0, gravity=9.81)
    >>> round(land.flight_time, 4), round(float(land.point[0]), 4)  # √(2/9.81), 1 m/s × that
    (0.4515, 0.4515)
    """
    p0 = _vec(position, 3, "position")
    v0 = _vec(velocity, 3, "velocity")
    g = _gravity(gravity)
    h = p0[2] - float(surface_z)
    if h < 0:
        raise ValueError(f"the payload is released {-h:.4g} m below the landing surface "
                         f"(release z = {p0[2]:.4g} m, surface z = {surface_z:.4g} m)")
    # later root of h + v_z τ − ½ g τ² = 0 (written to avoid cancellation when v_z < 0)
    disc = math.sqrt(v0[2] * v0[2] + 2.0 * g * h)
    tau = float((v0[2] + disc) / g if v0[2] >= 0 else 2.0 * h / (disc - v0[2]))
    point, vel = _fall(p0, v0, g, tau)
    point[2] = float(surface_z)  # exact by construction; remove rounding
    return Landing(float(t0) + tau, tau, point, vel)


def landing_on_moving_surface(position, velocity, surface: SurfaceFn, *, t0: float = 0.0,
                              gravity: float = GRAVITY, com_above_base: float = 0.0,
                              horizon: float = 10.0, scan_step: float = 0.01,
                              tol: float = 1e-12) -> tuple[Landing, np.ndarray, np.ndarray]:
    """Landing of a drag-free projectile on a surface that moves (e.g. a tray on a robot).

    The landing time is the first ``t > t0`` with ``z_COM(t) = z_surface(t) + com_above_base``:
    the gap is scanned every ``scan_step`` s, then the bracketed crossing is bisected to ``tol``
    s.  The surface's height may vary in time; only its centre matters, its tilt is ignored.

    Parameters
    ----------
    position, velocity : array_like, shape (3,)
        COM release state, world frame, m and m/s.
    surface : callable
        ``t -> (center (3,), velocity (3,))`` of the landing surface's centre, world frame.
    t0 : float
        Release time, s (absolute, the time base of ``surface``).
    gravity : float
        m/s².
    com_above_base : float
        Height of the payload COM above its bottom, m.
    horizon : float
        Give up after this long in the air, s.
    scan_step : float
        Scanning step, s; must be shorter than any interval in which the surface could rise
        through the falling payload and drop back.
    tol : float
        Landing-time tolerance, s.

    Returns
    -------
    landing : Landing
    surface_center, surface_velocity : ndarray, shape (3,)
        The surface's centre and velocity at the landing time.

    Raises
    ------
    ValueError
        If the release is below the surface or nothing is hit within ``horizon``.
    """
    p0 = _vec(position, 3, "position")
    v0 = _vec(velocity, 3, "velocity")
    g = _gravity(gravity)
    if not (scan_step > 0 and horizon > 0 and tol > 0):
        raise ValueError(f"scan_step, horizon and tol must be > 0, got {scan_step}, {horizon}, "
                         f"{tol}")

    def gap(tau: float) -> float:
        center, _ = surface(t0 + tau)
        return float(_fall(p0, v0, g, tau)[0][2] - (center[2] + com_above_base))

    g0 = gap(0.0)
    if g0 < 0:
        raise ValueError(f"the payload is released {-g0:.4g} m below the moving surface "
                         f"at t = {t0:.4g} s")
    lo, hi = 0.0, None
    n = int(math.ceil(horizon / scan_step))
    for k in range(1, n + 1):
        tau = min(k * scan_step, horizon)
        if gap(tau) <= 0.0:
            hi = tau
            break
        lo = tau
    if hi is None:
        raise ValueError(f"the payload does not reach the moving surface within {horizon} s "
                         f"of release")
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if gap(mid) > 0.0:
            lo = mid
        else:
            hi = mid
    tau = hi
    point, vel = _fall(p0, v0, g, tau)
    center, cvel = surface(t0 + tau)
    center = _vec(center, 3, "surface center")
    cvel = _vec(cvel, 3, "surface velocity")
    return Landing(float(t0 + tau), float(tau), point, vel), center, cvel


# ---------------------------------------------------------------------------------------------
# targets
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DropTarget:
    """A drop point: a disc of ``radius`` or an axis-aligned rectangle of ``half_size``.

    Parameters
    ----------
    name : str
        For tables.
    center : array_like, shape (3,)
        Centre of the landing surface, world frame, m; ``center[2]`` is its height.
    radius : float, optional
        Disc target: a landing within this horizontal distance (m) is a hit.
    half_size : array_like, shape (2,), optional
        Rectangle target (a tray): half extents along world x and y, m.

    Exactly one of ``radius`` and ``half_size`` is given.
    """

    name: str
    center: tuple[float, float, float]
    radius: float | None = None
    half_size: tuple[float, float] | None = None

    def __post_init__(self):
        object.__setattr__(self, "center", tuple(_vec(self.center, 3, "DropTarget.center")))
        if (self.radius is None) == (self.half_size is None):
            raise ValueError(f"DropTarget {self.name!r} needs exactly one of radius and "
                             f"half_size, got radius={self.radius!r}, half_size={self.half_size!r}")
        if self.radius is not None:
            r = float(self.radius)
            if not math.isfinite(r) or r <= 0:
                raise ValueError(f"DropTarget.radius must be > 0 m, got {self.radius!r}")
            object.__setattr__(self, "radius", r)
        else:
            hs = _vec(self.half_size, 2, "DropTarget.half_size")
            if np.any(hs <= 0):
                raise ValueError(f"DropTarget.half_size must be 2 numbers > 0 m, got "
                                 f"{self.half_size!r}")
            object.__setattr__(self, "half_size", (float(hs[0]), float(hs[1])))

    def miss_vector(self, landing_point, center=None) -> np.ndarray:
        """Horizontal offset (x, y) of a landing point from the target centre, m, shape (2,).

        ``center`` overrides the target's own (a moving target's centre at the landing time).
        """
        c = np.asarray(self.center if center is None else center, float)
        return _vec(landing_point, 3, "landing_point")[:2] - c[:2]

    def miss_distance(self, landing_point, center=None) -> float:
        """Horizontal distance of a landing point from the target centre, m."""
        return float(np.hypot(*self.miss_vector(landing_point, center)))

    def hit(self, landing_point, center=None) -> bool:
        """True when the landing point is on the target (boundary included)."""
        d = self.miss_vector(landing_point, center)
        if self.radius is not None:
            return bool(np.hypot(*d) <= self.radius)
        hs = cast("tuple[float, float]", self.half_size)  # set when radius is None
        return bool(abs(d[0]) <= hs[0] and abs(d[1]) <= hs[1])


@dataclass(frozen=True)
class MovingDropTarget:
    """A drop target carried by a moving surface (a tray on a ground robot).

    Parameters
    ----------
    name : str
    surface : callable
        ``t -> (center (3,), velocity (3,))``, world frame, m and m/s; ``center[2]`` is the
        height of the tray's floor.
    radius, half_size
        Target shape about the moving centre, as in :class:`DropTarget` (the tray keeps its
        axes aligned with the world's).
    """

    name: str
    surface: SurfaceFn
    radius: float | None = None
    half_size: tuple[float, float] | None = None

    def __post_init__(self):
        if not callable(self.surface):
            raise ValueError(f"MovingDropTarget.surface must be callable t -> (center, "
                             f"velocity), got {self.surface!r}")
        self.at(0.0)  # validates the shape once

    def at(self, t: float) -> DropTarget:
        """The target frozen at time ``t`` (s)."""
        center, _ = self.surface(t)
        return DropTarget(self.name, center, self.radius, self.half_size)


# ---------------------------------------------------------------------------------------------
# from a simulation
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class DropOutcome:
    """How a drop went.

    Attributes
    ----------
    target : str
        Target name.
    release_time : float
        s.
    release_position, release_velocity : ndarray, shape (3,)
        Payload COM state at release, world frame.
    landing : Landing
    surface_center, surface_velocity : ndarray, shape (3,)
        The landing surface's centre and velocity at the landing time (zero velocity for a
        fixed target).
    relative_point : ndarray, shape (3,)
        Landing point minus the surface centre at the landing time, m.
    relative_velocity : ndarray, shape (3,)
        Payload velocity minus surface velocity at touchdown, m/s.
    miss_distance : float
        Horizontal distance from the target centre, m.
    hit : bool
    """

    target: str
    release_time: float
    release_position: np.ndarray
    release_velocity: np.ndarray
    landing: Landing
    surface_center: np.ndarray
    surface_velocity: np.ndarray
    relative_point: np.ndarray
    relative_velocity: np.ndarray
    miss_distance: float
    hit: bool


def payload_release_state(x, payload_com) -> tuple[np.ndarray, np.ndarray]:
    """COM position and velocity of a payload rigidly attached to the vehicle in state ``x``.

    Parameters
    ----------
    x : array_like, shape (17,)
        Quadrotor state (layout :mod:`blfquad.layout`).
    payload_com : array_like, shape (3,)
        Payload COM from O in body axes, m.

    Returns
    -------
    (ndarray, ndarray)
        ``p_O + R c_p`` (m) and ``v_O + R (ω × c_p)`` (m/s), world frame, each shape (3,).
    """
    x = _vec(x, L.QX_N, "x")
    c = _vec(payload_com, 3, "payload_com")
    R = quat_to_rot_np(x[L.QX_QUAT])
    return x[L.QX_POS] + R @ c, x[L.QX_VEL] + R @ np.cross(x[L.QX_OMEGA], c)


def _event_index(res, event) -> int:
    events = list(res.events)
    labels = [label for _, label in events]
    if event is None:
        if len(events) != 1:
            raise ValueError(f"the run has {len(events)} events {labels}: say which one "
                             f"releases the payload (event=label or index)")
        return 0
    if isinstance(event, str):
        hits = [i for i, lab in enumerate(labels) if lab == event]
        if len(hits) != 1:
            raise ValueError(f"event {event!r} must name exactly one event of the run, "
                             f"found {len(hits)} among {labels}")
        return hits[0]
    i = int(event)
    if not -len(events) <= i < len(events):
        raise ValueError(f"event index {event} out of range for the run's {len(events)} events")
    return i % len(events)


def drop_outcome(res, payload, target: DropTarget | MovingDropTarget, *, event=None,
                 gravity: float = GRAVITY, com_above_base: float = 0.0,
                 horizon: float = 10.0) -> DropOutcome:
    """Where the payload released at a run's event lands, and how far from the target.

    Parameters
    ----------
    res : SimResult
        A run whose ``events`` include the release and whose ``event_states`` hold the vehicle
        state at that instant (the payload is still attached at that state).
    payload : Payload or array_like, shape (3,)
        The released payload (its ``com`` is used) or its COM from O in body axes, m.
    target : DropTarget or MovingDropTarget
    event : str or int, optional
        Label or index of the release event in ``res.events``; optional when there is one.
    gravity : float
        m/s².
    com_above_base : float
        Height of the payload COM above its bottom, m (the COM lands that far above the surface).
    horizon : float
        For a moving target: longest fall searched, s.

    Returns
    -------
    DropOutcome
    """
    i = _event_index(res, event)
    t_rel = float(res.events[i][0])
    x = np.asarray(res.event_states[i], float)
    if not np.all(np.isfinite(x)):
        raise ValueError(f"the run has no state at event {res.events[i][1]!r} "
                         f"(t = {t_rel:g} s): it ended before the release")
    com = getattr(payload, "com", payload)
    p0, v0 = payload_release_state(x, com)
    if isinstance(target, MovingDropTarget):
        landing, center, cvel = landing_on_moving_surface(
            p0, v0, target.surface, t0=t_rel, gravity=gravity, com_above_base=com_above_base,
            horizon=horizon)
        frozen = target.at(landing.time)
    elif isinstance(target, DropTarget):
        center = np.asarray(target.center, float)
        cvel = np.zeros(3)
        landing = ballistic_landing(p0, v0, center[2] + com_above_base, gravity=gravity,
                                    t0=t_rel)
        frozen = target
    else:
        raise TypeError(f"target must be a DropTarget or MovingDropTarget, got "
                        f"{type(target).__name__}")
    return DropOutcome(
        target=target.name, release_time=t_rel, release_position=p0, release_velocity=v0,
        landing=landing, surface_center=center, surface_velocity=cvel,
        relative_point=landing.point - center, relative_velocity=landing.velocity - cvel,
        miss_distance=frozen.miss_distance(landing.point, center),
        hit=frozen.hit(landing.point, center),
    )
