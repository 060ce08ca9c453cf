"""Linearised Coulomb friction cone (point contact with friction).

The cone :math:`\\{f : \\lVert f - (f\\cdot n) n \\rVert \\le \\mu\\, f \\cdot n\\}` is replaced by
the pyramid spanned by ``m`` edges lying on it,

.. math:: e_k = n + \\mu (\\cos\\phi_k\\, t_1 + \\sin\\phi_k\\, t_2),\\quad \\phi_k = 2\\pi k/m,

so the pyramid is inscribed in the true cone (conservative), as GraspIt does with its
default of 8 edges. ``n`` is the contact normal pointing into the object: a fingertip
pushing on the object has :math:`f \\cdot n > 0`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tendon_grasp_ros.theory.polytope import cross3

#: Default coefficient of friction (seed paper Sec. 2.2).
DEFAULT_MU = 0.5
#: Default number of pyramid faces (GraspIt's default).
DEFAULT_CONE_FACES = 8
#: A tangent whose component orthogonal to the normal is shorter than this is rejected.
TANGENT_TOL = 1e-9


@dataclass(frozen=True)
class FrictionPyramid:
    """Edges (unit rows, counter-clockwise about the normal) and faces ``G f <= 0``."""

    normal: np.ndarray
    edges: np.ndarray
    face_normals: np.ndarray

    def contains(self, f: np.ndarray, tol: float = 1e-9) -> np.ndarray:
        """True where the force(s) ``f`` (3,) or (k, 3) lie inside the pyramid."""
        f = np.atleast_2d(f)
        scale = max(1.0, float(np.max(np.abs(f))))
        return np.all(f @ self.face_normals.T <= tol * scale, axis=1)


def tangent_basis(normal: np.ndarray, tangent: np.ndarray | None = None) -> np.ndarray:
    """Orthonormal tangents (t1, t2) with t1 along ``tangent`` projected off the normal."""
    n = np.asarray(normal, dtype=float)
    if tangent is None:
        # The coordinate axis least aligned with n gives a well-conditioned tangent.
        tangent = np.eye(3)[int(np.argmin(np.abs(n)))]
    t = np.asarray(tangent, dtype=float)
    t = t - (t @ n) * n
    norm = np.linalg.norm(t)
    if norm < TANGENT_TOL:
        raise ValueError("reference tangent is parallel to the contact normal; give one across it")
    t1 = t / norm
    return np.stack([t1, np.cross(n, t1)])


def friction_pyramid(
    normal: np.ndarray,
    mu: float = DEFAULT_MU,
    faces: int = DEFAULT_CONE_FACES,
    tangent: np.ndarray | None = None,
) -> FrictionPyramid:
    """Pyramid of ``faces`` faces inscribed in the friction cone of coefficient ``mu``."""
    if not mu > 0:
        raise ValueError(f"coefficient of friction must be > 0, got mu = {mu}")
    if int(faces) != faces or faces < 3:
        raise ValueError(f"a friction pyramid needs an integer number of faces >= 3, got {faces}")
    n = np.asarray(normal, dtype=float)
    norm = np.linalg.norm(n)
    if norm == 0 or not np.isfinite(norm):
        raise ValueError(
            "contact normal is zero or not finite; give a unit vector into the object"
        )
    n = n / norm
    t1, t2 = tangent_basis(n, tangent)
    phi = 2.0 * np.pi * np.arange(int(faces)) / int(faces)
    edges = n + mu * (np.cos(phi)[:, None] * t1 + np.sin(phi)[:, None] * t2)
    edges /= np.linalg.norm(edges, axis=1, keepdims=True)
    # Face k lies between edges k and k+1; its outward normal is -(e_k x e_{k+1}).
    g = -cross3(edges, np.roll(edges, -1, axis=0))
    g /= np.linalg.norm(g, axis=1, keepdims=True)
    return FrictionPyramid(n, edges, g)
