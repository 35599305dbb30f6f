"""KITTI odometry loader: lazy scans, times, calibration, cam0 and LiDAR poses, bad input."""

import numpy as np
import pytest

from odolib.datasets.kitti import (KittiOdometrySequence, read_kitti_calib, read_velodyne_bin,
                                   write_kitti_calib, write_kitti_sequence_metadata, write_velodyne_bin)
from odolib.geometry import rpy_to_matrix, se3


def _make(tmp_path, n=4, with_poses=True):
    seq = tmp_path / "sequences" / "07"
    rng = np.random.default_rng(0)
    scans = [rng.normal(size=(50 + 10 * i, 4)).astype(np.float32) for i in range(n)]
    for i, s in enumerate(scans):
        write_velodyne_bin(seq / "velodyne" / f"{i:06d}.bin", s)
    lidar = np.stack([se3(rpy_to_matrix(0.01 * i, -0.02 * i, 0.1 * i), [i, 0.5 * i, 0.1]) for i in range(n)])
    lidar = np.linalg.inv(lidar[0]) @ lidar
    Tr = se3(np.array([[0, -1, 0], [0, 0, -1], [1, 0, 0]], float), [0.0, -0.08, -0.27])
    write_kitti_sequence_metadata(seq, np.arange(n) * 0.1, lidar, Tr)
    if not with_poses:
        (seq / "poses.txt").unlink()
    return seq, scans, lidar, Tr


def test_round_trip_and_lazy_access(tmp_path):
    seq_dir, scans, lidar, Tr = _make(tmp_path)
    seq = KittiOdometrySequence(seq_dir)
    assert len(seq) == 4 and np.allclose(seq.times, [0, 0.1, 0.2, 0.3])
    assert np.array_equal(seq.scan(2), scans[2]) and seq.scan(2).dtype == np.float32
    assert seq.points(1).shape == (60, 3) and seq.points(1).dtype == np.float64
    assert np.array_equal(seq[-1], scans[-1])
    assert [len(s) for s in seq] == [50, 60, 70, 80]
    assert np.allclose(seq.T_cam0_velo, Tr)
    # the file holds cam0 poses (KITTI), the loader converts back to LiDAR poses
    assert np.allclose(seq.poses.poses, Tr @ lidar @ np.linalg.inv(Tr), atol=1e-12)
    assert np.allclose(seq.lidar_poses.poses, lidar, atol=1e-12)
    with pytest.raises(IndexError):
        seq.scan(4)


def test_benchmark_layout_finds_poses_in_the_poses_folder(tmp_path):
    seq_dir, _, lidar, Tr = _make(tmp_path)
    (tmp_path / "poses").mkdir()
    (seq_dir / "poses.txt").rename(tmp_path / "poses" / "07.txt")
    seq = KittiOdometrySequence(seq_dir)
    assert seq.poses_path == tmp_path / "poses" / "07.txt"
    assert np.allclose(seq.lidar_poses.poses, lidar, atol=1e-12)
    seq_dir2, _, _, _ = _make(tmp_path / "other", with_poses=False)
    assert KittiOdometrySequence(seq_dir2).poses is None


def test_calib_file(tmp_path):
    Tr = se3(rpy_to_matrix(0.1, 0.2, 0.3), [1, 2, 3])
    write_kitti_calib(tmp_path / "calib.txt", Tr)
    cal = read_kitti_calib(tmp_path / "calib.txt")
    assert set(cal) == {"P0", "P1", "P2", "P3", "Tr"}
    assert cal["P0"].shape == (3, 4) and np.allclose(cal["Tr"], Tr)
    (tmp_path / "bad.txt").write_text("P0: 1 2 3\n")
    with pytest.raises(ValueError, match=r"bad.txt, line 1: P0 has 3 numbers"):
        read_kitti_calib(tmp_path / "bad.txt")


def test_bad_input_names_file_and_problem(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such KITTI sequence folder"):
        KittiOdometrySequence(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="velodyne"):
        KittiOdometrySequence(tmp_path / "empty")
    seq_dir, _, _, _ = _make(tmp_path)
    # a truncated scan: byte count not a multiple of 16
    f = seq_dir / "velodyne" / "000001.bin"
    f.write_bytes(f.read_bytes()[:-6])
    with pytest.raises(ValueError, match=r"000001.bin: \d+ bytes is not a multiple of 16"):
        KittiOdometrySequence(seq_dir).scan(1)
    # one timestamp missing
    times = seq_dir / "times.txt"
    times.write_text("\n".join(times.read_text().split("\n")[:3]) + "\n")
    with pytest.raises(ValueError, match=r"times.txt: has 3 timestamps but .* has 4 scans"):
        KittiOdometrySequence(seq_dir)
    # a gap in the numbering
    seq_dir2, _, _, _ = _make(tmp_path / "gap")
    (seq_dir2 / "velodyne" / "000002.bin").unlink()
    with pytest.raises(ValueError, match="000003.bin where 000002.bin belongs"):
        KittiOdometrySequence(seq_dir2)
    # poses with one line too few
    seq_dir3, _, _, _ = _make(tmp_path / "poses")
    p = seq_dir3 / "poses.txt"
    p.write_text("\n".join(p.read_text().split("\n")[:2]) + "\n")
    with pytest.raises(ValueError, match="times.txt: has 4 timestamps but .*poses.txt has 2 poses"):
        KittiOdometrySequence(seq_dir3).poses
    with pytest.raises(FileNotFoundError, match="no such scan file"):
        read_velodyne_bin(tmp_path / "x.bin")
