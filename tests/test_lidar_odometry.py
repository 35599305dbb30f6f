"""The LiDAR odometry pipeline: its adaptive threshold against KISS-ICP's own, its accuracy next to
KISS-ICP on simulator scans (the peer), the constant-velocity prediction, the scan-to-scan mode,
configuration and input errors."""

from __future__ import annotations

import numpy as np
import pytest

from odolib import geometry as g
from odolib.adaptive_threshold import AdaptiveThreshold, model_deviation_bound
from odolib.lidar_odometry import (LidarOdometry, LidarOdometryConfig, crop_range, kiss_icp_odometry,
                                   lidar_odometry, run_sequence)
from odolib.shapes import random_pose, room_scene

from .conftest import timing


def test_adaptive_threshold_matches_kiss_icp():
    from kiss_icp.pybind import kiss_icp_pybind
    theirs = kiss_icp_pybind._AdaptiveThreshold(2.0, 0.1, 100.0)
    ours = AdaptiveThreshold(2.0, 0.1, 100.0)
    rng = np.random.default_rng(0)
    for i in range(40):
        # small deviations (below min_motion, not counted) mixed with real ones
        T = random_pose(rng.uniform(0, 2e-3), rng.uniform(0, 0.3), seed=i)
        theirs._update_model_deviation(T)
        ours.update(T)
        assert ours.value == pytest.approx(theirs._compute_threshold(), rel=1e-12)
    assert 0 < ours.samples < 40


def test_model_deviation_bound():
    T = g.se3(g.rot_z(0.01), [0.3, 0.4, 0.0])
    assert model_deviation_bound(T, 100.0) == pytest.approx(2 * 100 * np.sin(0.005) + 0.5)
    with pytest.raises(ValueError, match="model_deviation"):
        model_deviation_bound(np.eye(3), 100.0)


def _world_sample(seed):
    """An independent sampling of the same static scene (three enlarged rooms in a row)."""
    return np.vstack([room_scene(5000, seed=100 * seed + s) * [4.0, 4.0, 1.0] + [30.0 * s, 0.0, 0.0]
                      for s in range(3)])


def _synthetic_drive(n=12, step=0.8):
    """Scans of a static scene from a sensor moving along x (with a slight turn), each scan an
    independent sampling of the surfaces (as two real scans are): T_0_k known."""
    poses = [np.eye(4)]
    for _ in range(n - 1):
        poses.append(poses[-1] @ g.se3(g.rot_z(0.01), [step, 0.0, 0.0]))
    scans = [g.transform_points(g.invert_pose(T), _world_sample(k)) for k, T in enumerate(poses)]
    return scans, np.array(poses)


def test_pipeline_tracks_a_synthetic_drive_and_matches_kiss_icp():
    scans, gt = _synthetic_drive()
    ours = lidar_odometry(scans, voxel_size=0.5, max_range=60.0)
    kiss = kiss_icp_odometry(scans, voxel_size=0.5, max_range=60.0)
    assert ours.shape == gt.shape and np.allclose(ours[0], np.eye(4))
    # 12 pts/m^2 of independent samples: both are limited by point-to-point's sampling bias
    err_ours = np.linalg.norm(ours[:, :3, 3] - gt[:, :3, 3], axis=1).max()
    err_kiss = np.linalg.norm(kiss[:, :3, 3] - gt[:, :3, 3], axis=1).max()
    assert err_ours < 0.15 and err_kiss < 0.15
    assert err_ours < 2.0 * err_kiss + 0.02
    yaw = np.arctan2(ours[-1, 1, 0], ours[-1, 0, 0])
    assert yaw == pytest.approx(0.11, abs=0.005)                    # 11 turns of 0.01 rad


def test_constant_velocity_prediction_and_poses():
    scans, gt = _synthetic_drive(n=5)
    odom = LidarOdometry(LidarOdometryConfig(voxel_size=0.5, max_range=60.0))
    for s in scans[:3]:
        odom.register_frame(s)
    # the prediction for scan 3 is T_2 (T_1^-1 T_2): the last motion repeated
    P = odom.poses
    predicted = P[2] @ g.invert_pose(P[1]) @ P[2]
    np.testing.assert_allclose(odom.last_pose @ odom._state.last_delta, predicted, atol=1e-12)
    assert len(odom.local_map) > 0 and odom.sigma() > 0


def test_scan_to_scan_mode_keeps_only_the_last_frame():
    scans, _ = _synthetic_drive(n=4)
    odom = LidarOdometry(LidarOdometryConfig(voxel_size=0.5, max_range=60.0, reference="previous_scan"))
    for s in scans:
        odom.register_frame(s)
    frame, _ = odom.voxelize(crop_range(scans[-1], 0.0, 60.0))
    assert len(odom.local_map) <= len(frame)


def test_crop_range_and_intensity_column():
    pts = np.array([[0.5, 0.0, 0.0], [10.0, 0.0, 0.0], [200.0, 0.0, 0.0]])
    np.testing.assert_array_equal(crop_range(pts, 1.0, 100.0), pts[1:2])
    scans, gt = _synthetic_drive(n=3)
    with_intensity = [np.c_[s, np.ones(len(s))] for s in scans]
    np.testing.assert_allclose(lidar_odometry(with_intensity, voxel_size=0.5, max_range=60.0),
                               lidar_odometry(scans, voxel_size=0.5, max_range=60.0))


@pytest.mark.parametrize("kwargs, match", [
    (dict(min_range=5.0, max_range=2.0), "min_range"),
    (dict(voxel_size=-1.0), "voxel_size"),
    (dict(kernel="bisquare"), "kernel"),
    (dict(kernel_scale="sigma"), "kernel_scale"),
    (dict(reference="keyframes"), "reference"),
    (dict(fixed_threshold=0.0), "fixed_threshold"),
])
def test_config_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        LidarOdometryConfig(**kwargs)


def test_input_errors():
    with pytest.raises(ValueError, match="scans"):
        lidar_odometry([])
    with pytest.raises(ValueError, match=r"scans\[1\]"):
        lidar_odometry([np.zeros((10, 3)) + 5.0, np.zeros((10, 2))])


@pytest.mark.slow
def test_drift_next_to_kiss_icp_on_campus_drive():
    """The issue's accuracy goal on a simulator sub-sequence: drift <= 1.5x KISS-ICP's."""
    from odolib.grading.exercises.m03 import kiss_icp_drift, lidar_segment, segment_drift
    scans, gt = lidar_segment("basic")
    ours = lidar_odometry(scans)
    assert segment_drift(gt, ours) <= 1.5 * kiss_icp_drift("basic")


def test_full_loop_next_to_kiss_icp(request):
    """m03's goal on the whole 536 m campus-drive loop, from the runs `make results` caches (the
    ones the lecture and the book show): drift <= 1.5x KISS-ICP's, and KISS-ICP itself within the
    simulator's realism goal (<= 1 %). Prints both drifts and times per scan."""
    from odolib.metrics import kitti_drift, path_length, segment_lengths

    from ._sandbox import need
    runs = {m: run_sequence("campus-drive", method=m, compute=False) for m in ("odolib", "kiss-icp")}
    need(all(r is not None for r in runs.values()), "no cached full campus-drive runs", "make results")
    gt = runs["odolib"][1]
    lengths = segment_lengths(path_length(gt))
    drift = {m: kitti_drift(gt, r[0], lengths=lengths).trans_pct for m, r in runs.items()}
    timing(request, f"lidar odometry, full campus-drive loop: drift odolib {drift['odolib']:.3f} % vs "
                    f"KISS-ICP {drift['kiss-icp']:.3f} %, {1e3 * runs['odolib'][2]:.0f} vs "
                    f"{1e3 * runs['kiss-icp'][2]:.0f} ms per scan (as cached by the run that made them)")
    assert drift["kiss-icp"] <= 1.0
    assert drift["odolib"] <= 1.5 * drift["kiss-icp"]


def test_lidar_command_runs_caches_and_writes_poses(tmp_path, capsys):
    from odolib.cli import main
    from odolib.trajectory import read_trajectory

    out = tmp_path / "poses.txt"
    assert main(["lidar", "campus-drive", "--first", "100", "--end", "112", "--refresh",
                 "--out", str(out)]) == 0
    first = capsys.readouterr().out
    assert "campus-drive odolib: 12 scans" in first and "drift" in first and "(this run)" in first
    assert read_trajectory(out, "kitti").poses.shape == (12, 4, 4)
    assert main(["lidar", "campus-drive", "--first", "100", "--end", "112"]) == 0
    assert "(cached run)" in capsys.readouterr().out
    assert main(["lidar", "campus-drive", "--first", "5", "--end", "2"]) == 2
    assert "first, end" in capsys.readouterr().err
