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
    ForceSetOutlines,
    ObjectForceSet,
    compute_feasible_force_set,
    force_set_outlines,
    interior_offsets,
    intersect_with_cone,
)
from tendon_grasp_ros.theory.friction import DEFAULT_CONE_FACES, DEFAULT_MU, friction_pyramid
from tendon_grasp_ros.theory.kinematics import check_posture
from tendon_grasp_ros.theory.polytope import (
    SPAN_RTOL,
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
class SupportFrame:
    """How finger force directions map to unit wrench directions, for one or two fingers.

    A wrench direction ``w`` in the span of the grasp wrench set pulls back to the finger
    directions :math:`g_i = A_i^T w`, and :math:`h(w) = \\sum_i h_i(g_i)`. The pull-back
    is one-to-one on the span; its image is every ``g`` with :math:`g \\cdot z = 0`, ``z``
    the null vector of :math:`[A_1 A_2]` (none for one finger), and
    :math:`\\lVert w \\rVert^2 = g^T Q g` with ``Q`` the Gram matrix of
    :math:`\\operatorname{pinv}([A_1 A_2]^T)` (blocks ``gram[i][j]``, 3 x 3).
    """

    null: list[np.ndarray]
    gram: list[list[np.ndarray]]

    @classmethod
    def of(cls, maps: list[np.ndarray]) -> SupportFrame | None:
        """The frame of the wrench maps, ``None`` where the exact route is not proven
        (more than two fingers, or two contacts at one point)."""
        m = len(maps)
        if m not in (1, 2):
            return None
        A = np.hstack(maps)  # 6 x 3m
        _, s, vt = np.linalg.svd(A)
        if int(np.sum(s > SPAN_RTOL * s[0])) != (3 if m == 1 else 5):
            return None
        P = np.linalg.pinv(A.T, rcond=SPAN_RTOL)  # 6 x 3m
        Q = P.T @ P
        gram = [
            [Q[3 * i : 3 * i + 3, 3 * j : 3 * j + 3].copy() for j in range(m)] for i in range(m)
        ]
        null = [] if m == 1 else [vt[-1, :3].copy(), vt[-1, 3:].copy()]
        return cls(null, gram)


def _quad(X: np.ndarray, Q: np.ndarray, Y: np.ndarray | None = None) -> np.ndarray:
    """Batched bilinear forms :math:`x^T Q y` of the rows of ``X`` (K, a, 3) and ``Y``
    (K, b, 3) (default ``X``, then only the diagonal, K x a) with ``Q`` (K, 3, 3)."""
    if Y is None:
        return ((X @ Q) * X).sum(axis=2)
    return (X @ Q) @ Y.mT


def _unit_min(values: np.ndarray, norm2: np.ndarray, axis) -> np.ndarray:
    """Minimum of ``values / sqrt(norm2)`` where ``norm2 > 0``, +inf where there is none."""
    ok = norm2 > 0.0
    ratio = values / np.sqrt(np.where(ok, norm2, 1.0))
    return np.where(ok, ratio, np.inf).min(axis=axis)


def one_finger_inradius(outlines: ForceSetOutlines, gram: np.ndarray) -> float:
    """Inradius of one finger's wrench set: the least support over its face normals."""
    hp, hn = outlines.support_pos, outlines.support_neg
    norm2 = _quad(outlines.normals, gram[None])
    return max(0.0, float(_unit_min(np.minimum(hp, hn), norm2, None)))


@dataclass(frozen=True)
class FingerFrames:
    """The :class:`SupportFrame` parts of G two-finger grasps, finger by finger (K = 2G).

    ``null`` (K, 3) and ``gram`` (K, 3, 3) are each finger's parts ``z_i`` and
    ``gram[i][i]``, ``cross_gram`` (G, 3, 3) each grasp's ``gram[0][1]``; ``edge_map``
    (K, 3, 3) takes an edge direction ``e`` (a row) to :math:`e \\times z_i`, and
    ``edge_gram`` is the Gram matrix in those coordinates.
    """

    null: np.ndarray
    gram: np.ndarray
    cross_gram: np.ndarray
    edge_map: np.ndarray
    edge_gram: np.ndarray

    @classmethod
    def of(cls, frames: list[SupportFrame]) -> FingerFrames:
        null = np.stack([z for f in frames for z in f.null])
        gram = np.stack([f.gram[k][k] for f in frames for k in (0, 1)])
        cross_gram = np.stack([f.gram[0][1] for f in frames])
        X = cross3(np.eye(3)[None, :, :], null[:, None, :])  # rows e_j x z
        return cls(null, gram, cross_gram, X, X @ gram @ X.mT)

    def select(self, grasps: np.ndarray) -> FingerFrames:
        """The frames of the grasps where ``grasps`` (G,) is true."""
        f = np.repeat(grasps, 2)
        return FingerFrames(
            self.null[f], self.gram[f], self.cross_gram[grasps], self.edge_map[f],
            self.edge_gram[f],
        )  # fmt: skip


def two_finger_inradius(outlines: ForceSetOutlines, frames: FingerFrames) -> np.ndarray:
    """Inradius of G two-finger grasp wrench sets from the outlines of their 3-D finger sets.

    ``outlines`` hold the fingers grasp by grasp (K = 2G), ``frames`` their grasps' frames.
    The minimum of the support function over the facet normals of the Minkowski sum (as
    :func:`support_inradius`), each candidate pulled back to the fingers' force space: a
    normal orthogonal to a 2-face of each set has :math:`g_1 = \\alpha n_1`,
    :math:`g_2 = \\beta n_2` with :math:`(\\alpha, \\beta) = (n_2 \\cdot z_2, -n_1 \\cdot z_1)`;
    one orthogonal to the whole first set and an edge ``e`` of the second has
    :math:`g_1 = 0`, :math:`g_2 = e \\times z_2` (and the same the other way round). The
    outlines hold every face normal and edge of the sets among others, and any unit
    direction only bounds the minimum from above, so the minimum over these candidates is
    the exact inradius.
    """
    hp, hn = outlines.support_pos, outlines.support_neg
    N, null, gram = outlines.normals, frames.null, frames.gram
    N1, N2 = N[0::2], N[1::2]
    # Two 2-faces: alpha = n2 . z2 (per column), beta = -n1 . z1 (per row). With
    # c = (h(n) + h(-n)) / 2 and d = (h(n) - h(-n)) / 2, the support at the candidate and
    # its negative is |a| c1 + |b| c2 +- (a d1 + b d2).
    al = (N2 @ null[1::2, :, None])[:, :, 0][:, None, :]
    be = -(N1 @ null[0::2, :, None])[:, :, 0][:, :, None]
    c, d = 0.5 * (hp + hn), 0.5 * (hp - hn)
    low = (
        np.abs(al) * c[0::2, :, None]
        + np.abs(be) * c[1::2, None, :]
        - np.abs(al * d[0::2, :, None] + be * d[1::2, None, :])
    )
    norm2 = (
        al * al * _quad(N1, gram[0::2])[:, :, None]
        + be * be * _quad(N2, gram[1::2])[:, None, :]
        + 2.0 * al * be * _quad(N1, frames.cross_gram, N2)
    )
    faces = _unit_min(low, norm2, (1, 2))
    # One whole set and an edge of the other: g = e x z = e @ edge_map.
    x = (outlines.points_n @ frames.edge_map.mT) @ outlines.edges.mT
    low = np.minimum(x.max(axis=1), -x.min(axis=1))
    edges = _unit_min(low, _quad(outlines.edges, frames.edge_gram), 1).reshape(-1, 2)
    best = np.minimum(faces, edges.min(axis=1))
    if not np.all(np.isfinite(best)):
        raise ValueError("no candidate facet normal of the grasp wrench set")
    return np.maximum(best, 0.0)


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
    pyramids, the wrench maps, the subspace the grasp wrench set spans and the
    :class:`SupportFrame` of its directions) is computed here; :meth:`evaluate` then costs
    only the force sets and the quality, :meth:`grasp_quality` only the quality.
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
        self.frame = SupportFrame.of(self.maps)
        self.finger_frames = (
            FingerFrames.of([self.frame])
            if self.frame is not None and len(geometry) == 2
            else None
        )
        self.inverse_jacobians_t = np.stack([np.linalg.inv(g.jacobian.T) for g in geometry])
        self.cone_face_normals = np.stack([p.face_normals for p in self.pyramids])
        self.cone_edges = np.stack([p.edges for p in self.pyramids])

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
        quality = None
        if basis is self.full_basis:
            quality = self._outline_quality([s.feasible.force_map for s in sets])
        if quality is None:
            quality = support_inradius(sets, self.maps, basis)
        evaluation = GraspEvaluation(sets, self.maps, self.torque_scale_m, basis, 0.0)
        if quality is None:
            quality = evaluation.hull_quality
        object.__setattr__(evaluation, "quality", float(quality))
        return evaluation

    def _outline_quality(self, force_maps: list[np.ndarray]) -> float | None:
        """Exact quality from the fingers' force maps (:func:`two_finger_inradius`), or
        ``None`` where that route does not apply (then :meth:`evaluate` decides)."""
        if self.frame is None or len({M.shape for M in force_maps}) != 1:
            return None
        M = np.stack(force_maps)
        zonotope = interior_offsets(M)
        if not np.all(zonotope[3]):
            return None
        outlines = force_set_outlines(M, self.cone_face_normals, self.cone_edges, zonotope[:3])
        if len(force_maps) == 1:
            return one_finger_inradius(outlines, self.frame.gram[0][0])
        return float(two_finger_inradius(outlines, self.finger_frames)[0])

    def grasp_quality(
        self, moment_arms: list[np.ndarray], max_tensions_n: list[np.ndarray]
    ) -> float:
        """The ``quality`` of :meth:`evaluate` without building the sets and their faces.

        Where a finger's force set is not 3-D (or the grasp has more than two fingers) this
        is :meth:`evaluate`, which raises the same errors.
        """
        maps = []
        for Jit, R, F in zip(self.inverse_jacobians_t, moment_arms, max_tensions_n):
            maps.append(Jit @ (np.asarray(R, dtype=float) * np.asarray(F, dtype=float)))
        quality = self._outline_quality(maps)
        if quality is None:
            return self.evaluate(moment_arms, max_tensions_n).quality
        return quality

    def quality(self, moment_arms: np.ndarray, max_tensions_n: np.ndarray) -> float:
        """Quality when every finger has the same design (R, F_max)."""
        n = len(self.geometry)
        return self.grasp_quality([moment_arms] * n, [max_tensions_n] * n)


class GraspSet:
    """Prepared grasps evaluated together: the quality of each for one design at a time.

    The two-finger grasps (grouped by their pyramids' face count) go through
    :func:`force_set_outlines` and :func:`two_finger_inradius` as one batch; a grasp of
    another kind, or whose finger sets are not 3-D, through its own
    :meth:`GraspModel.grasp_quality`.
    """

    def __init__(self, models: list[GraspModel]) -> None:
        self.models = list(models)
        groups: dict[int, list[int]] = {}
        for i, m in enumerate(self.models):
            if m.frame is not None and len(m.geometry) == 2:
                groups.setdefault(m.cone_faces, []).append(i)
        self._groups = [_GraspBatch([(i, self.models[i]) for i in idx]) for idx in groups.values()]

    def qualities(
        self,
        moment_arms: list[list[np.ndarray]],
        max_tensions_n: list[list[np.ndarray]],
        failed: float | None = None,
    ) -> list[float]:
        """Quality of grasp ``i`` with finger ``k`` built from ``moment_arms[i][k]`` and
        ``max_tensions_n[i][k]``; ``failed`` (if given) where a grasp raises ``ValueError``
        (a rank-deficient force map)."""
        out: list[float | None] = [None] * len(self.models)
        for batch in self._groups:
            for i, q in batch.qualities(moment_arms, max_tensions_n):
                out[i] = q
        for i, q in enumerate(out):
            if q is not None:
                continue
            try:
                out[i] = self.models[i].grasp_quality(moment_arms[i], max_tensions_n[i])
            except ValueError:
                if failed is None:
                    raise
                out[i] = failed
        return out  # type: ignore[return-value]


class _GraspBatch:
    """Two-finger grasps whose pyramids have as many faces, stacked finger by finger."""

    def __init__(self, members: list[tuple[int, GraspModel]]) -> None:
        self.index = np.array([i for i, _ in members])
        models = [m for _, m in members]
        self.jit = np.concatenate([m.inverse_jacobians_t for m in models])
        self.G = np.concatenate([m.cone_face_normals for m in models])
        self.E = np.concatenate([m.cone_edges for m in models])
        self.frames = FingerFrames.of([m.frame for m in models])

    def qualities(self, moment_arms, max_tensions_n) -> list[tuple[int, float]]:
        try:
            W = np.stack(
                [
                    np.asarray(moment_arms[i][k], dtype=float)
                    * np.asarray(max_tensions_n[i][k], dtype=float)
                    for i in self.index
                    for k in (0, 1)
                ]
            )
        except ValueError:  # fingers with different tendon counts: one grasp at a time
            return []
        M = self.jit @ W
        N, b_pos, b_neg, inside = interior_offsets(M)
        ok = inside.reshape(-1, 2).all(axis=1)
        if not np.any(ok):
            return []
        G, E, frames, index = self.G, self.E, self.frames, self.index
        if not np.all(ok):
            f = np.repeat(ok, 2)
            M, N, b_pos, b_neg, G, E = M[f], N[f], b_pos[f], b_neg[f], G[f], E[f]
            frames, index = frames.select(ok), index[ok]
        outlines = force_set_outlines(M, G, E, (N, b_pos, b_neg))
        q = two_finger_inradius(outlines, frames)
        return list(zip(index.tolist(), q.tolist()))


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
