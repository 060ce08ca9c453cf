"""Grasp wrench set of a multi-finger grasp and its quality (seed paper Sec. 2.2).

Each finger applies a force :math:`f_i` from its feasible object force set at the contact
point :math:`p_i` (object frame), i.e. the object wrench

.. math:: w_i = \\begin{bmatrix} f_i \\\\ (p_i \\times f_i) / L \\end{bmatrix},

with ``L`` the torque-scaling length (default: the largest contact radius, as GraspIt
scales by the object's radius), so that forces and scaled torques share the unit N. The
grasp wrench set is the Minkowski sum of the fingers' object wrench sets (footnote 3 of
the paper: every vertex of one set with every vertex of the other). Its quality is the
radius of the largest origin-centred ball inside it (Ferrari & Canny). Two point contacts
never resist a torque about the line through them, so the set spans only 5 of the 6
wrench dimensions: hull, quality and volume are computed in the subspace the set spans,
whose dimension is reported.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from itertools import product

import numpy as np

from tendon_grasp_ros.theory.force_sets import (
    ObjectForceSet,
    compute_feasible_force_set,
    intersect_with_cone,
)
from tendon_grasp_ros.theory.friction import DEFAULT_CONE_FACES, DEFAULT_MU, friction_pyramid
from tendon_grasp_ros.theory.kinematics import check_posture
from tendon_grasp_ros.theory.polytope import (
    cross3,
    generalized_cross,
    hull_in_span,
    inradius_from_hull,
    span_basis,
)

#: Candidate normals shorter than this (from unit direction vectors) are dependent sets.
NORMAL_TOL = 1e-9


@dataclass(frozen=True)
class FingerContact:
    """One finger at one contact, everything in the object frame.

    Parameters
    ----------
    jacobian : (3, 3) fingertip Jacobian, object frame (m/rad).
    moment_arms : (3, n) moment-arm matrix R (m).
    max_tensions_n : (n,) maximal tendon tensions :math:`F_{max}` (N).
    point_m : (3,) contact point (m).
    normal : (3,) contact normal pointing into the object (normalised here).
    tangent : optional (3,) reference tangent for the first friction-pyramid edge.
    """

    jacobian: np.ndarray
    moment_arms: np.ndarray
    max_tensions_n: np.ndarray
    point_m: np.ndarray
    normal: np.ndarray
    tangent: np.ndarray | None = None

    def __post_init__(self) -> None:
        J = np.asarray(self.jacobian, dtype=float)
        R = np.atleast_2d(np.asarray(self.moment_arms, dtype=float))
        F = np.atleast_1d(np.asarray(self.max_tensions_n, dtype=float))
        p = np.asarray(self.point_m, dtype=float)
        nrm = np.asarray(self.normal, dtype=float)
        check_posture(J)
        if R.ndim != 2 or R.shape[0] != 3:
            raise ValueError(f"moment_arms must be 3 x n (joints x tendons), got shape {R.shape}")
        if F.shape != (R.shape[1],):
            raise ValueError(
                f"max_tensions_n has {F.size} entries, the routing has {R.shape[1]} tendons"
            )
        if not np.all(np.isfinite(F)) or np.any(F <= 0):
            raise ValueError(f"max tensions must be positive and finite (N), got {F.tolist()}")
        if p.shape != (3,) or nrm.shape != (3,):
            raise ValueError("point_m and normal must be 3-vectors in the object frame")
        norm = np.linalg.norm(nrm)
        if not norm > 0 or not np.isfinite(norm):
            raise ValueError("contact normal is zero; give a unit vector pointing into the object")
        for name, value in (
            ("jacobian", J),
            ("moment_arms", R),
            ("max_tensions_n", F),
            ("point_m", p),
            ("normal", nrm / norm),
        ):
            object.__setattr__(self, name, value)


def object_wrench_map(point_m: np.ndarray, torque_scale_m: float) -> np.ndarray:
    """The 6 x 3 map :math:`f \\mapsto [f, (p \\times f)/L]`."""
    px, py, pz = np.asarray(point_m, dtype=float)
    skew = np.array([[0.0, -pz, py], [pz, 0.0, -px], [-py, px, 0.0]])
    return np.vstack([np.eye(3), skew / torque_scale_m])


@dataclass(frozen=True)
class GraspEvaluation:
    """The grasp wrench set of one grasp, its quality, volume and dimension.

    ``quality`` is computed from the support function (see :func:`support_inradius`);
    ``volume`` and ``vertices`` from the hull in the spanned subspace, on first use.
    """

    object_force_sets: list[ObjectForceSet]
    wrench_maps: list[np.ndarray]
    torque_scale_m: float
    basis: np.ndarray
    quality: float

    @property
    def dimension(self) -> int:
        """Dimension of the subspace the grasp wrench set spans (5 for two contacts)."""
        return int(self.basis.shape[1])

    @cached_property
    def finger_wrench_vertices(self) -> list[np.ndarray]:
        """Vertices (k_i x 6) of each finger's object wrench set."""
        return [s.vertices_n @ A.T for s, A in zip(self.object_force_sets, self.wrench_maps)]

    @cached_property
    def _hull(self):
        return hull_in_span(minkowski_sum(self.finger_wrench_vertices), self.basis)

    @cached_property
    def vertices(self) -> np.ndarray:
        """Vertices (k x 6) of the grasp wrench set, in wrench coordinates [N, N]."""
        pts = minkowski_sum(self.finger_wrench_vertices)
        if self._hull is None:
            return pts
        return pts[self._hull.vertices]

    @cached_property
    def volume(self) -> float:
        """Volume of the grasp wrench set in its spanned subspace (N^dimension)."""
        return 0.0 if self._hull is None else float(self._hull.volume)

    @cached_property
    def hull_quality(self) -> float:
        """The quality from the facets of the Qhull hull: a cross-check of ``quality``."""
        if self._hull is None:
            return 0.0
        return inradius_from_hull(self._hull)


def minkowski_sum(vertex_sets: list[np.ndarray]) -> np.ndarray:
    """All sums of one vertex from each set (rows)."""
    out = vertex_sets[0]
    for V in vertex_sets[1:]:
        out = (out[:, None, :] + V[None, :, :]).reshape(-1, V.shape[1])
    return out


def _face_directions(ofs: ObjectForceSet, B: np.ndarray, dim: int) -> np.ndarray:
    """Direction sets (count, dim, d) of the faces of dimension ``dim`` of one finger set."""
    if dim == 3:
        return B.T[None, :, :]
    if dim == 1:
        return (ofs.edge_directions() @ B.T)[:, None, :]
    if dim == 2:
        normals = ofs.faces.normals
        # Two in-plane directions per face: n x a and n x (n x a), a off the normal.
        a = np.eye(3)[np.argmin(np.abs(normals), axis=1)]
        t1 = cross3(normals, a)
        t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
        t2 = cross3(normals, t1)
        return np.stack([t1 @ B.T, t2 @ B.T], axis=1)
    raise ValueError(f"no faces of dimension {dim}")


def support_inradius(
    sets: list[ObjectForceSet], maps: list[np.ndarray], basis: np.ndarray
) -> float | None:
    """Inradius of the Minkowski sum from its support function, without building its hull.

    The largest origin-centred ball has radius :math:`\\min_{\\lVert u \\rVert = 1} h(u)`,
    :math:`h = \\sum_i h_i`, attained at a facet normal of the sum; every facet of a
    Minkowski sum is a sum of faces :math:`F_i` of the summands whose directions span a
    hyperplane, so its normal is orthogonal to face directions whose dimensions add up to
    ``d - 1`` (for two 3-D sets in 5-D: two 2-faces, or one whole set and an edge of the
    other). Evaluating ``h`` at every such candidate (both signs) gives the exact minimum;
    any other unit direction only gives an upper bound. Returns ``None`` where this route
    is not proven (a finger set that is not 3-D, more than two fingers, or a spanned
    dimension other than 3 or 5); the caller then uses the hull.
    """
    d = basis.shape[1]
    if any(s.dimension != 3 for s in sets) or (len(sets), d) not in ((1, 3), (2, 5)):
        return None
    Bs = [basis.T @ A for A in maps]  # d x 3 each
    pts = [s.vertices_n @ B.T for s, B in zip(sets, Bs)]
    candidates = []
    for dims in product(range(4), repeat=len(sets)):
        if sum(dims) != d - 1:
            continue
        groups = [_face_directions(s, B, k) for s, B, k in zip(sets, Bs, dims) if k > 0]
        combo = groups[0]
        for g in groups[1:]:
            combo = np.concatenate(
                [np.repeat(combo, len(g), axis=0), np.tile(g, (len(combo), 1, 1))], axis=1
            )
        combo = combo / np.linalg.norm(combo, axis=2, keepdims=True)
        candidates.append(generalized_cross(combo))
    U = np.vstack(candidates)
    norms = np.linalg.norm(U, axis=1)
    ok = norms > NORMAL_TOL
    if not np.any(ok):
        return None
    U = U[ok] / norms[ok, None]
    proj = [P @ U.T for P in pts]
    h_pos = sum(np.max(x, axis=0) for x in proj)  # h(u)
    h_neg = sum(np.max(-x, axis=0) for x in proj)  # h(-u)
    return max(0.0, float(min(h_pos.min(), h_neg.min())))


@dataclass(frozen=True)
class ContactGeometry:
    """Where and how a finger touches the object, independent of its design."""

    jacobian: np.ndarray
    point_m: np.ndarray
    normal: np.ndarray
    tangent: np.ndarray | None = None


class GraspModel:
    """A grasp's fixed geometry, prepared once to evaluate many finger designs quickly.

    Everything that does not depend on the design (the inverse Jacobians, the friction
    pyramids, the wrench maps and the subspace the grasp wrench set spans) is computed here;
    :meth:`evaluate` then costs only the force sets and the quality.
    """

    def __init__(
        self,
        geometry: list[ContactGeometry],
        mu: float = DEFAULT_MU,
        cone_faces: int = DEFAULT_CONE_FACES,
        torque_scale_m: float | None = None,
    ) -> None:
        if not geometry:
            raise ValueError("a grasp needs at least one finger contact")
        if torque_scale_m is None:
            torque_scale_m = max(float(np.linalg.norm(g.point_m)) for g in geometry)
            if torque_scale_m <= 0:
                raise ValueError(
                    "all contacts are at the object origin; give torque_scale_m explicitly"
                )
        elif not torque_scale_m > 0:
            raise ValueError(f"torque_scale_m must be > 0 (m), got {torque_scale_m}")
        self.geometry = list(geometry)
        self.mu, self.cone_faces = float(mu), int(cone_faces)
        self.torque_scale_m = float(torque_scale_m)
        self.pyramids = [friction_pyramid(g.normal, mu, cone_faces, g.tangent) for g in geometry]
        self.maps = [object_wrench_map(g.point_m, self.torque_scale_m) for g in geometry]
        # Each finger's wrench set spans the range of its map when its force set is 3-D.
        self.full_basis = span_basis(np.hstack(self.maps).T)

    def evaluate(self, moment_arms: list[np.ndarray], max_tensions_n: list[np.ndarray]):
        """Evaluate with finger ``i`` built from ``moment_arms[i]`` and ``max_tensions_n[i]``."""
        sets = []
        for g, pyr, R, F in zip(self.geometry, self.pyramids, moment_arms, max_tensions_n):
            ffs = compute_feasible_force_set(g.jacobian, R, F)
            sets.append(intersect_with_cone(ffs, pyr))
        if all(s.dimension == 3 for s in sets):
            basis = self.full_basis
        else:  # a flat finger set: the sum spans less
            basis = span_basis(np.vstack([s.vertices_n @ A.T for s, A in zip(sets, self.maps)]))
        quality = support_inradius(sets, self.maps, basis)
        evaluation = GraspEvaluation(sets, self.maps, self.torque_scale_m, basis, 0.0)
        if quality is None:
            quality = evaluation.hull_quality
        object.__setattr__(evaluation, "quality", float(quality))
        return evaluation

    def quality(self, moment_arms: np.ndarray, max_tensions_n: np.ndarray) -> float:
        """Quality when every finger has the same design (R, F_max)."""
        n = len(self.geometry)
        return self.evaluate([moment_arms] * n, [max_tensions_n] * n).quality


def evaluate_grasp(
    contacts: list[FingerContact],
    mu: float = DEFAULT_MU,
    cone_faces: int = DEFAULT_CONE_FACES,
    torque_scale_m: float | None = None,
) -> GraspEvaluation:
    """Grasp wrench set and quality of fingers at their contacts.

    Parameters
    ----------
    contacts : the fingers, each a :class:`FingerContact` in the object frame.
    mu : Coulomb friction coefficient (0.5 in the paper).
    cone_faces : faces of the inscribed friction pyramid (8, as GraspIt).
    torque_scale_m : torque-scaling length ``L``; default the largest contact radius.
    """
    geometry = [ContactGeometry(c.jacobian, c.point_m, c.normal, c.tangent) for c in contacts]
    model = GraspModel(geometry, mu, cone_faces, torque_scale_m)
    return model.evaluate([c.moment_arms for c in contacts], [c.max_tensions_n for c in contacts])
