"""Correspondence search, point subsets and the voxel hash map, against independent peers:
scipy's exhaustive distance matrix (cdist), KISS-ICP's voxel_down_sample and VoxelHashMap."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.distance import cdist

from odolib.correspondences import nearest_neighbors
from odolib.sampling import (normal_space_subsample, random_subsample, uniform_subsample, voxel_downsample,
                             voxel_keys)
from odolib.voxel_map import VoxelHashMap


def _clouds(seed, n=400, m=600, scale=5.0):
    rng = np.random.default_rng(seed)
    return rng.uniform(-scale, scale, (n, 3)), rng.uniform(-scale, scale, (m, 3))


# ---------------------------------------------------------------------- nearest neighbours

@pytest.mark.parametrize("method", ["brute", "kdtree"])
def test_nearest_neighbors_match_the_exhaustive_distance_matrix(method):
    src, dst = _clouds(0)
    D = cdist(src, dst)                       # scipy: every pairwise Euclidean distance
    idx, dist = nearest_neighbors(src, dst, method=method)
    np.testing.assert_array_equal(idx, np.argmin(D, axis=1))
    np.testing.assert_allclose(dist, D.min(axis=1), rtol=1e-12, atol=1e-12)


def test_distances_are_euclidean_not_squared():
    src = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]])
    dst = np.array([[3.0, 4.0, 0.0], [10.0, 0.0, 2.0]])
    for method in ("brute", "kdtree", "voxel"):
        idx, dist = nearest_neighbors(src, dst, method=method, voxel_size=6.0)
        np.testing.assert_array_equal(idx, [0, 1])
        np.testing.assert_allclose(dist, [5.0, 2.0])


def test_brute_force_keeps_full_precision_far_from_the_origin():
    # |a|^2 - 2ab + |b|^2 cancels catastrophically at 1e6 m; the distance is recomputed directly
    rng = np.random.default_rng(3)
    base = np.array([1e6, -2e6, 5e5])
    src = base + rng.uniform(0, 1, (50, 3))
    dst = base + rng.uniform(0, 1, (80, 3))
    _, dist = nearest_neighbors(src, dst, method="brute")
    np.testing.assert_allclose(dist, cdist(src, dst).min(axis=1), rtol=1e-9)


def test_voxel_search_is_exact_for_neighbours_closer_than_the_voxel():
    src, dst = _clouds(1, n=500, m=3000, scale=4.0)
    ref_idx, ref_dist = nearest_neighbors(src, dst, method="brute")
    idx, dist = nearest_neighbors(src, dst, method="voxel", voxel_size=0.8)
    close = ref_dist < 0.8
    assert close.mean() > 0.95
    np.testing.assert_array_equal(idx[close], ref_idx[close])
    np.testing.assert_allclose(dist[close], ref_dist[close])
    # it never reports a wrong (farther) neighbour as found
    found = np.isfinite(dist)
    assert np.all(dist[found] >= ref_dist[found] - 1e-12)


def test_max_distance_rejects_pairs():
    src, dst = _clouds(2)
    ref_idx, ref_dist = nearest_neighbors(src, dst, method="brute")
    for method in ("brute", "kdtree", "voxel"):
        idx, dist = nearest_neighbors(src, dst, method=method, max_distance=0.5)
        far = ref_dist > 0.5
        assert np.all(idx[far] == -1) and np.all(np.isinf(dist[far]))
        np.testing.assert_array_equal(idx[~far], ref_idx[~far])


@pytest.mark.parametrize("bad, match", [
    (dict(src=np.zeros((3, 2))), "src"),
    (dict(dst=np.zeros((0, 3))), "dst"),
    (dict(dst=np.full((2, 3), np.nan)), "dst"),
    (dict(method="octree"), "method"),
    (dict(max_distance=-1.0), "max_distance"),
])
def test_nearest_neighbors_bad_input(bad, match):
    args = dict(src=np.zeros((3, 3)), dst=np.ones((4, 3)))
    args.update(bad)
    with pytest.raises(ValueError, match=match):
        nearest_neighbors(**args)


# ---------------------------------------------------------------------- point subsets

def test_voxel_downsample_first_point_matches_kiss_icp():
    from kiss_icp.voxelization import voxel_down_sample
    rng = np.random.default_rng(4)
    pts = rng.uniform(-20, 20, (20000, 3))
    for v in (0.5, 1.3):
        ours = voxel_downsample(pts, v, reduce="first")
        kiss = voxel_down_sample(pts, v)
        assert len(ours) == len(kiss)
        np.testing.assert_array_equal(np.unique(ours, axis=0), np.unique(kiss, axis=0))


def test_voxel_downsample_centroids_by_a_dictionary():
    rng = np.random.default_rng(5)
    pts = rng.normal(0, 2.0, (3000, 3))
    v = 0.7
    groups: dict[tuple, list] = {}
    for p in pts:
        groups.setdefault(tuple(int(np.floor(c / v)) for c in p), []).append(p)
    expected = np.array([np.mean(groups[k], axis=0) for k in sorted(groups)])
    np.testing.assert_allclose(voxel_downsample(pts, v), expected, atol=1e-12)


def test_voxel_keys_floor_negative_coordinates():
    keys = voxel_keys(np.array([[-0.2, 0.2, -1.0], [0.99, -1.01, 2.5]]), 1.0)
    np.testing.assert_array_equal(keys, [[-1, 0, -1], [0, -2, 2]])


@settings(max_examples=30, deadline=None)
@given(st.floats(0.05, 3.0), st.integers(0, 10_000))
def test_voxel_downsample_properties(v, seed):
    pts = np.random.default_rng(seed).uniform(-5, 5, (300, 3))
    out = voxel_downsample(pts, v)
    keys_in = {tuple(k) for k in voxel_keys(pts, v)}
    assert len(out) == len(keys_in)
    # every centroid lies in the voxel it summarises (a voxel is convex)
    assert {tuple(k) for k in voxel_keys(out, v)} == keys_in


def test_subsets():
    rng = np.random.default_rng(6)
    pts = rng.normal(size=(1000, 3))
    np.testing.assert_array_equal(uniform_subsample(pts, 7), pts[::7])
    r = random_subsample(pts, 100, seed=1)
    assert r.shape == (100, 3) and len(np.unique(r, axis=0)) == 100
    np.testing.assert_array_equal(r, random_subsample(pts, 100, seed=1))
    # normal-space sampling: a rare direction keeps its share
    normals = np.tile([0.0, 0.0, 1.0], (1000, 1))
    normals[:20] = [1.0, 0.0, 0.0]                     # 2 % of the points are a "wall"
    idx = normal_space_subsample(pts, normals, 40, bins=4, seed=0)
    assert len(idx) == 40 and len(np.unique(idx)) == 40
    assert np.sum(idx < 20) == 20                      # the round-robin takes every wall point


@pytest.mark.parametrize("call, match", [
    (lambda p: voxel_downsample(p, 0.0), "voxel_size"),
    (lambda p: voxel_downsample(p, float("nan")), "voxel_size"),
    (lambda p: voxel_downsample(p[:, :2], 1.0), "points"),
    (lambda p: voxel_downsample(p, 1.0, reduce="median"), "reduce"),
    (lambda p: uniform_subsample(p, 0), "step"),
])
def test_subsets_bad_input(call, match):
    with pytest.raises(ValueError, match=match):
        call(np.ones((5, 3)))


# ---------------------------------------------------------------------- voxel hash map

def test_voxel_map_caps_voxels_and_spacing_like_kiss_icp():
    from kiss_icp.mapping import VoxelHashMap as KissMap
    rng = np.random.default_rng(7)
    pts = rng.uniform(0, 10, (20000, 3))
    ours = VoxelHashMap(1.0, max_points_per_voxel=20)
    ours.add_points(pts)
    kiss = KissMap(voxel_size=1.0, max_distance=100.0, max_points_per_voxel=20)
    kiss.add_points(pts)
    k_pts = kiss.point_cloud()
    # same voxels occupied, no voxel above the cap
    assert ours.num_voxels == len(np.unique(np.floor(k_pts), axis=0)) == 1000
    _, counts = np.unique(voxel_keys(ours.points, 1.0), axis=0, return_counts=True)
    assert counts.max() <= 20
    # the spacing rule keeps both maps far below the 20 000 input points and of similar size
    assert 0.5 < len(ours) / len(k_pts) < 2.0
    # adding the same points again adds nothing
    assert ours.add_points(pts) == 0


def test_voxel_map_removes_far_points_and_places_scans():
    m = VoxelHashMap(0.5, max_points_per_voxel=5, max_distance=10.0)
    local = np.array([[1.0, 0.0, 0.0], [8.0, 0.0, 0.0]])
    T = np.eye(4)
    T[:3, 3] = [5.0, 0.0, 0.0]
    m.update(local, T)                              # placed at x = 6 and 13
    np.testing.assert_allclose(np.sort(m.points[:, 0]), [6.0, 13.0])
    T2 = np.eye(4)
    T2[:3, 3] = [-3.0, 0.0, 0.0]
    m.update(np.empty((0, 3)), T2)                  # 13 m is now 16 m away: dropped
    np.testing.assert_allclose(m.points[:, 0], [6.0])
    with pytest.raises(ValueError, match="empty"):
        VoxelHashMap(1.0).nearest(np.zeros((1, 3)))


def test_voxel_map_searches_agree():
    rng = np.random.default_rng(8)
    m = VoxelHashMap(1.0, max_points_per_voxel=50, resolution=0.0)
    m.add_points(rng.uniform(0, 10, (5000, 3)))
    q = rng.uniform(0, 10, (300, 3))
    nb1, d1 = m.nearest(q)
    nb2, d2 = m.nearest_in_voxels(q)
    ok = d1 < 1.0
    np.testing.assert_allclose(d2[ok], d1[ok])
    np.testing.assert_allclose(nb2[ok], nb1[ok])


def test_sorted_membership_equals_numpy_isin():
    from odolib.voxel_map import _isin
    rng = np.random.default_rng(3)
    for n, m in ((0, 5), (5, 0), (1000, 300), (300, 1000)):
        values, members = rng.integers(-50, 50, n), rng.integers(-50, 50, m)
        np.testing.assert_array_equal(_isin(values, members), np.isin(values, members))
