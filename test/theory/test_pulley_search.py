"""Tests of the exhaustive pulley-size search (seed paper Sec. 2.3.1)."""

import functools

import numpy as np
import pytest

from tendon_grasp_ros.theory.pulley_search import (
    PulleySearchResult,
    evaluate_assignments,
    first_best,
    pulley_radii,
    search_pulley_sizes,
)
from tendon_grasp_ros.theory.routing_enumeration import NAIVE_2N
from tendon_grasp_ros.theory.tendons import LARGE_PULLEY_M, SMALL_PULLEY_M

N_PLUS_1 = np.array([[1, -1, 1, -1], [0, 1, -1, 1], [0, 0, 1, -1]])


def linear_fitness(R, max_tensions_n, weights):
    """sum(W o R): maximised by a large pulley where W S > 0 and a small one where W S < 0."""
    return float(np.sum(weights * R))


def tension_weighted_fitness(R, max_tensions_n):
    """A nonlinear fitness that uses both arguments."""
    return float(np.linalg.norm(R @ max_tensions_n) - 10.0 * np.abs(R).sum() ** 2)


def _known_best_mask(S, W):
    idx = np.flatnonzero(S)
    small = (W.ravel()[idx] * S.ravel()[idx]) < 0
    return int(sum(1 << i for i in np.flatnonzero(small)))


@pytest.fixture(scope="module")
def weights():
    return np.random.default_rng(7).normal(size=NAIVE_2N.shape)


def test_bit_order():
    S = N_PLUS_1
    r = pulley_radii(S, 0b101)  # arms 0 and 2 (row-major nonzeros) small
    expected = np.full(S.shape, LARGE_PULLEY_M)
    expected[S == 0] = 0.0
    expected[0, 0] = expected[0, 2] = SMALL_PULLEY_M
    assert np.array_equal(r, expected)
    assert np.all(pulley_radii(S, 0)[S != 0] == LARGE_PULLEY_M)
    assert np.all(pulley_radii(S, 2**9 - 1)[S != 0] == SMALL_PULLEY_M)
    with pytest.raises(ValueError, match="outside"):
        pulley_radii(S, 2**9)


def test_serial_matches_brute_force_and_known_argmax(weights):
    W = weights[:, :4]
    fitness = functools.partial(linear_fitness, weights=W)
    res = search_pulley_sizes(N_PLUS_1, fitness, workers=1)
    assert isinstance(res, PulleySearchResult) and res.fitness.shape == (512,)
    brute = [fitness(N_PLUS_1 * pulley_radii(N_PLUS_1, b), None) for b in range(512)]
    assert np.array_equal(res.fitness, brute)
    assert res.best_mask == _known_best_mask(N_PLUS_1, W) == int(np.argmax(brute))
    assert res.best_fitness == max(brute)
    assert np.allclose(res.best_moment_arms_m, N_PLUS_1 * res.best_radii_m)
    assert np.allclose(res.max_tensions_n, 15.0)


def test_pool_matches_serial(weights):
    fitness = functools.partial(linear_fitness, weights=weights)
    serial = search_pulley_sizes(NAIVE_2N, fitness, workers=1)
    calls = []
    pooled = search_pulley_sizes(NAIVE_2N, fitness, workers=2, progress=calls.append)
    assert np.array_equal(serial.fitness, pooled.fitness)
    assert pooled.best_mask == serial.best_mask == _known_best_mask(NAIVE_2N, weights)
    # The paper's optimum made 6 of the naive 2N's 12 arms small; here W decides.
    assert calls == sorted(calls) and calls[-1] == 4096


def test_nonlinear_fitness_and_custom_tensions():
    F = np.array([20.0, 10.0, 20.0, 10.0])
    res = search_pulley_sizes(N_PLUS_1, tension_weighted_fitness, F, workers=2, chunk_size=37)
    ref = evaluate_assignments(N_PLUS_1, tension_weighted_fitness, F, 0, 512)
    assert np.array_equal(res.fitness, ref)
    assert res.best_mask == int(np.argmax(ref))


def symmetric_fitness(R, max_tensions_n):
    """Depends only on the moment arms of the last joint, plus rounding-sized noise that
    grows with the small pulleys elsewhere: many assignments share the best fitness."""
    small = np.count_nonzero(np.isclose(np.abs(R[:-1]), SMALL_PULLEY_M))
    return float(np.sum(np.abs(R[-1])) * (1.0 + 1e-15 * small))


def test_ties_go_to_the_first_assignment_whatever_the_rounding():
    res = search_pulley_sizes(N_PLUS_1, symmetric_fitness, workers=1)
    top = res.fitness.max()
    tied = np.flatnonzero(res.fitness >= top * (1 - 1e-9))
    assert len(tied) > 1 and int(np.argmax(res.fitness)) != tied[0]  # noise picks another
    assert res.best_mask == tied[0]
    assert first_best([1.0, 3.0, 3.0 * (1 + 1e-12), 2.0]) == 1
    assert first_best([1.0, 3.0, 3.0 * (1 + 1e-6), 2.0]) == 2


def test_bad_input():
    with pytest.raises(ValueError, match="max tensions"):
        search_pulley_sizes(N_PLUS_1, tension_weighted_fitness, np.ones(3), workers=1)
    with pytest.raises(ValueError, match="workers"):
        search_pulley_sizes(N_PLUS_1, tension_weighted_fitness, workers=0)
    with pytest.raises(ValueError, match="-1, 0 or \\+1"):
        search_pulley_sizes(2 * N_PLUS_1, tension_weighted_fitness, workers=1)


def _listening_ips(pids):
    import psutil

    ips = set()
    for pid in pids:
        for conn in psutil.Process(pid).net_connections(kind="inet"):
            if conn.status == psutil.CONN_LISTEN:
                ips.add(conn.laddr.ip)
    return ips


def test_dask_matches_serial(weights):
    distributed = pytest.importorskip("dask.distributed")
    import os

    import psutil

    fitness = functools.partial(linear_fitness, weights=weights)
    serial = search_pulley_sizes(NAIVE_2N, fitness, workers=1)
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        death_timeout=30,  # bounded: workers give up on a lost scheduler
    ) as cluster:
        calls = []
        res = search_pulley_sizes(
            NAIVE_2N, fitness, scheduler=cluster.scheduler_address, progress=calls.append
        )
        pids = [os.getpid()] + [p.pid for p in psutil.Process().children(recursive=True)]
        ips = _listening_ips(pids)
    assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
    assert len(pids) >= 3  # this process plus two worker processes were inspected
    assert ips and ips <= {"127.0.0.1", "::1"}, ips
    assert np.array_equal(res.fitness, serial.fitness)
    assert res.best_mask == serial.best_mask
    assert calls[-1] == 4096
