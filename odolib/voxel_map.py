"""A voxel hash map: the local map of a LiDAR odometry, as in KISS-ICP (Vizzo et al. 2023, sec. III-C).

Space is cut into cubic voxels of size v; a point p lives in voxel ``floor(p / v)``. The map
stores at most ``max_points_per_voxel`` points per voxel (KISS-ICP: 20) and a new point is not
added where the map already has one closer than the *resolution* ``v / sqrt(max_points_per_voxel)``
(here: the same cell of a grid of that size), so a vehicle standing still does not fill the map
with copies. After each scan, points farther than ``max_distance`` from the vehicle are dropped:
the map stays local and its size bounded.

Here the voxels are not a Python dict but integer keys packed into one int64 per point
(``odolib.sampling.pack_keys``), kept in numpy arrays; inserting a scan is a sort.

Nearest-neighbour search, two ways:

* :meth:`VoxelHashMap.nearest` builds a k-d tree over the map's points once per change and
  queries it (fast in numpy; exact);
* :meth:`VoxelHashMap.nearest_in_voxels` looks only into the 27 voxels around each query, as
  KISS-ICP does: constant work per query for a bounded density, exact for neighbours closer
  than v (which is all ICP needs once its threshold is below v).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .sampling import pack_keys
from .validation import as_points, as_pose

__all__ = ["VoxelHashMap"]

_OFFSETS = np.array([(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)], dtype=np.int64)


def _packed(points: np.ndarray, size: float) -> np.ndarray:
    keys = np.floor(points / size).astype(np.int64)
    packed = pack_keys(keys)
    if packed is None:
        raise ValueError(f"points: coordinates beyond +-{size * 2**20:.3g} m do not fit the voxel keys "
                         f"of size {size} m")
    return packed


def _isin(values: np.ndarray, members: np.ndarray) -> np.ndarray:
    """``np.isin(values, members)`` for integer keys, by binary search in the sorted members:
    O((N + M) log M), and here about ten times faster than np.isin's hashing for a map's 200k keys."""
    if len(members) == 0:
        return np.zeros(len(values), dtype=bool)
    ordered = np.sort(members)
    pos = np.minimum(np.searchsorted(ordered, values), len(ordered) - 1)
    return ordered[pos] == values


class VoxelHashMap:
    """Points in voxels of ``voxel_size`` [m], at most ``max_points_per_voxel`` each.

    voxel_size: edge length v of a voxel [m] (KISS-ICP: max_range / 100).
    max_points_per_voxel: cap per voxel (KISS-ICP: 20).
    max_distance: points farther than this from the origin given to :meth:`remove_far` /
        :meth:`update` are dropped [m] (KISS-ICP: the LiDAR's max range).
    resolution: minimum spacing of map points [m]: a new point is skipped if the map has a point
        in the same cell of this size; default ``v / sqrt(max_points_per_voxel)``, 0 disables it.
    """

    def __init__(self, voxel_size: float, max_points_per_voxel: int = 20, max_distance: float = np.inf,
                 resolution: float | None = None) -> None:
        if not (float(voxel_size) > 0 and np.isfinite(voxel_size)):
            raise ValueError(f"voxel_size: expected a positive size [m], got {voxel_size!r}")
        if int(max_points_per_voxel) != max_points_per_voxel or max_points_per_voxel < 1:
            raise ValueError(f"max_points_per_voxel: expected an integer >= 1, got {max_points_per_voxel!r}")
        if not float(max_distance) > 0:
            raise ValueError(f"max_distance: expected a positive distance [m], got {max_distance!r}")
        self.voxel_size = float(voxel_size)
        self.max_points_per_voxel = int(max_points_per_voxel)
        self.max_distance = float(max_distance)
        if resolution is None:
            resolution = self.voxel_size / np.sqrt(self.max_points_per_voxel)
        if resolution < 0:
            raise ValueError(f"resolution: expected a size >= 0 [m], got {resolution!r}")
        self.resolution = float(resolution)
        self.clear()

    # ------------------------------------------------------------------ contents
    def clear(self) -> None:
        """Remove every point."""
        self._points = np.empty((0, 3))
        self._keys = np.empty(0, dtype=np.int64)       # packed voxel key of each point
        self._cells = np.empty(0, dtype=np.int64)      # packed key at the resolution grid
        self._tree: cKDTree | None = None
        self._index = None

    def __len__(self) -> int:
        return len(self._points)

    @property
    def points(self) -> np.ndarray:
        """(P,3) the map's points [m] (a read-only view)."""
        view = self._points.view()
        view.flags.writeable = False
        return view

    @property
    def num_voxels(self) -> int:
        """Number of occupied voxels."""
        return int(len(np.unique(self._keys)))

    def _changed(self) -> None:
        self._tree = None
        self._index = None

    def add_points(self, points) -> int:
        """Insert (N,3) points given in the map frame; returns how many were kept."""
        P = as_points("points", points)
        if len(P) == 0:
            return 0
        keys = _packed(P, self.voxel_size)
        keep = np.ones(len(P), dtype=bool)
        if self.resolution > 0:
            cells = _packed(P, self.resolution)
            # one point per resolution cell: drop cells the map has, and repeats within the scan
            keep &= ~_isin(cells, self._cells)
            _, first = np.unique(cells, return_index=True)
            once = np.zeros(len(P), dtype=bool)
            once[first] = True
            keep &= once
        else:
            cells = np.zeros(len(P), dtype=np.int64)
        # cap per voxel: existing points first, then the new ones in their order
        all_keys = np.concatenate([self._keys, keys])
        candidate = np.concatenate([np.ones(len(self._keys), dtype=bool), keep])
        order = np.argsort(all_keys[candidate], kind="stable")
        sorted_keys = all_keys[candidate][order]
        starts = np.flatnonzero(np.r_[True, sorted_keys[1:] != sorted_keys[:-1]])
        sizes = np.diff(np.r_[starts, len(sorted_keys)])
        rank_sorted = np.arange(len(sorted_keys)) - np.repeat(starts, sizes)
        rank = np.empty_like(rank_sorted)
        rank[order] = rank_sorted
        cand_idx = np.flatnonzero(candidate)
        ok = np.ones(len(all_keys), dtype=bool)
        ok[cand_idx] = rank < self.max_points_per_voxel
        ok &= candidate
        new_ok = ok[len(self._keys):]
        if np.any(new_ok):
            self._points = np.concatenate([self._points, P[new_ok]])
            self._keys = np.concatenate([self._keys, keys[new_ok]])
            self._cells = np.concatenate([self._cells, cells[new_ok]])
            self._changed()
        return int(new_ok.sum())

    def remove_far(self, origin) -> int:
        """Drop the points farther than ``max_distance`` from ``origin`` (3,) [m]; returns how many."""
        o = np.asarray(origin, dtype=float).reshape(3)
        if not np.isfinite(self.max_distance) or len(self._points) == 0:
            return 0
        d2 = np.sum((self._points - o) ** 2, axis=1)
        keep = d2 <= self.max_distance**2
        removed = int(len(keep) - keep.sum())
        if removed:
            self._points, self._keys, self._cells = self._points[keep], self._keys[keep], self._cells[keep]
            self._changed()
        return removed

    def update(self, points_local, T_map_sensor) -> None:
        """Add a scan: ``points_local`` (N,3) in the sensor frame, placed with the sensor pose
        ``T_map_sensor`` (4,4); then drop what is now farther than ``max_distance`` from the sensor."""
        T = as_pose("T_map_sensor", T_map_sensor, sizes=(4,))
        P = as_points("points_local", points_local)
        self.add_points(P @ T[:3, :3].T + T[:3, 3])
        self.remove_far(T[:3, 3])

    # ------------------------------------------------------------------ search
    def nearest(self, query, max_distance: float = np.inf, return_map_indices: bool = False):
        """Nearest map point of each (N,3) query point, by a k-d tree over the map (exact).

        Returns ``(neighbours (N,3), distances (N,))``; with ``return_map_indices`` the indices
        into :attr:`points` instead of the points. Queries without a map point within
        ``max_distance`` get distance inf (and index -1 / a NaN point).
        """
        Q = as_points("query", query)
        if len(self._points) == 0:
            raise ValueError("the map is empty: add points before searching it")
        if self._tree is None:
            # rebuilt after every change (once per scan in an odometry): sliding-midpoint splits
            # instead of median ones build faster and find the same (exact) neighbours
            self._tree = cKDTree(self._points, balanced_tree=False)
        dist, idx = self._tree.query(Q, k=1, distance_upper_bound=max_distance)
        return self._result(idx, dist, return_map_indices)

    def _result(self, idx, dist, return_map_indices):
        found = np.isfinite(dist)
        idx = np.where(found, idx, -1).astype(np.intp)
        if return_map_indices:
            return idx, dist
        nb = np.full((len(idx), 3), np.nan)
        nb[found] = self._points[idx[found]]
        return nb, dist

    def _voxel_index(self):
        if self._index is None:
            order = np.argsort(self._keys, kind="stable")
            sk = self._keys[order]
            uniq, starts, counts = np.unique(sk, return_index=True, return_counts=True)
            self._index = (order, uniq, starts, counts)
        return self._index

    def nearest_in_voxels(self, query, max_distance: float = np.inf, return_map_indices: bool = False):
        """Nearest map point of each query among the 27 voxels around the query's voxel.

        Same returns as :meth:`nearest`. Exact whenever the true neighbour is closer than
        ``voxel_size``; queries with no map point in their 27 voxels get distance inf.
        """
        Q = as_points("query", query)
        if len(self._points) == 0:
            raise ValueError("the map is empty: add points before searching it")
        order, uniq, starts, counts = self._voxel_index()
        qk = np.floor(Q / self.voxel_size).astype(np.int64)
        nk = (qk[:, None, :] + _OFFSETS[None, :, :]).reshape(-1, 3)
        packed = pack_keys(nk)
        if packed is None:
            raise ValueError("query: coordinates too large for the voxel keys")
        pos = np.minimum(np.searchsorted(uniq, packed), len(uniq) - 1)
        hit = uniq[pos] == packed
        c = np.where(hit, counts[pos], 0)
        total = int(c.sum())
        dist = np.full(len(Q), np.inf)
        idx = np.full(len(Q), -1, dtype=np.intp)
        if total:
            qi = np.repeat(np.arange(len(nk)) // 27, c)
            within = np.arange(total) - np.repeat(np.cumsum(c) - c, c)
            pi = order[np.repeat(starts[pos], c) + within]
            diff = Q[qi] - self._points[pi]
            d2 = np.einsum("ij,ij->i", diff, diff)
            # qi is sorted: the minimum of each query's run of candidates
            run = np.flatnonzero(np.r_[True, qi[1:] != qi[:-1]])
            best = np.minimum.reduceat(d2, run)
            at_min = np.flatnonzero(d2 == np.repeat(best, np.diff(np.r_[run, total])))
            _, first = np.unique(qi[at_min], return_index=True)   # the first candidate at the minimum
            winner = at_min[first]
            dist[qi[winner]] = np.sqrt(d2[winner])
            idx[qi[winner]] = pi[winner]
        far = dist > max_distance
        dist[far] = np.inf
        return self._result(np.where(far, -1, idx), dist, return_map_indices)
