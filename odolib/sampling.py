"""Point subsets: fewer points for registration (Rusinkiewicz & Levoy 2001, sec. 3).

A 64-beam scan has 10^4 to 10^5 points; ICP needs far fewer, but *which* ones matters:

* ``uniform_subsample``  -- every s-th point in the scan's order (cheap; keeps the ring pattern).
* ``random_subsample``   -- n points drawn without replacement (seeded).
* ``voxel_downsample``   -- one point per occupied voxel, the *centroid* of the voxel's points
  (or the first one, as KISS-ICP does): a spatially even density, independent of the range.
* ``normal_space_subsample`` -- points spread evenly over the directions of their normals
  (Rusinkiewicz & Levoy 2001, sec. 3.1): small features whose normals are rare (a curb, a wall
  seen at a grazing angle) keep their points, so the few constraints on a slide along a large
  plane are not drowned by the plane's points.

Voxel of a point p with cell size v: ``key = floor(p / v)`` per axis (floor, not rounding and not
truncation towards zero: -0.2 m belongs to cell -1, not 0).
"""

from __future__ import annotations

import numpy as np

from .validation import as_points

__all__ = ["voxel_keys", "pack_keys", "voxel_downsample", "uniform_subsample", "random_subsample",
           "normal_space_subsample"]


def _check_size(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name}: expected a number [m], got {value!r}") from None
    if not (v > 0 and np.isfinite(v)):
        raise ValueError(f"{name}: expected a positive, finite size [m], got {value!r}")
    return v


def voxel_keys(points, voxel_size: float) -> np.ndarray:
    """Integer voxel coordinates ``floor(p / voxel_size)`` of (N,3) points: (N,3) int64."""
    P = as_points("points", points)
    v = _check_size("voxel_size", voxel_size)
    return np.floor(P / v).astype(np.int64)


_KEY_BITS = 21                      # 3 x 21 bits: voxel coordinates within +-2^20 pack into one int64
_KEY_OFFSET = 1 << (_KEY_BITS - 1)


def pack_keys(keys: np.ndarray) -> np.ndarray | None:
    """One int64 per (N,3) integer voxel key, ordered as the keys lexicographically; None if a
    coordinate is outside +-2^20 (then the caller groups the rows directly)."""
    if len(keys) and (keys.min() < -_KEY_OFFSET or keys.max() >= _KEY_OFFSET):
        return None
    k = keys + _KEY_OFFSET
    return (k[:, 0] << (2 * _KEY_BITS)) | (k[:, 1] << _KEY_BITS) | k[:, 2]


def _group(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Group rows of integer keys (ordered lexicographically): (inverse (N,), counts (M,))."""
    packed = pack_keys(keys)
    if packed is None:
        _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    else:
        _, inverse, counts = np.unique(packed, return_inverse=True, return_counts=True)
    return inverse.reshape(-1), counts


def voxel_downsample(points, voxel_size: float, reduce: str = "centroid") -> np.ndarray:
    """One point per occupied voxel of size ``voxel_size``.

    points: (N,3) points [m]. voxel_size: edge length v [m] of the cubic cells, voxel
    ``floor(p / v)``. reduce: ``"centroid"`` (the mean of the voxel's points) or ``"first"``
    (the first point of the voxel in the input order, as KISS-ICP's ``voxel_down_sample``).

    Returns (M,3) points, M = number of occupied voxels, ordered by voxel key (lexicographic).
    """
    P = as_points("points", points)
    if reduce not in ("centroid", "first"):
        raise ValueError(f"reduce: expected 'centroid' or 'first', got {reduce!r}")
    keys = voxel_keys(P, voxel_size)
    if len(P) == 0:
        return np.empty((0, 3))
    inverse, counts = _group(keys)
    if reduce == "first":
        order = np.argsort(inverse, kind="stable")      # input order kept within a voxel
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        return P[order[starts]].copy()
    sums = np.stack([np.bincount(inverse, weights=P[:, a], minlength=len(counts)) for a in range(3)],
                    axis=1)
    return sums / counts[:, None]


def uniform_subsample(points, step: int) -> np.ndarray:
    """Every ``step``-th point (points 0, step, 2 step, ...) of an (N,3) cloud."""
    P = as_points("points", points)
    if int(step) != step or step < 1:
        raise ValueError(f"step: expected an integer >= 1, got {step!r}")
    return P[:: int(step)].copy()


def random_subsample(points, n: int, seed: int | np.random.Generator | None = 0) -> np.ndarray:
    """``n`` points drawn without replacement (all of them if the cloud has fewer), seeded."""
    P = as_points("points", points)
    if int(n) != n or n < 0:
        raise ValueError(f"n: expected a non-negative integer, got {n!r}")
    rng = np.random.default_rng(seed)
    if n >= len(P):
        return P.copy()
    return P[np.sort(rng.choice(len(P), size=int(n), replace=False))]


def normal_space_subsample(points, normals, n: int, bins: int = 8,
                           seed: int | np.random.Generator | None = 0) -> np.ndarray:
    """Indices of ``n`` points spread evenly over the normal directions (normal-space sampling).

    points: (N,3); normals: (N,3) unit normals (sign ignored: n and -n share a bin).
    n: number of points to keep. bins: the sphere of directions is cut into ``bins`` x
    ``2 bins`` cells of (polar angle of |n_z|, azimuth mod pi).

    Points are drawn round-robin, one at random from each non-empty direction cell in turn, until
    n are chosen (Rusinkiewicz & Levoy 2001, sec. 3.1). Returns (n,) sorted int indices.
    """
    P = as_points("points", points)
    Nn = as_points("normals", normals)
    if len(Nn) != len(P):
        raise ValueError(f"normals: expected one normal per point ({len(P)}), got {len(Nn)}")
    if int(bins) != bins or bins < 1:
        raise ValueError(f"bins: expected an integer >= 1, got {bins!r}")
    if int(n) != n or n < 0:
        raise ValueError(f"n: expected a non-negative integer, got {n!r}")
    rng = np.random.default_rng(seed)
    if n >= len(P):
        return np.arange(len(P))
    u = Nn / np.maximum(np.linalg.norm(Nn, axis=1, keepdims=True), 1e-12)
    u = np.where(u[:, 2:3] < 0, -u, u)                      # n and -n are the same plane
    polar = np.arccos(np.clip(u[:, 2], -1.0, 1.0))          # [0, pi/2]
    azimuth = np.mod(np.arctan2(u[:, 1], u[:, 0]), np.pi)   # [0, pi)
    bi = np.minimum((polar / (np.pi / 2) * bins).astype(int), bins - 1)
    bj = np.minimum((azimuth / np.pi * 2 * bins).astype(int), 2 * bins - 1)
    cell = bi * (2 * bins) + bj
    order = rng.permutation(len(P))
    cell_sorted = cell[order]
    by_cell = order[np.argsort(cell_sorted, kind="stable")]
    cells, starts, counts = np.unique(cell[by_cell], return_index=True, return_counts=True)
    # rank of each point within its cell; round-robin = sort by (rank, random cell order)
    rank = np.arange(len(P)) - np.repeat(starts, counts)
    cell_order = rng.permutation(len(cells))
    tie = np.repeat(cell_order, counts)
    chosen = by_cell[np.lexsort((tie, rank))][: int(n)]
    return np.sort(chosen)
