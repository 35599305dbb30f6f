"""EuRoC-style CSV folders and the Sequence object: round trips, lazy access, bad input."""

import numpy as np
import pytest

from odolib.datasets.euroc import (IMU_HEADER, read_gnss_csv, read_imu_csv, read_magnetometer_csv,
                                   read_wheels_csv, write_gnss_csv, write_imu_csv,
                                   write_magnetometer_csv, write_wheels_csv)
from odolib.datasets.sequence import Sequence
from odolib.trajectory import Trajectory, write_euroc_groundtruth


def test_imu_csv_round_trip_has_the_euroc_header(tmp_path):
    rng = np.random.default_rng(0)
    t = 1403636579.758555392 + np.arange(50) * 0.005
    g, a = rng.normal(size=(50, 3)), rng.normal(size=(50, 3)) + [0, 0, 9.81]
    f = tmp_path / "mav0" / "imu0" / "data.csv"
    write_imu_csv(f, t, g, a)
    assert f.read_text().splitlines()[0] == IMU_HEADER
    imu = read_imu_csv(f)
    assert len(imu) == 50
    assert np.abs(imu.t - t).max() < 1e-6  # nanosecond stamps of absolute (EuRoC-like) times
    assert np.allclose(imu.gyro, g, rtol=1e-9) and np.allclose(imu.accel, a, rtol=1e-9)


def test_other_sensor_csv_round_trips(tmp_path):
    t = np.arange(10) * 0.1
    write_wheels_csv(tmp_path / "w.csv", t, np.arange(10) * 1.5, -np.arange(10) * 0.5,
                     np.arange(10) * 7, np.arange(10) * 3)
    w = read_wheels_csv(tmp_path / "w.csv")
    assert np.allclose(w.omega_left, np.arange(10) * 1.5) and w.ticks_right.dtype == np.int64
    write_gnss_csv(tmp_path / "g.csv", t, 48.265 + t * 1e-5, 11.671 + t * 1e-5, 527 + t, np.full(10, 1.4), np.full(10, 2.8))
    g = read_gnss_csv(tmp_path / "g.csv")
    assert np.allclose(g.lat, 48.265 + t * 1e-5, atol=1e-10) and np.allclose(g.vertical_std, 2.8)
    write_magnetometer_csv(tmp_path / "m.csv", t, np.tile([1.4, 20.9, -43.5], (10, 1)))
    assert np.allclose(read_magnetometer_csv(tmp_path / "m.csv").field[3], [1.4, 20.9, -43.5])


def test_bad_csv_names_file_and_line(tmp_path):
    f = tmp_path / "imu.csv"
    write_imu_csv(f, np.arange(5) * 0.01, np.zeros((5, 3)), np.zeros((5, 3)))
    lines = f.read_text().splitlines()
    f.write_text("\n".join(lines[:4] + [lines[4][:12]]) + "\n")  # truncated last line
    with pytest.raises(ValueError, match=r"imu.csv, line 5: expected 7 .* got 3 \(the file may be truncated\)"):
        read_imu_csv(f)
    f.write_text("\n".join(lines[:3] + [lines[2]]) + "\n")  # repeated timestamp
    with pytest.raises(ValueError, match=r"line 4: timestamps must increase"):
        read_imu_csv(f)
    f.write_text(lines[0] + "\n" + lines[1].replace(",0", ",x", 1) + "\n")
    with pytest.raises(ValueError, match=r"line 2: non-numeric"):
        read_imu_csv(f)
    with pytest.raises(FileNotFoundError, match="no such IMU"):
        read_imu_csv(tmp_path / "missing.csv")
    f.write_text(lines[0] + "\n")
    with pytest.raises(ValueError, match="no data rows"):
        read_imu_csv(f)


def test_sequence_gathers_a_euroc_folder_lazily(tmp_path):
    root = tmp_path / "MH_01_easy"
    mav0 = root / "mav0"
    t = np.arange(20) * 0.005
    write_imu_csv(mav0 / "imu0" / "data.csv", t, np.zeros((20, 3)), np.tile([0, 0, 9.81], (20, 1)))
    poses = np.tile(np.eye(4), (20, 1, 1))
    poses[:, 0, 3] = t
    write_euroc_groundtruth(mav0 / "state_groundtruth_estimate0" / "data.csv",
                            Trajectory(t, poses, np.tile([1.0, 0, 0], (20, 1))))
    (mav0 / "imu0" / "sensor.yaml").write_text("sensor_type: imu\nrate_hz: 200\n")
    seq = Sequence(root)
    assert seq.has("imu") and seq.has("ground_truth") and not seq.has("gnss") and not seq.has("lidar")
    assert seq.gnss is None and seq.wheels is None and seq.lidar is None and seq.rgbd is None
    assert len(seq.imu) == 20 and np.allclose(seq.imu.accel[:, 2], 9.81)
    assert np.allclose(seq.ground_truth.positions[:, 0], t)
    assert seq.calib["imu0"]["rate_hz"] == 200
    assert "imu" in repr(seq)
    with pytest.raises(FileNotFoundError, match="no such sequence folder"):
        Sequence(tmp_path / "nothing")
    with pytest.raises(ValueError, match="kind"):
        seq.has("sonar")
