"""Correspondence search: the nearest neighbour in ``dst`` of every point of ``src``.

ICP spends most of its time here (Besl & McKay 1992, sec. III; Rusinkiewicz & Levoy 2001,
"Efficient variants of the ICP algorithm", sec. 5): for every source point the closest
reference point,

    j(i) = argmin_j |src_i - dst_j|,        d_i = |src_i - dst_j(i)|   (Euclidean, not squared).

Three ways to find it, with their cost for N queries against M reference points:

* ``"brute"``  -- every pair, O(N M) time; exact. Computed in blocks so that memory stays
  O(block M), with ``|a - b|^2 = |a|^2 - 2 a.b + |b|^2`` on clouds centred at dst's mean and the
  winner's distance recomputed directly (the expanded form loses digits when |a| >> |a - b|:
  1000 km from the origin, |b|^2 ~ 1e12 m^2 leaves 1e-4 m^2 of precision).
* ``"kdtree"`` -- a k-d tree (Bentley 1975; Friedman, Bentley & Finkel 1977) over ``dst``:
  O(M log M) to build, about O(log M) per query; exact. scipy's ``cKDTree``.
* ``"voxel"``  -- a voxel hash map (:class:`odolib.voxel_map.VoxelHashMap`, as KISS-ICP): only the
  3 x 3 x 3 voxels around the query are searched, O(1) per query for a bounded density;
  exact for every pair closer than the voxel size, else it may miss or return nothing.

Pairs farther than ``max_distance`` are reported with index -1 and distance inf (rejection).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .validation import as_points
from .voxel_map import VoxelHashMap

__all__ = ["nearest_neighbors", "METHODS"]

METHODS = ("brute", "kdtree", "voxel")

#: Pairwise distances computed at once by the brute-force search (rows x columns).
_BLOCK_ELEMENTS = 4_000_000


def _check_max_distance(max_distance: float) -> float:
    try:
        md = float(max_distance)
    except (TypeError, ValueError):
        raise TypeError(f"max_distance: expected a number [m], got {max_distance!r}") from None
    if not md > 0:
        raise ValueError(f"max_distance: expected a positive distance [m] (or inf), got {max_distance!r}")
    return md


def _brute_force(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact nearest neighbours by comparing every pair, block by block."""
    n = len(src)
    idx = np.empty(n, dtype=np.intp)
    block = max(1, _BLOCK_ELEMENTS // max(len(dst), 1))
    origin = dst.mean(axis=0)                            # far from the origin |b|^2 would swamp
    a_all, b = src - origin, dst - origin                # the differences: centre both clouds first
    dst_sq = np.einsum("ij,ij->i", b, b)
    for start in range(0, n, block):
        a = a_all[start:start + block]
        d2 = dst_sq[None, :] - 2.0 * a @ b.T            # |a|^2 is the same for a row: left out
        idx[start:start + block] = np.argmin(d2, axis=1)
    dist = np.linalg.norm(src - dst[idx], axis=1)       # recomputed directly: full precision
    return idx, dist


def nearest_neighbors(src, dst, method: str = "kdtree", max_distance: float = np.inf,
                      voxel_size: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """For every point of ``src`` its nearest neighbour in ``dst`` and the Euclidean distance.

    src: (N,3) query points [m] (any frame, the same as dst).
    dst: (M,3) reference points [m], M >= 1.
    method: ``"brute"`` (O(NM), exact), ``"kdtree"`` (scipy cKDTree, exact) or ``"voxel"``
        (voxel hash map of ``dst`` with cell size ``voxel_size``; searches the 27 cells around the
        query, exact for neighbours closer than ``voxel_size``).
    max_distance: pairs farther than this [m] are rejected: index -1, distance inf.
    voxel_size: cell size [m] of the voxel method (default: ``max_distance`` if finite, else 1 m).

    Returns ``indices``: (N,) int, ``dst[indices[i]]`` is closest to ``src[i]``; ``distances``:
    (N,) float, ``|src[i] - dst[indices[i]]|`` [m] (not squared). Ties go to the lower index for
    "brute"; the k-d tree may pick any of equally distant points.
    """
    if method not in METHODS:
        raise ValueError(f"method: expected one of {METHODS}, got {method!r}")
    S = as_points("src", src)
    D = as_points("dst", dst, min_count=1)
    md = _check_max_distance(max_distance)
    if len(S) == 0:
        return np.empty(0, dtype=np.intp), np.empty(0)
    if method == "brute":
        idx, dist = _brute_force(S, D)
    elif method == "kdtree":
        dist, idx = cKDTree(D).query(S, k=1, distance_upper_bound=md)
        idx = np.asarray(idx, dtype=np.intp)
    else:
        size = float(voxel_size) if voxel_size is not None else (md if np.isfinite(md) else 1.0)
        vmap = VoxelHashMap(size, max_points_per_voxel=len(D), resolution=0.0)
        vmap.add_points(D)                    # no cap, no spacing rule: map index = dst index
        idx, dist = vmap.nearest_in_voxels(S, max_distance=md, return_map_indices=True)
    far = ~(dist <= md)
    if np.any(far):
        idx = idx.copy()
        idx[far] = -1
        dist = np.where(far, np.inf, dist)
    return idx, dist
