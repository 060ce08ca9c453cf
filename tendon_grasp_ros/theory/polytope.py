"""Small convex-geometry helpers on top of Qhull (scipy.spatial).

Points are rows. Every function here works on full-dimensional input of the dimension it
states; callers reduce a flat set to the subspace it spans first (:func:`span_basis`) so that
Qhull is never handed a degenerate set.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull, QhullError

#: Relative size (to the largest singular value) below which a direction is not spanned.
SPAN_RTOL = 1e-9
#: Two unit facet normals closer than this (1 - cos) belong to the same face.
COPLANAR_TOL = 1e-9


_NEXT, _AFTER = np.array([1, 2, 0]), np.array([2, 0, 1])


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (..., 3) arrays (``np.cross`` without its axis handling)."""
    return a[..., _NEXT] * b[..., _AFTER] - a[..., _AFTER] * b[..., _NEXT]


def unique_directions(U: np.ndarray, tol: float = COPLANAR_TOL) -> np.ndarray:
    """Indices of the first of each group of (nearly) equal unit rows of ``U`` (k, 3)."""
    q = np.round(U / np.sqrt(tol)).astype(np.int64)
    # Each rounded component is within +-2^20, so three of them pack into one int64 key.
    key = ((q[:, 0] + (1 << 20)) << 42) | ((q[:, 1] + (1 << 20)) << 21) | (q[:, 2] + (1 << 20))
    _, first = np.unique(key, return_index=True)
    return np.sort(first)


def unique_points(P: np.ndarray, tol: float) -> np.ndarray:
    """Indices of the first of each group of rows of ``P`` closer than ``tol`` (sorted)."""
    diff = P[:, None, :] - P[None, :, :]
    close = np.einsum("ijk,ijk->ij", diff, diff) < tol * tol
    dup = np.any(np.triu(close, 1), axis=0)
    return np.nonzero(~dup)[0]


def span_basis(X: np.ndarray, rtol: float = SPAN_RTOL) -> np.ndarray:
    """Orthonormal basis (columns) of the linear span of the rows of ``X``.

    Returns an array of shape (X.shape[1], d), d the numerical rank of ``X``.
    """
    X = np.atleast_2d(np.asarray(X, dtype=float))
    if X.size == 0:
        return np.zeros((X.shape[1], 0))
    _, s, vt = np.linalg.svd(X, full_matrices=False)
    if s.size == 0 or s[0] == 0.0:
        return np.zeros((X.shape[1], 0))
    d = int(np.sum(s > rtol * s[0]))
    return vt[:d].T


@dataclass(frozen=True)
class Faces3D:
    """Vertices, faces and true edges of a full-dimensional 3-D polytope.

    Attributes
    ----------
    vertex_index : indices (into the input points) of the polytope's vertices.
    normals, offsets : one row per face: ``normals @ x <= offsets``, unit normals, coplanar
        triangles merged.
    edges : (m, 2) indices (into the input points) of the ends of each true edge (edges
        between two triangles of the same face are left out).
    """

    vertex_index: np.ndarray
    normals: np.ndarray
    offsets: np.ndarray
    edges: np.ndarray


def faces_3d(points: np.ndarray) -> Faces3D:
    """Faces of the convex hull of full-dimensional 3-D ``points`` (Qhull)."""
    hull = ConvexHull(points)
    eq = hull.equations
    normals, offsets = eq[:, :3], -eq[:, 3]
    # Merge the triangles of one face: same normal (to COPLANAR_TOL).
    first = unique_directions(normals)
    # An edge of the triangulation is a true edge when its two triangles are not coplanar.
    simp, nb = hull.simplices, hull.neighbors
    rows, cols = np.nonzero(np.arange(len(simp))[:, None] < nb)
    other = nb[rows, cols]
    cos = np.einsum("ij,ij->i", normals[rows], normals[other])
    keep = cos < 1.0 - COPLANAR_TOL
    rows, cols = rows[keep], cols[keep]
    ends = np.stack([simp[rows, (cols + 1) % 3], simp[rows, (cols + 2) % 3]], axis=1)
    return Faces3D(hull.vertices, normals[first], offsets[first], ends)


def hull_in_span(points: np.ndarray, basis: np.ndarray) -> ConvexHull | None:
    """Qhull hull of ``points`` expressed in the orthonormal ``basis`` of their span.

    Returns ``None`` when the span is 0- or 1-dimensional (Qhull needs at least 2-D).
    Qhull's default (exact merging of coplanar facets) is tried first, then joggled input.
    """
    if basis.shape[1] < 2:
        return None
    coords = np.asarray(points, dtype=float) @ basis
    try:
        return ConvexHull(coords)
    except QhullError:
        pass
    # Minkowski sums are full of coplanar points; where exact merging fails, joggle the
    # input (perturbations of about 1e-11 relative, far below any figure we report).
    try:
        return ConvexHull(coords, qhull_options="QJ")
    except QhullError as err:
        raise ValueError(
            f"convex hull failed in the {basis.shape[1]}-D span of {len(coords)} points: "
            f"{str(err).splitlines()[0]}"
        ) from err


def generalized_cross(M: np.ndarray) -> np.ndarray:
    """Vector orthogonal to the d-1 rows of each (d-1) x d matrix in the batch ``M``.

    ``M`` has shape (k, d-1, d); the result (k, d) is the cofactor vector
    :math:`u_j = (-1)^j \\det M_{:, \\hat j}`, zero where the rows are dependent.
    """
    k, m, d = M.shape
    if m != d - 1:
        raise ValueError(f"need d-1 = {d - 1} rows per matrix, got {m}")
    out = np.empty((k, d))
    for j in range(d):
        cols = [c for c in range(d) if c != j]
        out[:, j] = (-1.0) ** j * np.linalg.det(M[:, :, cols])
    return out


def inradius_from_hull(hull: ConvexHull) -> float:
    """Radius of the largest origin-centred ball in a Qhull hull (0 if origin not inside)."""
    return max(0.0, float(np.min(-hull.equations[:, -1])))
