"""Two-view geometry: the eight-point essential matrix (exact, constraints, against
cv2.findEssentialMat), decomposition and cheirality (against cv2.recoverPose), triangulation
(against cv2.triangulatePoints), RANSAC, degenerate and bad input."""

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from odolib import epipolar as ep
from odolib.geometry import invert_pose, rotation_angle, se3, so3_exp


def _scene(rng, n=60, noise=0.0, T=None):
    X1 = rng.uniform([-2.0, -1.5, 3.0], [2.0, 1.5, 9.0], (n, 3))
    if T is None:
        T = se3(so3_exp(rng.normal(0, 0.08, 3)), rng.normal(0, 0.3, 3) + [0.3, 0.0, 0.1])
    X2 = X1 @ T[:3, :3].T + T[:3, 3]
    x1 = X1[:, :2] / X1[:, 2:]
    x2 = X2[:, :2] / X2[:, 2:]
    if noise:
        x1 = x1 + rng.normal(0, noise, x1.shape)
        x2 = x2 + rng.normal(0, noise, x2.shape)
    return X1, x1, x2, T


def _same_E(A, B):
    a = A / np.linalg.norm(A)
    b = B / np.linalg.norm(B)
    return min(np.abs(a - b).max(), np.abs(a + b).max())


def test_eight_point_is_exact_without_noise():
    rng = np.random.default_rng(0)
    for n in (8, 9, 50):
        _, x1, x2, T = _scene(rng, n)
        E = ep.essential_eight_point(x1, x2)
        assert _same_E(E, ep.essential_from_pose(T)) < 1e-9
        h1 = np.column_stack([x1, np.ones(n)])
        h2 = np.column_stack([x2, np.ones(n)])
        assert np.abs(np.sum(h2 * (h1 @ E.T), axis=1)).max() < 1e-10


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), noise=st.sampled_from([1e-4, 1e-3, 5e-3]))
def test_eight_point_returns_an_essential_matrix(seed, noise):
    """Whatever the noise: rank 2, two equal singular values (scaled to 1), and the
    Huang-Faugeras identity 2 E E^T E - tr(E E^T) E = 0."""
    rng = np.random.default_rng(seed)
    _, x1, x2, _ = _scene(rng, 12, noise)
    E = ep.essential_eight_point(x1, x2)
    np.testing.assert_allclose(np.linalg.svd(E, compute_uv=False), [1.0, 1.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(2 * E @ E.T @ E - np.trace(E @ E.T) * E, 0.0, atol=1e-9)
    assert E.flat[np.argmax(np.abs(E))] > 0


def test_eight_point_with_noise_agrees_with_opencv():
    """Both are close to the true E; OpenCV's five-point RANSAC on the same points as peer."""
    rng = np.random.default_rng(1)
    _, x1, x2, T = _scene(rng, 200, noise=5e-4)
    E = ep.essential_eight_point(x1, x2)
    Ecv, mask = cv2.findEssentialMat(x1, x2, np.eye(3), cv2.RANSAC, 0.999, 3e-3)
    Et = ep.essential_from_pose(T)
    assert _same_E(E, Et) < 0.02 and _same_E(Ecv[:3], Et) < 0.02
    assert _same_E(E, Ecv[:3]) < 0.02


def test_decomposition_holds_the_true_motion_and_cheirality_picks_it():
    rng = np.random.default_rng(2)
    X1, x1, x2, T = _scene(rng, 40, noise=2e-4)
    E = ep.essential_eight_point(x1, x2)
    cands = ep.decompose_essential(E)
    assert len(cands) == 4
    t_true = T[:3, 3] / np.linalg.norm(T[:3, 3])
    errs = [rotation_angle(R.T @ T[:3, :3]) + np.linalg.norm(t - t_true) for R, t in cands]
    assert min(errs) < 0.02
    for R, t in cands:
        assert abs(np.linalg.det(R) - 1) < 1e-9 and abs(np.linalg.norm(t) - 1) < 1e-9
    R, t, mask = ep.recover_pose(E, x1, x2)
    assert rotation_angle(R.T @ T[:3, :3]) < 0.01 and np.linalg.norm(t - t_true) < 0.02
    assert mask.mean() > 0.95
    _, Rc, tc, mc = cv2.recoverPose(E, x1, x2, np.eye(3))
    np.testing.assert_allclose(R, Rc, atol=1e-9)
    np.testing.assert_allclose(t, tc.ravel(), atol=1e-9)
    assert abs(mask.sum() - (mc.ravel() > 0).sum()) <= 2


def test_triangulation_agrees_with_opencv_and_is_exact_without_noise():
    rng = np.random.default_rng(3)
    X1, x1, x2, T = _scene(rng, 30)
    np.testing.assert_allclose(ep.triangulate(T, x1, x2), X1, atol=1e-8)
    _, x1n, x2n, _ = _scene(np.random.default_rng(3), 30, noise=1e-3, T=T)
    P1 = np.hstack([np.eye(3), np.zeros((3, 1))])
    Xh = cv2.triangulatePoints(P1, T[:3], x1n.T, x2n.T)
    np.testing.assert_allclose(ep.triangulate(T, x1n, x2n), (Xh[:3] / Xh[3]).T, rtol=1e-6, atol=1e-8)
    # the scale ambiguity: a baseline twice as long gives a scene twice as large
    T2 = T.copy()
    T2[:3, 3] *= 2
    np.testing.assert_allclose(ep.triangulate(T2, x1, x2), 2 * X1, atol=1e-8)


def test_ransac_separates_outliers():
    rng = np.random.default_rng(4)
    _, x1, x2, T = _scene(rng, 150, noise=3e-4)
    bad = rng.choice(150, 45, replace=False)
    x2 = x2.copy()
    x2[bad] += rng.uniform(-0.2, 0.2, (45, 2))
    E, inl = ep.essential_ransac(x1, x2, 2e-3, seed=0)
    truth = np.ones(150, bool)
    truth[bad] = False
    assert inl[truth].mean() > 0.95 and inl[~truth].mean() < 0.15
    assert _same_E(E, ep.essential_from_pose(T)) < 0.02
    E2, inl2 = ep.essential_ransac(x1, x2, 2e-3, seed=0)
    np.testing.assert_array_equal(inl, inl2)           # seeded: reproducible
    # the plain eight-point on all points is ruined by the outliers
    assert _same_E(ep.essential_eight_point(x1, x2), ep.essential_from_pose(T)) > 0.1
    d = ep.sampson_distance(E, x1, x2)
    assert d.shape == (150,) and np.median(d[truth]) < 1e-6


def test_degenerate_and_bad_input():
    rng = np.random.default_rng(5)
    # all points on one plane and no noise: a family of solutions
    X1 = np.column_stack([rng.uniform(-1, 1, (20, 2)), np.full(20, 4.0)])
    T = se3(so3_exp([0.02, 0.05, 0.0]), [0.2, 0.0, 0.05])
    X2 = X1 @ T[:3, :3].T + T[:3, 3]
    with pytest.raises(ValueError, match="degenerate"):
        ep.essential_eight_point(X1[:, :2] / X1[:, 2:], X2[:, :2] / X2[:, 2:])
    _, x1, x2, _ = _scene(rng, 10)
    with pytest.raises(ValueError, match="at least 8"):
        ep.essential_eight_point(x1[:7], x2[:7])
    with pytest.raises(ValueError, match="x1 and x2"):
        ep.essential_eight_point(x1, x2[:9])
    with pytest.raises(ValueError, match="x2"):
        ep.essential_eight_point(x1, np.column_stack([x2, np.ones(10)]))
    with pytest.raises(ValueError, match="x1"):
        ep.essential_eight_point(np.full((10, 2), np.nan), x2)
    with pytest.raises(ValueError, match="translation"):
        ep.essential_from_pose(np.eye(4))
    with pytest.raises(ValueError, match="threshold"):
        ep.essential_ransac(x1, x2, -1.0)
    with pytest.raises(ValueError, match="E"):
        ep.decompose_essential(np.eye(4))
