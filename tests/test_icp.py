"""ICP variants: recovery of random rigid transforms (a law), agreement with KISS-ICP's own
registration and with the closed-form SVD of m02 (peers), rejection, info, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from odolib import geometry as g
from odolib.icp import (gauss_newton_point_to_point_step, gicp, icp_point_to_plane, icp_point_to_point,
                        icp_robust, point_to_plane_step, point_to_point_step)
from odolib.normals import estimate_normals
from odolib.shapes import random_pose, room_scene
from odolib.voxel_map import VoxelHashMap


def _errors(T_est, T_true):
    E = g.invert_pose(T_true) @ T_est
    return np.linalg.norm(E[:3, 3]), g.rotation_angle(E[:3, :3])


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 10_000), st.floats(0.0, 0.25), st.floats(0.0, 0.4))
def test_point_to_point_recovers_a_transform_of_the_same_points(seed, angle, shift):
    dst = room_scene(600, seed=seed)
    T_true = random_pose(angle, shift, seed=seed + 1)              # T_dst_src
    src = g.transform_points(g.invert_pose(T_true), dst[::2])
    T, info = icp_point_to_point(src, dst, max_iterations=200, tolerance=1e-10)
    dt, dr = _errors(T, T_true)
    assert dt < 1e-6 and dr < 1e-6
    assert info["rms"] < 1e-6 and 1 <= info["iterations"] <= 200


def test_variants_on_independent_samplings():
    dst = room_scene(3000, seed=1, noise=0.003)
    T_true = random_pose(0.12, 0.3, seed=2)
    src = g.transform_points(g.invert_pose(T_true), room_scene(3000, seed=3, noise=0.003))
    normals = estimate_normals(dst, k=12)
    T_pp, info_pp = icp_point_to_point(src, dst, max_distance=1.0, max_iterations=100)
    T_pl, info_pl = icp_point_to_plane(src, dst, normals, max_distance=1.0)
    T_gi, info_gi = gicp(src, dst, max_distance=1.0)
    e_pp, e_pl, e_gi = (_errors(T, T_true) for T in (T_pp, T_pl, T_gi))
    # point-to-plane and GICP: mm-level; point-to-point is limited by the sampling, and slower
    assert e_pl[0] < 0.005 and e_pl[1] < 0.002
    assert e_gi[0] < 0.005 and e_gi[1] < 0.002
    assert e_pp[0] < 0.05 and e_pp[1] < 0.02
    assert info_pl["iterations"] < info_pp["iterations"]
    assert info_gi["iterations"] < info_pp["iterations"]


def test_rejection_ignores_points_without_counterpart():
    dst = room_scene(1500, seed=4)
    T_true = random_pose(0.05, 0.2, seed=5)
    outliers = np.random.default_rng(6).uniform(-1, 1, (300, 3)) + [0.0, 0.0, 8.0]   # 8 m above
    src = np.vstack([g.transform_points(g.invert_pose(T_true), dst[::3]), outliers])
    T_rej, _ = icp_point_to_point(src, dst, max_distance=0.5, tolerance=1e-10, max_iterations=200)
    T_all, _ = icp_point_to_point(src, dst, tolerance=1e-10, max_iterations=200)
    assert max(_errors(T_rej, T_true)) < 1e-6
    assert max(_errors(T_all, T_true)) > 0.05


def test_info_and_history():
    dst = room_scene(800, seed=7)
    T_true = random_pose(0.1, 0.2, seed=8)
    src = g.transform_points(g.invert_pose(T_true), room_scene(800, seed=9))
    T, info = icp_point_to_point(src, dst, max_iterations=7, keep_history=True, max_distance=1.0)
    assert info["iterations"] == 7 and not info["converged"]
    assert len(info["T_history"]) == 8 and np.allclose(info["T_history"][-1], T)
    assert len(info["rms_history"]) == 7
    assert np.all(np.diff(info["rms_history"]) <= 1e-12)           # Besl & McKay: monotone
    from scipy.spatial import cKDTree
    d, _ = cKDTree(dst).query(g.transform_points(T, src), distance_upper_bound=1.0)
    assert info["rms"] == pytest.approx(np.sqrt(np.mean(d[np.isfinite(d)] ** 2)))
    assert info["inliers"] == int(np.isfinite(d).sum())


def test_t_init_is_used():
    dst = room_scene(800, seed=10)
    T_true = random_pose(2.5, 3.0, seed=11)                        # far outside the basin
    src = g.transform_points(g.invert_pose(T_true), dst[::2])
    T_bad, _ = icp_point_to_point(src, dst, max_iterations=100, max_distance=1.0)
    T_good, _ = icp_point_to_point(src, dst, T_init=T_true @ random_pose(0.05, 0.1, seed=12),
                                   max_iterations=200, tolerance=1e-12, max_distance=1.0)
    assert max(_errors(T_bad, T_true)) > 0.1
    assert max(_errors(T_good, T_true)) < 1e-6


def test_gauss_newton_steps_converge_to_the_svd_solution():
    # known pairs: iterating GN steps on SE(3) must reach Umeyama's closed form (m02)
    rng = np.random.default_rng(13)
    p = rng.normal(size=(100, 3))
    q = g.transform_points(random_pose(0.6, 1.0, seed=14), p) + rng.normal(0, 0.01, (100, 3))
    T_svd = point_to_point_step(p, q)
    T = np.eye(4)
    for _ in range(20):
        T = gauss_newton_point_to_point_step(g.transform_points(T, p), q) @ T
    np.testing.assert_allclose(T, T_svd, atol=1e-10)


def test_point_to_plane_step_is_exact_to_first_order():
    q = room_scene(2000, seed=16)
    n = estimate_normals(q, k=10)
    dT = random_pose(1e-4, 1e-4, seed=17)
    p = g.transform_points(g.invert_pose(dT), q)                   # p moved back by a tiny dT
    est = point_to_plane_step(p, q, n)
    assert max(_errors(est, dT)) < 1e-7


def test_robust_registration_matches_kiss_icp():
    from kiss_icp.mapping import VoxelHashMap as KissMap
    from kiss_icp.registration import Registration
    dst = room_scene(6000, seed=18, noise=0.002)
    T_true = random_pose(0.05, 0.25, seed=19)
    src = g.transform_points(g.invert_pose(T_true), room_scene(3000, seed=20, noise=0.002))
    kappa = 0.1                                                    # KISS-ICP's kernel parameter
    kiss_map = KissMap(voxel_size=0.5, max_distance=100.0, max_points_per_voxel=1000)
    kiss_map.add_points(dst)
    T_kiss = Registration(500, 1e-8).align_points_to_map(src, kiss_map, np.eye(4), 0.5, kappa)
    # KISS-ICP's map drops points closer than its resolution to a stored one: use the points it kept
    ours_map = VoxelHashMap(0.5, max_points_per_voxel=1000, resolution=0.0)
    ours_map.add_points(kiss_map.point_cloud())
    T_ours, info = icp_robust(src, ours_map, kernel="geman_mcclure", kernel_scale=np.sqrt(kappa),
                              max_distance=0.5, tolerance=1e-8, max_iterations=500)
    # the same cost and steps: KISS-ICP's weight kappa^2/(kappa + r^2)^2 is ours with k = sqrt(kappa)
    assert max(_errors(T_ours, T_kiss)) < 1e-9
    assert max(_errors(T_ours, T_true)) < 0.02
    # with an array as the reference instead of a map: the same result
    T_arr, _ = icp_robust(src, kiss_map.point_cloud(), kernel="geman_mcclure", kernel_scale=np.sqrt(kappa),
                          max_distance=0.5, tolerance=1e-8, max_iterations=500)
    np.testing.assert_allclose(T_arr, T_ours, atol=1e-9)


def test_robust_kernel_beats_l2_with_wrong_pairs():
    dst = room_scene(3000, seed=21, noise=0.002)
    T_true = random_pose(0.03, 0.15, seed=22)
    rng = np.random.default_rng(23)
    clean = g.transform_points(g.invert_pose(T_true), room_scene(3000, seed=24, noise=0.002))
    # 20 % of the source is a copy of the scene shifted by 0.4 m (a moving object's worth of wrong pairs)
    clutter = clean[rng.choice(len(clean), 600)] + [0.4, 0.0, 0.0]
    src = np.vstack([clean, clutter])
    T_l2, _ = icp_robust(src, dst, kernel="l2", max_distance=1.5)
    T_gm, _ = icp_robust(src, dst, kernel="geman_mcclure", kernel_scale=0.05, max_distance=1.5)
    assert _errors(T_gm, T_true)[0] < 0.5 * _errors(T_l2, T_true)[0]


@pytest.mark.parametrize("call, match", [
    (lambda s, d, n: icp_point_to_point(s, d, T_init=np.eye(3)), "T_init"),
    (lambda s, d, n: icp_point_to_point(s, d, max_iterations=0), "max_iterations"),
    (lambda s, d, n: icp_point_to_point(s, d, max_distance=0.0), "max_distance"),
    (lambda s, d, n: icp_point_to_point(s[:2], d), "src"),
    (lambda s, d, n: icp_point_to_point(s, d + np.array([100.0, 0, 0]), max_distance=0.1), "max_distance"),
    (lambda s, d, n: icp_point_to_plane(s, d, n[:10]), "dst_normals"),
    (lambda s, d, n: icp_point_to_plane(s, d, 2 * n), "unit"),
    (lambda s, d, n: icp_robust(s, d, kernel="bisquare"), "kernel"),
])
def test_bad_input(call, match):
    d = room_scene(300, seed=25)
    with pytest.raises(ValueError, match=match):
        call(d[::2].copy(), d, estimate_normals(d, k=8))
