from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from pareto_shev.analysis.pareto import hypervolume, is_nondominated, knee_index, nondominated_ranks, spacing


def brute_nondominated(p: np.ndarray, keep_weakly: bool) -> np.ndarray:
    n = len(p)
    out = np.zeros(n, dtype=bool)
    for i in range(n):
        if np.any(np.isnan(p[i])):
            continue
        dominated = False
        for j in range(n):
            if j != i and not np.any(np.isnan(p[j])) and np.all(p[j] <= p[i]) and np.any(p[j] < p[i]):
                dominated = True
                break
        if dominated:
            continue
        if not keep_weakly:
            earlier_dup = any(np.array_equal(p[j], p[i]) for j in range(i))
            if earlier_dup:
                continue
        out[i] = True
    return out


# small integer grids make ties and duplicates common
point_sets = st.integers(1, 4).flatmap(
    lambda m: arrays(np.float64, st.tuples(st.integers(0, 40), st.just(m)), elements=st.integers(0, 6).map(float))
)


@settings(max_examples=300, deadline=None)
@given(point_sets, st.booleans())
def test_nondominated_matches_brute_force(p, keep_weakly):
    np.testing.assert_array_equal(is_nondominated(p, keep_weakly=keep_weakly), brute_nondominated(p, keep_weakly))


@settings(max_examples=150, deadline=None)
@given(point_sets, st.randoms(use_true_random=False))
def test_permutation_invariance_and_no_mutation(p, rnd):
    before = p.copy()
    mask = is_nondominated(p, keep_weakly=True)
    np.testing.assert_array_equal(p, before)
    perm = list(range(len(p)))
    rnd.shuffle(perm)
    perm = np.array(perm, dtype=int)
    np.testing.assert_array_equal(is_nondominated(p[perm], keep_weakly=True), mask[perm])
    # without keep_weakly the set of distinct front points is the same whatever the order
    a = {tuple(r) for r in p[is_nondominated(p)]}
    b = {tuple(r) for r in p[perm][is_nondominated(p[perm])]}
    assert a == b


def test_nan_rows_empty_and_one_objective():
    p = np.array([[1.0, 2.0], [np.nan, 0.0], [2.0, 1.0], [3.0, 3.0]])
    np.testing.assert_array_equal(is_nondominated(p), [True, False, True, False])
    np.testing.assert_array_equal(nondominated_ranks(p), [0, -1, 0, 1])
    assert is_nondominated(np.zeros((0, 2))).shape == (0,)
    np.testing.assert_array_equal(is_nondominated(np.array([3.0, 1.0, 1.0])), [False, True, False])
    np.testing.assert_array_equal(is_nondominated(np.array([3.0, 1.0, 1.0]), keep_weakly=True), [False, True, True])
    with pytest.raises(ValueError):
        is_nondominated(np.zeros((2, 2, 2)))


@settings(max_examples=100, deadline=None)
@given(point_sets)
def test_ranks_peel_fronts(p):
    ranks = nondominated_ranks(p)
    for r in range(ranks.max(initial=-1) + 1):
        rest = ranks >= r
        # rank r is exactly the non-dominated set of what the earlier ranks left: no more, no fewer
        np.testing.assert_array_equal(brute_nondominated(p[rest], True), ranks[rest] == r)
        assert np.any(ranks == r)


def grid_hypervolume(p: np.ndarray, ref: np.ndarray) -> float:
    """Exact count on the grid of distinct coordinates (independent of the sweep algorithm)."""
    p = p[np.all(p < ref, axis=1)]
    if len(p) == 0:
        return 0.0
    axes = [np.unique(np.append(p[:, k], ref[k])) for k in range(p.shape[1])]
    total = 0.0
    for cell in itertools.product(*[range(len(a) - 1) for a in axes]):
        lo = np.array([axes[k][c] for k, c in enumerate(cell)])
        hi = np.array([axes[k][c + 1] for k, c in enumerate(cell)])
        if np.any(np.all(p <= lo, axis=1)):
            total += float(np.prod(hi - lo))
    return total


def inclusion_exclusion_hypervolume(p: np.ndarray, ref: np.ndarray) -> float:
    p = p[np.all(p < ref, axis=1)]
    total = 0.0
    for k in range(1, len(p) + 1):
        for subset in itertools.combinations(range(len(p)), k):
            corner = p[list(subset)].max(axis=0)
            total += (-1) ** (k + 1) * float(np.prod(ref - corner))
    return total


@settings(max_examples=120, deadline=None)
@given(
    st.integers(2, 3).flatmap(
        lambda m: arrays(np.float64, st.tuples(st.integers(0, 7), st.just(m)), elements=st.integers(0, 5).map(float))
    )
)
def test_hypervolume_against_grid_and_inclusion_exclusion(p):
    ref = np.full(p.shape[1], 6.0)
    hv = hypervolume(p, ref)
    assert hv == pytest.approx(grid_hypervolume(p, ref))
    assert hv == pytest.approx(inclusion_exclusion_hypervolume(p, ref))


def test_hypervolume_known_cases():
    assert hypervolume(np.array([[1.0, 1.0]]), np.array([3.0, 3.0])) == 4.0
    assert hypervolume(np.array([[0.0, 2.0], [2.0, 0.0]]), np.array([3.0, 3.0])) == 5.0
    assert hypervolume(np.array([[4.0, 1.0]]), np.array([3.0, 3.0])) == 0.0
    assert hypervolume(np.array([[0.0, 0.0, 0.0]]), np.array([1.0, 2.0, 3.0])) == 6.0


def test_knee_and_spacing():
    front = np.array([[0.0, 1.0], [0.1, 0.3], [0.5, 0.2], [1.0, 0.0], [0.9, 0.9]])
    assert knee_index(front) == 1
    even = np.array([[0.0, 3.0], [1.0, 2.0], [2.0, 1.0], [3.0, 0.0]])
    assert spacing(even) == pytest.approx(0.0)
    assert spacing(np.array([[0.0, 3.0], [0.1, 2.9], [3.0, 0.0]])) > 0.5


def test_front_stats_without_the_kpi_its_pair_needs_say_so_instead_of_failing():
    """An energy-set group whose runs have no ``fuel_equivalent_g`` (the energy KPI off) has no front and no knee,
    said in a note; with the KPI, the same rows have both."""
    import pandas as pd

    from pareto_shev.analysis.fronts import ENERGY_OBJECTIVES, front_stats, knee_row

    rows = pd.DataFrame(
        {
            "run_id": ["a", "b", "c"],
            "status": "ok",
            "J1": [1.0, 2.0, 3.0],
            "fuel_equivalent_g": [float("nan")] * 3,
            "alpha1_nominal": 0.5,
            "alpha2_nominal": 0.5,
            "alpha3_nominal": 0.0,
        }
    )
    stats = front_stats(rows, ENERGY_OBJECTIVES)
    assert stats["front_size"] == 0 and "knee_run_id" not in stats and "fuel_equivalent_g" in stats["note"]
    assert knee_row(rows, ENERGY_OBJECTIVES) is None
    rows["fuel_equivalent_g"] = [3.0, 1.5, 1.0]
    stats = front_stats(rows, ENERGY_OBJECTIVES)
    assert stats["front_size"] == 3 and stats["knee_run_id"] == "b" and "note" not in stats
