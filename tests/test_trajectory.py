"""Trajectory object, KITTI / TUM / EuRoC I/O and timestamp association (odolib.trajectory).

Peers: evo's file readers (``evo.tools.file_interface``) read what odolib writes, and evo's
``sync.associate_trajectories`` associates the same pairs; scipy checks the quaternion stacks.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial.transform import Rotation

from odolib.geometry import matrix_to_quat, quat_to_matrix, rot_z, se3
from odolib.trajectory import (
    Trajectory, associate, detect_format, read_euroc_groundtruth, read_kitti_poses,
    read_kitti_times, read_trajectory, read_tum, write_euroc_groundtruth, write_kitti_poses,
    write_kitti_times, write_tum,
)

evo_fi = pytest.importorskip("evo.tools.file_interface")
evo_sync = pytest.importorskip("evo.core.sync")
evo_traj = pytest.importorskip("evo.core.trajectory")


def random_trajectory(n: int = 40, seed: int = 0, t0: float = 1305031098.6659, dt: float = 0.033,
                      velocities: bool = False) -> Trajectory:
    rng = np.random.default_rng(seed)
    R = Rotation.random(n, random_state=seed).as_matrix()
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, :3, :3] = R
    poses[:, :3, 3] = np.cumsum(rng.normal(scale=0.3, size=(n, 3)), axis=0)
    t = t0 + dt * np.arange(n) + rng.uniform(0, 0.2 * dt, n)
    vel = rng.normal(size=(n, 3)) if velocities else None
    return Trajectory(t, poses, vel)


# --------------------------------------------------------------------------------------------
# The Trajectory object
# --------------------------------------------------------------------------------------------

def square_path() -> Trajectory:
    """Four 2 m sides of a square, one pose a metre, heading along the path."""
    pts, yaws = [], []
    corners = [(0, 0), (2, 0), (2, 2), (0, 2), (0, 0)]
    for (x0, y0), (x1, y1) in zip(corners, corners[1:]):
        for s in (0.0, 0.5):
            pts.append((x0 + s * (x1 - x0), y0 + s * (y1 - y0), 0.0))
            yaws.append(np.arctan2(y1 - y0, x1 - x0))
    pts.append((0, 0, 0))
    yaws.append(-np.pi / 2)
    poses = np.array([se3(rot_z(y), p) for p, y in zip(pts, yaws)])
    return Trajectory(np.arange(len(pts)) * 0.5, poses)


def test_derived_quantities_of_a_square():
    tr = square_path()
    assert len(tr) == 9
    np.testing.assert_allclose(tr.distances, np.arange(9.0))
    assert tr.path_length == pytest.approx(8.0)
    assert tr.duration == pytest.approx(4.0)
    np.testing.assert_allclose(tr.positions[2], [2, 0, 0])
    np.testing.assert_allclose(tr.rotations[2], rot_z(np.pi / 2), atol=1e-15)
    # copies: changing them leaves the trajectory alone
    tr.positions[:] = 99
    assert tr.poses[2, 0, 3] == 2.0


def test_indexing_returns_trajectories():
    tr = random_trajectory(20, velocities=True)
    one = tr[3]
    assert isinstance(one, Trajectory) and len(one) == 1
    np.testing.assert_array_equal(one.poses[0], tr.poses[3])
    assert tr[-1].timestamps[0] == tr.timestamps[-1]
    sub = tr[::5]
    assert isinstance(sub, Trajectory) and len(sub) == 4
    np.testing.assert_array_equal(sub.timestamps, tr.timestamps[::5])
    np.testing.assert_array_equal(sub.velocities, tr.velocities[::5])
    picked = tr[np.array([1, 4, 7])]
    np.testing.assert_array_equal(picked.poses, tr.poses[[1, 4, 7]])
    mask = tr.timestamps > tr.timestamps[10]
    assert len(tr[mask]) == 9
    assert len(tr[5:2]) == 0 and tr[5:2].path_length == 0.0
    with pytest.raises(IndexError):
        tr[20]


def test_copy_is_deep():
    tr = random_trajectory(5)
    c = tr.copy()
    c.poses[0, 0, 3] += 1.0
    c.timestamps[0] -= 1.0
    assert tr.poses[0, 0, 3] != c.poses[0, 0, 3] and tr.timestamps[0] != c.timestamps[0]


def test_quaternions_agree_with_geometry_and_scipy():
    tr = random_trajectory(200, seed=3)
    q = tr.quaternions
    assert np.all(q[:, 0] >= 0)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, rtol=0, atol=1e-15)
    for i in range(0, 200, 17):
        np.testing.assert_allclose(q[i], matrix_to_quat(tr.poses[i, :3, :3]), atol=1e-15)
    q_sp = Rotation.from_matrix(tr.rotations).as_quat(canonical=True)  # [x, y, z, w], w >= 0
    np.testing.assert_allclose(q, q_sp[:, [3, 0, 1, 2]], atol=1e-14)
    back = Trajectory.from_xyz_quat(tr.timestamps, tr.positions, 3.0 * q)  # any norm > 0
    np.testing.assert_allclose(back.poses, tr.poses, atol=1e-14)
    np.testing.assert_allclose(back.rotations[7], quat_to_matrix(q[7]), atol=1e-15)


def test_from_positions_has_identity_rotations():
    tr = Trajectory.from_positions([0.0, 1.0], [[0, 0, 0], [1, 2, 3]])
    np.testing.assert_array_equal(tr.rotations, np.tile(np.eye(3), (2, 1, 1)))
    assert tr.path_length == pytest.approx(np.sqrt(14))


@pytest.mark.parametrize("make, match", [
    (lambda: Trajectory(np.zeros((3, 1)), np.tile(np.eye(4), (3, 1, 1))), "timestamps"),
    (lambda: Trajectory(np.arange(3.0), np.tile(np.eye(3), (3, 1, 1))), "poses"),
    (lambda: Trajectory(np.arange(3.0), np.tile(np.eye(4), (2, 1, 1))), "mismatched lengths"),
    (lambda: Trajectory([0.0, 1.0, 1.0], np.tile(np.eye(4), (3, 1, 1))), r"poses\[2\].*increase"),
    (lambda: Trajectory([0.0, np.nan], np.tile(np.eye(4), (2, 1, 1))), "non-finite"),
    (lambda: Trajectory([0.0, 1.0], np.stack([np.eye(4), np.diag([1, 1, 1.1, 1])])),
     r"poses\[1\].*orthonormal"),
    (lambda: Trajectory([0.0, 1.0], np.stack([np.eye(4), np.diag([1, 1, -1.0, 1])])),
     r"poses\[1\].*reflection"),
    (lambda: Trajectory([0.0], np.tile(np.eye(4), (1, 1, 1)), velocities=np.zeros((2, 3))),
     "velocities"),
])
def test_invalid_trajectories_raise_clear_errors(make, match):
    with pytest.raises(ValueError, match=match):
        make()


# --------------------------------------------------------------------------------------------
# Round trips and evo's readers
# --------------------------------------------------------------------------------------------

def test_tum_round_trip_and_evo_reads_it(tmp_path):
    tr = random_trajectory(60, seed=1)
    path = tmp_path / "traj.tum"
    write_tum(path, tr)
    back = read_tum(path)
    np.testing.assert_array_equal(back.timestamps, tr.timestamps)
    np.testing.assert_allclose(back.poses, tr.poses, rtol=0, atol=1e-15)
    evo = evo_fi.read_tum_trajectory_file(str(path))
    np.testing.assert_array_equal(evo.timestamps, tr.timestamps)
    np.testing.assert_allclose(np.array(evo.poses_se3), tr.poses, rtol=0, atol=1e-15)


def test_kitti_round_trip_and_evo_reads_it(tmp_path):
    tr = random_trajectory(60, seed=2)
    write_kitti_poses(tmp_path / "poses.txt", tr)
    write_kitti_times(tmp_path / "times.txt", tr.timestamps)
    back = read_kitti_poses(tmp_path / "poses.txt", timestamps=tmp_path / "times.txt")
    np.testing.assert_array_equal(back.poses, tr.poses)  # shortest round-trip digits: exact
    np.testing.assert_array_equal(back.timestamps, tr.timestamps)
    np.testing.assert_array_equal(read_kitti_times(tmp_path / "times.txt"), tr.timestamps)
    by_index = read_kitti_poses(tmp_path / "poses.txt")
    np.testing.assert_array_equal(by_index.timestamps, np.arange(60.0))
    evo = evo_fi.read_kitti_poses_file(str(tmp_path / "poses.txt"))
    np.testing.assert_array_equal(np.array(evo.poses_se3), tr.poses)
    # an (N,4,4) array is accepted too
    write_kitti_poses(tmp_path / "p2.txt", tr.poses)
    assert (tmp_path / "p2.txt").read_text() == (tmp_path / "poses.txt").read_text()


@pytest.mark.parametrize("with_velocities", [False, True])
def test_euroc_round_trip_and_evo_reads_it(tmp_path, with_velocities):
    tr = random_trajectory(60, seed=4, t0=1403636579.0, velocities=with_velocities)
    path = tmp_path / "data.csv"
    write_euroc_groundtruth(path, tr)
    header = path.read_text().splitlines()[0]
    assert header.startswith("#timestamp [ns], p_RS_R_x [m]")
    assert ("v_RS_R_x" in header) == with_velocities
    back = read_euroc_groundtruth(path)
    np.testing.assert_allclose(back.timestamps, tr.timestamps, rtol=0, atol=1e-6)  # whole ns
    np.testing.assert_allclose(back.poses, tr.poses, rtol=0, atol=1e-15)
    if with_velocities:
        np.testing.assert_array_equal(back.velocities, tr.velocities)
    else:
        assert back.velocities is None
    evo = evo_fi.read_euroc_csv_trajectory(str(path))
    np.testing.assert_allclose(evo.timestamps, back.timestamps, rtol=0, atol=1e-6)
    np.testing.assert_allclose(np.array(evo.poses_se3), tr.poses, rtol=0, atol=1e-15)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 12))
def test_round_trips_property(tmp_path_factory, seed, n):
    tr = random_trajectory(n, seed=seed, t0=float(seed))
    d = tmp_path_factory.mktemp("rt")
    for fmt, write in (("tum", write_tum), ("kitti", write_kitti_poses),
                       ("euroc", write_euroc_groundtruth)):
        write(d / f"x.{fmt}", tr)
        back = read_trajectory(d / f"x.{fmt}")  # format detected from the content
        assert detect_format(d / f"x.{fmt}") == fmt
        np.testing.assert_allclose(back.poses, tr.poses, rtol=0, atol=1e-14)


# --------------------------------------------------------------------------------------------
# Files as the data sets ship them (typed by hand in the real layouts)
# --------------------------------------------------------------------------------------------

TUM_SAMPLE = """\
# ground truth trajectory
# file: 'rgbd_dataset_freiburg1_xyz.bag'
# timestamp tx ty tz qx qy qz qw
1305031098.6659 1.3563 0.6305 1.6380 0.6132 0.5962 -0.3311 -0.3986
1305031098.6758 1.3543 0.6306 1.6360 0.6129 0.5966 -0.3316 -0.3980
1305031098.6858 1.3518 0.6307 1.6345 0.6124 0.5970 -0.3319 -0.3977
"""

EUROC_SAMPLE = """\
#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z [], v_RS_R_x [m s^-1], v_RS_R_y [m s^-1], v_RS_R_z [m s^-1], b_w_RS_S_x [rad s^-1], b_w_RS_S_y [rad s^-1], b_w_RS_S_z [rad s^-1], b_a_RS_S_x [m s^-2], b_a_RS_S_y [m s^-2], b_a_RS_S_z [m s^-2]
1403636580838555648,4.688319,-1.786938,0.783338,0.534108,-0.153029,-0.827383,-0.082152,-0.027876,0.033207,0.800006,-0.003172,0.021267,0.078502,-0.025266,0.136696,0.075593
1403636580843555328,4.688177,-1.786770,0.787350,0.534640,-0.152990,-0.826976,-0.082863,-0.029272,0.033992,0.804161,-0.003172,0.021267,0.078502,-0.025266,0.136696,0.075593
"""

KITTI_SAMPLE = """\
1.000000e+00 9.043680e-12 2.326809e-11 5.551115e-17 9.043683e-12 1.000000e+00 2.392370e-10 3.330669e-16 2.326810e-11 2.392370e-10 9.999999e-01 -4.440892e-16
9.999978e-01 5.272628e-04 -2.066935e-03 -4.690294e-02 -5.296506e-04 9.999992e-01 -1.154865e-03 -2.839928e-02 2.066324e-03 1.155958e-03 9.999971e-01 8.586941e-01
"""


def test_reads_tum_sample_with_comments(tmp_path):
    path = tmp_path / "groundtruth.txt"
    path.write_text(TUM_SAMPLE)
    tr = read_tum(path)
    assert len(tr) == 3
    assert tr.timestamps[0] == 1305031098.6659
    np.testing.assert_allclose(tr.positions[0], [1.3563, 0.6305, 1.6380])
    q_file = np.array([-0.3986, 0.6132, 0.5962, -0.3311])  # [w, x, y, z] of line 4
    q_file /= np.linalg.norm(q_file)
    np.testing.assert_allclose(tr.rotations[0], quat_to_matrix(q_file), atol=1e-15)
    evo = evo_fi.read_tum_trajectory_file(str(path))
    np.testing.assert_allclose(np.array(evo.poses_se3), tr.poses, atol=1e-12)


def test_reads_euroc_sample_with_all_columns(tmp_path):
    path = tmp_path / "data.csv"
    path.write_text(EUROC_SAMPLE)
    tr = read_euroc_groundtruth(path)
    assert len(tr) == 2
    assert tr.timestamps[0] == pytest.approx(1403636580.838555648, abs=1e-6)
    np.testing.assert_allclose(tr.velocities[1], [-0.029272, 0.033992, 0.804161])
    np.testing.assert_allclose(tr.positions[1], [4.688177, -1.786770, 0.787350])
    evo = evo_fi.read_euroc_csv_trajectory(str(path))
    np.testing.assert_allclose(np.array(evo.poses_se3), tr.poses, atol=1e-12)
    assert detect_format(path) == "euroc"


def test_reads_kitti_sample(tmp_path):
    path = tmp_path / "00.txt"
    path.write_text(KITTI_SAMPLE)
    tr = read_kitti_poses(path)
    np.testing.assert_allclose(tr.positions[1], [-4.690294e-02, -2.839928e-02, 8.586941e-01])
    assert tr.poses[1, 1, 2] == -1.154865e-03
    assert detect_format(path) == "kitti"


# --------------------------------------------------------------------------------------------
# Bad files
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("reader, text, match", [
    (read_tum, "0 0 0 0 0 0 0 1\n1 0 0 0 0 0 0", r"line 2: expected 8 numbers.*got 7"),
    (read_tum, "# c\n0 0 0 0 0 0 0 1\n1 0 0 x 0 0 0 1\n", r"line 3, column 4: 'x' is not a number"),
    (read_tum, "0 0 0 0 0 0 0 1\n0 0 0 0 0 0 0 1\n", r"line 2: timestamps must increase"),
    (read_tum, "0 0 0 0 0 0 0 0\n", r"line 1: the quaternion has norm 0"),
    (read_tum, "0 0 0 nan 0 0 0 1\n", r"line 1, column 4: non-finite"),
    (read_tum, "", r"no data lines"),
    (read_tum, "# only a comment\n\n", r"no data lines"),
    (read_kitti_poses, "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0 0 0 0 1\n", r"line 2: expected 12"),
    (read_kitti_poses, "1 0 0 0 0 1 0 0 0 0 1 0\n2 0 0 0 0 1 0 0 0 0 1 0\n", r"line 2: .*orthonormal"),
    (read_kitti_poses, "1 0 0 0 0 1 0 0 0 0 -1 0\n", r"line 1: det\(R\)"),
    (read_euroc_groundtruth, "#timestamp\n1,0,0,0,1,0,0,0\n2,0,0,0,1,0,0\n", r"line 3: expected 8 or 11 or 17"),
    (read_euroc_groundtruth, "1,0,0,0,1,0,0,0\n2,0,0,0,1,0,0,0,1,2,3\n", r"line 2: has 11 columns"),
    (read_kitti_times, "0.0\n0.1 0.2\n", r"line 2: expected 1"),
    (read_kitti_times, "0.0\n0.0\n", r"line 2: timestamps must increase"),
])
def test_corrupt_files_name_file_and_line(tmp_path, reader, text, match):
    path = tmp_path / "bad_file.txt"
    path.write_text(text)
    with pytest.raises(ValueError, match=match) as info:
        reader(path)
    assert "bad_file.txt" in str(info.value)


def test_truncated_file_names_the_last_line(tmp_path):
    tr = random_trajectory(10)
    path = tmp_path / "cut.txt"
    write_tum(path, tr)
    text = path.read_text()
    path.write_text(text[: len(text) - 30])  # cut in the middle of the last line
    with pytest.raises(ValueError, match=r"cut.txt, line 11: expected 8 numbers"):
        read_tum(path)


def test_missing_files_and_directories(tmp_path):
    with pytest.raises(FileNotFoundError, match="nothing_here.txt"):
        read_tum(tmp_path / "nothing_here.txt")
    with pytest.raises(FileNotFoundError, match="nothing_here.txt"):
        read_trajectory(tmp_path / "nothing_here.txt")
    with pytest.raises(ValueError, match="is a directory"):
        read_kitti_poses(tmp_path)


def test_kitti_times_must_match_the_poses(tmp_path):
    write_kitti_poses(tmp_path / "poses.txt", random_trajectory(5))
    write_kitti_times(tmp_path / "times.txt", np.arange(4) * 0.1)
    with pytest.raises(ValueError, match=r"times.txt: has 4 timestamps but .*poses.txt has 5"):
        read_kitti_poses(tmp_path / "poses.txt", timestamps=tmp_path / "times.txt")
    with pytest.raises(ValueError, match="timestamps: 3 given"):
        read_kitti_poses(tmp_path / "poses.txt", timestamps=[0.0, 1.0, 2.0])


def test_format_detection_and_unknown_format(tmp_path):
    path = tmp_path / "odd.txt"
    path.write_text("1 2 3 4 5\n")
    with pytest.raises(ValueError, match=r"line 1: 5 numbers fit none"):
        read_trajectory(path)
    with pytest.raises(ValueError, match="format: unknown 'g2o'"):
        read_trajectory(path, "g2o")


def test_writers_reject_non_trajectories(tmp_path):
    with pytest.raises(TypeError, match="traj: expected a Trajectory"):
        write_tum(tmp_path / "x.txt", np.eye(4)[None])


# --------------------------------------------------------------------------------------------
# Association
# --------------------------------------------------------------------------------------------

def _evo_pairs(t_a, t_b, max_diff, offset=0.0):
    """Index pairs that evo's associate_trajectories keeps, recovered from the timestamps."""
    def traj(t):
        return evo_traj.PoseTrajectory3D(positions_xyz=np.zeros((len(t), 3)),
                                         orientations_quat_wxyz=np.tile([1.0, 0, 0, 0], (len(t), 1)),
                                         timestamps=np.asarray(t, float))
    ta, tb = evo_sync.associate_trajectories(traj(t_a), traj(t_b), max_diff=max_diff, offset_2=offset)
    ia = np.searchsorted(t_a, ta.timestamps)
    ib = np.searchsorted(t_b, tb.timestamps)
    return ia, ib


@pytest.mark.parametrize("offset", [0.0, 0.013])
def test_associate_agrees_with_evo(offset):
    rng = np.random.default_rng(5)
    t_gt = 100.0 + np.arange(0, 20, 0.01) + rng.uniform(-0.002, 0.002, 2000)   # 100 Hz mocap
    t_est = 100.2 + np.arange(0, 18, 1 / 30) + rng.uniform(-0.004, 0.004, 540)  # 30 Hz camera
    t_est = np.delete(t_est, [40, 41, 300])  # dropped frames
    ia, ib = associate(t_est, t_gt, max_difference=0.02, offset=offset)
    ea, eb = _evo_pairs(t_est, t_gt, 0.02, offset)
    np.testing.assert_array_equal(ia, ea)
    np.testing.assert_array_equal(ib, eb)
    assert len(ia) == len(t_est)
    assert np.all(np.abs(t_est[ia] - t_gt[ib] - offset) <= 0.02)
    # and the other way round (evo starts from the shorter one in both cases)
    ib2, ia2 = associate(t_gt, t_est, max_difference=0.02, offset=-offset)
    np.testing.assert_array_equal(ia2[np.argsort(ia2)], ia)


def test_associate_is_one_to_one_nearest_first():
    t_a = np.array([0.0, 0.9, 1.0, 2.0, 5.0])
    t_b = np.array([0.05, 1.02, 2.5])
    ia, ib = associate(t_a, t_b, max_difference=0.1)
    # 1.02 is nearest to 1.0 (diff 0.02); 0.9 then has no free partner; 2.0 and 5.0 none at all
    np.testing.assert_array_equal(ia, [0, 2])
    np.testing.assert_array_equal(ib, [0, 1])
    # evo starts from the shorter sequence (t_b) and finds the same partners here
    ea, eb = _evo_pairs(t_a, t_b, 0.1)
    np.testing.assert_array_equal(ea, ia)
    np.testing.assert_array_equal(eb, ib)
    ia, ib = associate(t_a, t_b, max_difference=0.0)
    assert ia.size == 0 and ib.size == 0


def test_associate_differs_from_evo_where_evo_reuses_a_stamp():
    """Two stamps of the shorter sequence share their nearest neighbour: evo uses it twice,
    the TUM rule gives it to the closer one and the other takes its next-best partner."""
    t_a = np.array([0.0, 1.0, 1.04])      # shorter sequence
    t_b = np.array([0.0, 1.03, 1.09, 2.0, 3.0])
    ia, ib = associate(t_a, t_b, max_difference=0.1)
    np.testing.assert_array_equal(ia, [0, 1, 2])
    np.testing.assert_array_equal(ib, [0, 2, 1])  # 1.04 <-> 1.03 (0.01), then 1.0 <-> 1.09 (0.09)
    ea, eb = _evo_pairs(t_a, t_b, 0.1)
    assert len(set(eb.tolist())) < len(eb)  # evo reuses 1.03


def test_associate_rejects_bad_tolerance():
    with pytest.raises(ValueError, match="max_difference"):
        associate([0.0], [0.0], max_difference=-1.0)
