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

import functools
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy.optimize import linprog, lsq_linear
from scipy.spatial import QhullError

from tendon_grasp_ros.theory.friction import FrictionPyramid
from tendon_grasp_ros.theory.polytope import (
    Faces3D,
    cross3,
    faces_3d,
    span_basis,
    unique_points,
)
from tendon_grasp_ros.theory.tendons import force_map

#: Relative tolerance (to the largest force) for geometric tests on force sets.
FORCE_RTOL = 1e-9
#: Largest relative residual accepted when solving for the tensions of a force.
TENSION_RESIDUAL_RTOL = 1e-6
#: Two generators whose cross product is shorter than this (relative: the sine of their
#: angle) are parallel; they span no facet.
PARALLEL_RTOL = 1e-14
#: Two facet normals whose angle has a smaller sine are one plane (coplanar generators
#: give normals that differ only by rounding).
SAME_PLANE_SIN = 1e-12
#: Above this sine a facet normal is orthogonal to its two generators to rounding, and their
#: rounding noise is left out of its offset.
EXACT_NORMAL_SIN = 1e-6
#: A facet of Z counts as touched by Z ∩ C where the support of the set comes this close
#: (relative to the sum of the generators' sizes) to the facet's offset; a facet counted
#: too many only adds candidates.
ACTIVE_RTOL = 1e-9
#: Relative tolerance (to the sum of the generators' sizes) of the points of an outline
#: inside the pyramid: points this far outside add at most this much to a support value.
OUTLINE_RTOL = 1e-12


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


@functools.lru_cache(maxsize=16)
def _cube_structure(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Corners of the unit cube, its edges (pairs of corner rows) and the generator pairs."""
    corners = cube_corners(n)
    i = np.arange(2**n)
    lo = [i[(i >> k) & 1 == 0] for k in range(n)]
    edges = np.concatenate([np.stack([a, a | (1 << k)], axis=1) for k, a in enumerate(lo)])
    gi, gj = np.triu_indices(n, 1)
    for a in (corners, edges, gi, gj):
        a.setflags(write=False)
    return corners, edges, gi, gj


@functools.lru_cache(maxsize=64)
def _face_bits(m: int) -> np.ndarray:
    return np.left_shift(np.uint64(1), np.arange(m, dtype=np.uint64))


@dataclass(frozen=True)
class ForceSetOutlines:
    """What the support functions and the faces of K sets :math:`Z_k \\cap C_k` need.

    ``points_n[k]`` (K, P, 3) are points of set ``k`` among which are all its vertices (a
    set with fewer rows repeats the origin, which every set holds): the maximum of
    ``points_n[k] @ u`` is its support function :math:`h_k(u)` exactly. Every face normal
    of set ``k`` is parallel to a row of ``normals[k]`` (unit), where the set's supports
    are ``support_pos`` (:math:`h_k(n)`) and ``support_neg`` (:math:`h_k(-n)`); every
    edge is parallel to a row of ``edges[k]``. The rows beyond a set's own faces and edges
    are harmless where only upper bounds of a minimum are taken.
    """

    points_n: np.ndarray
    normals: np.ndarray
    support_pos: np.ndarray
    support_neg: np.ndarray
    edges: np.ndarray


@functools.lru_cache(maxsize=16)
def _earlier(p: int) -> np.ndarray:
    """``out[a, b]``: b comes before a."""
    out = np.tril(np.ones((p, p), dtype=bool), -1)
    out.setflags(write=False)
    return out


def interior_offsets(M: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The zonotopes' facet normals and offsets from their force maps ``M`` (K, 3, n).

    Returns unit normals ``N`` (K, p, 3), the offsets ``b`` of ``N x <= b`` and of
    ``-N x <= b_neg`` (K, p) and whether the origin is strictly inside each zonotope
    (K,). The normals are the cross products of the pairs of generators (the columns of
    ``M``); with the support :math:`h_Z(n) = \\sum_k \\max(0, n \\cdot m_k)` they make a
    complete H-representation, without Qhull. Of the pairs that span one plane (coplanar
    generators) only the first is kept; a parallel pair's row repeats another normal.
    """
    K, _, n = M.shape
    _, _, gi, gj = _cube_structure(n)
    gen = M.mT  # (K, n, 3)
    c = cross3(gen[:, gi], gen[:, gj])  # (K, p, 3)
    cn = np.sqrt((c * c).sum(axis=2))
    gn = np.sqrt((gen * gen).sum(axis=2))
    sin = cn / np.maximum(gn[:, gi] * gn[:, gj], np.finfo(float).tiny)
    keep = sin > PARALLEL_RTOL
    # A dropped (parallel) pair repeats the finger's best-conditioned normal.
    best = np.argmax(sin, axis=1)
    rows = np.arange(K)
    N = np.where(keep[:, :, None], c, c[rows, best][:, None, :])
    N = (
        N
        / np.maximum(np.where(keep, cn, cn[rows, best][:, None]), np.finfo(float).tiny)[..., None]
    )
    # Pairs of coplanar generators repeat a facet plane: keep the first pair of each plane
    # (of any of the K sets, so that every set keeps the same rows).
    near = (np.abs(N @ N.mT) > 1.0 - 1e-9) & _earlier(len(gi))
    k, a, b = np.nonzero(near)
    c = cross3(N[k, a], N[k, b])
    same = (c * c).sum(axis=1) < SAME_PLANE_SIN**2
    repeat = np.zeros(sin.shape, dtype=bool)
    repeat[k[same], a[same]] = True
    first = ~repeat.all(axis=0)
    N, sin, gi, gj = N[:, first], sin[:, first], gi[first], gj[first]
    proj = N @ M  # (K, p, n)
    # A well-conditioned normal is orthogonal to its own pair: drop their rounding noise.
    kk, pp = np.nonzero(sin > EXACT_NORMAL_SIN)
    proj[kk, pp, gi[pp]] = 0.0
    proj[kk, pp, gj[pp]] = 0.0
    b_pos = np.maximum(proj, 0.0).sum(axis=2)
    b_neg = np.maximum(-proj, 0.0).sum(axis=2)
    scale = gn.sum(axis=1)
    inside = (np.minimum(b_pos.min(axis=1), b_neg.min(axis=1)) > FORCE_RTOL * scale) & np.any(
        keep, axis=1
    )
    return N, b_pos, b_neg, inside


def force_set_outlines(
    M: np.ndarray,
    face_normals: np.ndarray,
    cone_edges: np.ndarray,
    zonotope: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> ForceSetOutlines:
    """Outlines of :math:`Z_k \\cap C_k` for force maps ``M`` (K, 3, n) and pyramids of as
    many faces each (``face_normals``, ``cone_edges``: K, m, 3), from ``M`` alone.

    The vertices of each intersection lie among the cube corners inside the pyramid, the
    apex, the points where the pyramid's edges leave ``Z`` and the points where the images
    of the cube's edges (which cover every edge of ``Z``) cross the pyramid's face planes;
    each of these points is in the set. The faces of the set lie in facets of ``Z`` or
    faces of ``C``, so their normals are among those; its edges run along edges of ``Z``
    (generator directions), edges of ``C`` or the lines where a facet plane of ``Z`` meets a
    face plane of ``C``. Every origin must be strictly inside its zonotope (see
    :func:`interior_offsets`, whose first three results ``zonotope`` may pass on): that
    makes each set 3-dimensional; otherwise use :func:`intersect_with_cone`.
    """
    K, _, n = M.shape
    corners, cube_edges, _, _ = _cube_structure(n)
    N, b_pos, b_neg = zonotope if zonotope is not None else interior_offsets(M)[:3]
    G, E = face_normals, cone_edges
    gen = M.mT
    size = np.sqrt((gen * gen).sum(axis=2)).sum(axis=1)  # (K,) the sum of the generators
    tight = OUTLINE_RTOL * size
    pts = corners @ gen  # (K, 2^n, 3)
    s = pts @ G.mT  # (K, 2^n, m)
    out = s > tight[:, None, None]  # outside a face of the pyramid
    m = G.shape[1]
    if m <= 64:  # one bit per face
        bits = (out.astype(np.uint64) * _face_bits(m)).sum(axis=2, dtype=np.uint64)
        ck, ci = np.nonzero(bits == 0)
    else:
        bits = None
        ck, ci = np.nonzero(~out.any(axis=2))
    # Pyramid edges: the largest t with t e in Z, over the complete H-representation.
    H = np.concatenate([N, -N], axis=1)  # (K, 2p, 3): H x <= offsets
    offsets = np.concatenate([b_pos, b_neg], axis=1)
    Ae = E @ H.mT  # (K, m, 2p)
    pos = Ae > 0
    ratio = np.divide(
        np.broadcast_to(offsets[:, None, :], Ae.shape),
        Ae,
        out=np.full(Ae.shape, np.inf),
        where=pos,
    )
    rays = E * ratio.min(axis=2)[:, :, None]  # (K, m, 3)
    # Images of the cube edges crossing the planes of the pyramid's faces; s is linear
    # along an edge, so a crossing's face values interpolate those of its ends.
    # An edge with both ends outside one face is outside the pyramid: it crosses nothing
    # that counts.
    e0, e1 = cube_edges[:, 0], cube_edges[:, 1]
    if bits is not None:
        ek, ee = np.nonzero((bits[:, e0] & bits[:, e1]) == 0)
    else:
        ek, ee = np.nonzero(~(out[:, e0] & out[:, e1]).any(axis=2))
    s0, s1 = s[ek, e0[ee]], s[ek, e1[ee]]  # (edges, m)
    xt, xf = np.nonzero(s0 * s1 < 0)
    r0, r1 = s0[xt], s1[xt]
    a0 = r0[np.arange(len(xf)), xf]
    lam = a0 / (a0 - r1[np.arange(len(xf)), xf])
    xk, xe = ek[xt], ee[xt]
    ok = (r0 + lam[:, None] * (r1 - r0) <= tight[xk, None]).all(axis=1)
    xk, xe, lam = xk[ok], xe[ok], lam[ok]
    p0, p1 = pts[xk, cube_edges[xe, 0]], pts[xk, cube_edges[xe, 1]]
    cut = p0 + lam[:, None] * (p1 - p0)
    # Each set's points, padded with the origin (a point of every set) to one count.
    finger = np.concatenate([ck, xk])
    count = np.bincount(finger, minlength=K)
    order = np.argsort(finger, kind="stable")
    slot = np.arange(len(finger)) - np.repeat(np.cumsum(count) - count, count)
    points = np.zeros((K, m + int(count.max()), 3))
    points[:, :m] = rays
    points[finger[order], m + slot] = np.concatenate([pts[ck, ci], cut])[order]
    # Only facets of Z that the set touches (its support there reaches the facet's offset)
    # hold faces or edges of the set; each finger's list is padded with its first one.
    x = points @ N.mT  # (K, P, p)
    hz_pos, hz_neg = x.max(axis=1), -x.min(axis=1)
    slack = ACTIVE_RTOL * size[:, None]
    active = (hz_pos >= b_pos - slack) | (hz_neg >= b_neg - slack)
    count = active.sum(axis=1)
    order = np.argsort(~active, axis=1, kind="stable")[:, : max(1, int(count.max()))]
    idx = np.where(np.arange(order.shape[1]) < count[:, None], order, order[:, :1])
    rows = np.arange(K)[:, None]
    Na = N[rows, idx]
    y = points @ G.mT  # (K, P, m)
    normals = np.concatenate([Na, G], axis=1)
    # The pyramid's faces hold the apex, which is in the set: their support is exactly 0.
    h_pos = np.concatenate([hz_pos[rows, idx], np.zeros((K, m))], axis=1)
    h_neg = np.concatenate([hz_neg[rows, idx], -y.min(axis=1)], axis=1)
    a = Na.shape[1]
    edges = np.concatenate(
        [gen, E, cross3(Na[:, :, None, :], G[:, None, :, :]).reshape(K, a * m, 3)], axis=1
    )
    return ForceSetOutlines(points, normals, h_pos, h_neg, edges)
