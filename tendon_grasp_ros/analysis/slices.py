"""The 3-D force portion (torque zero) of a grasp wrench set, as in the paper's Fig. 9."""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull, HalfspaceIntersection, QhullError

from tendon_grasp_ros.analysis.measured import scaled_wrenches


def force_slice(
    wrench_points: np.ndarray, basis: np.ndarray, torque_scale_m: float, scaled: bool = False
) -> np.ndarray | None:
    """Vertices (k x 3, N) of {f : [f, 0] in conv(wrench_points)}.

    ``wrench_points`` are k x 6 wrenches (N, N·m; or already torque-scaled if ``scaled``),
    taken in the subspace of ``basis`` (6 x d). Returns ``None`` when the origin is not
    inside the set (the slice is then empty or flat).
    """
    W = np.asarray(wrench_points, dtype=float)
    if not scaled:
        W = scaled_wrenches(W, torque_scale_m)
    B = np.asarray(basis, dtype=float)
    try:
        hull = ConvexHull(W @ B)
    except QhullError:
        return None
    A, c = hull.equations[:, :-1], hull.equations[:, -1]
    if np.any(c >= 0):  # the origin is not strictly inside
        return None
    P = B[:3, :]  # coordinates of [f, 0] are f @ P
    halfspaces = np.hstack([A @ P.T, c[:, None]])
    try:
        cut = HalfspaceIntersection(halfspaces, np.zeros(3))
        return cut.intersections[ConvexHull(cut.intersections).vertices]
    except QhullError:
        return None
