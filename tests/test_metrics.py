"""ATE, RPE and KITTI drift (odolib.metrics) against evo 1.38 and KISS-ICP on the same inputs.

evo's ``main_ape.ape`` / ``main_rpe.rpe`` modify the estimate in place, so every call gets fresh
copies. KISS-ICP's ``metrics.sequence_error`` (a port of the KITTI devkit) converts rad to deg
with 180 / 3.14 and returns single-precision floats; the comparison accounts for both.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from odolib.geometry import rot_z, se3, se3_exp
from odolib.metrics import (
    ErrorStats, ate, kitti_drift, relative_pose_error, rpe,
)
from odolib.trajectory import Trajectory

evo_traj = pytest.importorskip("evo.core.trajectory")
evo_metrics = pytest.importorskip("evo.core.metrics")
evo_ape = pytest.importorskip("evo.main_ape").ape
evo_rpe = pytest.importorskip("evo.main_rpe").rpe
kiss_metrics = pytest.importorskip("kiss_icp.metrics")

REL = 1e-9


def drive(n: int = 1200, seed: int = 0, step: float = 1.0):
    """A car-like ground truth (``step`` m a frame, slow turns, a little roll/pitch) and an
    estimate that drifts, lives in another frame and has another scale."""
    rng = np.random.default_rng(seed)
    G, P = [np.eye(4)], [np.eye(4)]
    for i in range(n - 1):
        xi = np.array([step, 0, 0, 0, 0, 0.02 * np.sin(i / 50)])
        xi += rng.normal(scale=[0.05 * step, 0.01, 0.01, 0.002, 0.002, 0.002])
        M = se3_exp(xi)
        G.append(G[-1] @ M)
        P.append(P[-1] @ M @ se3_exp(rng.normal(scale=[0.01, 0.01, 0.01, 0.001, 0.001, 0.001])))
    G, P = np.array(G), np.array(P)
    T0 = se3_exp([3.0, 1.0, 2.0, 0.3, 0.2, 1.0])
    P = np.einsum("ij,njk->nik", T0, P)
    P[:, :3, 3] *= 1.3
    t = 1000.0 + 0.1 * np.arange(n)
    return Trajectory(t, G), Trajectory(t, P)


@pytest.fixture(scope="module")
def pair():
    return drive()


def evo_of(tr: Trajectory):
    return evo_traj.PoseTrajectory3D(poses_se3=[p.copy() for p in tr.poses],
                                     timestamps=tr.timestamps.copy())


def close(a, b, rel=REL, abs_=1e-15):
    np.testing.assert_allclose(a, b, rtol=rel, atol=abs_)


def assert_stats_equal(ours: ErrorStats, evo_stats: dict):
    for key in ("rmse", "mean", "median", "std", "min", "max"):
        close(getattr(ours, key), evo_stats[key], abs_=1e-14)


# --------------------------------------------------------------------------------------------
# ATE
# --------------------------------------------------------------------------------------------

EVO_ALIGN = {"none": {}, "se3": {"align": True}, "sim3": {"align": True, "correct_scale": True},
             "origin": {"align_origin": True}}


@pytest.mark.parametrize("align", ["none", "se3", "sim3", "origin"])
def test_ate_agrees_with_evo(pair, align):
    gt, est = pair
    ours = ate(gt, est, align=align)
    rel = evo_metrics.PoseRelation
    e_t = evo_ape(evo_of(gt), evo_of(est), rel.translation_part, **EVO_ALIGN[align])
    e_r = evo_ape(evo_of(gt), evo_of(est), rel.rotation_angle_rad, **EVO_ALIGN[align])
    close(ours.errors, e_t.np_arrays["error_array"], abs_=1e-12)
    close(ours.rot_errors, e_r.np_arrays["error_array"], abs_=1e-12)
    assert_stats_equal(ours.stats, e_t.stats)
    assert_stats_equal(ours.rot, e_r.stats)
    assert ours.rmse == ours.stats.rmse
    if align in ("se3", "sim3", "origin"):
        S = e_t.np_arrays["alignment_transformation_sim3"] if align != "origin" else None
        if S is not None:
            close(ours.s * ours.R, S[:3, :3], abs_=1e-12)
            close(ours.t, S[:3, 3], abs_=1e-10)
    if align == "sim3":
        assert ours.s == pytest.approx(1 / 1.3, rel=0.05)
    else:
        assert ours.s == 1.0
    # the aligned estimate is what the errors were measured on
    close(np.linalg.norm(ours.aligned[:, :3, 3] - gt.positions, axis=1), ours.errors)


def test_ate_se3_agrees_with_kiss_icp(pair):
    """KISS-ICP's absolute_trajectory_error: Eigen's Umeyama, then RMSE of the rotation angle
    [rad] and of the translation of inv(aligned est) gt [m], returned as float32 (rot, trans)."""
    gt, est = pair
    ours = ate(gt, est, "se3")
    rot_kiss, trans_kiss = kiss_metrics.absolute_trajectory_error(list(gt.poses), list(est.poses))
    assert np.float32(ours.rmse) == np.float32(trans_kiss)
    assert np.float32(ours.rot.rmse) == np.float32(rot_kiss)


def test_ate_of_a_shifted_copy():
    gt, _ = drive(200, seed=1)
    shift = se3(rot_z(0.3), [5.0, -2.0, 1.0])
    est = Trajectory(gt.timestamps, np.einsum("ij,njk->nik", shift, gt.poses))
    for align in ("se3", "sim3", "origin"):
        r = ate(gt, est, align)
        assert r.rmse < 1e-9 and r.rot.max < 1e-9
    r = ate(gt, est, "none")
    assert r.min > 0 and np.all(np.abs(r.rot_errors - 0.3) < 1e-9)


def test_ate_accepts_positions_and_pose_arrays(pair):
    gt, est = pair
    by_traj = ate(gt, est, "se3")
    by_pos = ate(gt.positions, est.positions, "se3")
    by_pose = ate(gt.poses, est.poses, "se3")
    close(by_pos.errors, by_traj.errors, abs_=1e-12)
    close(by_pose.errors, by_traj.errors, abs_=1e-12)


def test_ate_bad_input(pair):
    gt, est = pair
    with pytest.raises(ValueError, match="mismatched lengths.*associate"):
        ate(gt, est[:-1])
    with pytest.raises(ValueError, match="align: unknown 'scale'"):
        ate(gt, est, align="scale")
    with pytest.raises(ValueError, match=r"est: expected a Trajectory, \(N,4,4\) poses or \(N,3\)"):
        ate(gt, np.zeros((len(gt), 2)))


# --------------------------------------------------------------------------------------------
# RPE
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("delta, unit", [(1, "frames"), (7, "frames"), (10.0, "m"), (33.3, "m")])
@pytest.mark.parametrize("all_pairs", [False, True])
def test_rpe_agrees_with_evo(pair, delta, unit, all_pairs):
    gt, est = pair
    ours = rpe(gt, est, delta=delta, unit=unit, all_pairs=all_pairs)
    du = evo_metrics.Unit.frames if unit == "frames" else evo_metrics.Unit.meters
    rel = evo_metrics.PoseRelation
    kw = dict(delta=delta, delta_unit=du, all_pairs=all_pairs, pairs_from_reference=True)
    e_t = evo_rpe(evo_of(gt), evo_of(est), rel.translation_part, **kw)
    e_r = evo_rpe(evo_of(gt), evo_of(est), rel.rotation_angle_rad, **kw)
    assert len(ours.trans_errors) == len(e_t.np_arrays["error_array"])
    close(ours.trans_errors, e_t.np_arrays["error_array"])
    close(ours.rot_errors, e_r.np_arrays["error_array"])
    assert_stats_equal(ours.trans, e_t.stats)
    assert_stats_equal(ours.rot, e_r.stats)
    close(ours.rot_deg.rmse, np.degrees(e_r.stats["rmse"]))


def test_rpe_with_scale_alignment_agrees_with_evo(pair):
    gt, est = pair
    ours = rpe(gt, est, delta=5, align="sim3")
    e = evo_rpe(evo_of(gt), evo_of(est), evo_metrics.PoseRelation.translation_part, delta=5,
                delta_unit=evo_metrics.Unit.frames, align=True, correct_scale=True)
    close(ours.trans_errors, e.np_arrays["error_array"], rel=1e-8)
    assert rpe(gt, est, delta=5).trans.rmse > 2 * ours.trans.rmse  # the 1.3 scale error is gone


def test_rpe_pairs_in_metres_follow_the_ground_truth_path():
    """On a straight 1 m-per-frame line, pairs 10 m apart are exactly 10 frames apart."""
    n = 101
    poses = np.array([se3(np.eye(3), [i * 1.0, 0, 0]) for i in range(n)])
    gt = Trajectory(np.arange(n) * 0.1, poses)
    r = rpe(gt, gt, delta=10.0, unit="m")
    np.testing.assert_array_equal(r.pairs, np.stack([np.arange(0, 100, 10), np.arange(10, 101, 10)], 1))
    assert r.trans.max == 0.0
    r = rpe(gt, gt, delta=10.0, unit="m", all_pairs=True, rel_delta_tol=0.05)
    np.testing.assert_array_equal(r.pairs[:, 1] - r.pairs[:, 0], 10)
    assert len(r.pairs) == 91
    # with the default 10 % tolerance the last start (91 -> 100, 9 m) is still accepted
    r = rpe(gt, gt, delta=10.0, unit="m", all_pairs=True)
    assert len(r.pairs) == 92 and tuple(r.pairs[-1]) == (91, 100)


def test_relative_pose_error_is_rpe_with_all_pairs(pair):
    """The m00 graded reference keeps its behaviour: (i, i+delta) for every i."""
    gt, est = pair
    for d in (1, 4):
        old = relative_pose_error(gt.poses, est.poses, delta=d)
        close(old, rpe(gt, est, delta=d, all_pairs=True).trans_errors, rel=1e-12)
        e = evo_rpe(evo_of(gt), evo_of(est), evo_metrics.PoseRelation.translation_part, delta=d,
                    delta_unit=evo_metrics.Unit.frames, all_pairs=True)
        close(old, e.np_arrays["error_array"])


def test_rpe_bad_input(pair):
    gt, est = pair
    with pytest.raises(ValueError, match="integer number of frames"):
        rpe(gt, est, delta=1.5)
    with pytest.raises(ValueError, match="smaller than the number of poses"):
        rpe(gt, est, delta=len(gt))
    with pytest.raises(ValueError, match="unit"):
        rpe(gt, est, delta=1, unit="s")
    with pytest.raises(ValueError, match="delta: expected a positive"):
        rpe(gt, est, delta=0)
    with pytest.raises(ValueError, match="no pose pair 5000.0 m apart"):
        rpe(gt, est, delta=5000.0, unit="m")


# --------------------------------------------------------------------------------------------
# KITTI drift
# --------------------------------------------------------------------------------------------

def test_kitti_drift_agrees_with_kiss_icp(pair):
    gt, est = pair
    ours = kitti_drift(gt, est)
    t_kiss, r_kiss = kiss_metrics.sequence_error(list(gt.poses), list(est.poses))
    # KISS-ICP returns float32: compare at that precision (half an ulp of the float32 value,
    # i.e. agreement of the double results to ~3e-8 relative or better)
    assert np.float32(ours.trans_pct) == np.float32(t_kiss)
    # KISS-ICP's rotation: mean(r_err) / 3.14 * 180 instead of * 180 / pi
    assert np.float32(ours.rot_deg_per_m * np.pi / 3.14) == np.float32(r_kiss)
    assert ours.trans_pct > 1.0 and ours.rot_deg_per_m > 0
    np.testing.assert_array_equal(ours.lengths, np.arange(100.0, 801.0, 100.0))
    assert np.all(ours.counts > 0)
    # overall means are the segment-count-weighted means of the per-length values
    close(np.sum(ours.counts * ours.trans_pct_per_length) / ours.counts.sum(), ours.trans_pct, rel=1e-12)


def test_kitti_drift_of_a_pure_scale_error():
    """est = gt with positions scaled by 1.01 on a straight 1 m-per-frame line: the segment of
    length L ends L + 1 frames later (first frame with dist > L), so t_err = 1 % (L + 1) / L."""
    n = 1000
    poses = np.array([se3(np.eye(3), [float(i), 0, 0]) for i in range(n)])
    gt = Trajectory(np.arange(n) * 0.1, poses)
    scaled = poses.copy()
    scaled[:, :3, 3] *= 1.01
    est = Trajectory(gt.timestamps, scaled)
    r = kitti_drift(gt, est)
    L = np.arange(100.0, 801.0, 100.0)
    close(r.trans_pct_per_length, 1.0 * (L + 1) / L, rel=1e-9)
    assert r.rot_deg_per_m == 0.0
    np.testing.assert_array_equal(r.counts, [len(range(0, n - int(x) - 1, 10)) for x in L])


def test_kitti_drift_short_lengths_on_a_short_sequence():
    gt, est = drive(150, seed=2, step=0.5)  # 75 m: no 100 m segment
    with pytest.raises(ValueError, match=r"shorter than every segment length.*lengths="):
        kitti_drift(gt, est)
    r = kitti_drift(gt, est, lengths=(10, 20, 30, 40, 50, 60, 70, 80))
    assert np.isnan(r.trans_pct_per_length[-1]) and r.counts[-1] == 0  # no 80 m segment in 75 m
    assert np.all(r.counts[:-1] > 0) and np.isfinite(r.trans_pct)
    assert r.segments.shape == (r.counts.sum(), 4)


def test_kitti_drift_bad_input(pair):
    gt, est = pair
    with pytest.raises(ValueError, match="lengths"):
        kitti_drift(gt, est, lengths=(0, 100))
    with pytest.raises(ValueError, match="step"):
        kitti_drift(gt, est, step=0)
    with pytest.raises(ValueError, match="mismatched lengths"):
        kitti_drift(gt, est[:10])


def test_error_stats():
    s = ErrorStats.of([3.0, 4.0])
    assert s.rmse == pytest.approx(np.sqrt(12.5)) and s.median == 3.5 and s.std == 0.5
    assert s.scaled(2.0).max == 8.0 and s.count == 2
    with pytest.raises(ValueError):
        ErrorStats.of([])


@pytest.mark.parametrize("delta", [0.1, 1.0, 7.7])
@pytest.mark.parametrize("all_pairs", [False, True])
def test_rpe_in_metres_with_stops_agrees_with_evo(delta, all_pairs):
    """A robot that stands still for a while (repeated path lengths: ties in the pair search)."""
    rng = np.random.default_rng(3)
    n = 600
    steps = rng.uniform(0, 0.3, n - 1)
    steps[100:160] = 0.0
    steps[300:303] = 0.0
    steps[400:420] = 0.1
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[1:, 0, 3] = np.cumsum(steps)
    noisy = poses.copy()
    noisy[:, :3, 3] += rng.normal(scale=0.01, size=(n, 3))
    gt, est = Trajectory(np.arange(n) * 0.1, poses), Trajectory(np.arange(n) * 0.1, noisy)
    ours = rpe(gt, est, delta=delta, unit="m", all_pairs=all_pairs)
    e = evo_rpe(evo_of(gt), evo_of(est), evo_metrics.PoseRelation.translation_part, delta=delta,
                delta_unit=evo_metrics.Unit.meters, all_pairs=all_pairs, pairs_from_reference=True)
    assert len(ours.trans_errors) == len(e.np_arrays["error_array"])
    close(ours.trans_errors, e.np_arrays["error_array"])


def test_segment_lengths():
    from odolib.metrics import KITTI_LENGTHS, path_length, segment_lengths
    square = np.array([[0, 0, 0], [3, 0, 0], [3, 4, 0], [0, 4, 0]], dtype=float)
    assert path_length(square) == pytest.approx(10.0)
    poses = np.tile(np.eye(4), (4, 1, 1))
    poses[:, :3, 3] = square
    assert path_length(poses) == path_length(Trajectory(np.arange(4.0), poses)) == pytest.approx(10.0)
    assert segment_lengths(900.0) == KITTI_LENGTHS
    assert segment_lengths(536.0) == tuple(59.0 * k for k in range(1, 9))
    assert segment_lengths(5.0) == tuple(float(k) for k in range(1, 9))
    for bad in (0.0, -3.0, float("nan")):
        with pytest.raises(ValueError, match="path_length"):
            segment_lengths(bad)
