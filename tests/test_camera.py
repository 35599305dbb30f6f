"""The pinhole camera model against OpenCV (projectPoints, undistortPoints) and its own laws."""

import cv2
import numpy as np
import pytest

from odolib.camera import (R_BODY_OPTICAL, T_BODY_OPTICAL, TUM_FR1, PinholeCamera, backproject,
                           distort_points, project_points, undistort_points)


def _points(n=200, seed=0):
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-0.5, 0.5, size=(n, 2))
    z = rng.uniform(0.5, 6.0, size=n)
    return np.column_stack([xy * z[:, None], z])


def test_project_matches_opencv_without_distortion():
    P = _points()
    K = TUM_FR1.K
    ref, _ = cv2.projectPoints(P, np.zeros(3), np.zeros(3), K, None)
    np.testing.assert_allclose(project_points(K, P), ref[:, 0], atol=1e-9)


def test_project_backproject_roundtrip_and_depth_is_z():
    P = _points(seed=1)
    K = TUM_FR1.K
    uv = project_points(K, P)
    back = backproject(K, uv, P[:, 2])
    np.testing.assert_allclose(back, P, atol=1e-9)
    # depth is the z coordinate: a pixel off the axis at depth 2 has range > 2
    X = backproject(K, [[0.0, 0.0]], [2.0])[0]
    assert X[2] == pytest.approx(2.0)
    assert np.linalg.norm(X) > 2.0


def test_projection_conventions_u_right_v_down():
    cam = PinholeCamera(500, 500, 319.5, 239.5, 640, 480)
    uv = project_points(cam.K, [[0.1, 0.0, 1.0], [0.0, 0.1, 1.0], [0.0, 0.0, 3.0]])
    assert uv[0, 0] > cam.cx and uv[0, 1] == pytest.approx(cam.cy)    # +x -> right
    assert uv[1, 1] > cam.cy and uv[1, 0] == pytest.approx(cam.cx)    # +y -> down
    np.testing.assert_allclose(uv[2], [cam.cx, cam.cy])               # optical axis -> centre


def test_bad_input_names_the_argument():
    with pytest.raises(ValueError, match="points_cam"):
        project_points(np.eye(3), [[0.0, 0.0, -1.0]])
    with pytest.raises(ValueError, match="points_cam"):
        project_points(np.eye(3), np.zeros((4, 2)))
    with pytest.raises(ValueError, match="depth"):
        backproject(np.eye(3), np.zeros((3, 2)), np.zeros(2))
    with pytest.raises(ValueError, match="depth"):
        backproject(np.eye(3), np.zeros((2, 2)), [1.0, 0.0])
    with pytest.raises(ValueError, match="K"):
        project_points(np.zeros((3, 3)), [[0.0, 0.0, 1.0]])
    with pytest.raises(ValueError, match="fx"):
        PinholeCamera(-1, 500, 0, 0, 640, 480)


@pytest.mark.parametrize("cam", [TUM_FR1, PinholeCamera(400, 410, 300, 220, 640, 480,
                                                        -0.28, 0.07, 0.001, -0.0005, 0.0)])
def test_distortion_agrees_with_opencv(cam):
    P = _points(seed=2)
    K, d = cam.K, cam.dist
    ref, _ = cv2.projectPoints(P, np.zeros(3), np.zeros(3), K, d)
    uv, valid = cam.project(P)
    np.testing.assert_allclose(uv, ref[:, 0], atol=1e-8)
    np.testing.assert_allclose(distort_points(P[:, :2] / P[:, 2:], d, K), ref[:, 0], atol=1e-8)
    # undistortion: exact inverse, and equal to OpenCV's iterative undistortion (5.x takes
    # the termination criterion as the last argument of undistortPoints)
    xy = undistort_points(ref[:, 0], K, d)
    np.testing.assert_allclose(xy, P[:, :2] / P[:, 2:], atol=1e-9)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-14)
    ref_u = cv2.undistortPoints(ref.astype(np.float64), K, d, None, None, None, crit)[:, 0]
    np.testing.assert_allclose(xy, ref_u, atol=1e-7)
    # with a new camera matrix P the result is in pixels
    np.testing.assert_allclose(undistort_points(ref[:, 0], K, d, P=K),
                               project_points(K, P), atol=1e-6)


def test_opencv_default_undistort_close_for_mild_distortion():
    cam = PinholeCamera(520, 520, 320, 240, 640, 480, 0.05, -0.01, 0.0, 0.0, 0.0)
    uv = np.random.default_rng(3).uniform([0, 0], [640, 480], size=(100, 2))
    ref = cv2.undistortPoints(uv[:, None, :], cam.K, cam.dist)[:, 0]
    np.testing.assert_allclose(undistort_points(uv, cam.K, cam.dist), ref, atol=1e-5)


def test_camera_backproject_with_distortion_roundtrip():
    P = _points(seed=4)
    uv, _ = TUM_FR1.project(P)
    np.testing.assert_allclose(TUM_FR1.backproject(uv, P[:, 2]), P, atol=1e-8)


def test_scaled_matches_resize_convention():
    cam = TUM_FR1.undistorted()
    half = cam.scaled(0.5)
    assert (half.width, half.height) == (320, 240)
    P = _points(seed=5)
    uv = project_points(cam.K, P)
    uv_half = project_points(half.K, P)
    # pixel-centre convention of cv2.resize: u' = (u + 0.5) / 2 - 0.5
    np.testing.assert_allclose(uv_half, (uv + 0.5) * 0.5 - 0.5, atol=1e-9)
    # and an image resized with INTER_AREA by 2 puts a bright dot where the half camera says
    img = np.zeros((480, 640), np.float32)
    img[100:102, 200:202] = 1.0   # a 2x2 blob centred on (200.5, 100.5)
    small = cv2.resize(img, (320, 240), interpolation=cv2.INTER_AREA)
    v, u = np.unravel_index(np.argmax(small), small.shape)
    assert (u, v) == (100, 50)
    assert (200.5 + 0.5) * 0.5 - 0.5 == u


def test_body_optical_rotation():
    assert np.allclose(R_BODY_OPTICAL @ R_BODY_OPTICAL.T, np.eye(3))
    assert np.linalg.det(R_BODY_OPTICAL) == pytest.approx(1.0)
    # optical z (forward) is body x; optical x (right) is body -y; optical y (down) is body -z
    np.testing.assert_allclose(R_BODY_OPTICAL @ [0, 0, 1], [1, 0, 0])
    np.testing.assert_allclose(R_BODY_OPTICAL @ [1, 0, 0], [0, -1, 0])
    np.testing.assert_allclose(R_BODY_OPTICAL @ [0, 1, 0], [0, 0, -1])
    np.testing.assert_allclose(T_BODY_OPTICAL[:3, :3], R_BODY_OPTICAL)
    with pytest.raises(ValueError):
        R_BODY_OPTICAL[0, 0] = 2.0


def test_dict_and_matrix_roundtrip():
    assert PinholeCamera.from_dict(TUM_FR1.to_dict()) == TUM_FR1
    assert PinholeCamera.from_K(TUM_FR1.K, 640, 480, TUM_FR1.dist) == TUM_FR1
    with pytest.raises(ValueError, match="skew"):
        PinholeCamera.from_K([[500, 1, 320], [0, 500, 240], [0, 0, 1]], 640, 480)
