"""Deskewing: the closed form against the exponential point by point, KISS-ICP's Preprocessor as the
peer, the simulator's motion-distorted sweeps undone, the reference time, the per-point times of
``campus-drive-skewed``, pose interpolation, the odometry's deskew mode, and input errors."""

from __future__ import annotations

import numpy as np
import pytest

from odolib.deskew import constant_velocity_delta, deskew_scan, sweep_twist
from odolib.geometry import invert_pose, se3_exp, se3_log
from odolib.trajectory import interpolate_poses


def _sweep(n=500, seed=0):
    rng = np.random.default_rng(seed)
    return rng.normal(0.0, 20.0, (n, 3)), rng.uniform(10.0, 10.1, n)


@pytest.mark.parametrize("xi", [
    [1.0, 0.1, 0.02, 0.01, -0.02, 0.03],     # a car: forward, a little yaw
    [0.3, -2.0, 0.5, 1.2, 0.4, -0.9],        # a large rotation over the interval
    [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],          # pure translation
    [0.5, 0.2, 0.0, 0.0, 0.0, 1e-13],        # rotation below the closed form's threshold
    [0.5, 0.2, 0.0, 0.0, 0.0, 1e-8],         # tiny rotation through the closed form
])
def test_closed_form_equals_the_exponential_point_by_point(xi):
    P, t = _sweep()
    D, dt, t_ref = se3_exp(xi), 0.1, 10.03
    twist = se3_log(D) / dt
    expected = np.array([(se3_exp((ti - t_ref) * twist) @ np.r_[p, 1.0])[:3] for p, ti in zip(P, t)])
    np.testing.assert_allclose(deskew_scan(P, t, D, dt, t_ref), expected, atol=1e-11)


def test_inverse_motion_undoes_it_and_the_reference_point_stays():
    P, t = _sweep(seed=1)
    D = se3_exp([1.0, 0.1, 0.0, 0.0, 0.0, 0.3])
    out = deskew_scan(P, t, D, 0.1, 10.05)
    np.testing.assert_allclose(deskew_scan(out, t, invert_pose(D), 0.1, 10.05), P, atol=1e-11)
    at_ref = deskew_scan(P, np.full(len(P), 10.05), D, 0.1, 10.05)
    np.testing.assert_allclose(at_ref, P, atol=1e-12)
    # the times' origin does not matter, only t - t_ref
    np.testing.assert_allclose(deskew_scan(P, t - 10.0, D, 0.1, 0.05), out, atol=1e-9)


def test_equals_kiss_icp_preprocessor_referenced_to_the_sweep_end():
    """KISS-ICP normalises a sweep's times to [0, 1] and deskews with exp((s - 1) log(delta)):
    ours with t_ref = the latest time and dt = the times' span."""
    from kiss_icp.preprocess import Preprocessor

    P, t = _sweep(2000, seed=2)
    D = se3_exp([0.9, 0.05, 0.01, 0.004, -0.01, 0.05])
    theirs = Preprocessor(1e9, 0.0, True, 1).preprocess(P, t, D)
    ours = deskew_scan(P, t, D, t.max() - t.min(), t.max())
    key = lambda a: np.lexsort(np.round(a, 9).T)           # KISS-ICP may reorder nothing, but be safe
    np.testing.assert_allclose(ours[key(ours)], theirs[key(theirs)], atol=1e-10)


def test_twist_and_constant_velocity_delta():
    D = se3_exp([1.0, 0.0, 0.0, 0.0, 0.0, 0.2])
    np.testing.assert_allclose(sweep_twist(D, 0.1), se3_log(D) / 0.1)
    A, B = se3_exp([0.1, 0.2, 0, 0, 0, 0.1]), se3_exp([1, 0.3, 0, 0, 0, 0.2])
    np.testing.assert_allclose(constant_velocity_delta(A, B), invert_pose(A) @ B, atol=1e-15)


@pytest.mark.parametrize("call, match", [
    (lambda P, t, D: deskew_scan(P[:, :2], t, D, 0.1, 0.0), "points"),
    (lambda P, t, D: deskew_scan(P, t[:-1], D, 0.1, 0.0), "times"),
    (lambda P, t, D: deskew_scan(P, np.where(np.arange(len(t)) == 3, np.nan, t), D, 0.1, 0.0), "times"),
    (lambda P, t, D: deskew_scan(np.where(P == P[0, 0], np.inf, P), t, D, 0.1, 0.0), "points"),
    (lambda P, t, D: deskew_scan(P, t, D, 0.0, 0.0), "dt"),
    (lambda P, t, D: deskew_scan(P, t, D, -0.1, 0.0), "dt"),
    (lambda P, t, D: deskew_scan(P, t, D, 0.1, float("nan")), "t_ref"),
    (lambda P, t, D: deskew_scan(P, t, D[:3], 0.1, 0.0), "delta_T"),
    (lambda P, t, D: deskew_scan(P, t, np.diag([1.0, 1.0, -1.0, 1.0]), 0.1, 0.0), "delta_T"),
    (lambda P, t, D: deskew_scan(P, t, 2 * np.eye(4) - np.diag([0, 0, 0, 1.0]), 0.1, 0.0), "delta_T"),
    (lambda P, t, D: deskew_scan(P, t, se3_exp([0, 0, 0, 0, 0, np.pi]), 0.1, 0.0), "delta_T"),
])
def test_bad_input_names_the_argument(call, match):
    P, t = _sweep(10)
    with pytest.raises(ValueError, match=match):
        call(P, t, se3_exp([1.0, 0, 0, 0, 0, 0.1]))


def test_interpolate_poses():
    t = np.array([0.0, 1.0, 2.0])
    T = np.stack([np.eye(4), se3_exp([1.0, 0, 0, 0, 0, 0.5]), se3_exp([2.0, 1.0, 0, 0, 0, 0.5])])
    np.testing.assert_allclose(interpolate_poses(t, T, t), T, atol=1e-12)
    half = interpolate_poses(t, T, [0.5])[0]
    np.testing.assert_allclose(half, se3_exp(0.5 * se3_log(T[1])), atol=1e-12)
    with pytest.raises(ValueError, match="query"):
        interpolate_poses(t, T, [3.5])
    with pytest.raises(ValueError, match="poses"):
        interpolate_poses(t, T[:2], [0.5])


# ------------------------------------------------------------- the simulator's skewed sweeps

@pytest.fixture(scope="module")
def skewed():
    from odolib.sim.sequences import load_sequence
    return load_sequence("campus-drive-skewed")


@pytest.mark.parametrize("k", [100, 200, 350])           # straight at 9 m/s, in a turn, after it
def test_deskewing_undoes_the_simulated_distortion(skewed, k):
    from odolib.lidar_odometry import exact_deskewed, lidar_poses_at

    t = skewed.lidar.times[k]
    P, ts, ideal = skewed.lidar.points(k), skewed.lidar.point_times(k), exact_deskewed(skewed, k, t)
    assert ts.min() == pytest.approx(t - 0.05, abs=1e-6) and ts.max() < t + 0.05
    G = lidar_poses_at(skewed, [t - 0.05, t + 0.05, t - 0.1, t])
    err = lambda Q: float(np.linalg.norm(Q - ideal, axis=1).mean())
    raw = err(P)
    true_twist = err(deskew_scan(P, ts, invert_pose(G[0]) @ G[1], 0.1, t))
    last_motion = err(deskew_scan(P, ts, invert_pose(G[2]) @ G[3], 0.1, t))   # what odometry has
    wrong_ref = err(deskew_scan(P, ts, invert_pose(G[0]) @ G[1], 0.1, t + 0.05))
    assert raw > 0.1                          # the distortion is tens of centimetres
    assert true_twist < 0.01 * raw            # the constant-velocity model removes 99 % of it
    assert last_motion < 0.05 * raw           # the previous frame's motion removes 95 %
    assert wrong_ref > raw                    # the end of the sweep is not the scan time's frame


def test_point_times_of_the_kitti_folder(skewed, tmp_path):
    from odolib.datasets.kitti import KittiOdometrySequence, read_point_times, write_point_times

    L = skewed.lidar
    assert L.has_point_times and len(L.point_times(5)) == len(L.points(5))
    write_point_times(tmp_path / "a.bin", [0.0, 0.01])
    with pytest.raises(ValueError, match="has 2 times"):
        read_point_times(tmp_path / "a.bin", 3)
    with pytest.raises(ValueError, match="offsets"):
        write_point_times(tmp_path / "b.bin", [[0.0]])
    from odolib.sim.sequences import load_sequence
    clean = load_sequence("campus-drive").lidar
    assert isinstance(clean, KittiOdometrySequence) and not clean.has_point_times
    with pytest.raises(FileNotFoundError, match="per-point times"):
        clean.point_times(0)


def test_odometry_deskew_mode_and_its_errors(skewed):
    from odolib.lidar_odometry import LidarOdometry, LidarOdometryConfig, lidar_odometry, run_sequence

    L = skewed.lidar
    odom = LidarOdometry(LidarOdometryConfig(deskew=True))
    with pytest.raises(ValueError, match="timestamps, time"):
        odom.register_frame(L.points(0))
    odom.register_frame(L.points(0), L.point_times(0), L.times[0])
    with pytest.raises(ValueError, match="time"):
        odom.register_frame(L.points(1), L.point_times(1), L.times[0])
    with pytest.raises(ValueError, match="point_times, times"):
        lidar_odometry([L.points(0)], point_times=[L.point_times(0)])
    with pytest.raises(ValueError, match="per-point times"):
        run_sequence("campus-drive", 0, 3, method="odolib-deskew", cache=False)


def test_deskew_reference_option():
    from odolib.lidar_odometry import LidarOdometryConfig

    with pytest.raises(ValueError, match="deskew_to"):
        LidarOdometryConfig(deskew=True, deskew_to="middle")
    assert LidarOdometryConfig().deskew_to == "scan_time"
