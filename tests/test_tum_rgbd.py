"""TUM RGB-D writer and loader: format details, round trips, a real-TUM-like folder, errors."""

import json
import shutil

import cv2
import numpy as np
import pytest

from odolib.camera import T_BODY_OPTICAL, TUM_DEFAULT, TUM_FR1, PinholeCamera
from odolib.datasets.tum_rgbd import TumRgbdSequence, camera_for_folder, read_tum_list
from odolib.geometry import rot_z, se3
from odolib.sim.render import RenderOptions, RgbdRenderer, rect_facet
from odolib.sim.rgbd_sequences import (DEPTH_SCALE, DESK_SEGMENTS, ExposureChange, MotionBlur,
                                       RgbdStreamOptions, build_desk_rgbd, desk_camera_motion,
                                       write_rgbd_stream)
from odolib.trajectory import Trajectory, write_tum

SMALL = PinholeCamera(160.0, 160.0, 79.5, 59.5, 160, 120)


def _room():
    f = rect_facet([2.0, 0.0, 0.0], [-1, 0, 0], 6.0, 4.0, "poster", max_size=2.0)
    f += rect_facet([0.0, 0.0, -1.0], [0, 0, 1], 8.0, 8.0, "carpet", max_size=2.0)
    return f


def _poses(n, step=0.01):
    return np.stack([se3(rot_z(0.01 * i), [step * i, 0.0, 0.0]) @ T_BODY_OPTICAL for i in range(n)])


@pytest.fixture(scope="module")
def desk_short(tmp_path_factory):
    out = tmp_path_factory.mktemp("desk") / "desk-rgbd"
    return build_desk_rgbd(out, frames=6, camera=TUM_DEFAULT.scaled(0.5))


def test_desk_folder_layout_and_loader(desk_short):
    seq = TumRgbdSequence(desk_short)
    assert len(seq) == 6
    for name in ("rgb.txt", "depth.txt", "groundtruth.txt", "camera.json", "segments.json"):
        assert (desk_short / name).is_file()
    lines = (desk_short / "rgb.txt").read_text().splitlines()
    assert lines[0].startswith("#") and lines[3] == "0.000000 rgb/0.000000.png"
    rgb, depth, t = seq.frame(2)
    assert rgb.shape == (240, 320, 3) and rgb.dtype == np.uint8
    assert depth.shape == (240, 320) and depth.dtype == np.float32
    assert t == pytest.approx(2 / 30, abs=1e-6)
    assert seq.camera == TUM_DEFAULT.scaled(0.5)
    assert [s["name"] for s in seq.segments] == ["nominal"]
    assert list(seq.segment("nominal")[0]) == list(range(6))
    # depth PNGs are 16-bit with scale 5000
    raw = cv2.imread(str(seq.depth_path(2)), cv2.IMREAD_UNCHANGED)
    assert raw.dtype == np.uint16
    np.testing.assert_allclose(depth, raw / DEPTH_SCALE, rtol=1e-6)
    assert 0.3 < np.median(depth[depth > 0]) < 3.0
    # ground truth: the optical-frame pose of the desk motion at the frame times
    idx, gt = seq.ground_truth_at_frames()
    assert list(idx) == list(range(6))
    expect = desk_camera_motion(0).pose(np.arange(6) / 30.0) @ T_BODY_OPTICAL
    np.testing.assert_allclose(gt.poses, expect, atol=1e-9)
    # iteration and grey images
    frames = list(seq)
    assert len(frames) == 6 and np.array_equal(frames[2][0], rgb)
    assert seq.gray(0).shape == (240, 320)


def test_groundtruth_reads_in_evo(desk_short):
    from evo.tools import file_interface
    traj = file_interface.read_tum_trajectory_file(str(desk_short / "groundtruth.txt"))
    seq = TumRgbdSequence(desk_short)
    np.testing.assert_allclose(np.array(traj.poses_se3), seq.ground_truth.poses, atol=1e-9)


def test_rendered_frames_are_what_was_written(tmp_path):
    cam = SMALL
    T = _poses(3)
    opts = RgbdStreamOptions(render=RenderOptions(noise=False))
    out = write_rgbd_stream(_room(), np.array([0.0, 0.1, 0.2]), T, cam, tmp_path / "s", opts,
                            seed=3)
    seq = TumRgbdSequence(out)
    r = RgbdRenderer(_room(), cam, opts.render, seed=3)
    rgb, depth = r.render(T[1], rng=np.random.default_rng([3, 1]))
    got_rgb, got_depth, _ = seq.frame(1)
    assert np.array_equal(got_rgb, rgb)
    assert np.abs(got_depth - depth).max() <= 0.5 / DEPTH_SCALE + 1e-6
    meta = json.loads((out / "camera.json").read_text())
    assert meta["depth_scale"] == 5000.0 and meta["seed"] == 3
    assert "optical" in meta["frames"]["groundtruth"]


def test_stream_exposure_and_blur_options(tmp_path):
    cam = SMALL
    t = np.arange(6) * 0.1
    T = _poses(6, step=0.12)
    opts = RgbdStreamOptions(render=RenderOptions(noise=False),
                             exposure_changes=(ExposureChange(0.15, 0.35, gain=1.5, bias=5.0, ramp=0.0),),
                             motion_blur=(MotionBlur(0.45, 0.6, exposure=0.08, subframes=5),))
    seq = TumRgbdSequence(write_rgbd_stream(_room(), t, T, cam, tmp_path / "s", opts))
    plain = TumRgbdSequence(write_rgbd_stream(_room(), t, T, cam, tmp_path / "p",
                                              RenderOptions(noise=False)))
    g = lambda s, i: s.gray(i).astype(float)
    for i in range(6):
        a, b = g(seq, i), g(plain, i)
        if i in (2, 3):                                 # exposure on
            assert np.median(a - (1.5 * b + 5.0)) == pytest.approx(0.0, abs=1.0)
        elif i == 5:                                    # blurred
            energy = lambda x: np.abs(np.diff(x, axis=1)).mean()
            assert energy(a) < 0.8 * energy(b)
        else:
            assert np.array_equal(a, b)


def test_real_tum_like_folder(tmp_path):
    """A folder named like a real TUM sequence: rgb and depth stamps differ by a few ms, the
    ground truth runs at 100 Hz, no camera.json -> TUM's fr1 calibration."""
    d = tmp_path / "rgbd_dataset_freiburg1_xyz"
    (d / "rgb").mkdir(parents=True)
    (d / "depth").mkdir()
    t_rgb = 1305031102.175304 + np.arange(5) / 30.0
    t_depth = t_rgb + 0.004
    rgb_lines, depth_lines = ["# color images", "# file: x", "# timestamp filename"], ["# depth"]
    for tr, td in zip(t_rgb, t_depth):
        cv2.imwrite(str(d / "rgb" / f"{tr:.6f}.png"), np.full((480, 640, 3), (10, 20, 30), np.uint8))
        cv2.imwrite(str(d / "depth" / f"{td:.6f}.png"), np.full((480, 640), 7500, np.uint16))
        rgb_lines.append(f"{tr:.6f} rgb/{tr:.6f}.png")
        depth_lines.append(f"{td:.6f} depth/{td:.6f}.png")
    (d / "rgb.txt").write_text("\n".join(rgb_lines) + "\n")
    (d / "depth.txt").write_text("\n".join(depth_lines) + "\n")
    t_gt = t_rgb[0] - 0.05 + np.arange(25) / 100.0
    write_tum(d / "groundtruth.txt", Trajectory(t_gt, np.stack([se3(t=[0.01 * k, 0, 0]) for k in range(25)])))
    seq = TumRgbdSequence(d)
    assert seq.camera == TUM_FR1 and seq.camera.has_distortion
    assert len(seq) == 5
    rgb, depth, t = seq.frame(0)
    assert tuple(rgb[0, 0]) == (30, 20, 10)              # BGR on disk -> RGB in memory
    assert np.all(depth == 1.5) and t == pytest.approx(t_rgb[0])
    np.testing.assert_allclose(seq.depth_timestamps, t_depth)
    idx, gt = seq.ground_truth_at_frames()
    assert len(idx) == 5
    k = np.round((t_rgb - t_gt[0]) * 100).astype(int)   # nearest 100 Hz pose of each frame
    np.testing.assert_allclose(gt.poses[:, 0, 3], 0.01 * k, atol=1e-12)
    assert camera_for_folder(tmp_path / "rgbd_dataset_freiburg3_long_office") .fx == 535.4
    assert camera_for_folder(tmp_path / "mydata") == TUM_DEFAULT


def test_errors_name_the_file(tmp_path, desk_short):
    with pytest.raises(FileNotFoundError, match="nowhere"):
        TumRgbdSequence(tmp_path / "nowhere")
    broken = tmp_path / "broken"
    shutil.copytree(desk_short, broken)
    (broken / "depth.txt").unlink()
    with pytest.raises(FileNotFoundError, match="depth.txt"):
        TumRgbdSequence(broken)
    shutil.copy(desk_short / "depth.txt", broken / "depth.txt")
    text = (broken / "rgb.txt").read_text().splitlines()
    text[5] = "0.066667 rgb/0.066667.png extra"
    (broken / "rgb.txt").write_text("\n".join(text) + "\n")
    with pytest.raises(ValueError, match=r"rgb.txt, line 6"):
        TumRgbdSequence(broken)
    shutil.copy(desk_short / "rgb.txt", broken / "rgb.txt")
    seq = TumRgbdSequence(broken)
    p = seq.rgb_path(1)
    p.write_bytes(p.read_bytes()[:200])                  # truncated PNG
    with pytest.raises(ValueError, match=str(p.name)):
        seq.frame(1)
    seq.depth_path(2).unlink()
    with pytest.raises(FileNotFoundError, match=seq.depth_path(2).name):
        seq.frame(2)
    cv2.imwrite(str(seq.depth_path(3)), np.zeros((240, 320), np.uint8))
    with pytest.raises(ValueError, match="16-bit"):
        seq.depth(3)
    with pytest.raises(IndexError):
        seq.frame(99)
    with pytest.raises(KeyError, match="fast_motion"):
        seq.segment("fast_motion")
    (broken / "camera.json").write_text("{not json")
    with pytest.raises(ValueError, match="camera.json"):
        TumRgbdSequence(broken)
    bad = tmp_path / "list.txt"
    bad.write_text("1.0 a.png\n0.5 b.png\n")
    with pytest.raises(ValueError, match="increase"):
        read_tum_list(bad)


def test_write_stream_bad_input(tmp_path):
    T = _poses(3)
    with pytest.raises(ValueError, match="mismatched"):
        write_rgbd_stream(_room(), [0.0, 0.1], T, SMALL, tmp_path / "x")
    with pytest.raises(ValueError, match="timestamps"):
        write_rgbd_stream(_room(), [0.0, 0.1, 0.1], T, SMALL, tmp_path / "x")
    with pytest.raises(TypeError, match="camera"):
        write_rgbd_stream(_room(), [0.0, 0.1, 0.2], T, SMALL.K, tmp_path / "x")
    with pytest.raises(ValueError, match="frames"):
        build_desk_rgbd(tmp_path / "y", frames=0)
    with pytest.raises(ValueError, match="t_end"):
        ExposureChange(2.0, 1.0)


def test_desk_segments_cover_the_sequence():
    names = [s["name"] for s in DESK_SEGMENTS]
    for need in ("nominal", "exposure", "low_texture", "motion_blur", "fast_motion"):
        assert need in names
    for a, b in zip(DESK_SEGMENTS[:-1], DESK_SEGMENTS[1:]):
        assert a["t_end"] == b["t_start"]
    m = desk_camera_motion(0)
    t = np.arange(0, 10, 1 / 30)                          # nominal: TUM fr1/desk-like speeds
    v = np.linalg.norm(m.velocity(t), axis=1).mean()
    w = np.degrees(np.linalg.norm(m.angular_velocity(t), axis=1)).mean()
    assert 0.25 < v < 0.6 and 15 < w < 45
