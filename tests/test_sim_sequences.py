"""Named sequences: registry, cache (env override, lock, atomic rename, version stamp),
determinism, the written formats read back through the loaders, and the CLI."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from odolib.cli import main as odolib_main
from odolib.geodesy import geodetic_to_enu
from odolib.sim import sequences as S


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("ODOLIB_DATA", str(tmp_path / "cache"))
    return tmp_path / "cache"


def test_registry_names_and_errors():
    assert {"campus-drive", "campus-drive-flat", "lab-robot", "desk-rgbd"} <= set(S.list_sequences())
    with pytest.raises(ValueError, match="unknown sequence 'kitti-00'; known sequences: campus-drive"):
        S.sequence_path("kitti-00")
    with pytest.raises(ValueError, match="frames"):
        S.sequence_path("campus-drive", frames=0)
    with pytest.raises(TypeError, match="name"):
        S.sequence_path(3)


def test_data_root_honours_the_environment(cache):
    assert S.data_root() == cache and cache.is_dir()


def test_campus_drive_short_version_round_trip(cache):
    seq = S.load_sequence("campus-drive", frames=3)
    path = seq.path
    assert path == cache / "campus-drive-frames3"
    stamp = json.loads((path / ".odolib-sequence.json").read_text())
    assert stamp["frames"] == 3 and stamp["generator_version"] == S.GENERATOR_VERSION
    # KITTI part: scans, times, poses in the LiDAR frame equal the ground truth
    assert len(seq.lidar) == 3 and seq.lidar.scan(0).shape[1] == 4 and len(seq.lidar.scan(0)) > 55000
    assert np.allclose(seq.lidar.times, [0.0, 0.1, 0.2])
    T_b_l = seq.extrinsic("T_b_lidar")
    gt = seq.ground_truth
    idx = [int(round(t * 200)) for t in seq.lidar.times]
    T_w_l = gt.poses[idx] @ T_b_l
    rel = np.linalg.inv(T_w_l[0]) @ T_w_l
    assert np.allclose(seq.lidar.lidar_poses.poses, rel, atol=1e-9)
    # EuRoC part: IMU 200 Hz and wheels 50 Hz up to the last scan; GNSS fixes near the ground truth
    assert seq.imu.t[-1] == pytest.approx(0.2) and len(seq.imu) == 41
    assert len(seq.wheels) == 11 and seq.magnetometer is None and seq.rgbd is None
    enu = geodetic_to_enu(seq.gnss.lat, seq.gnss.lon, seq.gnss.alt, *seq.gnss_origin)
    assert np.linalg.norm(enu[:, :2] - gt.positions[0, :2], axis=1).max() < 20
    assert seq.calib["gnss_origin"]["lat"] == pytest.approx(48.265)
    # a second call reads the cache (nothing is regenerated)
    mtime = (path / ".odolib-sequence.json").stat().st_mtime_ns
    assert S.sequence_path("campus-drive", frames=3) == path
    assert (path / ".odolib-sequence.json").stat().st_mtime_ns == mtime
    assert not [p for p in cache.iterdir() if ".tmp-" in p.name]


def test_changed_generator_version_regenerates(cache, monkeypatch):
    path = S.sequence_path("campus-drive", frames=2)
    (path / "marker").write_text("old")
    monkeypatch.setattr(S, "GENERATOR_VERSION", S.GENERATOR_VERSION + "-test")
    again = S.sequence_path("campus-drive", frames=2)
    assert again == path and not (path / "marker").exists()


def test_generation_is_deterministic(tmp_path):
    a = S.make_sequence("campus-drive", tmp_path / "a", frames=2)
    b = S.make_sequence("campus-drive", tmp_path / "b", frames=2)
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert len(files) > 10
    for f in files:
        assert (a / f).read_bytes() == (b / f).read_bytes(), f


def test_short_versions_are_prefixes_of_longer_ones(tmp_path):
    a = S.make_sequence("campus-drive", tmp_path / "a", frames=2)
    b = S.make_sequence("campus-drive", tmp_path / "b", frames=4)
    assert (a / "velodyne" / "000001.bin").read_bytes() == (b / "velodyne" / "000001.bin").read_bytes()
    ia = (a / "imu0" / "data.csv").read_text().splitlines()
    ib = (b / "imu0" / "data.csv").read_text().splitlines()
    assert ia == ib[: len(ia)]


def test_two_processes_generate_once(cache):
    code = ("import os, sys; from odolib.sim.sequences import sequence_path; "
            "p = sequence_path('campus-drive', frames=2); "
            "print(os.stat(p / '.odolib-sequence.json').st_ino)")
    env = dict(os.environ, ODOLIB_DATA=str(cache), ODOLIB_SIM_WORKERS="1")
    procs = [subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, text=True)
             for _ in range(2)]
    inodes = [p.communicate(timeout=300)[0].strip() for p in procs]
    assert all(p.returncode == 0 for p in procs)
    assert inodes[0] == inodes[1]  # the second process found the first one's result
    assert not [p for p in cache.iterdir() if ".tmp-" in p.name or ".old-" in p.name]


def test_lab_robot_short_version(cache):
    seq = S.load_sequence("lab-robot", frames=3)
    assert seq.gnss is None and seq.lidar is None
    assert seq.magnetometer is not None and len(seq.wheels) > 10
    assert seq.rgbd is not None and len(seq.rgbd) == 3
    rgb, depth, t = seq.rgbd.frame(1)
    assert rgb.shape == (240, 320, 3) and depth.shape == (240, 320) and t == pytest.approx(0.1)
    assert np.nanmedian(depth[depth > 0]) < 10.0  # inside a 10 m room
    T_b_c = seq.extrinsic("T_b_camera")
    assert np.allclose(T_b_c[:3, :3] @ [0, 0, 1], [np.cos(np.radians(10)), 0, -np.sin(np.radians(10))])


def test_cli_list_and_make(cache, tmp_path, capsys):
    assert odolib_main(["data", "list"]) == 0
    out = capsys.readouterr().out
    assert "campus-drive" in out and "lab-robot" in out and str(cache) in out
    assert odolib_main(["data", "make", "campus-drive", "--frames", "2", "--out", str(tmp_path / "x")]) == 0
    assert (tmp_path / "x" / "velodyne" / "000001.bin").is_file()
    assert odolib_main(["data", "make", "no-such"]) == 2
    assert "known sequences" in capsys.readouterr().err


def test_desk_rgbd_is_built_through_its_dotted_path(cache):
    seq = S.load_sequence("desk-rgbd", frames=2)
    assert S.SEQUENCES["desk-rgbd"].builder == "odolib.sim.rgbd_sequences:build_desk_rgbd"
    assert seq.rgbd is not None and len(seq.rgbd) == 2
    assert seq.ground_truth is not None and len(seq.ground_truth) == 2
    assert seq.imu is None and seq.lidar is None
