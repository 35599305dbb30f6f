"""Realism of the simulated RGB-D camera: real algorithms behave as on real data.

* ORB features + matching + back-projection with depth + RANSAC rigid fit, frame to frame on
  the short desk-rgbd: median RPE <= 1 cm and 0.5 deg per frame (issue 3).
* Brightness constancy: warping with the ground-truth pose and depth predicts the next image
  to the noise level; direct photometric alignment between consecutive frames converges.
* The low-texture rug starves ORB; the exposure change breaks brightness constancy.
(Exact projection/back-projection and analytic plane depth are in test_render.py.)
"""

import cv2
import numpy as np
import pytest

from odolib.alignment import ransac_rigid
from odolib.camera import T_BODY_OPTICAL, TUM_DEFAULT, backproject
from odolib.datasets.tum_rgbd import TumRgbdSequence
from odolib.direct import direct_align, photometric_residuals
from odolib.geometry import invert_pose, rotation_angle
from odolib.sim.desk import desk_world
from odolib.sim.render import RenderOptions, RgbdRenderer
from odolib.sim.rgbd_sequences import build_desk_rgbd, desk_camera_motion

N_FRAMES = 21


@pytest.fixture(scope="module")
def desk(tmp_path_factory):
    return TumRgbdSequence(build_desk_rgbd(tmp_path_factory.mktemp("realism") / "desk-rgbd",
                                           frames=N_FRAMES))


def _relative_gt(seq, i):
    """T_cur_ref of frames i-1 -> i from the ground truth (T_w_c)."""
    _, gt = seq.ground_truth_at_frames()
    return invert_pose(gt.poses[i]) @ gt.poses[i - 1]


def _errors(T, T_gt):
    E = invert_pose(T_gt) @ T
    return np.linalg.norm(E[:3, 3]), np.degrees(rotation_angle(E[:3, :3]))


def _orb_motion(orb, matcher, K, g0, d0, g1, d1, seed=0):
    kp0, des0 = orb.detectAndCompute(g0, None)
    kp1, des1 = orb.detectAndCompute(g1, None)
    m = matcher.match(des0, des1)
    uv0 = np.array([kp0[x.queryIdx].pt for x in m])
    uv1 = np.array([kp1[x.trainIdx].pt for x in m])
    z0 = d0[np.round(uv0[:, 1]).astype(int), np.round(uv0[:, 0]).astype(int)]
    z1 = d1[np.round(uv1[:, 1]).astype(int), np.round(uv1[:, 0]).astype(int)]
    ok = (z0 > 0) & (z1 > 0)
    P0 = backproject(K, uv0[ok], z0[ok])
    P1 = backproject(K, uv1[ok], z1[ok])
    R, t, inliers = ransac_rigid(P0, P1, threshold=0.02, iterations=300, seed=seed)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T, int(inliers.sum())


@pytest.mark.slow
def test_orb_ransac_frame_to_frame_rpe(desk):
    orb = cv2.ORB_create(1000)
    matcher = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True)
    K = desk.camera.K
    errs, inl = [], []
    for i in range(1, len(desk)):
        T, n = _orb_motion(orb, matcher, K, desk.gray(i - 1), desk.depth(i - 1), desk.gray(i),
                           desk.depth(i), seed=i)
        errs.append(_errors(T, _relative_gt(desk, i)))
        inl.append(n)
    errs = np.array(errs)
    assert np.median(errs[:, 0]) <= 0.01, errs[:, 0]
    assert np.median(errs[:, 1]) <= 0.5, errs[:, 1]
    assert np.median(inl) > 200                       # plenty of texture for ORB


@pytest.mark.slow
def test_brightness_constancy_with_ground_truth(desk):
    """Warping with the true pose and depth predicts the next image to about the noise level
    (two images with read + shot noise of about 2 grey levels each); without motion
    compensation the residuals are several times larger."""
    K = desk.camera.K
    for i in (1, 7, 14):
        T_gt = _relative_gt(desk, i)
        r = photometric_residuals(desk.gray(i - 1), desk.depth(i - 1), desk.gray(i), K, T_gt)
        r0 = photometric_residuals(desk.gray(i - 1), desk.depth(i - 1), desk.gray(i), K, np.eye(4))
        assert len(r) > 0.8 * desk.camera.width * desk.camera.height
        assert np.median(np.abs(r)) < 2.0
        assert abs(np.median(r)) < 0.5                # no brightness drift between frames
        assert np.median(np.abs(r)) < 0.35 * np.median(np.abs(r0))


def test_brightness_constancy_noise_free_is_tight():
    """Without sensor noise the warp residual at the true pose is below one grey level for
    most pixels (what remains: interpolation, mip-level changes, depth edges)."""
    motion = desk_camera_motion(0)
    r = RgbdRenderer(desk_world(0), TUM_DEFAULT.scaled(0.5), RenderOptions(noise=False))
    K = r.camera.K
    T0, T1 = (motion.pose(t) @ T_BODY_OPTICAL for t in (3.0, 3.0 + 1 / 30))
    (c0, d0), (c1, _) = r.render(T0), r.render(T1)
    g0, g1 = (cv2.cvtColor(c, cv2.COLOR_RGB2GRAY) for c in (c0, c1))
    res = photometric_residuals(g0, d0, g1, K, invert_pose(T1) @ T0)
    assert np.median(np.abs(res)) < 1.0
    assert np.percentile(np.abs(res), 90) < 5.0


@pytest.mark.slow
def test_direct_alignment_converges_between_consecutive_frames(desk):
    K = desk.camera.K
    before, after = [], []
    for i in (2, 6, 10, 14, 18):
        T_gt = _relative_gt(desk, i)
        T = direct_align(desk.gray(i - 1), desk.depth(i - 1), desk.gray(i), K, levels=3)
        before.append(_errors(np.eye(4), T_gt))
        after.append(_errors(T, T_gt))
    before, after = np.array(before), np.array(after)
    assert np.all(after[:, 0] < 0.2 * before[:, 0]) and np.all(after[:, 1] < 0.2 * before[:, 1])
    assert np.median(after[:, 0]) < 0.002 and np.median(after[:, 1]) < 0.1


def test_low_texture_rug_starves_orb_and_exposure_breaks_constancy():
    motion = desk_camera_motion(0)
    r = RgbdRenderer(desk_world(0), TUM_DEFAULT, RenderOptions())
    orb = cv2.ORB_create(1000)
    T_desk = motion.pose(3.0) @ T_BODY_OPTICAL
    T_rug = motion.pose(15.5) @ T_BODY_OPTICAL               # inside the low_texture segment
    g_desk = cv2.cvtColor(r.render(T_desk, rng=1)[0], cv2.COLOR_RGB2GRAY)
    g_rug = cv2.cvtColor(r.render(T_rug, rng=2)[0], cv2.COLOR_RGB2GRAY)
    assert len(orb.detect(g_desk, None)) >= 900
    assert len(orb.detect(g_rug, None)) < 50
    # a 1.6x gain between two frames: residuals at the true pose are no longer small
    T1 = motion.pose(3.0 + 1 / 30) @ T_BODY_OPTICAL
    c0, d0 = r.render(T_desk, rng=3)
    c1, _ = r.render(T1, rng=4, gain=1.6, bias=10.0)
    g0, g1 = (cv2.cvtColor(c, cv2.COLOR_RGB2GRAY) for c in (c0, c1))
    res = photometric_residuals(g0, d0, g1, r.camera.K, invert_pose(T1) @ T_desk)
    assert np.median(np.abs(res)) > 20


@pytest.mark.slow
def test_direct_alignment_agrees_with_opencv_rgb_odometry(desk):
    """OpenCV 5's cv2.Odometry of type RGB (the dense photometric method of Steinbruecker et
    al. 2011) returns Rt with ``Rt * src = dst``, i.e. T_cur_ref as direct_align does. On the
    desk frames both land within a few millimetres of each other and of the truth."""
    K = desk.camera.K
    settings = cv2.OdometrySettings()
    settings.setCameraMatrix(K.astype(np.float32))
    odo = cv2.Odometry(cv2.OdometryType_RGB, settings, cv2.OdometryAlgoType_COMMON)
    ours, peer, between = [], [], []
    for i in (3, 9, 15):
        I0, D0, I1, D1 = desk.gray(i - 1), desk.depth(i - 1), desk.gray(i), desk.depth(i)
        f0, f1 = cv2.OdometryFrame(D0, I0), cv2.OdometryFrame(D1, I1)
        odo.prepareFrames(f0, f1)
        ok, T_cv = odo.compute(f0, f1)
        assert ok
        T = direct_align(I0, D0, I1, K, levels=3)
        T_gt = _relative_gt(desk, i)
        ours.append(_errors(T, T_gt))
        peer.append(_errors(T_cv, T_gt))
        between.append(_errors(T, T_cv))
    ours, peer, between = np.array(ours), np.array(peer), np.array(between)
    assert np.all(between[:, 0] < 0.003) and np.all(between[:, 1] < 0.1), between
    assert np.median(ours[:, 0]) <= np.median(peer[:, 0]) + 2e-4, (ours, peer)
