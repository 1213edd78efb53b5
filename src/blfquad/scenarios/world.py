"""World geometry of the scenarios (pipes, rings, boxes, ground) and the compiled clearance check.

Obstacles are frozen dataclasses; a :class:`World` packs them into one float vector and exposes
the compiled function the engine calls after every physics step (``world_fn`` signature of
:mod:`blfquad.sim.engine`).  World frame ENU (z up), SI units throughout.

Obstacles
---------
:class:`Pipe`
    A finite thick-walled cylinder: the solid between the bore radius ``inner_diameter / 2`` and
    ``inner_diameter / 2 + wall_thickness`` over ``0 <= a <= length`` along the axis from
    ``start``, including the two annular end rims.  ``inner_diameter`` is the *free bore*: the
    thesis's "pipes of 1.5 m diameter" are ``inner_diameter=1.5``.
:class:`Ring`
    A torus.  ``diameter`` is the *inner free diameter of the opening* (tube surface to tube
    surface across the hole), so the thesis's rings of 1.2 m and 1.5 m are ``diameter=1.2`` and
    ``1.5``; the tube's centre line has radius ``diameter / 2 + tube_radius``.
:class:`Box`
    A solid axis-aligned box (tables, tray walls).
:class:`Ground`
    The half-space below ``z``.  Sinking into it ends a flight as *crashed*
    (``Ground.ends_flight``, default True); a contact with any other obstacle is recorded and the
    flight goes on (the plant models no contact forces).

A world may also have ``bounds``, an axis-aligned box: a flight whose body origin leaves it ends
as crashed.  The compiled check returns the engine's ``WORLD_*`` flags (contact, crash into
obstacle j, outside the box).

The vehicle footprint
---------------------
A solid flat cylinder fixed to the body (:class:`Footprint`): axis body z through O, radius
``R_f = arm_length + rotor_radius`` (rotor tips), from ``-height / 2`` to
``max(height / 2, rotor_offset_top)`` along body z (the rotor discs are inside it; for the
Pelican ``R_f = 0.338`` m, z in [-0.1, 0.1] m).  It turns with the body, so tilt matters.

Clearance and its approximation
-------------------------------
The clearance of obstacle j is the distance (m) between the footprint and the obstacle's
solid; when they overlap it is negative: minus the depth of the deepest sampled point of one
body inside the other (an estimate of overlap, not the translational penetration depth).  It is
the smallest of two sets of exact point distances:

1. *footprint points against the obstacle's exact signed distance function (SDF)* — pipes and
   boxes: the bottom and top rim circles of the cylinder (:data:`N_RIM` = 16 points each, at
   body angles ``2πk/16`` from body x); for pipes also the middle circle and the two end-face
   centres (the extreme points against a pipe's convex outside), refined as below.  Pipe wall:
   the 2-D SDF of the annular meridian rectangle ``[r_i, r_o] × [0, L]`` (exact for a solid of
   revolution, end rims included); box: the standard box SDF; ground: the exact lowest point of
   the tilted cylinder, no sampling;
2. *obstacle features against the footprint cylinder's exact SDF*, so that an edge or a thin
   tube cannot slip between rim points — the four end-rim edge circles of a pipe, the twelve
   edges of a box (corners are their ends) and the ring's tube centre line: a torus is exactly
   the set of points within ``tube_radius`` of that circle, so ``min_q SDF_cyl(q) − r`` over
   its points is the ring's clearance and rings need nothing else.  Only the part of a feature
   within reach of the footprint is sampled (:data:`M_CIRCLE` = 16 / :data:`M_SEGMENT` = 8
   points).

The best samples are refined by bisecting the sample spacing (three times on the rims, five
times on features).

Each sampled value is the distance of a true point, so the estimate is one-sided: it never
reports less clearance than the truth, only up to the following excess (Pelican numbers):

* guaranteed, rim against a face flat or concave toward the vehicle (pipe bore, box face): the
  chord sagitta of the rim sampling, ``s = R_f (1 − cos(π / N_RIM))`` = 6.5 mm, whatever the
  refinement finds; against a convex face of radius ``ρ`` (a pipe's outside) about
  ``s (1 + R_f / ρ) + (h / 4)² / (2ρ)`` (h the footprint height), 11 mm for ``ρ`` = 0.8 m;
* the refinement searches every basin that could hold the minimum: the best sample of each
  rim circle within twice the sagitta of the best, and, since an SDF is 1-Lipschitz, every
  local minimum of a feature's samples less than half a sample spacing above the estimate.
  The excess left is then ``s / 64`` for smooth contacts and, for an obstacle edge crossing a
  footprint rim (the one non-smooth, first-order case), at most half the final feature spacing
  times the sine of the crossing angle, at most about 2 mm;
* measured against a dense brute-force reference (4·10⁵ footprint surface points, 2·10⁴
  points per feature) on 300 random near-contact poses per obstacle, tilted up to 0.5 rad
  (the check of ``tests/test_world.py`` with more poses): at most 1.0 mm for pipes (median
  0.003 mm), 0.5 mm for boxes, 0.01 mm for rings, 0 for the ground.

A single check can miss a thin wall that cuts through the footprint between rim points without
touching a rim (the vehicle straddling a 5 cm pipe wall).  A flight only gets there by first
touching the wall's face or edge, which the bounds above cover, so the engine records the
contact at its first step.

Cost.  Each obstacle is first tested with a bounding sphere: the footprint lies within
``R_s = √(R_f² + (h/2)²)`` of its centre ``c`` and every SDF here is exact, so
``SDF(c) − R_s`` bounds the clearance from below.  An obstacle is skipped when that bound is
positive (no contact possible) and at least ``best − RECORD_RTOL · bound`` with ``best`` its
recorded minimum (:data:`RECORD_RTOL` = 2 %); features are culled likewise.  A run's
``clearance`` record is therefore within 2 % (plus the bounds above) of the minimum over its
steps, a tolerance that vanishes at contact; :meth:`World.clearances` is never culled.
Measured on one core of the development machine (a shared 2.6 GHz Xeon VM, so ±20 %): 0.25 µs
per check on average over a 19 s mission path through a six-obstacle world (two pipes, a ring,
two boxes, ground) with the running record, 0.07 µs while hovering in a pipe, 0.4–0.9 µs for a
step at which one pipe, ring or box is evaluated in full (approaching it head-on), 4 µs if all
six are (a run's first step, or :meth:`World.clearances`).  The engine's own physics step costs
about 0.7 µs there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit, types

from .. import layout as L
from ..rotations import quat_to_rot_scalars
from ..sim import engine as E
from ..sim.engine import WORLD_CONTACT, WORLD_CRASH, WORLD_CRASH_SHIFT, WORLD_FREE, WORLD_OUTSIDE

# ---------------------------------------------------------------------------------------------
# sampling constants (compile-time)
# ---------------------------------------------------------------------------------------------
#: points on each rim circle of the footprint (bottom, top and, for pipes, middle)
N_RIM = 16
#: points sampled on the part of a circle feature (pipe rim edge, ring centre line) in reach
M_CIRCLE = 16
#: points sampled on the part of an edge feature (box edge) in reach
M_SEGMENT = 8
_RIM_COS = np.cos(2.0 * np.pi * np.arange(N_RIM) / N_RIM)
_RIM_SIN = np.sin(2.0 * np.pi * np.arange(N_RIM) / N_RIM)
#: relative tolerance of a run's recorded minimum clearance: a part whose clearance is at least
#: ``lb > 0`` is skipped when ``lb >= record − RECORD_RTOL · lb`` (so never near contact)
RECORD_RTOL = 0.02
#: bisection steps refining a rim circle's best point (±1/2, ±1/4, ±1/8 of the spacing)
_RIM_REFINE = 3
_REFINE_COS = np.cos(np.pi / N_RIM / 2.0 ** np.arange(_RIM_REFINE))
_REFINE_SIN = np.sin(np.pi / N_RIM / 2.0 ** np.arange(_RIM_REFINE))
#: bisection steps refining a local minimum of a feature's samples
_FEATURE_REFINE = 5

# ---------------------------------------------------------------------------------------------
# packed world vector ``wp`` (private layout, written by World.params, read by world_clearance)
# ---------------------------------------------------------------------------------------------
WORLD_HEADER = L.Layout("world.header", "head of the packed world wp (obstacle records follow)", [
    L.Field("n_obstacles", (), "", "number of obstacles"),
    L.Field("radius", (), "m", "footprint radius R_f"),
    L.Field("z_lo", (), "m", "footprint bottom along body z"),
    L.Field("z_hi", (), "m", "footprint top along body z"),
    L.Field("sphere", (), "m", "radius of the footprint's bounding sphere about its mid-height"),
    L.Field("has_box", (), "flag", "1 when the world has bounds"),
    L.Field("spare_a", 2, "", "unused (the offsets predate the declaration)"),
    L.Field("box", (2, 3), "m", "world bounds: x, y, z minimum then x, y, z maximum"),
    L.Field("spare_b", 2, "", "unused"),
])
_WP_N_OBS = WORLD_HEADER.offset("n_obstacles")
_WP_RADIUS = WORLD_HEADER.offset("radius")
_WP_Z_LO, _WP_Z_HI = WORLD_HEADER.offsets("z_lo", "z_hi")
_WP_SPHERE = WORLD_HEADER.offset("sphere")
_WP_HAS_BOX = WORLD_HEADER.offset("has_box")
_WP_BOX = WORLD_HEADER.offset("box")
_WP_BOX_HI = _WP_BOX + 3  # the maximum corner
_WP_HEAD = WORLD_HEADER.n
#: obstacle record, one per obstacle after the header
WORLD_OBSTACLE = L.Layout("world.obstacle", "one obstacle record of the packed world", [
    L.Field("type", (), "code", "_GROUND, _BOX, _PIPE or _RING"),
    L.Field("first_feature", (), "", "first feature record (absolute index into wp)"),
    L.Field("n_features", (), "", "feature count"),
    L.Field("geometry", 9, "m", "the obstacle's own geometry (its pack)"),
    L.Field("ends_flight", (), "flag", "1: a contact ends the flight, 0: recorded, flown through"),
    L.Field("spare", 3, "", "unused"),
])
_OB_TYPE, _OB_FEAT = WORLD_OBSTACLE.offsets("type", "first_feature")
_OB_NFEAT, _OB_G = WORLD_OBSTACLE.offsets("n_features", "geometry")
_OB_ENDS = WORLD_OBSTACLE.offset("ends_flight")
_OB_N = WORLD_OBSTACLE.n
#: feature record (the features of all obstacles follow the obstacle records)
WORLD_FEATURE = L.Layout("world.feature", "one feature record of the packed world", [
    L.Field("kind", (), "code", "_CIRCLE or _SEGMENT"),
    L.Field("inflation", (), "m", "inflation radius"),
    L.Field("geometry", 10, "m", "the feature's geometry"),
])
_FT_KIND, _FT_INFL, _FT_G = WORLD_FEATURE.offsets("kind", "inflation", "geometry")
_FT_N = WORLD_FEATURE.n

_GROUND, _BOX, _PIPE, _RING = 0, 1, 2, 3
_CIRCLE, _SEGMENT = 0, 1


# ---------------------------------------------------------------------------------------------
# validation helpers
# ---------------------------------------------------------------------------------------------
def _vec3(owner: str, name: str, value) -> tuple[float, float, float]:
    a = np.asarray(value, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{owner}.{name} must be 3 finite numbers, got {value!r}")
    return (float(a[0]), float(a[1]), float(a[2]))


def _unit3(owner: str, name: str, value) -> tuple[float, float, float]:
    v = np.array(_vec3(owner, name, value))
    n = float(np.linalg.norm(v))
    if n < 1e-12:
        raise ValueError(f"{owner}.{name} must be a non-zero direction, got {value!r}")
    v = v / n
    return (float(v[0]), float(v[1]), float(v[2]))


def _positive(owner: str, name: str, value, unit: str = "m") -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{owner}.{name} must be a number > 0 {unit}, got {value!r}") from None
    if not math.isfinite(v) or v <= 0.0:
        raise ValueError(f"{owner}.{name} must be a finite number > 0 {unit}, got {value!r}")
    return v


def _name(owner: str, value) -> str:
    if not isinstance(value, str) or not value:
        raise ValueError(f"{owner}.name must be a non-empty string, got {value!r}")
    return value


def _set(obj, **values) -> None:
    for k, v in values.items():
        object.__setattr__(obj, k, v)


def plane_basis(n) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors spanning the plane normal to ``n`` (normalised first), shape (3,) each;
    with ``n`` they form a right-handed frame."""
    n = np.asarray(n, float) / np.linalg.norm(n)
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(n, helper)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(n, e1)


# ---------------------------------------------------------------------------------------------
# passages (free-flight regions of pipes and rings)
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Passage:
    """The free-flight corridor of a pipe or ring, for designing trajectories through it.

    Attributes
    ----------
    name : str
        The obstacle's name.
    entry, exit : ndarray, shape (3,)
        Points on the axis where the obstacle's solid begins and ends along the direction of
        travel (moved ``margin`` m outward when asked for), world frame, m.
    direction : ndarray, shape (3,)
        Unit vector from ``entry`` to ``exit``.
    radius : float
        Free radius about the axis inside the passage (bore or opening radius), m.
    """

    name: str
    entry: np.ndarray
    exit: np.ndarray
    direction: np.ndarray
    radius: float

    @property
    def length(self) -> float:
        """Distance from ``entry`` to ``exit``, m."""
        return float(np.linalg.norm(self.exit - self.entry))

    def reversed(self) -> Passage:
        """The same corridor flown the other way."""
        return Passage(self.name, self.exit.copy(), self.entry.copy(), -self.direction,
                       self.radius)

    def radial_margin(self, footprint: Footprint) -> float:
        """Free radius left around a footprint whose disc is perpendicular to the axis, m.

        ``radius − R_f``: how far O may stray from the axis when the vehicle flies along the
        axis with its rotor plane across it (e.g. up a vertical pipe).  Other attitudes leave
        less (use :meth:`World.clearances` for those).
        """
        return self.radius - footprint.radius


# ---------------------------------------------------------------------------------------------
# obstacles
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Pipe:
    """A straight thick-walled pipe of finite length.

    Parameters
    ----------
    name : str
        Unique within a world (the clearance is reported under it).
    start : array_like, shape (3,)
        Centre of the end face at axial coordinate 0, world frame, m.
    axis_direction : array_like, shape (3,)
        Direction from ``start`` to the other end (normalised on construction).
    length : float
        Along the axis, m, > 0.
    inner_diameter : float
        Free bore (wall inner surface to inner surface), m, > 0.
    wall_thickness : float, default 0.05
        m, > 0; the outer diameter is ``inner_diameter + 2 wall_thickness``.
    """

    name: str
    start: tuple[float, float, float]
    axis_direction: tuple[float, float, float]
    length: float
    inner_diameter: float
    wall_thickness: float = 0.05

    def __post_init__(self):
        _set(self, name=_name("Pipe", self.name), start=_vec3("Pipe", "start", self.start),
             axis_direction=_unit3("Pipe", "axis_direction", self.axis_direction),
             length=_positive("Pipe", "length", self.length),
             inner_diameter=_positive("Pipe", "inner_diameter", self.inner_diameter),
             wall_thickness=_positive("Pipe", "wall_thickness", self.wall_thickness))

    @property
    def inner_radius(self) -> float:
        """Bore radius, m."""
        return 0.5 * self.inner_diameter

    @property
    def outer_radius(self) -> float:
        """Outer wall radius, m."""
        return 0.5 * self.inner_diameter + self.wall_thickness

    @property
    def end(self) -> np.ndarray:
        """Centre of the far end face, shape (3,), m."""
        return np.asarray(self.start) + self.length * np.asarray(self.axis_direction)

    def passage(self, margin: float = 0.0) -> Passage:
        """Entry and exit on the axis, each moved ``margin`` m outward (m, >= 0).

        With ``margin >= R_f`` a level vehicle at the entry point is wholly outside the pipe.
        """
        if not math.isfinite(margin) or margin < 0:
            raise ValueError(f"margin must be >= 0 m, got {margin!r}")
        u = np.asarray(self.axis_direction)
        s = np.asarray(self.start)
        return Passage(self.name, s - margin * u, s + (self.length + margin) * u, u.copy(),
                       self.inner_radius)

    def _record(self):
        rec = [_PIPE, *self.start, *self.axis_direction, 0.5 * self.length,
               0.5 * (self.inner_radius + self.outer_radius), 0.5 * self.wall_thickness]
        u = np.asarray(self.axis_direction)
        e1, e2 = plane_basis(u)
        feats = []
        for a in (0.0, self.length):  # the four rim edges of the two end faces
            c = np.asarray(self.start) + a * u
            for rad in (self.inner_radius, self.outer_radius):
                feats.append([_CIRCLE, 0.0, *c, *e1, *e2, rad])
        return rec, feats


@dataclass(frozen=True)
class Ring:
    """A ring (torus) to fly through.

    Parameters
    ----------
    name : str
        Unique within a world.
    center : array_like, shape (3,)
        Centre of the opening, world frame, m.
    normal : array_like, shape (3,)
        Axis of the opening (normalised); the direction of travel through it.
    diameter : float
        Inner free diameter of the opening (tube surface to tube surface), m, > 0.
    tube_radius : float
        Radius of the tube's cross-section, m, > 0.
    """

    name: str
    center: tuple[float, float, float]
    normal: tuple[float, float, float]
    diameter: float
    tube_radius: float

    def __post_init__(self):
        _set(self, name=_name("Ring", self.name), center=_vec3("Ring", "center", self.center),
             normal=_unit3("Ring", "normal", self.normal),
             diameter=_positive("Ring", "diameter", self.diameter),
             tube_radius=_positive("Ring", "tube_radius", self.tube_radius))

    @property
    def centerline_radius(self) -> float:
        """Radius of the tube's centre line, ``diameter / 2 + tube_radius``, m."""
        return 0.5 * self.diameter + self.tube_radius

    def passage(self, margin: float = 0.0) -> Passage:
        """Entry and exit on the axis at the tube's faces (``± tube_radius``), moved ``margin``."""
        if not math.isfinite(margin) or margin < 0:
            raise ValueError(f"margin must be >= 0 m, got {margin!r}")
        n = np.asarray(self.normal)
        c = np.asarray(self.center)
        d = self.tube_radius + margin
        return Passage(self.name, c - d * n, c + d * n, n.copy(), 0.5 * self.diameter)

    def _record(self):
        rec = [_RING, *self.center, *self.normal, self.centerline_radius, self.tube_radius]
        e1, e2 = plane_basis(np.asarray(self.normal))
        return rec, [[_CIRCLE, self.tube_radius, *self.center, *e1, *e2,
                      self.centerline_radius]]


@dataclass(frozen=True)
class Box:
    """A solid axis-aligned box (a table, a tray wall).

    Parameters
    ----------
    name : str
        Unique within a world.
    center : array_like, shape (3,)
        World frame, m.
    size : array_like, shape (3,)
        Full edge lengths along world x, y, z, m, each > 0.
    """

    name: str
    center: tuple[float, float, float]
    size: tuple[float, float, float]

    def __post_init__(self):
        size = _vec3("Box", "size", self.size)
        if min(size) <= 0:
            raise ValueError(f"Box.size must be 3 numbers > 0 m, got {self.size!r}")
        _set(self, name=_name("Box", self.name), center=_vec3("Box", "center", self.center),
             size=size)

    def _record(self):
        h = 0.5 * np.asarray(self.size)
        c = np.asarray(self.center)
        rec = [_BOX, *c, *h]
        corners = [c + h * np.array(s) for s in
                   [(-1, -1, -1), (1, -1, -1), (-1, 1, -1), (1, 1, -1),
                    (-1, -1, 1), (1, -1, 1), (-1, 1, 1), (1, 1, 1)]]
        # the 12 edges join corners whose index differs in one bit
        feats = [[_SEGMENT, 0.0, *corners[i], *corners[i | bit]]
                 for bit in (1, 2, 4) for i in range(8) if not i & bit]
        return rec, feats


@dataclass(frozen=True)
class Ground:
    """The ground: solid below height ``z`` (m).

    ``ends_flight`` (default True): sinking into the ground (clearance < 0) ends the flight as
    *crashed* — the plant models no contact forces, so what it computes beyond is not a flight.
    A contact with clearance exactly 0 (a vehicle resting on the ground, e.g. before take-off)
    is a contact only.  With ``ends_flight=False`` the ground is like every other obstacle: the
    contact is recorded and the flight goes on.
    """

    z: float = 0.0
    name: str = "ground"
    ends_flight: bool = True

    def __post_init__(self):
        z = float(self.z)
        if not math.isfinite(z):
            raise ValueError(f"Ground.z must be a finite height in m, got {self.z!r}")
        if not isinstance(self.ends_flight, (bool, np.bool_)):
            raise ValueError(f"Ground.ends_flight must be True or False, got {self.ends_flight!r}")
        _set(self, z=z, name=_name("Ground", self.name), ends_flight=bool(self.ends_flight))

    def _record(self):
        return [_GROUND, self.z], []


# ---------------------------------------------------------------------------------------------
# the footprint
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Footprint:
    """The vehicle's collision volume: a solid cylinder about body z through O.

    Parameters
    ----------
    radius : float
        m, > 0 (``arm_length + rotor_radius``).
    bottom, top : float
        Extent along body z from O, m, ``bottom < top``.
    """

    radius: float
    bottom: float
    top: float

    def __post_init__(self):
        _set(self, radius=_positive("Footprint", "radius", self.radius))
        if not (math.isfinite(self.bottom) and math.isfinite(self.top)) or self.bottom >= self.top:
            raise ValueError(f"Footprint.bottom must be below Footprint.top, got bottom="
                             f"{self.bottom!r}, top={self.top!r}")

    @classmethod
    def of(cls, vehicle) -> Footprint:
        """The footprint of a ``QuadrotorPlant``, ``QuadrotorConfig`` or a Footprint itself."""
        if isinstance(vehicle, Footprint):
            return vehicle
        cfg = getattr(vehicle, "config", vehicle)
        try:
            radius = cfg.arm_length + cfg.rotor_radius
            half = 0.5 * cfg.height
            top = max(half, cfg.rotor_offset_top)
        except AttributeError:
            raise TypeError(f"cannot derive a footprint from {type(vehicle).__name__}: pass a "
                            "QuadrotorPlant, QuadrotorConfig or Footprint") from None
        return cls(radius, -half, top)

    @property
    def half_height(self) -> float:
        """Half the cylinder's height, m."""
        return 0.5 * (self.top - self.bottom)

    @property
    def bounding_radius(self) -> float:
        """Radius of the smallest sphere about the mid-height centre holding the cylinder, m."""
        return math.hypot(self.radius, self.half_height)

    @property
    def rim_sagitta(self) -> float:
        """Chord sagitta of the rim sampling, ``R_f (1 − cos(π / N_RIM))``, m."""
        return self.radius * (1.0 - math.cos(math.pi / N_RIM))


# ---------------------------------------------------------------------------------------------
# compiled geometry
# ---------------------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _box2(qx, qy):
    """Signed distance to a 2-D box from the components ``|p − centre| − half_size``."""
    if qx > 0.0 and qy > 0.0:
        return np.sqrt(qx * qx + qy * qy)
    return max(qx, qy)  # one side out (its distance) or inside (minus the depth)


@njit(cache=True, inline="always")
def _sdf(typ, g, px, py, pz):
    """Exact signed distance (m) from world point p to an obstacle's solid.

    ``g`` is the obstacle's packed geometry (9 floats, see the ``_record`` methods).
    """
    if typ == _PIPE:  # start, unit axis, half length, mid-wall radius, half wall thickness
        dx, dy, dz = px - g[0], py - g[1], pz - g[2]
        a = dx * g[3] + dy * g[4] + dz * g[5]
        rho = np.sqrt(max(dx * dx + dy * dy + dz * dz - a * a, 0.0))
        # a solid of revolution: the 2-D SDF of its meridian rectangle is exact
        return _box2(abs(rho - g[7]) - g[8], abs(a - g[6]) - g[6])
    if typ == _RING:  # centre, unit normal, centre-line radius R, tube radius r
        dx, dy, dz = px - g[0], py - g[1], pz - g[2]
        h = dx * g[3] + dy * g[4] + dz * g[5]
        e = np.sqrt(max(dx * dx + dy * dy + dz * dz - h * h, 0.0)) - g[6]
        return np.sqrt(e * e + h * h) - g[7]
    if typ == _BOX:  # centre, half size
        qx = abs(px - g[0]) - g[3]
        qy = abs(py - g[1]) - g[4]
        qz = abs(pz - g[2]) - g[5]
        m = max(qx, max(qy, qz))
        if m <= 0.0:
            return m
        ox, oy, oz = max(qx, 0.0), max(qy, 0.0), max(qz, 0.0)
        return np.sqrt(ox * ox + oy * oy + oz * oz)
    return pz - g[0]  # ground at height g[0]


@njit(cache=True, inline="always")
def _may_matter(lb, v, best):
    """Whether a part whose clearance is at least ``lb`` (m) needs evaluating.

    Not when it can neither touch (``lb > 0``), nor lower the current estimate ``v``, nor lower
    the run's record ``best`` by more than the fraction ``RECORD_RTOL``.
    """
    return lb <= 0.0 or (lb < v and lb < best - RECORD_RTOL * lb)


@njit(cache=True, inline="always")
def _cyl_sdf(qx, qy, qz, fr):
    """Exact signed distance (m) from world point q to the footprint cylinder.

    ``fr`` = (mid-height centre (3), R row-major (9), R_f, half height).
    """
    dx, dy, dz = qx - fr[0], qy - fr[1], qz - fr[2]
    bx = fr[3] * dx + fr[6] * dy + fr[9] * dz  # body coordinates Rᵀ (q − c)
    by = fr[4] * dx + fr[7] * dy + fr[10] * dz
    bz = fr[5] * dx + fr[8] * dy + fr[11] * dz
    return _box2(np.sqrt(bx * bx + by * by) - fr[12], abs(bz) - fr[13])


@njit(cache=True)
def _rim_points(typ, g, px, py, pz, ez, ax, ay, az, bx, by, bz, rf, zlo, zhi, n_lev, v):
    """Lower ``v`` with the obstacle's SDF at the footprint's rim circles.

    ``n_lev`` circles evenly from body z ``zlo`` to ``zhi`` (2: bottom and top rims; 3: also
    the middle, and then the two end-face centres too).  On each circle whose best sample could
    still be the minimum after refinement (within twice the sagitta of the best so far), that
    sample is refined by bisection of the angular spacing.
    """
    ezx, ezy, ezz = ez
    if n_lev == 3:
        v = min(v, _sdf(typ, g, px + ezx * zlo, py + ezy * zlo, pz + ezz * zlo))
        v = min(v, _sdf(typ, g, px + ezx * zhi, py + ezy * zhi, pz + ezz * zhi))
    v_in = v
    margin = 2.0 * rf * (1.0 - _REFINE_COS[0])  # twice the sagitta: the most refining can gain
    dz = (zhi - zlo) / (n_lev - 1)
    ds = np.empty(N_RIM)
    for lev in range(n_lev):
        zl = zlo + lev * dz
        ox, oy, oz = px + ezx * zl, py + ezy * zl, pz + ezz * zl
        # the circle's samples first, then their minimum: a loop without a carried dependence
        # that the compiler vectorises (the same arithmetic point by point)
        if typ == _PIPE:
            for k in range(N_RIM):
                c, s = _RIM_COS[k], _RIM_SIN[k]
                ds[k] = _sdf(_PIPE, g, ox + c * ax + s * bx, oy + c * ay + s * by,
                            oz + c * az + s * bz)
        else:
            for k in range(N_RIM):
                c, s = _RIM_COS[k], _RIM_SIN[k]
                ds[k] = _sdf(typ, g, ox + c * ax + s * bx, oy + c * ay + s * by,
                            oz + c * az + s * bz)
        vl = np.inf
        kb = 0
        for k in range(N_RIM):
            if ds[k] < vl:
                vl, kb = ds[k], k
        if vl < v_in and vl <= v + margin:
            cb, sb = _RIM_COS[kb], _RIM_SIN[kb]
            for i in range(_RIM_REFINE):
                c0, s0 = cb, sb
                cst, sst = _REFINE_COS[i], _REFINE_SIN[i]
                for sgn in (-1.0, 1.0):
                    c, s = c0 * cst - sgn * s0 * sst, s0 * cst + sgn * c0 * sst
                    d = _sdf(typ, g, ox + c * ax + s * bx, oy + c * ay + s * by,
                             oz + c * az + s * bz)
                    if d < vl:
                        vl, cb, sb = d, c, s
        v = min(v, vl)
    return v


@njit(cache=True, inline="always")
def _circle_sdf(cs, sn, cg, fr):
    """Footprint SDF at the point at angle (cos, sin) of circle ``cg`` minus its inflation."""
    ox, oy, oz, e1x, e1y, e1z, e2x, e2y, e2z, rc, infl = cg
    return _cyl_sdf(ox + rc * (cs * e1x + sn * e2x), oy + rc * (cs * e1y + sn * e2y),
                    oz + rc * (cs * e1z + sn * e2z), fr) - infl


@njit(cache=True, inline="always")
def _cos_sin_small(x):
    """``(cos x, sin x)`` by Taylor series for ``|x| <= 0.42`` rad (2π/15); error < 1e-9."""
    x2 = x * x
    c = 1.0 - x2 / 2.0 * (1.0 - x2 / 12.0 * (1.0 - x2 / 30.0 * (1.0 - x2 / 56.0)))
    s = x * (1.0 - x2 / 6.0 * (1.0 - x2 / 20.0 * (1.0 - x2 / 42.0 * (1.0 - x2 / 72.0))))
    return c, s


@njit(cache=True)
def _refine_circle(v, cs, sn, step, cg, fr):
    """Bisect the angular ``step`` around the sample at ``(cos, sin)``; lower ``v``."""
    for i in range(_FEATURE_REFINE):
        cst, sst = _cos_sin_small(step * 0.5 ** (i + 1))
        c0, s0 = cs, sn
        for sgn in (-1.0, 1.0):
            c1, s1 = c0 * cst - sgn * s0 * sst, s0 * cst + sgn * c0 * sst
            d = _circle_sdf(c1, s1, cg, fr)
            if d < v:
                v, cs, sn = d, c1, s1
    return v


@njit(cache=True)
def _circle_feature(wp, f, v, best, fr, rs):
    """Lower ``v`` with samples of the circle feature ``wp[f:]`` against the footprint.

    Only the arc within ``reach = rs + inflation + max(min(v, best), 0)`` of the footprint
    centre can lower the estimate; it is sampled with ``M_CIRCLE`` points and the two lowest
    local minima of the samples (a tilted footprint near a tube has one per rim) are refined
    by ``_FEATURE_REFINE`` bisection steps.
    """
    g = f + _FT_G
    cg = (wp[g], wp[g + 1], wp[g + 2], wp[g + 3], wp[g + 4], wp[g + 5], wp[g + 6], wp[g + 7],
          wp[g + 8], wp[g + 9], wp[f + _FT_INFL])
    ox, oy, oz, e1x, e1y, e1z, e2x, e2y, e2z, rc, infl = cg
    lim = min(v, best)
    dx, dy, dz = fr[0] - ox, fr[1] - oy, fr[2] - oz
    u1 = dx * e1x + dy * e1y + dz * e1z
    u2 = dx * e2x + dy * e2y + dz * e2z
    d2 = dx * dx + dy * dy + dz * dz
    rho = np.sqrt(u1 * u1 + u2 * u2)
    er = rho - rc
    lb = np.sqrt(er * er + max(d2 - rho * rho, 0.0)) - infl - rs
    # the footprint lies within hh of its mid plane: bound by the circle's span along body z
    a1 = e1x * fr[5] + e1y * fr[8] + e1z * fr[11]
    a2 = e2x * fr[5] + e2y * fr[8] + e2z * fr[11]
    mid = -(dx * fr[5] + dy * fr[8] + dz * fr[11])
    lb = max(lb, abs(mid) - rc * np.sqrt(a1 * a1 + a2 * a2) - fr[13] - infl)
    if not _may_matter(lb, v, best):
        return v
    cphi, sphi = 1.0, 0.0
    if rho > 1e-9 * rc:
        cphi, sphi = u1 / rho, u2 / rho
    # the circle point nearest the centre is a sample whose value narrows the reach
    v = min(v, _circle_sdf(cphi, sphi, cg, fr))
    lim = min(lim, v)
    reach = rs + infl + max(lim, 0.0)
    # circle points q(φ) have |q − c|² = d2 + rc² − 2 ρ rc cos(φ − φ_c) <= reach² on an arc
    kap = -2.0
    if rho > 1e-9 * rc:
        kap = (d2 + rc * rc - reach * reach) / (2.0 * rho * rc)
    full = kap <= -1.0
    if full:
        cs, sn = cphi, sphi
        step = 2.0 * np.pi / M_CIRCLE
    else:
        kap = min(kap, 1.0)
        sk = np.sqrt(1.0 - kap * kap)
        cs, sn = cphi * kap + sphi * sk, sphi * kap - cphi * sk  # at angle φ_c − arccos κ
        step = 2.0 * np.arccos(kap) / (M_CIRCLE - 1)
    cst, sst = _cos_sin_small(step)
    # the sample angles (a rotation recurrence), then the samples (independent of each other,
    # so evaluated without a carried dependence), then the minima
    cs_k = np.empty((3, M_CIRCLE))
    for k in range(M_CIRCLE):
        cs_k[0, k], cs_k[1, k] = cs, sn
        if k < M_CIRCLE - 1:
            cs, sn = cs * cst - sn * sst, sn * cst + cs * sst
    for k in range(M_CIRCLE):
        cs_k[2, k] = _circle_sdf(cs_k[0, k], cs_k[1, k], cg, fr)
    # coarse pass keeping the two lowest local minima (value, cos, sin) of the samples; a full
    # circle wraps around (samples 0 and 1 are revisited), an arc's ends have +inf outside
    m1, m1c, m1s = np.inf, 1.0, 0.0
    m2, m2c, m2s = np.inf, 1.0, 0.0
    pv = ppv = np.inf
    pc, ps = 1.0, 0.0
    first_check = 2 if full else 1
    for k in range(M_CIRCLE + first_check):
        if k < M_CIRCLE or full:
            i = k if k < M_CIRCLE else k - M_CIRCLE
            d, cs, sn = cs_k[2, i], cs_k[0, i], cs_k[1, i]
        else:
            d = np.inf
        if k >= first_check and pv <= ppv and pv <= d:  # sample k - 1 is a local minimum
            if pv < m1:
                m2, m2c, m2s = m1, m1c, m1s
                m1, m1c, m1s = pv, pc, ps
            elif pv < m2:
                m2, m2c, m2s = pv, pc, ps
        ppv = pv
        pv, pc, ps = d, cs, sn
    # the SDF is 1-Lipschitz: between samples it can dip at most half a chord below them
    half_chord = rc * np.sin(0.5 * step)
    if _may_matter(m1 - half_chord, v, best):
        v = min(v, _refine_circle(m1, m1c, m1s, step, cg, fr))
    if _may_matter(m2 - half_chord, v, best):
        v = min(v, _refine_circle(m2, m2c, m2s, step, cg, fr))
    return v


@njit(cache=True)
def _segment_feature(wp, f, v, best, fr, rs):
    """Lower ``v`` with samples of the edge feature ``wp[f:]`` (segment A–B) vs the footprint.

    The footprint's SDF is convex along a straight edge, so sampling the part within reach
    with ``M_SEGMENT`` points and bisecting around the best one converges to the minimum.
    """
    infl = wp[f + _FT_INFL]
    g = f + _FT_G
    lim = min(v, best)
    ax, ay, az = wp[g], wp[g + 1], wp[g + 2]
    ex, ey, ez = wp[g + 3] - ax, wp[g + 4] - ay, wp[g + 5] - az
    wx, wy, wz = fr[0] - ax, fr[1] - ay, fr[2] - az
    l2 = ex * ex + ey * ey + ez * ez
    we = wx * ex + wy * ey + wz * ez
    sc = we / l2
    s = min(max(sc, 0.0), 1.0)
    px, py, pz = wx - s * ex, wy - s * ey, wz - s * ez
    lb = np.sqrt(px * px + py * py + pz * pz) - infl - rs
    # bound by the edge's span along body z (the footprint lies within hh of its mid plane)
    a0 = -(wx * fr[5] + wy * fr[8] + wz * fr[11])
    a1 = a0 + ex * fr[5] + ey * fr[8] + ez * fr[11]
    if a0 * a1 > 0.0:
        lb = max(lb, min(abs(a0), abs(a1)) - fr[13] - infl)
    if not _may_matter(lb, v, best):
        return v
    reach = rs + infl + max(lim, 0.0)
    perp2 = max(wx * wx + wy * wy + wz * wz - we * sc, 0.0)  # squared distance to the line
    hw = np.sqrt(max(reach * reach - perp2, 0.0) / l2)
    s0 = max(sc - hw, 0.0)
    s1 = min(sc + hw, 1.0)
    if s1 < s0:
        return v
    ds = (s1 - s0) / (M_SEGMENT - 1)
    mb = np.inf
    sb = s0
    for k in range(M_SEGMENT):
        sk = s0 + k * ds
        d = _cyl_sdf(ax + sk * ex, ay + sk * ey, az + sk * ez, fr) - infl
        if d < mb:
            mb, sb = d, sk
    v = min(v, mb)
    # the SDF is 1-Lipschitz: between samples it can dip at most half a spacing below them
    if not _may_matter(mb - 0.5 * ds * np.sqrt(l2), v, best):
        return v
    for _ in range(_FEATURE_REFINE):
        ds *= 0.5
        s_mid = sb
        for sgn in (-1.0, 1.0):
            sk = min(max(s_mid + sgn * ds, 0.0), 1.0)
            d = _cyl_sdf(ax + sk * ex, ay + sk * ey, az + sk * ez, fr) - infl
            if d < mb:
                mb, sb = d, sk
    return min(v, mb)


@njit(cache=True)
def world_clearance(t, x, wp, clearance):
    """Engine ``world_fn``: lower ``clearance[j]`` to obstacle j's clearance now; True on contact.

    Parameters
    ----------
    t : float
        s (unused: the obstacles are static).
    x : ndarray, shape (17,)
        Quadrotor state (layout :mod:`blfquad.layout`).
    wp : ndarray
        Packed world (:meth:`World.params`).
    clearance : ndarray, shape (n_obstacles,)
        In/out: smallest clearance seen so far per obstacle, m.

    Returns
    -------
    int
        ``WORLD_*`` flags of :mod:`blfquad.sim.engine` (0 when free): ``WORLD_CONTACT`` when the
        footprint touches or overlaps any obstacle (clearance <= 0) now; ``WORLD_CRASH`` with
        the obstacle's index above ``WORLD_CRASH_SHIFT`` when it is inside (clearance < 0) the
        first obstacle whose contact ends a flight (the ground); ``WORLD_OUTSIDE`` when O has
        left the world's bounds.
    """
    q0 = L.QX_Q0
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = quat_to_rot_scalars(
        x[q0], x[q0 + 1], x[q0 + 2], x[q0 + 3])
    px, py, pz = x[L.QX_P0], x[L.QX_P0 + 1], x[L.QX_P0 + 2]
    rf = wp[_WP_RADIUS]
    zlo = wp[_WP_Z_LO]
    zhi = wp[_WP_Z_HI]
    rs = wp[_WP_SPHERE]
    hh = 0.5 * (zhi - zlo)
    zm = 0.5 * (zhi + zlo)
    cx, cy, cz = px + r02 * zm, py + r12 * zm, pz + r22 * zm  # mid-height centre
    fr = (cx, cy, cz, r00, r01, r02, r10, r11, r12, r20, r21, r22, rf, hh)
    ez = (r02, r12, r22)
    # R_f·(body x) and R_f·(body y) in world axes: rim point at angle θ is o + cos θ a + sin θ b
    ax, ay, az = rf * r00, rf * r10, rf * r20
    bx, by, bz = rf * r01, rf * r11, rf * r21
    code = WORLD_FREE
    if wp[_WP_HAS_BOX] != 0.0 and not (
            wp[_WP_BOX] <= px <= wp[_WP_BOX_HI] and wp[_WP_BOX + 1] <= py <= wp[_WP_BOX_HI + 1]
            and wp[_WP_BOX + 2] <= pz <= wp[_WP_BOX_HI + 2]):
        code |= WORLD_OUTSIDE
    for j in range(int(wp[_WP_N_OBS])):
        b = _WP_HEAD + j * _OB_N
        typ = int(wp[b + _OB_TYPE])
        o = b + _OB_G
        g = (wp[o], wp[o + 1], wp[o + 2], wp[o + 3], wp[o + 4], wp[o + 5], wp[o + 6],
             wp[o + 7], wp[o + 8])
        best = clearance[j]
        if typ == _GROUND:
            # exact: a disc's lowest point is its centre − R_f √(1 − n_z²) (n its unit normal)
            v = (min(pz + r22 * zlo, pz + r22 * zhi) - rf * np.sqrt(max(1.0 - r22 * r22, 0.0))
                 - g[0])
        else:
            if not _may_matter(_sdf(typ, g, cx, cy, cz) - rs, np.inf, best):
                continue
            v = np.inf
            if typ != _RING:  # pipes also need the middle circle and the face centres
                v = _rim_points(typ, g, px, py, pz, ez, ax, ay, az, bx, by, bz, rf, zlo, zhi,
                                3 if typ == _PIPE else 2, v)
            # a ring is its tube's centre line inflated by the tube radius: features only
            f0 = int(wp[b + _OB_FEAT])
            for i in range(int(wp[b + _OB_NFEAT])):
                f = f0 + i * _FT_N
                if int(wp[f + _FT_KIND]) == _CIRCLE:
                    v = _circle_feature(wp, f, v, best, fr, rs)
                else:
                    v = _segment_feature(wp, f, v, best, fr, rs)
        if v < best:
            clearance[j] = v
        if v <= 0.0:
            code |= WORLD_CONTACT
            if v < 0.0 and wp[b + _OB_ENDS] != 0.0 and not code & WORLD_CRASH:
                code |= WORLD_CRASH | (j << WORLD_CRASH_SHIFT)
    return code


_HF, _HI = types.float64, types.int64  # the helpers' argument types
_HFEAT = (types.float64[::1], _HI, _HF, _HF, types.UniTuple(_HF, 14), _HF)
#: The helpers :func:`world_clearance` calls (three quarters of its first compile, 3.3 s here),
#: with the types it calls them with: on a first run the engine's second process compiles them
#: from the end of this list while this one does from its start, before the check itself
#: (:meth:`World.compile_check`; ``tests/test_world.py`` checks the types).
CHECK_HELPERS = (
    (_rim_points, (_HI, types.UniTuple(_HF, 9), _HF, _HF, _HF, types.UniTuple(_HF, 3),
                   *(_HF,) * 9, _HI, _HF)),
    (_segment_feature, _HFEAT),
    (_refine_circle, (_HF, _HF, _HF, _HF, types.UniTuple(_HF, 11), types.UniTuple(_HF, 14))),
    (_circle_feature, _HFEAT),
)


# ---------------------------------------------------------------------------------------------
# the world
# ---------------------------------------------------------------------------------------------
_OBSTACLE_TYPES = (Pipe, Ring, Box, Ground)
#: packed worlds by (id of the World, Footprint) -> (the World, vector); see World.params
_PACKED: dict = {}
_PACKED_MAX = 64


@dataclass(frozen=True)
class World:
    """A set of static obstacles and the compiled clearance check the simulator runs.

    Parameters
    ----------
    obstacles : tuple of Pipe, Ring, Box or Ground
        Names must be unique (clearances are reported per name).
    bounds : ((xmin, ymin, zmin), (xmax, ymax, zmax)), optional
        An axis-aligned box of the world frame, m: a flight whose body origin O leaves it ends
        as *crashed* (the test volume, the flight arena).  Default: unbounded.

    Examples
    --------
    >>> from blfquad.models.quadrotor import QuadrotorPlant
    >>> plant = QuadrotorPlant("pelican")
    >>> world = World((Ground(), Pipe("pipe 1", (0, 0, 0.5), (0, 0, 1), 2.0, 1.5)))
    >>> c = world.clearances(plant.hover_state((0, 0, 1.5)), plant)
    >>> round(c["pipe 1"], 3)  # bore radius 0.75 minus footprint radius 0.338
    0.412
    """

    obstacles: tuple = field(default_factory=tuple)
    bounds: tuple | None = None

    def __post_init__(self):
        if self.bounds is not None:
            try:
                box = np.asarray(self.bounds, dtype=float)
            except (TypeError, ValueError):
                box = np.zeros(0)
            if box.shape != (2, 3) or not np.all(np.isfinite(box)) or np.any(box[0] >= box[1]):
                raise ValueError("World.bounds must be ((xmin, ymin, zmin), (xmax, ymax, zmax)), "
                                 f"finite, each minimum below its maximum, in m; got "
                                 f"{self.bounds!r}")
            _set(self, bounds=(tuple(map(float, box[0])), tuple(map(float, box[1]))))
        obs = tuple(self.obstacles)
        for i, o in enumerate(obs):
            if not isinstance(o, _OBSTACLE_TYPES):
                raise ValueError(f"World.obstacles[{i}] must be a Pipe, Ring, Box or Ground, "
                                 f"got {type(o).__name__}")
        names = [o.name for o in obs]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"World.obstacles names must be unique, repeated: {dup}")
        _set(self, obstacles=obs)

    @property
    def fn(self):
        """The compiled check (engine ``world_fn`` signature)."""
        return world_clearance

    @staticmethod
    def compile_check(shared=()) -> None:
        """Compile the check (:attr:`fn`) now, before its first use.  On a fresh installation
        with a core idle this starts the engine's compile in a second process
        (:func:`~blfquad.sim.engine.compile_in_background`; where the engine is compiled, one
        for the check's parts alone), which first shares the check's helpers
        (:data:`CHECK_HELPERS`) and ``shared``, and later the first flight's roles: a mission's
        checks before flight (:meth:`blfquad.scenarios.mission.WaypointMission.check`) come
        before its first flight, so the engine compiles beside them.  Otherwise the check
        compiles here.

        Parameters
        ----------
        shared : sequence of (function, role)
            Other roles the caller is about to use (the mission's reference), compiled in
            either process (:func:`~blfquad.sim.engine.compile_roles`).
        """
        E.compile_in_background(roles=shared, helpers=CHECK_HELPERS)
        E.compile_roles([(world_clearance, "world")], shared, CHECK_HELPERS)

    def obstacle_names(self) -> list[str]:
        """Names in clearance-slot order."""
        return [o.name for o in self.obstacles]

    def params(self, vehicle) -> np.ndarray:
        """Packed world for ``vehicle`` (``QuadrotorPlant``, ``QuadrotorConfig`` or Footprint).

        Packing costs about 0.1 ms, paid by every run; a campaign flies one world object with
        one footprint, so the vector is kept per (this very world object, footprint) and each
        call gets its own copy.
        """
        fp = Footprint.of(vehicle)
        key = (id(self), fp)
        hit = _PACKED.get(key)
        if hit is None or hit[0] is not self:  # (an id is reused only once its world is gone)
            if len(_PACKED) >= _PACKED_MAX:
                _PACKED.clear()
            hit = _PACKED[key] = (self, self._pack(fp))
        return hit[1].copy()

    def _pack(self, fp: Footprint) -> np.ndarray:
        n = len(self.obstacles)
        records = [o._record() for o in self.obstacles]
        n_feat = sum(len(f) for _, f in records)
        wp = np.zeros(_WP_HEAD + n * _OB_N + n_feat * _FT_N)
        wp[_WP_N_OBS] = n
        wp[_WP_RADIUS] = fp.radius
        wp[_WP_Z_LO] = fp.bottom
        wp[_WP_Z_HI] = fp.top
        wp[_WP_SPHERE] = fp.bounding_radius
        if self.bounds is not None:
            wp[_WP_HAS_BOX] = 1.0
            wp[WORLD_HEADER.slice("box")] = (*self.bounds[0], *self.bounds[1])
        f = _WP_HEAD + n * _OB_N
        for j, (rec, feats) in enumerate(records):
            b = _WP_HEAD + j * _OB_N
            kind, *geometry = rec  # (type, geometry...)
            wp[b + _OB_TYPE] = kind
            wp[b + _OB_FEAT] = f
            wp[b + _OB_NFEAT] = len(feats)
            wp[b + _OB_G:b + _OB_G + len(geometry)] = geometry
            wp[b + _OB_ENDS] = float(getattr(self.obstacles[j], "ends_flight", False))
            for feat in feats:
                wp[f:f + len(feat)] = feat
                f += _FT_N
        return wp

    def clearances(self, x, vehicle) -> dict[str, float]:
        """Clearance (m, negative = overlap) of each obstacle for one state ``x`` (17,)."""
        x = np.ascontiguousarray(x, dtype=float)
        if x.shape != (L.QX_N,):
            raise ValueError(f"x must be a quadrotor state of shape ({L.QX_N},), got {x.shape}")
        clr = np.full(len(self.obstacles), np.inf)
        world_clearance(0.0, x, self.params(vehicle), clr)
        return dict(zip(self.obstacle_names(), clr.tolist()))

    def passages(self, margin: float = 0.0) -> dict[str, Passage]:
        """The corridor of every pipe and ring, by name (see :meth:`Pipe.passage`)."""
        return {o.name: o.passage(margin) for o in self.obstacles if isinstance(o, (Pipe, Ring))}
