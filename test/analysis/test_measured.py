"""Quality of a measured grasp wrench set in the predicted subspace."""

import numpy as np
import pytest

from tendon_grasp_ros.analysis.measured import experimental_quality, scaled_wrenches
from tendon_grasp_ros.design.study import evaluate_design, load_study


@pytest.fixture(scope="module")
def prediction():
    return evaluate_design(load_study())["grasp_1"]


def as_measured(ev, scale=1.0):
    """The predicted vertices as a sensor would report them: torques in N·m."""
    W = ev.vertices * scale
    W[:, 3:] *= ev.torque_scale_m
    return W


def test_predicted_vertices_give_the_predicted_quality(prediction):
    q = experimental_quality(as_measured(prediction), prediction.basis, prediction.torque_scale_m)
    assert q.dimension == prediction.dimension == 5
    assert q.quality == pytest.approx(prediction.quality, rel=1e-6)
    assert q.volume == pytest.approx(prediction.volume, rel=1e-6)


def test_contracted_set_scales_quality_and_volume(prediction):
    q = experimental_quality(
        as_measured(prediction, 0.7), prediction.basis, prediction.torque_scale_m
    )
    assert q.quality == pytest.approx(0.7 * prediction.quality, rel=1e-6)
    assert q.volume == pytest.approx(0.7**5 * prediction.volume, rel=1e-6)


def test_out_of_span_noise_is_projected_away(prediction):
    W = as_measured(prediction)
    normal = np.linalg.svd(prediction.basis.T)[2][-1]  # the unspanned direction (6-D)
    noise = np.outer(np.random.default_rng(1).normal(size=len(W)), normal)
    noise[:, 3:] *= prediction.torque_scale_m
    q = experimental_quality(W + 0.5 * noise, prediction.basis, prediction.torque_scale_m)
    assert q.quality == pytest.approx(prediction.quality, rel=1e-6)


def test_origin_outside_gives_zero_quality(prediction):
    W = as_measured(prediction)
    W[:, 0] += 100.0  # every wrench pushes +x far: the origin is outside
    q = experimental_quality(W, prediction.basis, prediction.torque_scale_m)
    assert q.quality == 0.0 and q.volume > 0


def test_bad_input_is_named(prediction):
    B, L = prediction.basis, prediction.torque_scale_m
    with pytest.raises(ValueError, match="k x 6"):
        experimental_quality(np.zeros((10, 5)), B, L)
    with pytest.raises(ValueError, match="at least 6 steps"):
        experimental_quality(as_measured(prediction)[:5], B, L)
    with pytest.raises(ValueError, match="orthonormal"):
        experimental_quality(as_measured(prediction), 2 * B, L)
    with pytest.raises(ValueError, match="torque_scale_m"):
        scaled_wrenches(np.zeros((1, 6)), 0.0)
    W = as_measured(prediction)
    W[3, 2] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        experimental_quality(W, B, L)
