"""Grasp wrench sets, quality, volume and dimension."""

import itertools

import numpy as np
import pytest

from tendon_grasp_ros.design.study import evaluate_design, grasp_contacts, load_study
from tendon_grasp_ros.theory import FingerContact, evaluate_grasp, moment_arm_matrix
from tendon_grasp_ros.theory.tendons import LARGE_PULLEY_M, SMALL_PULLEY_M

PAIRS = np.array([[1, -1, 0, 0, 0, 0], [0, 0, 1, -1, 0, 0], [0, 0, 0, 0, 1, -1]])
NAIVE_2N = np.array([[1, -1, 1, -1, 1, -1], [0, 0, 1, -1, 1, -1], [0, 0, 0, 0, 1, -1]])


def rotation(axis, angle):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


@pytest.fixture(scope="module")
def study():
    return load_study()


def test_six_thin_cones_make_a_box():
    # Six fingers at the object centre pushing along +-x, +-y, +-z with almost no friction:
    # each object force set is (nearly) the segment [0, a n], and their sum the cube
    # [-a, a]^3, whose inradius is a.
    r, F = 0.01, 10.0
    a = r * F
    R = moment_arm_matrix(PAIRS, r)
    normals = np.vstack([np.eye(3), -np.eye(3)])
    contacts = [FingerContact(np.eye(3), R, np.full(6, F), np.zeros(3), n) for n in normals]
    ev = evaluate_grasp(contacts, mu=1e-6, cone_faces=4, torque_scale_m=0.02)
    assert ev.dimension == 3
    assert ev.quality == pytest.approx(a, rel=1e-4)
    assert ev.volume == pytest.approx((2 * a) ** 3, rel=1e-4)


def test_one_contact_has_quality_zero():
    R = moment_arm_matrix(PAIRS, 0.01)
    c = FingerContact(np.eye(3), R, np.full(6, 10.0), [0.02, 0, 0], [-1, 0, 0])
    ev = evaluate_grasp([c])
    assert ev.dimension == 3
    assert ev.quality == 0.0  # the apex of the cone is on the boundary
    assert ev.volume > 0


def test_two_contacts_span_five_dimensions(study):
    for name, ev in evaluate_design(study).items():
        assert ev.dimension == 5, name
        p1, p2 = (
            p.point_m for p in study.grasps[[g.name for g in study.grasps].index(name)].placements
        )
        d = p2 - p1
        L = ev.torque_scale_m
        # The one wrench direction two point contacts cannot produce: torque about the line
        # through them, n = [-(d x p1), L d] in scaled coordinates.
        nu = np.concatenate([-np.cross(d, p1), L * d])
        assert np.allclose(ev.basis.T @ nu / np.linalg.norm(nu), 0, atol=1e-9)
        assert np.allclose(ev.vertices @ nu, 0, atol=1e-9)


def test_support_quality_matches_the_hull(study):
    for ev in evaluate_design(study).values():
        assert ev.quality == pytest.approx(ev.hull_quality, rel=1e-9, abs=1e-12)
        assert ev.quality > 0


def scaled(c: FingerContact, k: float) -> FingerContact:
    return FingerContact(
        c.jacobian, c.moment_arms, k * c.max_tensions_n, c.point_m, c.normal, c.tangent
    )


def test_scaling_tensions_scales_quality(study):
    g = study.grasps[0]
    contacts = grasp_contacts(study, g, study.selected)
    base = evaluate_grasp(contacts)
    k = 2.5
    ev = evaluate_grasp([scaled(c, k) for c in contacts])
    assert ev.quality == pytest.approx(k * base.quality, rel=1e-9)
    assert ev.volume == pytest.approx(k**5 * base.volume, rel=1e-6)


def test_reordering_tendons_changes_nothing(study):
    g = study.grasps[1]
    contacts = grasp_contacts(study, g, study.selected)
    perm = np.array([4, 0, 5, 2, 1, 3])
    shuffled = [
        FingerContact(
            c.jacobian, c.moment_arms[:, perm], c.max_tensions_n[perm], c.point_m, c.normal
        )
        for c in contacts
    ]
    a, b = evaluate_grasp(contacts), evaluate_grasp(shuffled)
    assert b.quality == pytest.approx(a.quality, rel=1e-9)
    assert b.volume == pytest.approx(a.volume, rel=1e-6)


def test_rigid_rotation_leaves_quality_unchanged(study):
    g = study.grasps[0]
    contacts = grasp_contacts(study, g, study.selected)
    tangents = [np.cross(c.normal, [0.0, 0.3, 1.0]) for c in contacts]
    fixed = [
        FingerContact(c.jacobian, c.moment_arms, c.max_tensions_n, c.point_m, c.normal, t)
        for c, t in zip(contacts, tangents)
    ]
    Q = rotation([0.3, -0.5, 0.8], 1.1)
    turned = [
        FingerContact(
            Q @ c.jacobian, c.moment_arms, c.max_tensions_n, Q @ c.point_m, Q @ c.normal, Q @ t
        )
        for c, t in zip(contacts, tangents)
    ]
    a, b = evaluate_grasp(fixed), evaluate_grasp(turned)
    assert b.quality == pytest.approx(a.quality, rel=1e-9)
    assert b.volume == pytest.approx(a.volume, rel=1e-6)


def test_quality_grows_and_converges_with_cone_faces(study):
    contacts = grasp_contacts(study, study.grasps[0], study.selected)
    tangents = [np.cross(c.normal, [0.0, 0.0, 1.0]) for c in contacts]
    contacts = [
        FingerContact(c.jacobian, c.moment_arms, c.max_tensions_n, c.point_m, c.normal, t)
        for c, t in zip(contacts, tangents)
    ]
    q = [evaluate_grasp(contacts, cone_faces=m).quality for m in (4, 8, 16, 32, 64, 128)]
    # Doubling the faces keeps every edge, so each pyramid contains the one before.
    assert all(b >= a - 1e-12 for a, b in itertools.pairwise(q))
    assert abs(q[-1] - q[-2]) / q[-1] < 2e-3
    assert q[0] < q[-1]


def test_no_contacts_and_bad_scale():
    with pytest.raises(ValueError, match="at least one"):
        evaluate_grasp([])
    R = moment_arm_matrix(PAIRS, 0.01)
    c = FingerContact(np.eye(3), R, np.full(6, 1.0), np.zeros(3), [0, 0, 1])
    with pytest.raises(ValueError, match="torque_scale_m"):
        evaluate_grasp([c])
    with pytest.raises(ValueError, match="torque_scale_m"):
        evaluate_grasp([c], torque_scale_m=-1.0)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"jacobian": np.zeros((3, 3))}, "singular"),
        ({"moment_arms": np.zeros((2, 6))}, "3 x n"),
        ({"max_tensions_n": np.full(5, 1.0)}, "5 entries"),
        ({"max_tensions_n": np.array([1, 1, 1, 1, 1, -1.0])}, "positive"),
        ({"normal": np.zeros(3)}, "normal"),
    ],
)
def test_finger_contact_validation(kwargs, match):
    args = {
        "jacobian": np.eye(3),
        "moment_arms": moment_arm_matrix(PAIRS, 0.01),
        "max_tensions_n": np.full(6, 1.0),
        "point_m": np.zeros(3),
        "normal": [0, 0, 1.0],
    }
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        FingerContact(**args)


def random_contact(rng, side):
    n_t = int(rng.integers(4, 7))
    signs = np.zeros((3, n_t))
    for j in range(3):
        cols = rng.permutation(n_t)[: max(2, n_t - j)]
        signs[j, cols] = rng.choice([-1, 1], size=len(cols))
        signs[j, cols[:2]] = [1, -1]
    radii = np.where(rng.random((3, n_t)) < 0.5, LARGE_PULLEY_M, SMALL_PULLEY_M)
    F = rng.dirichlet(np.ones(n_t)) * 60.0 + 0.5
    J = rng.normal(scale=0.04, size=(3, 3))
    while abs(np.linalg.det(J)) < 1e-6:
        J = rng.normal(scale=0.04, size=(3, 3))
    p = np.array([side * 0.02, 0.0, 0.0]) + rng.normal(scale=0.005, size=3)
    n = -p / np.linalg.norm(p) + rng.normal(scale=0.15, size=3)
    return FingerContact(J, moment_arm_matrix(signs, radii), F, p, n)


def test_support_method_matches_hull_on_random_designs():
    rng = np.random.default_rng(20131)
    positive, checked = 0, 0
    while checked < 1000:
        try:
            contacts = [random_contact(rng, -1), random_contact(rng, 1)]
            ev = evaluate_grasp(
                contacts, mu=float(rng.uniform(0.3, 1.0)), cone_faces=int(rng.integers(4, 10))
            )
        except ValueError:  # a random routing of rank < 3
            continue
        checked += 1
        positive += ev.quality > 0
        # Qhull merges nearly coplanar facets of the 5-D sum, which moves them by up to
        # ~1e-7 relative; the support figure is exact at each candidate normal.
        assert ev.quality == pytest.approx(ev.hull_quality, rel=1e-6, abs=1e-9)
    assert positive > 100  # the check covers force-closure grasps, not only zeros


def test_batched_study_fitness_matches_the_hull_route(study):
    # StudyFitness evaluates its grasps as one batch; every design here goes through it
    # (or falls back to the hull where a finger set is not 3-D) and is checked against the
    # support over the Qhull sets and the hull's own facets.
    from tendon_grasp_ros.design.rig_losses import RigLosses
    from tendon_grasp_ros.design.study import StudyFitness, grasp_models
    from tendon_grasp_ros.theory.force_sets import interior_offsets
    from tendon_grasp_ros.theory.grasp import support_inradius
    from tendon_grasp_ros.theory.routing_enumeration import enumerate_routings

    rng = np.random.default_rng(44)
    losses = RigLosses(base_efficiency=0.9, per_joint_efficiency=0.8)
    routings = [S for f in ("N+1", "N+2", "2N") for S in enumerate_routings(f)]
    batched = 0
    for lossy in (None, losses):
        fitness, models = StudyFitness(study, lossy), grasp_models(study, lossy)
        for k in range(100):
            S = routings[rng.integers(len(routings))] if k % 10 else rng.choice([-1, 1], (3, 5))
            radii = np.where(rng.random(S.shape) < 0.5, LARGE_PULLEY_M, SMALL_PULLEY_M)
            R = moment_arm_matrix(S, radii)
            F = rng.dirichlet(np.ones(S.shape[1])) * 60.0 + 0.01
            got = fitness.qualities(R, F)
            batched += bool(interior_offsets((R * F)[None])[3][0])  # the batch's own route
            for name, model in models.items():
                Rs = [R] * 2
                if lossy is not None:
                    Rs = [R * lossy.efficiencies(None, R, i) for i in range(2)]
                try:
                    ev = model.evaluate(Rs, [F, F])
                except ValueError:
                    assert got[name] == 0.0
                    continue
                ref = support_inradius(ev.object_force_sets, model.maps, ev.basis)
                ref = ev.hull_quality if ref is None else ref
                assert got[name] == pytest.approx(ref, rel=1e-9, abs=1e-12)
                assert got[name] == pytest.approx(ev.hull_quality, rel=1e-6, abs=1e-9)
    assert batched > 150  # most designs took the batched route, not the fallback


def test_grasp_set_mixes_batched_and_fallback_grasps(study):
    # Different designs per grasp: one whose origin is inside its zonotopes (batched), one
    # whose tendons all pull one way in some direction (its own route), one rank-deficient.
    from tendon_grasp_ros.design.study import grasp_models
    from tendon_grasp_ros.theory.grasp import GraspSet

    models = list(grasp_models(study).values())
    good = moment_arm_matrix(NAIVE_2N, LARGE_PULLEY_M)
    one_sided = moment_arm_matrix(np.array([[1, 1, 1, -1], [0, 1, -1, 1], [0, 0, 1, -1]]))
    flat = moment_arm_matrix(np.array([[1, -1, 1, -1], [1, -1, 1, -1], [0, 0, 1, -1]]))
    grasps = GraspSet(models + models)
    designs = [good, one_sided, one_sided, good]
    R = [[D, D] for D in designs]
    F = [[np.full(D.shape[1], 10.0)] * 2 for D in designs]
    got = grasps.qualities(R, F)
    for q, m, D in zip(got, models + models, designs):
        ev = m.evaluate([D, D], [np.full(D.shape[1], 10.0)] * 2)
        assert q == pytest.approx(ev.hull_quality, rel=1e-6, abs=1e-12)
    assert got[0] > 0 and got[3] > 0
    with pytest.raises(ValueError, match="rank"):
        grasps.qualities([[flat, flat]] * 4, [[np.full(4, 10.0)] * 2] * 4)
    assert (
        grasps.qualities([[flat, flat]] * 4, [[np.full(4, 10.0)] * 2] * 4, failed=0.0) == [0.0] * 4
    )
