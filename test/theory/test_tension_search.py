"""Tests of the greedy MCMC on maximal tendon tensions (seed paper Sec. 2.3.2)."""

import functools

import numpy as np
import pytest

from tendon_grasp_ros.theory.tension_search import (
    constrain_tensions,
    project_onto_hyperplane,
    project_onto_simplex,
    reflect_into_interval,
    search_tension_distribution,
)

T = 60.0
R4 = np.array([[1.0, -1.0, 1.0, -1.0], [0.0, 1.0, -1.0, 1.0], [0.0, 0.0, 1.0, -1.0]]) * 0.008


def distance_fitness(R, max_tensions_n, target_n):
    """Concave, maximal (0) at ``target_n``."""
    return -float(np.sum((max_tensions_n - target_n) ** 2))


def noisy_fitness(R, max_tensions_n):
    """Depends on R too, so the search does not ignore it."""
    return float(np.min(np.abs(R) @ max_tensions_n) - 0.01 * np.ptp(max_tensions_n))


def _assert_on_simplex(points):
    points = np.atleast_2d(points)
    assert np.all(np.abs(points.sum(axis=1) - T) <= 1e-9)
    assert np.all(points >= 0.0) and np.all(points <= T)


def test_reflection_hand_cases():
    got = reflect_into_interval(np.array([-1.0, 61.0, 30.0, 125.0, -130.0, 0.0, 60.0]), T)
    assert np.allclose(got, [1.0, 59.0, 30.0, 5.0, 10.0, 0.0, 60.0])
    with pytest.raises(ValueError, match="positive"):
        reflect_into_interval(np.zeros(2), 0.0)


def test_projection_hand_cases():
    assert np.allclose(project_onto_hyperplane(np.array([10.0, 20.0, 36.0]), T), [8, 18, 34])
    assert np.allclose(project_onto_simplex(np.array([70.0, -5.0, 1.0]), T), [60, 0, 0])
    assert np.allclose(project_onto_simplex(np.array([40.0, 30.0, -10.0]), T), [35, 25, 0])


def test_constrain_hand_cases():
    assert np.allclose(constrain_tensions(np.array([-5.0, 65.0]), T), [5.0, 55.0])
    # sum 60, reflect -3 -> 3 (sum 66), project: subtract 2 each.
    assert np.allclose(constrain_tensions(np.array([-3.0, 30.0, 33.0]), T), [1.0, 28.0, 31.0])
    rng = np.random.default_rng(3)
    for _ in range(2000):
        n = int(rng.integers(2, 7))
        F = rng.dirichlet(np.ones(n)) * T + rng.normal(0, 20.0, n)
        _assert_on_simplex(constrain_tensions(F, T))
    with pytest.raises(ValueError, match="positive"):
        constrain_tensions(np.ones(3), -1.0)


@pytest.fixture(scope="module")
def run():
    return search_tension_distribution(noisy_fitness, R4, T, seed=11, max_steps=600)


def test_path_is_greedy_and_feasible(run):
    assert run.chain_fitness[0] == run.initial_fitness
    assert np.allclose(run.initial_max_tensions_n, 15.0)
    assert np.all(np.diff(run.chain_fitness) > 0)
    assert run.fitness == run.chain_fitness[-1] >= run.initial_fitness
    assert len(run.chain_n) == run.accepted.sum() + 1
    assert np.array_equal(run.proposal_fitness[run.accepted], run.chain_fitness[1:])
    rejected = run.proposal_fitness[~run.accepted]
    best_before = np.maximum.accumulate(np.r_[run.initial_fitness, run.proposal_fitness])[:-1]
    assert np.all(rejected <= best_before[~run.accepted])
    _assert_on_simplex(run.proposals_n)
    _assert_on_simplex(run.chain_n)
    assert np.allclose(noisy_fitness(R4, run.max_tensions_n), run.fitness)


def test_reproducible_by_seed(run):
    again = search_tension_distribution(noisy_fitness, R4, T, seed=11, max_steps=600)
    other = search_tension_distribution(noisy_fitness, R4, T, seed=12, max_steps=600)
    assert np.array_equal(again.proposals_n, run.proposals_n)
    assert np.array_equal(again.accepted, run.accepted)
    assert not np.array_equal(other.proposals_n[:5], run.proposals_n[:5])


@pytest.mark.parametrize(
    "target", [[25.0, 5.0, 20.0, 10.0], [0.5, 59.5], [2.0, 1.0, 30.0, 0.5, 26.5]]
)
def test_reaches_known_optimum(target):
    target = np.array(target)
    fitness = functools.partial(distance_fitness, target_n=target)
    R = np.ones((3, target.size))
    res = search_tension_distribution(fitness, R, T, seed=5, max_steps=5000, max_rejections=400)
    _assert_on_simplex(res.chain_n)
    assert np.linalg.norm(res.max_tensions_n - target) < 1.0  # sigma is 0.6 N
    assert res.fitness > res.initial_fitness


def test_stops_when_stalled():
    flat = functools.partial(distance_fitness, target_n=np.full(4, 15.0))
    res = search_tension_distribution(flat, R4, T, max_rejections=25)
    assert res.stop_reason == "stalled" and res.accepted.size == 25 and not res.accepted.any()


def test_bad_input():
    with pytest.raises(ValueError, match="initial tensions"):
        search_tension_distribution(noisy_fitness, R4, initial_n=np.ones(3))
    with pytest.raises(ValueError, match="sigma_fraction"):
        search_tension_distribution(noisy_fitness, R4, sigma_fraction=0.0)


def test_constrain_falls_back_to_simplex_projection(monkeypatch):
    import tendon_grasp_ros.theory.tension_search as ts

    monkeypatch.setattr(ts, "MAX_CONSTRAINT_ROUNDS", 0)
    F = np.array([-5.0, 40.0, 30.0])
    got = ts.constrain_tensions(F, T)
    _assert_on_simplex(got)
    assert np.allclose(got, project_onto_simplex(project_onto_hyperplane(F, T), T))


def test_parallel_proposals_do_not_change_the_path():
    target = np.array([25.0, 5.0, 20.0, 10.0])
    fitness = functools.partial(distance_fitness, target_n=target)
    kwargs = {"seed": 2, "max_steps": 60, "proposals_per_step": 4}
    serial = search_tension_distribution(fitness, R4, T, workers=1, **kwargs)
    pooled = search_tension_distribution(fitness, R4, T, workers=2, **kwargs)
    assert np.array_equal(serial.proposals_n, pooled.proposals_n)
    assert np.array_equal(serial.proposal_fitness, pooled.proposal_fitness)
    assert np.array_equal(serial.chain_n, pooled.chain_n)
    assert serial.proposals_n.shape == (240, 4)
    steps = serial.accepted.reshape(60, 4)
    assert np.all(steps.sum(axis=1) <= 1)
    taken = [
        (step, values)
        for step, values in zip(steps, serial.proposal_fitness.reshape(60, 4), strict=True)
        if step.any()
    ]
    assert len(taken) == len(serial.chain_fitness) - 1 > 0  # each accepted step, the best
    assert all(values[step.argmax()] == values.max() for step, values in taken)
    assert np.all(np.diff(serial.chain_fitness) > 0)
    _assert_on_simplex(serial.proposals_n)
    with pytest.raises(ValueError, match="proposals_per_step"):
        search_tension_distribution(fitness, R4, proposals_per_step=0)
