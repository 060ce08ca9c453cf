"""Enumeration of realizable, unique tendon routings (seed paper Sec. 2.2, Fig. 3).

A routing of a three-joint finger is a sign matrix :math:`S \\in \\{-1, 0, 1\\}^{3 \\times n}`
(rows: joints from the base, columns: tendons). The finger only admits pseudo-triangular
routings, so each family starts from a base pattern whose ``#`` entries are filled with
:math:`\\pm 1` in a full combinatoric search. A filled pattern is *realizable* (the
controllability conditions of Lee & Tsai, the paper's Ref. [25]) when

1. :math:`\\operatorname{rank} S = 3` (every joint torque can be produced),
2. every row holds a +1 and a -1 (each joint has a flexor and an extensor),
3. the null space of :math:`S` holds a vector with all elements of one sign (the tendons
   can all be taut while the finger holds a posture: :math:`S x = 0`, :math:`x > 0`).

Routings that differ only by tendon order (a column permutation) are the same routing.

Condition 3 has several computational readings, chosen by ``criterion``:

``"exact"``
    The linear program :math:`\\exists x: S x = 0,\\ x \\ge 1` (HiGHS). The exact test.
``"projection"``
    The orthogonal projection :math:`p = (I - S^+ S)\\,\\mathbf{1}` of uniform tensions onto
    the null space (built from the SVD null-space basis :math:`N`, :math:`p = N^T N \\mathbf{1}`)
    is strictly one-signed. Basis-independent and sufficient but not necessary; it rejects
    eight 2N routings whose positive null vectors all lie away from the uniform direction
    (their projection has an exact zero), giving the paper's 12 / 80 / 160.
``"svd-any"``, ``"svd-last"``
    Some (any) / the last right-singular null vector of ``numpy.linalg.svd`` is one-signed.
    These depend on the arbitrary basis LAPACK returns and on tendon order; a routing is
    kept if any member of its column-permutation class passes.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import numpy as np
from scipy.optimize import linprog

#: Singular values below this count as zero (entries of S are -1, 0, +1).
RANK_TOL = 1e-9
#: A null-vector element must exceed this (in magnitude) to count as signed.
SIGN_TOL = 1e-9

BASE_PATTERNS: dict[str, np.ndarray] = {
    "N+1": np.array([[1, 1, 1, 1], [0, 1, 1, 1], [0, 0, 1, 1]], dtype=bool),
    "N+2": np.array([[1, 1, 1, 1, 1], [0, 1, 1, 1, 1], [0, 0, 0, 1, 1]], dtype=bool),
    "2N": np.array([[1, 1, 1, 1, 1, 1], [0, 0, 1, 1, 1, 1], [0, 0, 0, 0, 1, 1]], dtype=bool),
}
"""Masks of the ``#`` entries of the paper's base moment-arm matrices (Fig. 3)."""

#: The paper's naive 2N routing (Sec. 2.3.1), all large pulleys.
NAIVE_2N = np.array([[1, -1, 1, -1, 1, -1], [0, 0, 1, -1, 1, -1], [0, 0, 0, 0, 1, -1]], dtype=int)


def _as_signs(S: np.ndarray) -> np.ndarray:
    S = np.asarray(S)
    if S.ndim != 2 or not np.all(np.isin(S, (-1, 0, 1))):
        raise ValueError(f"routing must be a 2-D matrix of -1/0/+1, got shape {S.shape}")
    return S.astype(float)


def is_full_rank(S: np.ndarray) -> bool:
    """Condition 1: :math:`\\operatorname{rank} S` equals the number of joints."""
    S = _as_signs(S)
    return int(np.linalg.matrix_rank(S, tol=RANK_TOL)) == S.shape[0]


def has_sign_change_per_row(S: np.ndarray) -> bool:
    """Condition 2: every joint has a tendon of each sign (a flexor and an extensor)."""
    S = _as_signs(S)
    return bool(np.all((S > 0).any(axis=1) & (S < 0).any(axis=1)))


def has_positive_null_vector(S: np.ndarray) -> bool:
    """Condition 3, exact: :math:`\\exists x \\in \\mathbb{R}^n,\\ S x = 0,\\ x \\ge 1`.

    The scaling :math:`x \\ge 1` makes strict positivity a closed LP constraint; an
    all-negative null vector is the negation of a positive one. A one-signed projection
    of uniform tensions (see ``"projection"``) is a witness, so the LP runs only without it.
    """
    S = _as_signs(S)
    if _projection_test(S):
        return True
    m, n = S.shape
    result = linprog(
        np.zeros(n), A_eq=S, b_eq=np.zeros(m), bounds=[(1.0, None)] * n, method="highs"
    )
    return result.status == 0


def null_space_basis(S: np.ndarray) -> np.ndarray:
    """Orthonormal null-space basis of ``S`` from the SVD, one vector per row."""
    S = _as_signs(S)
    _, sigma, Vt = np.linalg.svd(S)
    return Vt[int(np.sum(sigma > RANK_TOL)) :]


def _one_signed(v: np.ndarray) -> bool:
    return bool(np.all(v > SIGN_TOL) or np.all(v < -SIGN_TOL))


def _projection_test(S: np.ndarray) -> bool:
    N = null_space_basis(S)
    return _one_signed(N.T @ (N @ np.ones(N.shape[1])))


def _svd_any_test(S: np.ndarray) -> bool:
    return any(_one_signed(v) for v in null_space_basis(S))


def _svd_last_test(S: np.ndarray) -> bool:
    N = null_space_basis(S)
    return len(N) > 0 and _one_signed(N[-1])


_NULL_TESTS: dict[str, Callable[[np.ndarray], bool]] = {
    "exact": has_positive_null_vector,
    "projection": _projection_test,
    "svd-any": _svd_any_test,
    "svd-last": _svd_last_test,
}
CRITERIA: tuple[str, ...] = tuple(_NULL_TESTS)
#: Criteria whose verdict does not change under a column permutation.
PERMUTATION_INVARIANT = frozenset({"exact", "projection"})


def _null_test(criterion: str) -> Callable[[np.ndarray], bool]:
    if criterion not in _NULL_TESTS:
        raise ValueError(f"unknown criterion {criterion!r}; valid: {', '.join(CRITERIA)}")
    return _NULL_TESTS[criterion]


def is_realizable(S: np.ndarray, criterion: str = "exact") -> bool:
    """All three controllability conditions, condition 3 read by ``criterion``."""
    test = _null_test(criterion)
    return is_full_rank(S) and has_sign_change_per_row(S) and test(_as_signs(S))


def canonicalize_routing(S: np.ndarray) -> np.ndarray:
    """Representative of the column-permutation class of ``S``.

    Columns are sorted by their zero pattern (base-most joint first, longest tendons last)
    and, within one zero pattern, in descending lexicographic order of signs, so a
    pseudo-triangular routing stays pseudo-triangular and :data:`NAIVE_2N` maps to itself.
    """
    S = np.asarray(S, dtype=int)
    return np.array(sorted(S.T.tolist(), key=_column_order), dtype=int).T


def _column_order(column: list[int]) -> tuple:
    crossed = [x != 0 for x in column]
    return (sum(crossed), crossed, [-x for x in column])


def fill_pattern(family: str) -> np.ndarray:
    """All :math:`2^k` fillings of a base pattern, shape ``(2**k, joints, tendons)``.

    Filling ``b`` sets the ``i``-th ``#`` (row-major order) to -1 when bit ``i`` of ``b``
    is set and to +1 when it is clear.
    """
    mask = _pattern(family)
    idx = np.flatnonzero(mask)
    bits = (np.arange(2**idx.size)[:, None] >> np.arange(idx.size)) & 1
    fillings = np.zeros((bits.shape[0], mask.size), dtype=int)
    fillings[:, idx] = 1 - 2 * bits
    return fillings.reshape(-1, *mask.shape)


def _pattern(family: str) -> np.ndarray:
    if family not in BASE_PATTERNS:
        raise ValueError(f"unknown family {family!r}; valid: {', '.join(BASE_PATTERNS)}")
    return BASE_PATTERNS[family]


def enumerate_routings(
    family: str, criterion: str = "exact", unique: bool = True
) -> list[np.ndarray]:
    """Realizable routings of one family, one canonical matrix per permutation class.

    Classes are listed in the order their first member appears in :func:`fill_pattern`,
    each as :func:`canonicalize_routing` of it. For a basis-dependent criterion (``svd-*``)
    a class is kept when any of its members passes; otherwise one member is tested. With
    ``unique=False`` every realizable filling is returned as filled (column-permuted
    copies included). Results are cached; the caller receives copies.
    """
    return [S.copy() for S in _enumerate_routings(family, criterion, unique)]


@functools.cache
def _enumerate_routings(family: str, criterion: str, unique: bool) -> tuple[np.ndarray, ...]:
    test = _null_test(criterion)
    fillings = fill_pattern(family)
    # Conditions 1 and 2 for all fillings at once; condition 3 only for the survivors.
    sigma = np.linalg.svd(fillings.astype(float), compute_uv=False)
    ranked = np.sum(sigma > RANK_TOL, axis=1) == fillings.shape[1]
    signed = np.all((fillings > 0).any(axis=2) & (fillings < 0).any(axis=2), axis=1)
    candidates = fillings[ranked & signed]
    if not unique:
        return tuple(S for S in candidates if test(S.astype(float)))
    classes: dict[bytes, list[np.ndarray]] = {}
    for S in candidates:
        classes.setdefault(canonicalize_routing(S).tobytes(), []).append(S)
    kept = []
    for members in classes.values():
        if criterion in PERMUTATION_INVARIANT:
            members = members[:1]
        if any(test(M.astype(float)) for M in members):
            kept.append(canonicalize_routing(members[0]))
    return tuple(kept)


def count_routings(criterion: str = "exact", unique: bool = True) -> dict[str, int]:
    """Number of realizable routings per family (paper: 12, 80, 160 unique; 252 in all).

    ``unique=False`` counts column-permuted copies too (see :func:`enumerate_routings`).
    """
    return {f: len(enumerate_routings(f, criterion, unique)) for f in BASE_PATTERNS}
