"""Feasible force sets of a tendon-driven finger and their intersection with friction.

The feasible force set (seed paper Sec. 2.2, Valero-Cuevas 2005) is the zonotope

.. math:: Z = \\{ f = M a : a \\in [0,1]^n \\},\\qquad M = J^{-T} R F_0,

the image of the unit cube of tendon activations. Every vertex of ``Z`` is the image of one
cube corner, so its tensions :math:`F_0 a` are unique. The feasible object force set is
``Z`` cut by the friction pyramid of the contact; a vertex made by the cut is not a corner,
and many tension vectors produce it: we report the one of least total tension (a linear
program), the cheapest way for the motors to make that force.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy.optimize import linprog, lsq_linear
from scipy.spatial import QhullError

from tendon_grasp_ros.theory.friction import FrictionPyramid
from tendon_grasp_ros.theory.polytope import Faces3D, faces_3d, span_basis, unique_points
from tendon_grasp_ros.theory.tendons import force_map

#: Relative tolerance (to the largest force) for geometric tests on force sets.
FORCE_RTOL = 1e-9
#: Largest relative residual accepted when solving for the tensions of a force.
TENSION_RESIDUAL_RTOL = 1e-6


def cube_corners(n: int) -> np.ndarray:
    """All 2^n corners of the unit cube; row ``i`` has ``a_k = (i >> k) & 1``."""
    i = np.arange(2**n)[:, None]
    return ((i >> np.arange(n)) & 1).astype(float)


@dataclass(frozen=True)
class FeasibleForceSet:
    """The zonotope ``Z`` of fingertip forces (N) and the tensions (N) of its vertices."""

    force_map: np.ndarray
    max_tensions_n: np.ndarray
    vertices_n: np.ndarray
    tensions_n: np.ndarray
    faces: Faces3D
    points_n: np.ndarray = field(repr=False)

    @property
    def facet_normals(self) -> np.ndarray:
        """Unit outward normals ``A`` of the H-representation ``A f <= b``."""
        return self.faces.normals

    @property
    def facet_offsets_n(self) -> np.ndarray:
        """Offsets ``b`` (N) of the H-representation ``A f <= b``."""
        return self.faces.offsets

    def edge_segments(self) -> np.ndarray:
        """True edges as (m, 2, 3) end points (N)."""
        return self.points_n[self.faces.edges]

    def contains(self, f: np.ndarray) -> np.ndarray:
        """True where the force(s) ``f`` lie in the set."""
        f = np.atleast_2d(f)
        tol = FORCE_RTOL * max(1.0, float(np.max(np.abs(self.vertices_n))))
        return np.all(f @ self.facet_normals.T <= self.facet_offsets_n + tol, axis=1)


def compute_feasible_force_set(
    J: np.ndarray, R: np.ndarray, max_tensions_n: np.ndarray
) -> FeasibleForceSet:
    """Zonotope of fingertip forces for Jacobian ``J`` (3x3), moment arms ``R`` (3 x n, m)."""
    F0 = np.asarray(max_tensions_n, dtype=float)
    R = np.asarray(R, dtype=float)
    M = force_map(J, R, F0)
    corners = cube_corners(R.shape[1])
    points = corners @ M.T
    try:
        faces = faces_3d(points)
    except QhullError as err:
        rank = np.linalg.matrix_rank(M)
        raise ValueError(
            f"the moment-arm matrix has rank {rank} < 3: the tendons cannot make force in every"
            " direction; use a routing with full row rank"
        ) from err
    idx = faces.vertex_index
    return FeasibleForceSet(M, F0, points[idx], corners[idx] * F0, faces, points)


@dataclass(frozen=True)
class ObjectForceSet:
    """Feasible object force set: the forces (N) a fingertip can apply inside its cone.

    ``vertices_n`` are its vertices; ``tensions_n`` (computed on first use) the tendon
    tensions that produce each one (exact for zonotope vertices, least total tension for
    vertices made by the cut). ``faces`` is ``None`` when the set is not 3-dimensional.
    """

    feasible: FeasibleForceSet
    pyramid: FrictionPyramid
    vertices_n: np.ndarray
    corner_tensions_n: np.ndarray = field(repr=False)
    faces: Faces3D | None
    dimension: int

    @cached_property
    def tensions_n(self) -> np.ndarray:
        """Tendon tensions (N), one row per vertex, that produce ``vertices_n``."""
        out = self.corner_tensions_n.copy()
        for i in np.nonzero(np.isnan(out[:, 0]))[0]:
            out[i] = solve_tensions(self.feasible, self.vertices_n[i])
        return out

    def edge_directions(self) -> np.ndarray:
        """Unit direction of every true edge (m, 3)."""
        if self.faces is None:
            return np.zeros((0, 3))
        d = self.vertices_n[self.faces.edges[:, 1]] - self.vertices_n[self.faces.edges[:, 0]]
        return d / np.linalg.norm(d, axis=1, keepdims=True)


def solve_tensions(ffs: FeasibleForceSet, f: np.ndarray) -> np.ndarray:
    """Tensions in ``[0, F_max]`` of least total that produce the fingertip force ``f``.

    Solves :math:`\\min \\sum_i t_i` s.t. :math:`J^{-T} R t = f`, :math:`0 \\le t \\le F_{max}`
    (HiGHS). A force a rounding error outside the set gets the closest feasible tensions;
    a force farther out raises ``ValueError``.
    """
    M, F0 = ffs.force_map, ffs.max_tensions_n
    f = np.asarray(f, dtype=float)
    res = linprog(F0, A_eq=M, b_eq=f, bounds=[(0.0, 1.0)] * len(F0), method="highs")
    if res.status == 0:
        return np.clip(res.x, 0.0, 1.0) * F0
    ls = lsq_linear(M, f, bounds=(0.0, 1.0))
    scale = max(1.0, float(np.max(np.abs(ffs.vertices_n))))
    resid = float(np.linalg.norm(M @ ls.x - f)) / scale
    if resid > TENSION_RESIDUAL_RTOL:
        raise ValueError(
            f"force {np.round(f, 6).tolist()} N is outside the feasible force set (relative"
            f" residual {resid:.1e}); no tensions within [0, F_max] produce it"
        )
    return ls.x * F0


def intersect_with_cone(ffs: FeasibleForceSet, pyramid: FrictionPyramid) -> ObjectForceSet:
    """Feasible object force set :math:`Z \\cap C` (vertex enumeration of an intersection).

    The vertices of :math:`Z \\cap C` are among: the vertices of ``Z`` inside ``C``; the apex
    of ``C`` (the origin, always in ``Z`` since :math:`a = 0` is feasible); the points where
    the edges of ``C`` leave ``Z``; and the points where the edges of ``Z`` cross the faces
    of ``C``. Their hull is the set.
    """
    V, n = ffs.vertices_n, ffs.max_tensions_n.size
    scale = max(1.0, float(np.max(np.abs(V))))
    tol = FORCE_RTOL * scale
    inside = pyramid.contains(V, FORCE_RTOL)
    # Cone edges: largest t with t e_k in Z (b >= 0 because the origin is in Z).
    Ae = pyramid.edges @ ffs.facet_normals.T
    with np.errstate(divide="ignore"):
        ratio = np.where(Ae > FORCE_RTOL, np.maximum(ffs.facet_offsets_n, 0.0) / Ae, np.inf)
    ray_pts = pyramid.edges * np.min(ratio, axis=1)[:, None]
    # Edges of Z crossing the planes of the faces of C.
    seg = ffs.edge_segments()
    s = seg @ pyramid.face_normals.T  # (m, 2, faces)
    s0, s1 = s[:, 0, :], s[:, 1, :]
    e_idx, f_idx = np.nonzero(s0 * s1 < 0)
    lam = s0[e_idx, f_idx] / (s0[e_idx, f_idx] - s1[e_idx, f_idx])
    cut = seg[e_idx, 0] + lam[:, None] * (seg[e_idx, 1] - seg[e_idx, 0])
    cut = cut[pyramid.contains(cut, FORCE_RTOL)] if len(cut) else cut.reshape(0, 3)

    pts = np.vstack([np.zeros((1, 3)), V[inside], ray_pts, cut])
    corner_t = np.full((len(pts), n), np.nan)
    corner_t[0] = 0.0
    corner_t[1 : 1 + int(inside.sum())] = ffs.tensions_n[inside]
    # Merge duplicates (a zonotope vertex on a cone face appears twice).
    first = unique_points(pts, tol)
    pts, corner_t = pts[first], corner_t[first]
    try:
        faces = faces_3d(pts) if len(pts) > 3 else None
    except QhullError:  # the cut is flat: fewer than three dimensions
        faces = None
    if faces is not None:
        keep = faces.vertex_index
        remap = np.full(len(pts), -1)
        remap[keep] = np.arange(len(keep))
        faces = Faces3D(np.arange(len(keep)), faces.normals, faces.offsets, remap[faces.edges])
        return ObjectForceSet(ffs, pyramid, pts[keep], corner_t[keep], faces, 3)
    dim = span_basis(pts).shape[1]
    return ObjectForceSet(ffs, pyramid, pts, corner_t, None, dim)
