"""The collision model against independent computations (fondue_cli.robot.collision and collision_*).

Every distance is checked against something written here from the definitions (segment–
segment by its five candidate minima, point–box and point–cylinder in closed form, a 1-D
search along a segment), against Pinocchio's kinematics, or against PyBullet's own meshes.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import minimize_scalar

from fondue_cli.geometry import quaternion as quat
from fondue_cli.robot import panda
from fondue_cli.robot.batch_kinematics import Chain
from fondue_cli.robot.capsules import (
    CAPSULES,
    LINKS,
    PYBULLET_MARGIN,
    collision_vertices,
    fit_capsules,
)
from fondue_cli.robot.collision import CollisionModel
from fondue_cli.robot.collision_scene import Held, Obstacle, Table
from fondue_cli.robot.distance import (
    point_cylinder,
    segment_box,
    segment_cylinder,
    segment_segment,
)
from fondue_cli.robot.model import PandaModel
from fondue_cli.robot.self_collision import ADJACENT, MARGIN, NEVER_CLOSE, clearances

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])
TOL = 1e-9


# ---------------------------------------------------------------------- independent formulas


def point_segment(x, a, b):
    d = b - a
    t = 0.0 if d @ d == 0 else float(np.clip((x - a) @ d / (d @ d), 0.0, 1.0))
    return float(np.linalg.norm(x - a - t * d))


def segment_segment_reference(p1, q1, p2, q2):
    """min |X1(s) − X2(t)| over the unit square: the four edges (point–segment distances)
    and the interior critical point of the quadratic, when it is inside."""
    candidates = [point_segment(p1, p2, q2), point_segment(q1, p2, q2),
                  point_segment(p2, p1, q1), point_segment(q2, p1, q1)]
    d1, d2, w = q1 - p1, q2 - p2, p1 - p2
    M = np.array([[d1 @ d1, -(d1 @ d2)], [-(d1 @ d2), d2 @ d2]])
    if abs(np.linalg.det(M)) > 1e-14:
        s, t = np.linalg.solve(M, [-(d1 @ w), d2 @ w])
        if 0 <= s <= 1 and 0 <= t <= 1:
            candidates.append(float(np.linalg.norm(w + s * d1 - t * d2)))
    return min(candidates)


def point_box_reference(x, half):
    q = np.abs(x) - half
    return float(np.linalg.norm(np.maximum(q, 0))) if np.any(q > 0) else float(q.max())


def point_cylinder_reference(x, r, h):
    a, b = math.hypot(x[0], x[1]) - r, abs(x[2]) - h
    return math.hypot(max(a, 0), max(b, 0)) if (a > 0 or b > 0) else max(a, b)


def along_segment(f, p, q):
    """min over s in [0, 1] of f(p + s (q − p)) for convex f: a grid, then Brent's method."""
    s = np.linspace(0, 1, 21)
    values = [f(p + x * (q - p)) for x in s]
    k = int(np.argmin(values))
    lo, hi = s[max(k - 1, 0)], s[min(k + 1, 20)]
    res = minimize_scalar(lambda x: f(p + x * (q - p)), bounds=(lo, hi), method="bounded",
                          options={"xatol": 1e-13})
    return min(min(values), float(res.fun))


def rotation(rng):
    return quat.to_matrix(quat.normalize(rng.normal(size=4)))


# ---------------------------------------------------------------------- fixtures


def two_arms():
    return {"left": PandaModel(base=(np.array([0.0, 0.45, 0.0]), np.eye(3))),
            "right": PandaModel(base=(np.array([0.0, -0.45, 0.0]), np.eye(3)))}


def capsule_world(model: PandaModel, q, link):
    """A link's capsule in the world, from Pinocchio's frame placement (not the model's)."""
    m, d = model.model, model.model.createData()
    pin.forwardKinematics(m, d, q)
    X = pin.updateFramePlacement(m, d, m.getFrameId(link))
    c = CAPSULES[link]
    return X.act(np.array(c.a)), X.act(np.array(c.b)), c.radius


def random_q(rng, n=None):
    size = (7,) if n is None else (n, 7)
    return rng.uniform(panda.Q_MIN, panda.Q_MAX, size)


def pair_index(cm, a, b):
    for k, p in enumerate(cm.pairs):
        if {p.a, p.b} == {a, b}:
            return k
    raise KeyError((a, b))


# ---------------------------------------------------------------------- capsules


def test_every_capsule_contains_its_geometry_with_pybullets_margin():
    vertices = collision_vertices()
    assert set(LINKS) <= set(vertices)
    for link in LINKS:
        excess = CAPSULES[link].excess(vertices[link])
        assert excess <= -PYBULLET_MARGIN, (link, excess)


def test_refit_from_the_installed_urdf_matches_the_stored_capsules():
    fitted = fit_capsules()
    vertices = collision_vertices()
    for link in LINKS:
        new, stored = fitted[link], CAPSULES[link]
        assert new.excess(vertices[link]) <= -PYBULLET_MARGIN
        # the stored capsules are as tight as a fresh fit (a changed URDF shows here too)
        assert stored.volume <= 1.02 * new.volume, (link, stored.volume, new.volume)
        assert new.volume <= 1.02 * stored.volume, (link, stored.volume, new.volume)


# ---------------------------------------------------------------------- kernels


def test_segment_segment_matches_its_five_candidates():
    rng = np.random.default_rng(1)
    n = 4000
    P1, Q1, P2, Q2 = (rng.uniform(-0.3, 0.3, (n, 3)) for _ in range(4))
    Q1[:500] = P1[:500]  # points
    Q2[500:1000] = P2[500:1000]
    Q2[1000:1500] = P2[1000:1500] + (Q1[1000:1500] - P1[1000:1500]) * 0.7  # parallel
    d, s, t = segment_segment(P1.T, Q1.T, P2.T, Q2.T)
    ref = np.array([segment_segment_reference(*x) for x in zip(P1, Q1, P2, Q2)])
    assert np.abs(d - ref).max() < TOL
    X1, X2 = P1 + s[:, None] * (Q1 - P1), P2 + t[:, None] * (Q2 - P2)
    assert np.abs(np.linalg.norm(X1 - X2, axis=1) - d).max() < TOL


def test_segment_box_apart_matches_a_search_along_the_segment_and_points_the_closed_form():
    rng = np.random.default_rng(2)
    n = 600
    half = rng.uniform(0.02, 0.2, (n, 3))
    P = rng.uniform(-0.4, 0.4, (n, 3))
    Q = P + rng.normal(size=(n, 3)) * 0.15
    Q[:100] = P[:100]  # spheres
    sd = segment_box(P.T, Q.T, half.T)
    for i in range(n):
        if i < 100:
            assert abs(sd[i] - point_box_reference(P[i], half[i])) < TOL
        elif sd[i] > 0:
            ref = along_segment(lambda x, h=half[i]: point_box_reference(x, h), P[i], Q[i])
            assert abs(sd[i] - ref) < TOL, i


def test_segment_box_penetration_depth_in_cases_solved_by_hand():
    half = np.array([0.1, 0.2, 0.3])
    # a segment along x through the centre, sticking out on both sides: leave along ±y (0.2)
    # or ±z (0.3), not x, whose overlap is the whole box plus the segment
    P, Q = np.array([-0.5, 0.0, 0.0]), np.array([0.5, 0.0, 0.0])
    assert abs(segment_box(P[:, None], Q[:, None], half[:, None])[0] + 0.2) < TOL
    # a segment along z inside, 0.03 below the +x face: out through +x, 0.03
    P, Q = np.array([0.07, 0.0, -0.1]), np.array([0.07, 0.0, 0.1])
    assert abs(segment_box(P[:, None], Q[:, None], half[:, None])[0] + 0.03) < TOL
    # a point 0.05 inside the -z face
    x = np.array([0.0, 0.0, -0.25])
    assert abs(segment_box(x[:, None], x[:, None], half[:, None])[0] + 0.05) < TOL
    # a diagonal segment across a cube's vertical edge (x + y = 0.14 < 0.2 at z = 0): out
    # along the edge's normal (1, 1, 0)/√2 by (0.2 − 0.14)/√2, less than through a face (0.08)
    cube = np.array([0.1, 0.1, 0.1])
    P, Q = np.array([0.12, 0.02, 0.0]), np.array([0.02, 0.12, 0.0])
    assert abs(segment_box(P[:, None], Q[:, None], cube[:, None])[0] + 0.06 / math.sqrt(2)) < TOL


def test_segment_cylinder_apart_matches_the_closed_form_for_points_and_a_search_for_segments():
    rng = np.random.default_rng(3)
    n = 600
    r, h = rng.uniform(0.02, 0.15, n), rng.uniform(0.02, 0.2, n)
    P = rng.uniform(-0.4, 0.4, (n, 3))
    Q = P + rng.normal(size=(n, 3)) * 0.15
    Q[:200] = P[:200]
    reference = [point_cylinder_reference(x, a, b) for x, a, b in zip(P, r, h)]
    assert np.abs(point_cylinder(P.T, r, h) - reference).max() < TOL
    sd = segment_cylinder(P.T, Q.T, r, h)
    for i in range(n):
        if sd[i] > 0:
            ref = along_segment(lambda x, a=r[i], b=h[i]: point_cylinder_reference(x, a, b), P[i], Q[i])
            assert abs(sd[i] - ref) < TOL, i


def test_batched_kinematics_is_pinocchios():
    rng = np.random.default_rng(4)
    model = PandaModel(base=(np.array([0.1, -0.2, 0.3]), rotation(rng)))
    q = random_q(rng, 50)
    R, p = Chain(model.model).frames(q)
    d = model.model.createData()
    for i in range(50):
        pin.forwardKinematics(model.model, d, q[i])
        for j in range(7):
            assert np.abs(d.oMi[j + 1].rotation - R[j, :, :, i]).max() < 1e-12
            assert np.abs(d.oMi[j + 1].translation - p[j, :, i]).max() < 1e-12


# ---------------------------------------------------------------------- the model's distances


def test_link_link_distances_are_segment_distances_minus_radii():
    arms = two_arms()
    cm = CollisionModel(arms)
    rng = np.random.default_rng(5)
    links = {f"arm '{a}' {link}": (a, link) for a in arms for link in LINKS}
    checked = 0
    for _ in range(40):
        q = {a: random_q(rng) for a in arms}
        d = cm.distances(q)
        for k, pair in enumerate(cm.pairs):
            (arm_a, la), (arm_b, lb) = links[pair.a], links[pair.b]
            pa, qa, ra = capsule_world(arms[arm_a], q[arm_a], la)
            pb, qb, rb = capsule_world(arms[arm_b], q[arm_b], lb)
            assert abs(d[k] - (segment_segment_reference(pa, qa, pb, qb) - ra - rb)) < TOL, pair
            checked += 1
    assert checked == 40 * len(cm.pairs)


def test_spheres_boxes_cylinders_and_the_table_against_closed_forms():
    arm = PandaModel()
    rng = np.random.default_rng(6)
    R_box, R_cyl = rotation(rng), rotation(rng)
    objects = [
        Obstacle("ball", np.array([0.45, 0.1, 0.45]), IDENTITY, {"type": "sphere", "radius": 0.05}),
        Obstacle("crate", np.array([0.5, -0.2, 0.3]), quat.from_matrix(R_box),
                 {"type": "box", "size": [0.1, 0.16, 0.3]}),
        Obstacle("vase", np.array([0.3, 0.35, 0.25]), quat.from_matrix(R_cyl),
                 {"type": "cylinder", "radius": 0.05, "height": 0.3}),
    ]
    cm = CollisionModel({"a": arm}, objects, table=Table(-0.02))
    half = np.array([0.05, 0.08, 0.15])
    counts = dict.fromkeys(("ball", "crate", "table", "vase"), 0)
    for _ in range(60):
        q = random_q(rng)
        d = cm.distances({"a": q})
        for link in LINKS[2:]:
            pa, qa, r = capsule_world(arm, q, link)
            name = f"arm 'a' {link}"
            ref = point_segment(objects[0].position, pa, qa) - r - 0.05
            assert abs(d[pair_index(cm, name, "object 'ball'")] - ref) < TOL
            counts["ball"] += 1
            # the box, apart: a search along the segment in the box's frame
            local = [R_box.T @ (x - objects[1].position) for x in (pa, qa)]
            k = pair_index(cm, name, "object 'crate'")
            if d[k] > 0:
                ref = along_segment(lambda x: point_box_reference(x, half), *local) - r
                assert abs(d[k] - ref) < TOL
                counts["crate"] += 1
            # the table: above its top, the distance is the lowest end's height minus r
            k = pair_index(cm, name, "the table")
            if min(pa[2], qa[2]) - r > -0.02:
                assert abs(d[k] - (min(pa[2], qa[2]) - r + 0.02)) < TOL
                counts["table"] += 1
            # the cylinder (coal's GJK, tolerance 1e-10), apart: a search along the segment
            local = [R_cyl.T @ (x - objects[2].position) for x in (pa, qa)]
            k = pair_index(cm, name, "object 'vase'")
            if d[k] > 0:
                ref = along_segment(lambda x: point_cylinder_reference(x, 0.05, 0.15), *local) - r
                assert abs(d[k] - ref) < TOL
                counts["vase"] += 1
    assert min(counts.values()) > 100, counts


def test_a_held_object_moves_with_the_hand():
    arms = two_arms()
    offset = np.array([0.0, 0.02, 0.05])  # the ball's centre in the tool frame
    held = Held("right", "ball", {"type": "sphere", "radius": 0.04}, offset, IDENTITY)
    post = Obstacle("post", np.array([0.45, 0.0, 0.2]), IDENTITY, {"type": "cylinder", "radius": 0.03, "height": 0.4})
    cm = CollisionModel(arms, [post], held=[held])
    rng = np.random.default_rng(7)
    k_post = pair_index(cm, "held 'ball' (arm 'right')", "object 'post'")
    k_other = pair_index(cm, "arm 'left' panda_hand", "held 'ball' (arm 'right')")
    for _ in range(50):
        q = {a: random_q(rng) for a in arms}
        d = cm.distances(q)
        p, R = arms["right"].tool_pose(q["right"])
        centre = p + R @ offset
        ref = point_cylinder_reference(centre - post.position, 0.03, 0.2) - 0.04
        if ref > 0:
            assert abs(d[k_post] - ref) < TOL
        pa, qa, r = capsule_world(arms["left"], q["left"], "panda_hand")
        assert abs(d[k_other] - (point_segment(centre, pa, qa) - r - 0.04)) < TOL


def test_held_grasped_computes_the_pose_in_the_tool_frame():
    arm = PandaModel()
    q = panda.READY_Q
    p, R = arm.tool_pose(q)
    bottle = Obstacle("bottle", p + np.array([0.0, 0.0, -0.03]), quat.from_matrix(R),
                      {"type": "cylinder", "radius": 0.03, "height": 0.2})
    held = Held.grasped("a", bottle, (p, R))
    assert np.allclose(held.position, R.T @ np.array([0.0, 0.0, -0.03]))
    cm = CollisionModel({"a": arm}, held=[held], table=0.0)
    # the bottle as a fixed object at the same place has the same distance to the table
    fixed = CollisionModel({"a": arm}, [bottle], table=0.0)
    k1 = pair_index(cm, "held 'bottle' (arm 'a')", "the table")
    k2 = [k for k, e in enumerate(fixed.excluded) if e.pair.a == "object 'bottle'"]
    assert k2, "a fixed object and the table are both fixed: excluded"
    expected = bottle.position[2] - 0.1  # its axis is the tool's z, pointing down
    assert abs(cm.distances({"a": q})[k1] - expected) < TOL


def test_closest_gives_witness_points_and_the_normal():
    arms = two_arms()
    crate = Obstacle("crate", np.array([0.4, 0.0, 0.3]), IDENTITY, {"type": "box", "size": [0.1, 0.1, 0.1]})
    cm = CollisionModel(arms, [crate], table=0.0)
    rng = np.random.default_rng(8)
    for _ in range(20):
        q = {a: random_q(rng) for a in arms}
        c = cm.closest(q)
        d = cm.distances(q)
        assert c.distance == pytest.approx(d.min(), abs=1e-12)
        assert c.pair == cm.pairs[int(d.argmin())]
        assert np.allclose(c.point_b - c.point_a, c.distance * c.normal, atol=1e-9)
        assert abs(np.linalg.norm(c.normal) - 1) < 1e-9


# ---------------------------------------------------------------------- pairs


def test_checked_and_excluded_pairs_partition_every_pair_with_their_reasons():
    arms = two_arms()
    objects = [Obstacle("caquelon", np.array([0.55, 0.0, 0.09]), IDENTITY,
                        {"type": "cylinder", "radius": 0.1, "height": 0.1},
                        parts=(({"type": "box", "size": [0.03, 0.12, 0.02]}, np.array([0.0, 0.15, 0.03]), IDENTITY),)),
               Obstacle("bottle", np.array([0.58, -0.33, 0.09]), IDENTITY,
                        {"type": "cylinder", "radius": 0.03, "height": 0.18})]
    held = [Held("right", "spatula", {"type": "box", "size": [0.015, 0.03, 0.2]}, np.zeros(3), IDENTITY)]
    cm = CollisionModel(arms, objects, table=0.0, held=held, grasps=[("left", "bottle")],
                        allowed=[("spatula", "caquelon")])
    all_pairs = {frozenset(p) for p in itertools.combinations(cm.bodies, 2)}
    checked = {frozenset((p.a, p.b)) for p in cm.pairs}
    excluded = {frozenset((e.pair.a, e.pair.b)): e.reason for e in cm.excluded}
    assert checked | set(excluded) == all_pairs and not checked & set(excluded)
    assert len(cm.distances({a: panda.READY_Q for a in arms})) == len(cm.pairs)

    def reason(a, b):
        return excluded.get(frozenset((a, b)))

    L, Rt = "arm 'left' ", "arm 'right' "
    for arm in (L, Rt):
        for link_a, link_b in itertools.combinations(LINKS, 2):
            key = frozenset((link_a, link_b))
            r = reason(arm + link_a, arm + link_b)
            if key in ADJACENT:
                assert r == "adjacent links"
            elif key in NEVER_CLOSE:
                assert r.startswith("never within 1 cm")
            elif {link_a, link_b} <= {"panda_link7", "panda_hand", *LINKS[-2:]}:
                assert r == "fixed together (same joint)"
            else:
                assert r is None, (link_a, link_b)
        assert reason(arm + "panda_link0", "the table") == "both fixed in the world"
        assert reason(arm + "panda_link1", "the table").startswith("link1 turns")
        assert reason(arm + "panda_link2", "the table") is None
    assert sum(1 for p in cm.pairs if p.a.startswith(L) and p.b.startswith(L)) == 26
    # every link of one arm against every link of the other but the two bases
    cross = [p for p in cm.pairs if p.a.startswith(L) and p.b.startswith(Rt)]
    assert len(cross) == 11 * 11 - 1
    # the grasp: the left fingers may touch the bottle, the left hand may not
    assert reason(L + "panda_leftfinger", "object 'bottle'").startswith("the fingers of arm 'left'")
    assert reason(L + "panda_hand", "object 'bottle'") is None
    assert reason(Rt + "panda_leftfinger", "object 'bottle'") is None
    # the held spatula: not with the hand and fingers that hold it, fixed to link7, checked
    # against the rest of its arm, the other arm, the objects (but the allowed pot), the table
    S = "held 'spatula' (arm 'right')"
    for link in ("panda_hand", "panda_leftfinger", "panda_rightfinger"):
        assert reason(Rt + link, S) == "held in this hand"
    assert reason(Rt + "panda_link7", S) == "fixed together (same joint)"
    assert reason(Rt + "panda_link5", S) is None
    assert reason(L + "panda_hand", S) is None
    assert reason(S, "object 'caquelon'") == "allowed to touch (spatula, caquelon)"
    assert reason(S, "object 'bottle'") is None and reason(S, "the table") is None
    assert reason("object 'caquelon'", "object 'bottle'") == "both fixed in the world"


def test_user_names_for_allowed_contacts_and_clear_errors():
    arms = two_arms()
    vase = Obstacle("vase", np.array([0.5, 0.0, 0.1]), IDENTITY, {"type": "sphere", "radius": 0.05})
    cm = CollisionModel(arms, [vase], table=0.0, allowed=[("left:hand", "vase"), ("right:fingers", "table"),
                                                          ("arm 'left' panda_link5", "right:panda_link5")])
    reasons = {frozenset((e.pair.a, e.pair.b)) for e in cm.excluded}
    assert frozenset(("arm 'left' panda_hand", "object 'vase'")) in reasons
    assert frozenset(("arm 'right' panda_leftfinger", "the table")) in reasons
    assert frozenset(("arm 'left' panda_link5", "arm 'right' panda_link5")) in reasons
    assert frozenset(("arm 'left' panda_link7", "object 'vase'")) not in reasons
    with pytest.raises(ValueError, match="'pot' names no body"):
        CollisionModel(arms, [vase], allowed=[("pot", "vase")])
    with pytest.raises(ValueError, match="unknown shape"):
        CollisionModel(arms, [Obstacle("x", np.zeros(3), IDENTITY, {"type": "cone", "radius": 1})])
    with pytest.raises(ValueError, match="radius as 1 positive"):
        CollisionModel(arms, [Obstacle("x", np.zeros(3), IDENTITY, {"type": "sphere", "radius": -1})])
    with pytest.raises(ValueError, match="unknown arm 'middle'"):
        CollisionModel(arms, held=[Held("middle", "x", {"type": "sphere", "radius": 0.1}, np.zeros(3), IDENTITY)])
    with pytest.raises(ValueError, match="expected 14 joint positions"):
        cm.distances(np.zeros(7))
    with pytest.raises(ValueError, match="missing arm"):
        cm.sweep({"left": np.zeros((5, 7))})


def test_never_close_pairs_stay_away_in_fresh_samples():
    found = clearances(samples=20_000, seed=123, refine=0)
    for pair, minimum in NEVER_CLOSE.items():
        sampled, in_collision = found[pair]
        assert in_collision == 0.0
        assert sampled >= MARGIN
        assert sampled >= minimum - 1e-9  # the stored minimum is the smallest known


# ---------------------------------------------------------------------- trajectories


def scene_for_sweeps():
    arms = two_arms()
    rng = np.random.default_rng(9)
    objects = [
        Obstacle("ball", np.array([0.4, 0.2, 0.5]), IDENTITY, {"type": "sphere", "radius": 0.06}),
        Obstacle("crate", np.array([0.45, -0.25, 0.35]), quat.from_matrix(rotation(rng)),
                 {"type": "box", "size": [0.12, 0.1, 0.2]},
                 parts=(({"type": "cylinder", "radius": 0.02, "height": 0.1}, np.array([0.0, 0.0, 0.15]), IDENTITY),)),
        Obstacle("vase", np.array([0.35, 0.0, 0.3]), quat.from_matrix(rotation(rng)),
                 {"type": "cylinder", "radius": 0.05, "height": 0.25}),
    ]
    held = [Held("right", "bottle", {"type": "cylinder", "radius": 0.03, "height": 0.2}, np.array([0.0, 0.0, 0.03]),
                 IDENTITY),
            Held("left", "box", {"type": "box", "size": [0.04, 0.04, 0.1]}, np.array([0.0, 0.0, 0.02]), IDENTITY)]
    return CollisionModel(arms, objects, table=0.0, held=held)


def smooth_trajectory(rng, n):
    t = np.linspace(0.0, 1.0, n)[:, None]
    q0 = panda.READY_Q + rng.uniform(-0.6, 0.6, 7)
    return np.clip(q0 + 0.8 * np.sin(2 * np.pi * t * rng.uniform(0.3, 1.5, 7) + rng.uniform(0, 6, 7)),
                   panda.Q_MIN, panda.Q_MAX)


def test_the_sweep_equals_the_per_configuration_distances():
    cm = scene_for_sweeps()
    rng = np.random.default_rng(10)
    n = 240
    qs = {a: smooth_trajectory(rng, n) for a in cm.arms}
    ref = np.array([cm.distances({a: qs[a][i] for a in cm.arms}) for i in range(n)])
    assert (ref < 0).any() and (ref < 0.05).sum() > 200  # collisions and near pairs happen
    exact = cm.sweep(qs, threshold=math.inf)
    assert np.abs(exact.distances - ref).max() < TOL
    assert set(exact.exact) == {"capsule-capsule", "capsule-box", "capsule-cylinder", "coal"}
    assert min(exact.exact.values()) > 0
    for threshold in (0.0, 0.05, 0.2):
        sw = cm.sweep(qs, threshold=threshold, window=8)
        near = ref < threshold
        assert np.abs(sw.distances - ref)[near].max(initial=0.0) < TOL
        assert np.all(sw.distances <= ref + TOL)  # elsewhere a lower bound
        assert np.all((sw.distances >= threshold) | (np.abs(sw.distances - ref) < TOL))
        assert np.array_equal(sw.min_distance, sw.distances.min(1))
        assert np.array_equal(sw.closest, sw.distances.argmin(1))
        if ref.min() < threshold:
            assert sw.minimum == pytest.approx(ref.min(), abs=TOL)
            assert sw.pair == cm.pairs[int(np.unravel_index(ref.argmin(), ref.shape)[1])]
            assert sw.sample == int(np.unravel_index(ref.argmin(), ref.shape)[0])


def test_jacobians_match_finite_differences():
    cm = scene_for_sweeps()
    rng = np.random.default_rng(11)
    h = 1e-4  # coal's GJK answers to 1e-10 m: the difference quotient's noise is 1e-6
    tested = 0
    for _ in range(8):
        q = cm.configuration({a: random_q(rng) for a in cm.arms})
        lin = cm.jacobians(q, threshold=0.3)
        assert np.abs(lin.distance - cm.distances(q)[lin.index]).max() < TOL
        for row, k in enumerate(lin.index):
            if lin.distance[row] <= 1e-3:
                continue  # at a contact the distance is only directionally differentiable
            fd = np.empty(cm.nq)
            for j in range(cm.nq):
                e = np.zeros(cm.nq)
                e[j] = h
                fd[j] = (cm.distances(q + e)[k] - cm.distances(q - e)[k]) / (2 * h)
            assert np.abs(lin.jacobian[row] - fd).max() < 1e-5, cm.pairs[k]
            tested += 1
        for a in cm.arms:
            assert lin.of(a).shape == (len(lin.index), 7)
    assert tested > 50


# ---------------------------------------------------------------------- against the simulator


def test_capsules_are_conservative_against_pybullets_meshes():
    from fondue_cli.backends.sim import ArmSpec, SimBackend, pb
    from fondue_cli.task.model import SceneObject

    objects = [SceneObject("ball", np.array([0.45, 0.0, 0.35]), IDENTITY, {"type": "sphere", "radius": 0.06}),
               SceneObject("crate", np.array([0.5, 0.25, 0.15]), IDENTITY, {"type": "box", "size": [0.12, 0.1, 0.3]}),
               SceneObject("vase", np.array([0.45, -0.25, 0.15]), quat.from_rpy(0.0, 0.8, 0.0),
                           {"type": "cylinder", "radius": 0.05, "height": 0.3})]
    cm = CollisionModel({"a": PandaModel()}, objects)
    gaps = []
    with SimBackend([ArmSpec("a", np.zeros(3), IDENTITY)], objects=objects, table=False) as sim:
        arm = sim.arms[0]
        link_index = {name: i for i, name in arm.link_names.items()}
        bodies = {name: body for body, name in sim.objects.items()}
        rng = np.random.default_rng(12)
        for _ in range(400):
            q = random_q(rng)
            sim.reset(0, q)
            d = cm.distances({"a": q})
            for k, pair in enumerate(cm.pairs):
                if d[k] > 0.15 or not pair.b.startswith("object"):
                    continue
                link, obj = pair.a.split()[-1], pair.b.split("'")[1]
                points = pb.getClosestPoints(arm.body, bodies[obj], 0.5, linkIndexA=link_index[link],
                                             physicsClientId=sim.cid)
                if points:
                    bullet = min(c[8] for c in points)
                    assert d[k] <= bullet + 1e-6, (pair, d[k], bullet)
                    gaps.append(bullet - d[k])
    assert len(gaps) > 300
    assert np.median(gaps) < 0.02  # conservative, not absurdly so (measured: 7 mm)


def test_a_recipe_scene_with_parts_and_the_simulators_world_agree():
    from fondue_cli.backends.sim import pb
    from fondue_cli.recipe.world import RecipeWorld
    from fondue_cli.task.scene import load_scene

    scene = load_scene("tasks/scenes/fonduebot.yaml")
    arms = {name: PandaModel(base=(p, quat.to_matrix(q))) for name, (p, q) in scene.bases.items()}
    cm = CollisionModel(arms, scene.objects.values(), table=Table.of(scene.table))
    shaped = {n for n, o in scene.objects.items() if o.shape is not None}
    assert {b for b in cm.bodies if b.startswith("object")} == {f"object '{n}'" for n in shaped}
    pot = scene.objects["caquelon"]
    handle_shape, handle_at, _ = pot.parts[0]
    handle_centre = pot.position + handle_at
    # configurations of the left arm that come within 10 cm of the pot or its handle
    Q = random_q(np.random.default_rng(13), 5000)
    sweep = cm.sweep({"left": Q, "right": panda.READY_Q}, threshold=0.1, window=1)  # unrelated samples
    cols = [k for k, p in enumerate(cm.pairs) if p.a.startswith("arm 'left'") and p.b == "object 'caquelon'"]
    near = Q[sweep.distances[:, cols].min(1) < 0.1][:40]
    assert len(near) == 40
    checked = 0
    gaps = []
    with RecipeWorld(scene, {"persons": 2}) as world:
        arm = world.arms[0]
        assert arm.name == "left"
        link_index = {name: i for i, name in arm.link_names.items()}
        pot_body = world.bodies["caquelon"]
        for q in near:
            world.reset(0, q)
            d = cm.distances({"left": q, "right": panda.READY_Q})
            for link in LINKS[2:]:
                k = pair_index(cm, f"arm 'left' {link}", "object 'caquelon'")
                pa, qa, r = capsule_world(arms["left"], q, link)
                if d[k] > 0:  # the pot and its handle, each by a search along the capsule's segment
                    pot_ref = along_segment(lambda x: point_cylinder_reference(x - pot.position, 0.1, 0.05), pa, qa)
                    half = 0.5 * np.asarray(handle_shape["size"])
                    handle_ref = along_segment(lambda x, h=half: point_box_reference(x - handle_centre, h), pa, qa)
                    assert abs(d[k] - (min(pot_ref, handle_ref) - r)) < TOL
                    checked += 1
                if d[k] < 0.15:
                    points = pb.getClosestPoints(arm.body, pot_body, 0.5, linkIndexA=link_index[link],
                                                 physicsClientId=world.cid)
                    if points:
                        bullet = min(c[8] for c in points)
                        assert d[k] <= bullet + 1e-6
                        gaps.append(bullet - d[k])
    assert checked > 80 and len(gaps) > 40
    assert np.median(gaps) < 0.02
