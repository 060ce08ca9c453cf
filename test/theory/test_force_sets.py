"""Moment arms, feasible force sets and their intersection with the friction pyramid."""

import numpy as np
import pytest

from tendon_grasp_ros.theory import (
    compute_feasible_force_set,
    friction_pyramid,
    intersect_with_cone,
    moment_arm_matrix,
    solve_tensions,
)
from tendon_grasp_ros.theory.tendons import LARGE_PULLEY_M, SMALL_PULLEY_M, fingertip_force

# One antagonist pair per joint: with J = I the force set is the cube [-rF, rF]^3.
PAIRS = np.array([[1, -1, 0, 0, 0, 0], [0, 0, 1, -1, 0, 0], [0, 0, 0, 0, 1, -1]])


def rows_match(A, B, tol=1e-9):
    A, B = np.atleast_2d(A), np.atleast_2d(B)
    return len(A) == len(B) and all(np.min(np.linalg.norm(B - a, axis=1)) < tol for a in A)


def test_moment_arms_from_signs_and_radii():
    S = np.array([[1, -1, 1], [0, 1, -1], [0, 0, 1]])
    radii = np.array([["L", "S", "L"]] * 3)
    r = np.where(radii == "L", LARGE_PULLEY_M, SMALL_PULLEY_M)
    R = moment_arm_matrix(S, r)
    assert R[0, 1] == pytest.approx(-0.0044) and R[2, 2] == pytest.approx(0.008)
    assert R[1, 0] == 0.0


def test_bad_sign_entry_rejected():
    with pytest.raises(ValueError, match="-1, 0 or \\+1"):
        moment_arm_matrix(np.array([[1, 2, 0]]))


def test_cube_force_set_by_hand():
    r, F = 0.01, 10.0
    ffs = compute_feasible_force_set(np.eye(3), moment_arm_matrix(PAIRS, r), np.full(6, F))
    a = r * F
    corners = np.array([[x, y, z] for x in (-a, a) for y in (-a, a) for z in (-a, a)])
    assert rows_match(ffs.vertices_n, corners)
    assert len(ffs.facet_normals) == 6  # coplanar triangles merged into the 6 faces
    assert len(ffs.faces.edges) == 12
    # Each vertex: for every joint, exactly the tendon pulling its way at F, the other slack.
    for v, t in zip(ffs.vertices_n, ffs.tensions_n):
        assert np.allclose(fingertip_force(np.eye(3), moment_arm_matrix(PAIRS, r), t), v)
        assert set(np.round(t, 9)) <= {0.0, F}


def test_vertex_tensions_reproduce_vertices():
    S = np.array([[1, -1, 1, -1], [0, 1, -1, 1], [0, 0, 1, -1]])
    J = np.array([[0.05, 0.01, 0.0], [0.0, 0.04, 0.02], [0.01, 0.0, 0.03]])
    R = moment_arm_matrix(S)
    ffs = compute_feasible_force_set(J, R, np.array([15.0, 12.0, 20.0, 13.0]))
    assert np.allclose(fingertip_force(J, R, ffs.tensions_n), ffs.vertices_n)
    assert np.all(ffs.contains(ffs.vertices_n))


def test_rank_deficient_routing_is_an_error():
    S = np.array([[1, -1, 1, -1], [1, -1, 1, -1], [0, 0, 1, -1]])
    with pytest.raises(ValueError, match="rank 2"):
        compute_feasible_force_set(np.eye(3), moment_arm_matrix(S), np.full(4, 10.0))


def test_cone_cut_of_the_cube_by_hand():
    r, F = 0.01, 10.0
    a = r * F
    ffs = compute_feasible_force_set(np.eye(3), moment_arm_matrix(PAIRS, r), np.full(6, F))
    # Four faces with edges along +-x and +-y: the cut is a pyramid on the diamond
    # |x| + |y| <= mu z at the top face z = a.
    pyr = friction_pyramid([0, 0, 1], mu=0.5, faces=4, tangent=[1, 0, 0])
    ofs = intersect_with_cone(ffs, pyr)
    expected = [[0, 0, 0], [a / 2, 0, a], [-a / 2, 0, a], [0, a / 2, a], [0, -a / 2, a]]
    assert ofs.dimension == 3
    assert rows_match(ofs.vertices_n, np.array(expected))
    R = moment_arm_matrix(PAIRS, r)
    assert np.allclose(fingertip_force(np.eye(3), R, ofs.tensions_n), ofs.vertices_n)
    # Least total tension: the vertex (a/2, 0, a) needs tendon 1 at F/2 and tendon 5 at F.
    i = int(np.argmin(np.linalg.norm(ofs.vertices_n - [a / 2, 0, a], axis=1)))
    assert np.allclose(ofs.tensions_n[i], [F / 2, 0, 0, 0, F, 0])
    assert np.all(ofs.tensions_n >= 0) and np.all(ofs.tensions_n <= F + 1e-9)


def test_cut_vertices_lie_in_both_sets():
    S = np.array([[1, -1, 1, -1, 1, -1], [0, 0, 1, -1, 1, -1], [0, 0, 0, 0, 1, -1]])
    J = np.array([[0.0, -0.07, -0.04], [0.03, 0.0, 0.0], [0.0, 0.03, -0.007]])
    ffs = compute_feasible_force_set(J, moment_arm_matrix(S), np.full(6, 10.0))
    pyr = friction_pyramid([1.0, 0.2, -0.1], mu=0.5, faces=8)
    ofs = intersect_with_cone(ffs, pyr)
    assert np.all(ffs.contains(ofs.vertices_n))
    assert np.all(pyr.contains(ofs.vertices_n, 1e-9))
    # The apex is always a vertex: zero force with every tendon slack.
    assert np.any(np.all(np.abs(ofs.vertices_n) < 1e-12, axis=1))


def test_tensions_of_an_outside_force_rejected():
    ffs = compute_feasible_force_set(np.eye(3), moment_arm_matrix(PAIRS, 0.01), np.full(6, 1.0))
    with pytest.raises(ValueError, match="outside the feasible force set"):
        solve_tensions(ffs, np.array([1.0, 0.0, 0.0]))
