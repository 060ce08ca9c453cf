"""Quality of a measured grasp wrench set, in the same subspace as the prediction.

The hold-phase mean wrenches of a trial (one per vertex pair, force in N and torque in N·m,
object/sensor frame) are the vertices of the experimental grasp wrench set (seed paper
Sec. 2.4.3). To compare them with the prediction they get the prediction's coordinates:
torques scaled by :math:`1/L` (the prediction's ``torque_scale_m``), then projected onto the
prediction's orthonormal basis (6 x d) of the subspace its set spans; the hull, its volume
(N^d) and the largest origin-centred ball (quality, N; 0 when the origin is outside) are taken
there. A measured set is never quite flat, and projecting it onto the predicted span is what
makes "quality 0.70 of predicted" a like-for-like figure.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from tendon_grasp_ros.theory.polytope import hull_in_span, inradius_from_hull


class MeasuredQuality(NamedTuple):
    """Quality (N), volume (N^dimension) and dimension of a measured grasp wrench set."""

    quality: float
    volume: float
    dimension: int


def scaled_wrenches(wrenches: np.ndarray, torque_scale_m: float) -> np.ndarray:
    """[f (N), tau (N·m)] rows -> [f, tau / L] (N), the theory's wrench coordinates."""
    W = np.atleast_2d(np.asarray(wrenches, dtype=float))
    if W.ndim != 2 or W.shape[1] != 6:
        raise ValueError(f"wrenches must be k x 6 (fx, fy, fz, tx, ty, tz), got {W.shape}")
    if not torque_scale_m > 0:
        raise ValueError(f"torque_scale_m must be > 0 (m), got {torque_scale_m}")
    out = W.copy()
    out[:, 3:] /= float(torque_scale_m)
    return out


def experimental_quality(
    hold_mean_wrenches: np.ndarray, basis: np.ndarray, torque_scale_m: float
) -> MeasuredQuality:
    """Quality, volume and dimension of the hull of measured wrenches in the predicted span.

    Parameters
    ----------
    hold_mean_wrenches : (k, 6) mean wrench of each hold phase: N and N·m.
    basis : (6, d) orthonormal basis of the predicted set's span (``GraspEvaluation.basis``).
    torque_scale_m : the prediction's torque-scaling length ``L`` (m).
    """
    W = scaled_wrenches(hold_mean_wrenches, torque_scale_m)
    if not np.all(np.isfinite(W)):
        raise ValueError("hold-phase wrenches hold NaN or inf; drop the steps without data")
    B = np.asarray(basis, dtype=float)
    if B.ndim != 2 or B.shape[0] != 6 or not 1 <= B.shape[1] <= 6:
        raise ValueError(f"basis must be 6 x d (1 <= d <= 6), got shape {B.shape}")
    if not np.allclose(B.T @ B, np.eye(B.shape[1]), atol=1e-8):
        raise ValueError("basis columns are not orthonormal; pass GraspEvaluation.basis")
    d = B.shape[1]
    if len(W) < d + 1:
        raise ValueError(
            f"{len(W)} wrenches cannot span a {d}-D hull; a trial needs at least {d + 1} steps"
        )
    hull = hull_in_span(W, B)
    if hull is None:  # a 1-D span: an interval
        x = W @ B[:, 0]
        lo, hi = float(x.min()), float(x.max())
        return MeasuredQuality(max(0.0, min(-lo, hi)), hi - lo, d)
    return MeasuredQuality(inradius_from_hull(hull), float(hull.volume), d)


def force_portion_triangles(force_vertex_sets: list[np.ndarray]) -> np.ndarray:
    """Triangles (m, 3, 3) of the hull of the Minkowski sum of 3-D force sets (N).

    The 3-D force portion of a two-finger grasp wrench set as the paper's Fig. 9 draws it:
    every force of one finger's object force set plus every force of the other's. Each
    triangle is wound counter-clockwise seen from outside (outward normal).
    """
    P = np.zeros((1, 3))
    for V in force_vertex_sets:
        V = np.atleast_2d(np.asarray(V, dtype=float))
        if V.shape[1] != 3:
            raise ValueError(f"force vertex sets must be k x 3 (N), got {V.shape}")
        P = (P[:, None, :] + V[None, :, :]).reshape(-1, 3)
    try:
        hull = ConvexHull(P)
    except QhullError as err:
        raise ValueError("the force portion is flat (not 3-D); nothing to draw") from err
    tri = P[hull.simplices]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    flip = np.einsum("ij,ij->i", normal, hull.equations[:, :3]) < 0
    tri[flip] = tri[flip][:, ::-1]
    return tri
