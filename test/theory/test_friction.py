"""The linearised friction cone."""

import numpy as np
import pytest

from tendon_grasp_ros.theory import friction_pyramid


def test_edges_lie_on_the_true_cone():
    n = np.array([0.3, -0.2, 0.9])
    pyr = friction_pyramid(n, mu=0.5, faces=8)
    n = n / np.linalg.norm(n)
    along = pyr.edges @ n
    across = np.linalg.norm(pyr.edges - along[:, None] * n, axis=1)
    assert np.allclose(across / along, 0.5)


def test_pyramid_is_inside_the_cone_and_contains_the_axis():
    pyr = friction_pyramid([0, 0, 1], mu=0.5, faces=6)
    assert pyr.contains(np.array([0, 0, 1.0]))
    # A direction on the true cone between two edges is outside the inscribed pyramid.
    phi = np.pi / 6
    on_cone = np.array([0.5 * np.cos(phi), 0.5 * np.sin(phi), 1.0])
    assert not pyr.contains(on_cone)
    assert not pyr.contains(np.array([0, 0, -1.0]))


def test_first_edge_follows_the_reference_tangent():
    pyr = friction_pyramid([0, 0, 1], mu=1.0, faces=4, tangent=[0, 1, 0.3])
    assert np.allclose(pyr.edges[0], np.array([0, 1, 1]) / np.sqrt(2))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"mu": 0.0}, "mu"),
        ({"mu": -1.0}, "mu"),
        ({"faces": 2}, "faces"),
    ],
)
def test_bad_cone_parameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        friction_pyramid([0, 0, 1], **kwargs)


def test_zero_normal_and_parallel_tangent():
    with pytest.raises(ValueError, match="normal"):
        friction_pyramid([0, 0, 0])
    with pytest.raises(ValueError, match="tangent"):
        friction_pyramid([0, 0, 1], tangent=[0, 0, 2])
