"""Pareto analysis (minimisation), numpy only: dominance, ranks, hypervolume, knee, spacing.

Conventions, for every function here:

* objectives are columns, to be minimised; inputs are never modified;
* a row with a NaN is never non-dominated, takes no part in dominance, and gets rank -1
  (failed runs are excluded and reported by the caller);
* point a dominates b when a <= b in every objective and a < b in at least one;
* duplicates: identical non-dominated rows do not dominate each other; with
  ``keep_weakly=False`` only the first of them (lowest index) is marked, with
  ``keep_weakly=True`` all are;
* 0 rows give empty results; 1 objective is handled (the minimum).
"""

from __future__ import annotations

import numpy as np


def _as_points(points: np.ndarray) -> np.ndarray:
    arr = np.asarray(points, dtype=float)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise ValueError(f"points must be a 2-D array (rows = points, columns = objectives), got shape {arr.shape}")
    if arr.shape[1] < 1 and arr.shape[0] > 0:
        raise ValueError("points need at least one objective column")
    return arr


def _nondominated_2d(p: np.ndarray, keep_weakly: bool) -> np.ndarray:
    n = len(p)
    order = np.lexsort((np.arange(n), p[:, 1], p[:, 0]))  # by f1, then f2, then index
    f1, f2 = p[order, 0], p[order, 1]
    # a point is non-dominated iff its f2 beats every f2 before it in this order
    prev_min = np.concatenate(([np.inf], np.minimum.accumulate(f2)[:-1]))
    strict = f2 < prev_min
    if keep_weakly:
        # identical points are adjacent: each copies the verdict on the first of its run
        new_run = np.concatenate(([True], (f1[1:] != f1[:-1]) | (f2[1:] != f2[:-1])))
        run_id = np.cumsum(new_run) - 1
        strict = strict[new_run][run_id]
    mask = np.zeros(n, dtype=bool)
    mask[order] = strict
    return mask


def _nondominated_nd(p: np.ndarray, keep_weakly: bool) -> np.ndarray:
    n = len(p)
    mask = np.ones(n, dtype=bool)
    chunk = max(1, 2_000_000 // max(n * p.shape[1], 1))
    for start in range(0, n, chunk):
        block = p[start : start + chunk]  # (b, m)
        le = np.all(p[None, :, :] <= block[:, None, :], axis=2)  # (b, n): p_j <= block_i
        lt = np.any(p[None, :, :] < block[:, None, :], axis=2)
        mask[start : start + chunk] = ~np.any(le & lt, axis=1)
    if not keep_weakly:
        idx = np.flatnonzero(mask)
        _, first = np.unique(p[idx], axis=0, return_index=True)
        keep = np.zeros(n, dtype=bool)
        keep[idx[first]] = True
        mask = keep
    return mask


def is_nondominated(points: np.ndarray, /, *, keep_weakly: bool = False) -> np.ndarray:
    """Boolean mask of the non-dominated rows of ``points`` (minimisation).

    Parameters
    ----------
    points : array of shape (n, m)
        n points, m objectives (a 1-D array is one objective).
    keep_weakly : bool
        Also mark duplicates of non-dominated points (see module docstring).

    Returns
    -------
    ndarray of bool, shape (n,)

    Notes
    -----
    Two objectives take O(n log n) (sort, then one sweep); more take O(n^2 m) in blocks.
    """
    p = _as_points(points)
    n = len(p)
    out = np.zeros(n, dtype=bool)
    if n == 0:
        return out
    finite = ~np.any(np.isnan(p), axis=1)
    idx = np.flatnonzero(finite)
    q = p[idx]
    if q.shape[1] == 1:
        lowest = q[:, 0] == q[:, 0].min() if len(q) else np.zeros(0, dtype=bool)
        if not keep_weakly and lowest.any():
            first = np.flatnonzero(lowest)[0]
            lowest = np.zeros_like(lowest)
            lowest[first] = True
        sub = lowest
    elif q.shape[1] == 2:
        sub = _nondominated_2d(q, keep_weakly)
    else:
        sub = _nondominated_nd(q, keep_weakly)
    out[idx] = sub
    return out


def nondominated_ranks(points: np.ndarray, /) -> np.ndarray:
    """Non-dominated sorting: rank 0 for the front, 1 for the front of the rest, ...; -1 for NaN rows.

    Duplicates share a rank.
    """
    p = _as_points(points)
    ranks = np.full(len(p), -1, dtype=int)
    remaining = np.flatnonzero(~np.any(np.isnan(p), axis=1))
    rank = 0
    while remaining.size:
        front = is_nondominated(p[remaining], keep_weakly=True)
        ranks[remaining[front]] = rank
        remaining = remaining[~front]
        rank += 1
    return ranks


def hypervolume(points: np.ndarray, reference: np.ndarray) -> float:
    """Exact hypervolume dominated by ``points`` and bounded by ``reference`` (2 or 3 objectives).

    Points that do not strictly dominate the reference in every objective contribute nothing.
    NaN rows are ignored.
    """
    p = _as_points(points)
    ref = np.asarray(reference, dtype=float).ravel()
    if p.shape[1] != ref.size:
        raise ValueError(f"reference has {ref.size} objectives, points have {p.shape[1]}")
    p = p[~np.any(np.isnan(p), axis=1)]
    p = p[np.all(p < ref, axis=1)]
    if len(p) == 0:
        return 0.0
    if p.shape[1] == 2:
        return _hv2d(p, ref)
    if p.shape[1] == 3:
        return _hv3d(p, ref)
    raise ValueError(f"hypervolume is implemented for 2 or 3 objectives, got {p.shape[1]}")


def _hv2d(p: np.ndarray, ref: np.ndarray) -> float:
    front = p[is_nondominated(p)]
    front = front[np.argsort(front[:, 0], kind="stable")]
    right = np.append(front[1:, 0], ref[0])
    return float(np.sum((right - front[:, 0]) * (ref[1] - front[:, 1])))


def _hv3d(p: np.ndarray, ref: np.ndarray) -> float:
    front = p[is_nondominated(p)]
    front = front[np.argsort(front[:, 2], kind="stable")]
    levels = np.append(front[1:, 2], ref[2])
    total = 0.0
    for i in range(len(front)):
        height = levels[i] - front[i, 2]
        if height > 0:
            total += height * _hv2d(front[: i + 1, :2], ref[:2])
    return float(total)


def knee_index(points: np.ndarray) -> int:
    """Index of the knee of a 2-D front: the point farthest below the line through the extremes.

    Each objective is normalised to [0, 1] by the front's own minimum and maximum, so the line
    joins (0, 1) and (1, 0); the knee maximises 1 - f1 - f2 (distance to that line, up to sqrt(2)).
    Only non-dominated, finite rows are candidates; the index refers to ``points``.

    Raises
    ------
    ValueError
        If there are not two objectives or no finite point.
    """
    p = _as_points(points)
    if p.shape[1] != 2:
        raise ValueError(f"the knee is defined here for 2 objectives, got {p.shape[1]}")
    mask = is_nondominated(p)
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        raise ValueError("no finite point to take a knee of")
    f = p[idx]
    lo, hi = f.min(axis=0), f.max(axis=0)
    span = np.where(hi > lo, hi - lo, 1.0)
    z = (f - lo) / span
    return int(idx[np.argmax(1.0 - z[:, 0] - z[:, 1])])


def spacing(points: np.ndarray) -> float:
    """Schott's spacing of a set: the standard deviation of each point's L1 distance to its nearest other.

    0 for evenly spaced sets; NaN rows ignored; 0.0 for fewer than two points.
    """
    p = _as_points(points)
    p = p[~np.any(np.isnan(p), axis=1)]
    if len(p) < 2:
        return 0.0
    d = np.abs(p[:, None, :] - p[None, :, :]).sum(axis=2)
    np.fill_diagonal(d, np.inf)
    nearest = d.min(axis=1)
    return float(np.sqrt(np.sum((nearest - nearest.mean()) ** 2) / (len(p) - 1)))


def normalise(points: np.ndarray, lower: np.ndarray | None = None, upper: np.ndarray | None = None) -> np.ndarray:
    """Scale each objective to [0, 1] by ``lower`` and ``upper`` (default: the finite rows' min and max)."""
    p = _as_points(points)
    finite = p[~np.any(np.isnan(p), axis=1)]
    lo = np.asarray(lower, dtype=float) if lower is not None else finite.min(axis=0)
    hi = np.asarray(upper, dtype=float) if upper is not None else finite.max(axis=0)
    span = np.where(hi > lo, hi - lo, 1.0)
    return (p - lo) / span
