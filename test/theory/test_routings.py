"""Tests of the routing enumeration (seed paper Sec. 2.2) and the ``routings`` command."""

import argparse
import contextlib
import io
import json

import numpy as np
import pytest
from scipy.linalg import null_space
from scipy.optimize import linprog

from tendon_grasp_ros.commands import routings as routings_command
from tendon_grasp_ros.theory import routing_enumeration as R

# Counts of unique routings per criterion. "exact" is the LP test; "projection" (uniform
# tensions projected onto the null space) is the only criterion found to give the paper's
# 12 / 80 / 160: it drops the eight 2N classes whose projection has an exact zero element.
EXPECTED_COUNTS = {
    "exact": {"N+1": 12, "N+2": 80, "2N": 168},
    "projection": {"N+1": 12, "N+2": 80, "2N": 160},
}


def _positive_null_vector(S):
    """Independent construction: an x >= 1 with S x = 0, via an LP on a scipy basis."""
    N = null_space(S.astype(float))  # n x d, x = N c
    res = linprog(
        np.zeros(N.shape[1]),
        A_ub=-N,
        b_ub=-np.ones(N.shape[0]),
        bounds=[(None, None)] * N.shape[1],
        method="highs",
    )
    return None if res.status != 0 else N @ res.x


def _column_class(S):
    return tuple(sorted(map(tuple, np.asarray(S).T.tolist())))


@pytest.fixture(scope="module")
def routings_by_criterion():
    return {c: {f: R.enumerate_routings(f, c) for f in R.BASE_PATTERNS} for c in R.CRITERIA}


def test_base_patterns_match_paper_evaluation_counts():
    assert {f: 2 ** int(m.sum()) for f, m in R.BASE_PATTERNS.items()} == {
        "N+1": 512,
        "N+2": 2048,
        "2N": 4096,
    }
    for mask in R.BASE_PATTERNS.values():
        assert mask.shape[0] == 3 and mask[:, -1].all()  # every row reaches the last tendon
        starts = mask.argmax(axis=1)
        assert np.all(np.diff(starts) >= 0)  # pseudo-triangular
    assert np.array_equal(R.NAIVE_2N != 0, R.BASE_PATTERNS["2N"])


@pytest.mark.parametrize("criterion", sorted(EXPECTED_COUNTS))
def test_counts(routings_by_criterion, criterion):
    counts = {f: len(v) for f, v in routings_by_criterion[criterion].items()}
    assert counts == EXPECTED_COUNTS[criterion]
    assert R.count_routings("projection") == EXPECTED_COUNTS["projection"]


def test_svd_basis_criteria_cannot_reproduce_n_plus_2(routings_by_criterion):
    # A single SVD basis vector is basis-dependent and misses routings whose positive null
    # vectors are combinations of basis vectors (observed with numpy/LAPACK: 68 of 80 for
    # N+2, 108 and 94 of 168 for 2N); they are always subsets of the exact set.
    exact = {f: {_column_class(S) for S in v} for f, v in routings_by_criterion["exact"].items()}
    for criterion in ("svd-any", "svd-last"):
        found = routings_by_criterion[criterion]
        assert len(found["N+1"]) == 12
        assert len(found["N+2"]) < 80
        for family, Ss in found.items():
            assert {_column_class(S) for S in Ss} <= exact[family]


def test_raw_counts_with_permuted_copies():
    assert R.count_routings("exact", unique=False) == {"N+1": 24, "N+2": 296, "2N": 936}


@pytest.mark.parametrize("criterion", R.CRITERIA)
def test_every_routing_meets_each_condition(routings_by_criterion, criterion):
    for family, Ss in routings_by_criterion[criterion].items():
        mask = R.BASE_PATTERNS[family]
        for S in Ss:
            assert np.array_equal(S != 0, mask)
            assert np.linalg.matrix_rank(S.astype(float)) == 3
            assert all((row > 0).any() and (row < 0).any() for row in S)
            x = _positive_null_vector(S)
            assert x is not None and np.all(x > 0.5)
            assert np.allclose(S @ x, 0.0, atol=1e-9)


def test_no_two_routings_are_column_permutations(routings_by_criterion):
    for by_family in routings_by_criterion.values():
        for Ss in by_family.values():
            classes = [_column_class(S) for S in Ss]
            assert len(set(classes)) == len(classes)


def test_enumeration_is_deterministic():
    a = R.enumerate_routings("N+2")
    b = R.enumerate_routings("N+2")
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


def test_naive_2n_is_realizable_and_enumerated(routings_by_criterion):
    for criterion in ("exact", "projection"):
        assert R.is_realizable(R.NAIVE_2N, criterion)
        assert any(np.array_equal(S, R.NAIVE_2N) for S in routings_by_criterion[criterion]["2N"])
    assert np.array_equal(R.canonicalize_routing(R.NAIVE_2N[:, ::-1]), R.NAIVE_2N)


def test_rejects_rank_deficient():
    S = np.array([[1, -1, 1, -1], [0, 1, 1, -1], [0, 1, 1, -1]])  # rows 1 and 2 equal
    assert not R.is_full_rank(S)
    assert R.has_sign_change_per_row(S) and R.has_positive_null_vector(S)
    assert not R.is_realizable(S)


def test_rejects_missing_sign_change():
    S = np.array([[1, 1, 1, 1], [0, 1, -1, 1], [0, 0, 1, -1]])  # joint 0 has no extensor
    assert R.is_full_rank(S) and not R.has_sign_change_per_row(S)
    assert not R.is_realizable(S)


def test_rejects_without_positive_null_vector():
    # Full rank, a sign change per row, but every null vector has x[1] = 0 (rows 1, 2).
    S = np.array([[1, -1, -1, 1], [0, 1, 1, -1], [0, 0, 1, -1]])
    assert R.is_full_rank(S) and R.has_sign_change_per_row(S)
    assert not R.has_positive_null_vector(S)
    assert not R.is_realizable(S)
    assert not any(R.is_realizable(S, c) for c in R.CRITERIA)


def test_projection_rejects_a_zero_projection_that_exact_accepts():
    dropped = [
        S for S in R.enumerate_routings("2N", "exact") if not R.is_realizable(S, "projection")
    ]
    assert len(dropped) == 8
    for S in dropped:
        N = R.null_space_basis(S)
        p = N.T @ (N @ np.ones(6))
        assert np.isclose(p.min(), 0.0, atol=1e-9) and p.max() > 0.1


def test_bad_input_raises():
    with pytest.raises(ValueError, match="valid: N\\+1, N\\+2, 2N"):
        R.enumerate_routings("3N")
    with pytest.raises(ValueError, match="criterion"):
        R.is_realizable(R.NAIVE_2N, "magic")
    with pytest.raises(ValueError, match="-1/0/\\+1"):
        R.is_full_rank(np.array([[2, -1]]))


def _run_cli(argv):
    parser = argparse.ArgumentParser()
    routings_command.register(parser.add_subparsers())
    args = parser.parse_args(argv)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert args.func(args) == 0
    return out.getvalue()


def test_command_json_and_text():
    doc = json.loads(_run_cli(["routings", "--json", "--criterion", "projection"]))
    assert doc["criterion"] == "projection"
    assert {f: v["count"] for f, v in doc["families"].items()} == EXPECTED_COUNTS["projection"]
    assert np.array(doc["families"]["N+1"]["routings"]).shape == (12, 3, 4)
    text = _run_cli(["routings", "--family", "N+1"])
    assert "N+1: 12 routings" in text and "total: 12" in text
