"""The previous fitness pipeline, kept as the baseline of the fitness benchmarks.

Each finger's feasible force set and its cut by the friction pyramid from Qhull
(:func:`compute_feasible_force_set`, :func:`intersect_with_cone`), then the quality from
the support function over the faces of those sets (:func:`support_inradius`), or from the
hull of the grasp wrench set where that route is not proven. Same values as
:class:`StudyFitness` (the benchmarks check it), computed as the package did before it
built its sets without Qhull.
"""

from __future__ import annotations

import numpy as np

from tendon_grasp_ros.design.study import StudyFitness, lossy_moment_arms
from tendon_grasp_ros.theory.force_sets import compute_feasible_force_set, intersect_with_cone
from tendon_grasp_ros.theory.grasp import GraspEvaluation, GraspModel, support_inradius
from tendon_grasp_ros.theory.polytope import span_basis


def reference_quality(model: GraspModel, moment_arms: list, max_tensions_n: list) -> float:
    """A grasp's quality as the previous ``GraspModel.evaluate`` computed it."""
    sets = []
    for g, pyr, R, F in zip(model.geometry, model.pyramids, moment_arms, max_tensions_n):
        sets.append(intersect_with_cone(compute_feasible_force_set(g.jacobian, R, F), pyr))
    if all(s.dimension == 3 for s in sets):
        basis = model.full_basis
    else:
        basis = span_basis(np.vstack([s.vertices_n @ A.T for s, A in zip(sets, model.maps)]))
    quality = support_inradius(sets, model.maps, basis)
    if quality is None:
        quality = GraspEvaluation(sets, model.maps, model.torque_scale_m, basis, 0.0).hull_quality
    return float(quality)


class ReferenceFitness(StudyFitness):
    """:class:`StudyFitness` computed grasp by grasp through :func:`reference_quality`."""

    def qualities(self, moment_arms: np.ndarray, max_tensions_n: np.ndarray) -> dict[str, float]:
        out = {}
        for name, model in self.models.items():
            n = len(model.geometry)
            R = lossy_moment_arms(moment_arms, n, self.losses)
            try:
                out[name] = reference_quality(model, R, [max_tensions_n] * n)
            except ValueError:  # a rank-deficient force map: no closure
                out[name] = 0.0
        return out


def spread(values) -> str:
    """``min / median / max`` of a list of figures."""
    v = np.asarray(values, dtype=float)
    return f"{v.min():.3f} / {np.median(v):.3f} / {v.max():.3f}"
