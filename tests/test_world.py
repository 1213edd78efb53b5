"""World geometry and the compiled clearance check, against hand-computed cases and a dense
brute-force reference; one run through the simulator that collides.

Pelican footprint: R_f = arm 0.21 + rotor 0.128 = 0.338 m, body z in [-0.1, 0.1] m (h/2 = 0.1).
Unless a test says otherwise the estimate must equal the hand value to 1e-9 m: the rim samples
sit at body angles 2πk/16 and the tests put the extreme point on one of them (or the feature
refinement converges onto it), so only rounding remains.
"""

import math

import numpy as np
import pytest

from blfquad.controllers.geometric import GeometricController
from blfquad.references.quadrotor import CircleReference, HoverReference
from blfquad.rotations import euler_to_quat_np, quat_to_rot_np
from blfquad.scenarios.world import (
    M_CIRCLE,
    N_RIM,
    RECORD_RTOL,
    Box,
    Footprint,
    Ground,
    Pipe,
    Ring,
    World,
    world_clearance,
)
from blfquad.sim.result import OutcomeKind
from blfquad.sim.simulate import simulate

EXACT = 1e-9  # m: rounding only


@pytest.fixture(scope="module")
def fp(pelican):
    return Footprint.of(pelican)


def state(plant, position, roll=0.0, pitch=0.0, yaw=0.0):
    x = plant.hover_state(position)
    x[6:10] = euler_to_quat_np(roll, pitch, yaw)
    return x


def clearance(obstacle, plant, x):
    return World((obstacle,)).clearances(x, plant)[obstacle.name]


# --- footprint and obstacle definitions -----------------------------------------------------
def test_footprint_of_the_pelican_is_rotor_tips_by_body_height(pelican, fp):
    assert fp.radius == pytest.approx(0.21 + 0.128, abs=1e-15)
    assert (fp.bottom, fp.top) == (-0.1, 0.1)  # rotor hubs at +0.05 are inside
    assert fp.rim_sagitta == pytest.approx(0.338 * (1 - math.cos(math.pi / N_RIM)))


@pytest.mark.parametrize("make, field, value", [
    (lambda v: Pipe("p", (0, 0, 0), (1, 0, 0), 1.0, v), "Pipe.inner_diameter", "-1.5"),
    (lambda v: Pipe("p", (0, 0, 0), (0, 0, 0), 1.0, 1.5), "Pipe.axis_direction", "(0, 0, 0)"),
    (lambda v: Pipe("p", (0, 0, 0), (1, 0, 0), 0.0, 1.5), "Pipe.length", "0.0"),
    (lambda v: Pipe("p", (0, 0, 0), (1, 0, 0), 1.0, 1.5, wall_thickness=-0.1),
     "Pipe.wall_thickness", "-0.1"),
    (lambda v: Ring("r", (0, 0, 1), (1, 0, 0), 1.2, 0.0), "Ring.tube_radius", "0.0"),
    (lambda v: Ring("r", (0, 0, np.nan), (1, 0, 0), 1.2, 0.05), "Ring.center", "nan"),
    (lambda v: Box("b", (0, 0, 0), (1, -1, 1)), "Box.size", "(1, -1, 1)"),
    (lambda v: Ground(z=np.inf), "Ground.z", "inf"),
])
def test_bad_obstacles_are_refused_naming_the_field_and_value(make, field, value):
    with pytest.raises(ValueError) as err:
        make(-1.5)
    assert field in str(err.value) and value in str(err.value)


def test_world_refuses_repeated_names_and_foreign_objects():
    with pytest.raises(ValueError, match="repeated: \\['a'\\]"):
        World((Box("a", (0, 0, 0), (1, 1, 1)), Box("a", (3, 0, 0), (1, 1, 1))))
    with pytest.raises(ValueError, match="obstacles\\[0\\]"):
        World(("pipe",))


def test_passages_give_entry_and_exit_on_the_axis():
    pipe = Pipe("p", (1, 2, 1), (0, 2, 0), 3.0, 1.5)  # axis normalised to +y
    pas = pipe.passage(margin=0.5)
    np.testing.assert_allclose(pas.entry, (1, 1.5, 1), atol=1e-15)
    np.testing.assert_allclose(pas.exit, (1, 5.5, 1), atol=1e-15)
    assert pas.radius == 0.75 and pas.length == pytest.approx(4.0)
    back = pas.reversed()
    np.testing.assert_allclose(back.entry, pas.exit)
    np.testing.assert_allclose(back.direction, (0, -1, 0))
    ring = Ring("r", (0, 0, 1), (1, 0, 0), 1.2, 0.05)
    rp = ring.passage()
    np.testing.assert_allclose(rp.entry, (-0.05, 0, 1))
    np.testing.assert_allclose(rp.exit, (0.05, 0, 1))
    assert rp.radius == 0.6  # the free opening: diameter is the inner diameter
    assert ring.centerline_radius == pytest.approx(0.65)
    world = World((pipe, ring, Ground()))
    assert set(world.passages()) == {"p", "r"}


# --- pipes ---------------------------------------------------------------------------------
VPIPE = Pipe("vertical", (0, 0, 0), (0, 0, 1), 3.0, 1.5)  # bore radius 0.75, outer 0.8
HPIPE = Pipe("horizontal", (0, 0, 1), (1, 0, 0), 3.0, 1.5)


@pytest.mark.parametrize("yaw", [0.0, 0.3, math.pi / N_RIM])
def test_level_vehicle_centred_in_a_vertical_pipe_has_bore_minus_footprint_radius(
        pelican, fp, yaw):
    # every rim point is R_f from the axis whatever the yaw
    c = clearance(VPIPE, pelican, state(pelican, (0, 0, 1.5), yaw=yaw))
    assert c == pytest.approx(0.75 - fp.radius, abs=EXACT)


@pytest.mark.parametrize("yaw", [0.0, math.pi / N_RIM])
def test_level_vehicle_on_a_horizontal_pipe_axis_is_limited_by_its_rim_corners(
        pelican, fp, yaw):
    # the rim points beside the body at ±h/2 are √(R_f² + (h/2)²) from the axis; yaw π/16 puts
    # them half-way between rim samples, which the angular refinement recovers to < s/64
    c = clearance(HPIPE, pelican, state(pelican, (1.5, 0, 1), yaw=yaw))
    exact = 0.75 - math.hypot(fp.radius, fp.half_height)
    assert exact - EXACT <= c <= exact + fp.rim_sagitta / 64


@pytest.mark.parametrize("deg", [10.0, 25.0])
def test_tilted_vehicle_centred_in_a_vertical_pipe(pelican, fp, deg):
    # rolled by θ, the farthest point from the axis is the low rim point on the tilted side,
    # R_f cos θ + (h/2) sin θ, until tan θ = (h/2)/R_f (16.5°); beyond, the rim corner
    # √(R_f² + (h/2)²) reaches a horizontal line through the axis
    th = math.radians(deg)
    rf, hh = fp.radius, fp.half_height
    far = rf * math.cos(th) + hh * math.sin(th) if math.tan(th) <= hh / rf else math.hypot(rf, hh)
    for az in (0.0, math.pi / N_RIM):
        # R = Rx(θ) Rz(az): the roll axis seen from the body turns by −az, which puts the
        # extreme point half-way between rim samples for az = π/16; the pipe cannot tell
        x = state(pelican, (0, 0, 1.5))
        c1, s1, c2, s2 = math.cos(th / 2), math.sin(th / 2), math.cos(az / 2), math.sin(az / 2)
        x[6:10] = (c1 * c2, s1 * c2, -s1 * s2, c1 * s2)
        excess = clearance(VPIPE, pelican, x) - (0.75 - far)
        assert -EXACT <= excess <= fp.rim_sagitta / 64  # refined to 1/8 of the spacing


def test_a_vehicle_passing_beside_the_pipe_does_not_collide(pelican, fp):
    # level, 5 cm outside the outer wall at axis height: the closest footprint point is the
    # middle of its side (middle rim circle), 0.05 m from the outer surface
    wp = World((HPIPE,)).params(pelican)
    clr = np.full(1, np.inf)
    touched = False
    y = 0.8 + fp.radius + 0.05
    for xp in np.linspace(-1.0, 4.0, 501):  # 1 cm steps, past both ends
        touched |= world_clearance(0.0, state(pelican, (xp, y, 1.0), yaw=0.2), wp, clr)
    assert not touched
    assert clr[0] == pytest.approx(0.05, abs=fp.rim_sagitta / 64)


def test_touching_the_entry_rim_collides_even_between_rim_samples(pelican, fp):
    # flying up into the vertical pipe, O off the axis so the rim overhangs the annular end
    # face by 1 mm; top 2 cm above the face plane.  Deepest footprint point in the wall:
    # 1 mm (overhang).  Yaw π/16 puts no rim sample in the overhang: the inner rim edge of the
    # pipe, sampled as a feature, sits 1 mm inside the footprint.
    d = 0.75 - fp.radius + 0.001
    x = state(pelican, (d, 0, -fp.half_height + 0.02), yaw=math.pi / N_RIM)
    wp = World((VPIPE,)).params(pelican)
    clr = np.full(1, np.inf)
    assert world_clearance(0.0, x, wp, clr)
    assert clr[0] == pytest.approx(-0.001, abs=EXACT)
    # 1 cm lower the vehicle is below the face: clear by 1 cm, no contact
    x = state(pelican, (d, 0, -fp.half_height - 0.01), yaw=math.pi / N_RIM)
    clr[:] = np.inf
    assert not world_clearance(0.0, x, wp, clr)
    assert clr[0] == pytest.approx(0.01, abs=EXACT)


def test_overlapping_the_entry_face_reports_the_depth(pelican, fp):
    # rim overhangs the end face by 3 cm and is 2 cm above it: deepest point 2 cm in the wall
    x = state(pelican, (0.75 - fp.radius + 0.03, 0, -fp.half_height + 0.02))
    assert clearance(VPIPE, pelican, x) == pytest.approx(-0.02, abs=EXACT)


# --- rings ---------------------------------------------------------------------------------
def _ring_refinement_bound(ring, rho):
    """Excess left by the centre-line refinement near a point ``rho`` from the ring axis.

    The refined sample is within half the final step δ = 2π/M_CIRCLE/2⁵/2 of the minimum;
    the distance along the circle curves as R ρ / (R − ρ) there, so excess <= ½ f'' δ².
    """
    R = ring.centerline_radius
    delta = 2 * math.pi / M_CIRCLE / 2 ** 5 / 2
    return 0.5 * R * rho / (R - rho) * delta ** 2 + EXACT


def test_centred_in_a_ring_flown_along_its_normal_horizontally(pelican, fp):
    # ring in the y-z plane, level vehicle at its centre: the footprint's section by the ring
    # plane is the rectangle |y| <= R_f, |z| <= h/2; its corners are nearest the tube
    ring = Ring("ring 1", (0, 0, 1), (1, 0, 0), 1.2, 0.05)
    corner = math.hypot(fp.radius, fp.half_height)
    for yaw in (0.0, 0.4):
        c = clearance(ring, pelican, state(pelican, (0, 0, 1), yaw=yaw))
        assert 0 <= c - (0.6 - corner) <= _ring_refinement_bound(ring, corner)


def test_centred_in_a_ring_flown_up_its_normal(pelican, fp):
    # horizontal ring, vertical flight: the footprint disc lies in the ring plane and the
    # clearance is the brief's inner radius minus footprint radius
    ring = Ring("hoop", (0, 0, 1), (0, 0, 1), 1.2, 0.05)
    c = clearance(ring, pelican, state(pelican, (0, 0, 1)))
    assert c == pytest.approx(0.6 - fp.radius, abs=EXACT)


@pytest.mark.parametrize("yaw", [0.0, 0.3])
def test_tilt_in_a_ring_brings_the_side_closer(pelican, fp, yaw):
    # rolled by θ in the horizontal ring's plane: the side ruling of the footprint through the
    # tilt direction is the line through (R_f cos θ, R_f sin θ) along (−sin θ, cos θ) in the
    # meridian plane; its distance from the tube centre (R, 0) is R cos θ − R_f (the foot lies
    # inside the side while R sin θ <= h/2)
    ring = Ring("hoop", (0, 0, 1), (0, 0, 1), 1.2, 0.05)
    th = math.radians(5)
    R = ring.centerline_radius
    assert R * math.sin(th) <= fp.half_height
    x = state(pelican, (0, 0, 1), roll=th, yaw=yaw)
    exact = R * math.cos(th) - fp.radius - ring.tube_radius
    assert 0 <= clearance(ring, pelican, x) - exact <= _ring_refinement_bound(ring, fp.radius)
    assert exact < 0.6 - fp.radius  # tilt costs clearance


# --- ground and boxes ------------------------------------------------------------------------
def test_ground_clearance_is_the_lowest_point_of_the_tilted_footprint(pelican, fp):
    assert clearance(Ground(), pelican, state(pelican, (0, 0, 0.5))) == pytest.approx(0.4)
    th = 0.3  # the low rim point drops by R_f sin θ, the face centre rises to (h/2) cos θ
    x = state(pelican, (0, 0, 0.5), pitch=th, yaw=0.7)
    exact = 0.5 - fp.half_height * math.cos(th) - fp.radius * math.sin(th)
    assert clearance(Ground(), pelican, x) == pytest.approx(exact, abs=EXACT)
    assert clearance(Ground(z=0.5), pelican, state(pelican, (0, 0, 0.6))) == pytest.approx(0.0)


def test_box_faces_and_a_post_poking_into_the_bottom_face(pelican, fp):
    table = Box("table", (0, 0, 0.4), (1, 1, 0.8))
    assert clearance(table, pelican, state(pelican, (0.2, 0.1, 1.0))) == pytest.approx(
        1.0 - 0.1 - 0.8, abs=EXACT)
    beside = state(pelican, (0.5 + fp.radius + 0.03, 0, 0.5), yaw=0.1)
    assert 0 <= clearance(table, pelican, beside) - 0.03 <= fp.rim_sagitta / 64
    # a 2 cm post 0.15 m off the axis, its top 1 cm inside the footprint: between the rim and
    # the centre, found through the post's top edges
    post = Box("post", (0.15, 0, 0.5), (0.02, 0.02, 1.0))
    assert clearance(post, pelican, state(pelican, (0, 0, 1.0 + 0.1 - 0.01))) == pytest.approx(
        -0.01, abs=EXACT)


# --- a dense brute-force reference -------------------------------------------------------------
def _sdf_np(o, p):
    if isinstance(o, Pipe):
        d = p - np.array(o.start)
        a = d @ np.array(o.axis_direction)
        rho = np.sqrt(np.maximum((d * d).sum(-1) - a * a, 0))
        ri, ro, half = o.inner_radius, o.outer_radius, o.length / 2
        qx, qy = np.abs(rho - (ri + ro) / 2) - (ro - ri) / 2, np.abs(a - half) - half
        return np.hypot(np.maximum(qx, 0), np.maximum(qy, 0)) + np.minimum(np.maximum(qx, qy), 0)
    if isinstance(o, Ring):
        d = p - np.array(o.center)
        h = d @ np.array(o.normal)
        rho = np.sqrt(np.maximum((d * d).sum(-1) - h * h, 0))
        return np.hypot(rho - o.centerline_radius, h) - o.tube_radius
    q = np.abs(p - np.array(o.center)) - np.array(o.size) / 2
    return np.linalg.norm(np.maximum(q, 0), axis=-1) + np.minimum(q.max(-1), 0)


def _footprint_surface(fp, n_angle=1440, n_z=41, n_r=30):
    th = np.linspace(0, 2 * np.pi, n_angle, endpoint=False)
    side = np.stack(np.broadcast_arrays(fp.radius * np.cos(th), fp.radius * np.sin(th),
                                        np.linspace(fp.bottom, fp.top, n_z)[:, None]), -1)
    r = np.linspace(0, fp.radius, n_r)[:, None]
    faces = [np.stack(np.broadcast_arrays(r * np.cos(th), r * np.sin(th), z), -1)
             for z in (fp.bottom, fp.top)]
    return np.concatenate([a.reshape(-1, 3) for a in [side, *faces]])


def _reference(o, fp, x, body_points):
    """Exact point distances densely over the footprint surface and the obstacle's features."""
    p, R = x[0:3], quat_to_rot_np(x[6:10])
    best = _sdf_np(o, p + body_points @ R.T).min()
    t = np.linspace(0, 2 * np.pi, 8000, endpoint=False)[:, None]
    features = []
    if isinstance(o, (Pipe, Ring)):
        n = np.array(o.axis_direction if isinstance(o, Pipe) else o.normal)
        e1 = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(n, e1)
        if isinstance(o, Pipe):
            for a in (0, o.length):
                for r in (o.inner_radius, o.outer_radius):
                    ring = r * (np.cos(t) * e1 + np.sin(t) * e2)
                    features.append((np.array(o.start) + a * n + ring, 0.0))
        else:
            features.append((np.array(o.center) + o.centerline_radius
                             * (np.cos(t) * e1 + np.sin(t) * e2), o.tube_radius))
    else:
        c, h = np.array(o.center), np.array(o.size) / 2
        s = np.linspace(-1, 1, 2001)
        for axis in range(3):
            j, k = [i for i in range(3) if i != axis]
            for sj in (-1, 1):
                for sk in (-1, 1):
                    q = np.zeros((s.size, 3))
                    q[:, axis], q[:, j], q[:, k] = s * h[axis], sj * h[j], sk * h[k]
                    features.append((c + q, 0.0))
    zm, hh = (fp.top + fp.bottom) / 2, fp.half_height
    centre = p + R[:, 2] * zm
    for q, inflation in features:
        b = (q - centre) @ R
        qx, qz = np.hypot(b[:, 0], b[:, 1]) - fp.radius, np.abs(b[:, 2]) - hh
        d = np.hypot(np.maximum(qx, 0), np.maximum(qz, 0)) + np.minimum(np.maximum(qx, qz), 0)
        best = min(best, (d - inflation).min())
    return best


@pytest.mark.parametrize("obstacle, bound", [
    # guaranteed excess: the rim sagitta s for flat or concave faces; for the pipe's convex
    # outside (ρ = 0.8 m) s (1 + R_f/ρ) + (h/4)²/(2ρ); rings are sampled on their centre line
    (HPIPE, "convex"),
    (Pipe("tilted pipe", (0, 0, 1), (1, 1, 0.5), 2.0, 1.2, 0.03), "convex"),
    (Ring("ring", (0, 0, 1), (1, 0, 0), 1.2, 0.05), "sagitta"),
    (Ring("tilted ring", (0, 0, 1), (0.3, 0.2, 1), 1.5, 0.03), "sagitta"),
    (Box("table", (0, 0, 0.4), (1, 1, 0.8)), "sagitta"),
    (Box("tray wall", (0, 0, 1), (0.02, 2, 0.3)), "sagitta"),
])
def test_the_estimate_matches_a_dense_reference_on_random_near_contact_poses(
        pelican, fp, obstacle, bound):
    rng = np.random.default_rng(7)
    wp = World((obstacle,)).params(pelican)
    body = _footprint_surface(fp)
    s = fp.rim_sagitta
    if bound == "convex":
        rho = obstacle.outer_radius
        limit = s * (1 + fp.radius / rho) + (fp.half_height / 2) ** 2 / (2 * rho)
    else:
        limit = s
    centre = np.asarray(getattr(obstacle, "start", getattr(obstacle, "center", None)))
    excess = []
    while len(excess) < 25:
        x = state(pelican, centre + rng.normal(0, 0.6, 3), *rng.uniform(-0.5, 0.5, 2),
                  rng.uniform(-np.pi, np.pi))
        clr = np.full(1, np.inf)
        world_clearance(0.0, x, wp, clr)
        if not 0.0 < clr[0] < 0.05:  # near contact
            continue
        ref = _reference(obstacle, fp, x, body)
        if ref < 0.0:
            # the documented blind spot of a single check: a thin wall cutting through the
            # footprint between rim samples (a flight touches the wall's face first)
            continue
        excess.append(clr[0] - ref)
    excess = np.array(excess)
    # one-sided: never less clearance than the (denser) reference, up to the reference's own
    # sampling error (1440 angles, 1 cm between its circles: below 1e-4 m)
    assert excess.min() >= -1e-4
    assert excess.max() <= limit
    assert np.median(excess) <= s / 64 + 1e-4  # refinement usually lands in the right basin


# --- through the simulator ----------------------------------------------------------------
def test_a_hover_inside_a_crate_collides_and_names_it(pelican):
    crate = Box("crate", (0.1, 0, 1.0), (0.5, 0.5, 0.5))
    world = World((Ground(), crate, Ring("far ring", (5, 0, 1), (1, 0, 0), 1.2, 0.05)))
    x0 = pelican.hover_state((0, 0, 1))
    res = simulate(pelican, GeometricController(), HoverReference((0, 0, 1)), x0, 0.2,
                   world=world)
    assert res.outcome.kind is OutcomeKind.COLLIDED
    assert "crate" in res.outcome.message and "ground" not in res.outcome.message
    assert res.outcome.time == 0.0  # the start itself is checked: it is already in contact
    assert res.clearance["crate"] < 0
    assert res.clearance["ground"] == pytest.approx(0.9, abs=1e-3)  # hover barely moves
    assert res.clearance["far ring"] > 4
    stopped = simulate(pelican, GeometricController(), HoverReference((0, 0, 1)), x0, 0.2,
                       world=world, stop_on_collision=True)
    assert stopped.outcome.kind is OutcomeKind.COLLIDED and stopped.t[-1] <= 0.001 + 1e-12


def test_a_runs_clearance_record_matches_the_check_on_its_states(pelican):
    # a 1 m circle at 0.8 m/s passing 0.25 m beside a box and through a ring, recorded at the
    # physics rate: the engine's record (skipping obstacles within RECORD_RTOL of their
    # record) must agree with fresh checks of every recorded state
    world = World((Ground(), Box("box", (1.0 + 0.338 + 0.25 + 0.1, 0, 1), (0.2, 0.2, 2.0)),
                   Ring("ring", (-1, 0, 1.0), (0, 1, 0), 1.2, 0.05)))
    ref = CircleReference((0, 0, 1), 1.0, 0.8, phase=0.0)
    x0 = pelican.hover_state((1, 0, 1))
    res = simulate(pelican, GeometricController(), ref, x0, 5.0, world=world)
    assert res.outcome.kind is OutcomeKind.COMPLETED, res.outcome
    fresh = np.array([list(world.clearances(x, pelican).values()) for x in res.x]).min(axis=0)
    for name, lo in zip(world.obstacle_names(), fresh):
        rec = res.clearance[name]
        # >= fresh minimum less the refinement residual, which depends on the sampling window
        # (< 1.5e-5 m for this ring, see _ring_refinement_bound); <= fresh minimum plus the
        # documented record tolerance
        assert lo - 5e-5 <= rec <= lo + RECORD_RTOL * abs(lo) + 1e-9, name


CHECK_HELPERS_TYPES = """
from blfquad.scenarios import world as W
from blfquad.sim.engine import ensure_role
for fn, args in W.CHECK_HELPERS:
    fn.compile(args)
ensure_role(W.world_clearance, "world")
for fn, args in W.CHECK_HELPERS:
    print(fn.__name__, len(fn.signatures), list(fn.signatures[0]) == list(args))
"""


@pytest.mark.slow
def test_the_check_helpers_are_listed_with_the_types_the_check_calls_them_with(tmp_path):
    """``CHECK_HELPERS`` (what a first mission check shares with the engine's second process)
    names each helper with the exact types ``world_clearance`` calls it with: compiled first for
    those types, none gets another specialisation when the check compiles."""
    import os
    import subprocess
    import sys

    from blfquad.scenarios.world import CHECK_HELPERS

    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path), BLFQUAD_BACKGROUND="0")
    out = subprocess.run([sys.executable, "-c", CHECK_HELPERS_TYPES], env=env, check=True,
                         capture_output=True, text=True).stdout.split()
    rows = [out[i:i + 3] for i in range(0, len(out), 3)]
    assert [r[0] for r in rows] == [fn.__name__ for fn, _ in CHECK_HELPERS]
    assert all(r[1:] == ["1", "True"] for r in rows), rows
