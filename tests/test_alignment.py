"""Umeyama / Kabsch alignment, RANSAC and trajectory alignment (odolib.alignment, module m02).

Peers: evo's ``geometry.umeyama_alignment`` (points as *columns*: ``umeyama_alignment(x, y)``
maps x onto y), scipy's ``Rotation.align_vectors(a, b)`` (the rotation taking b onto a, for
centred vectors), OpenCV's Umeyama ``cv2.estimateAffine3D(src, dst, force_rotation=True)``,
and the RANSAC sample counts tabulated by Hartley & Zisserman (2nd ed., table 4.3).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial.transform import Rotation

from odolib.alignment import align_trajectory, ransac_iterations, ransac_rigid, umeyama

evo_geometry = pytest.importorskip("evo.core.geometry")
cv2 = pytest.importorskip("cv2")


def random_rotation(seed: int) -> np.ndarray:
    return Rotation.random(random_state=seed).as_matrix()


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(3, 60),
       spread=st.floats(0.05, 100.0), shift=st.floats(-1e3, 1e3))
def test_recovers_random_rigid_transform(seed, n, spread, shift):
    rng = np.random.default_rng(seed)
    src = rng.normal(scale=spread, size=(n, 3))
    R_true = random_rotation(seed)
    t_true = rng.normal(size=3) * shift
    dst = src @ R_true.T + t_true
    R, t, s = umeyama(src, dst)
    assert s == 1.0
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(R, R_true, atol=1e-8)
    np.testing.assert_allclose(t, t_true, atol=1e-8 * max(1.0, abs(shift), spread))


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(3, 60), scale=st.floats(0.01, 100.0))
def test_recovers_random_similarity(seed, n, scale):
    rng = np.random.default_rng(seed)
    src = rng.normal(scale=3.0, size=(n, 3))
    R_true = random_rotation(seed + 1)
    t_true = rng.normal(scale=10.0, size=3)
    dst = scale * src @ R_true.T + t_true
    R, t, s = umeyama(src, dst, with_scale=True)
    assert s == pytest.approx(scale, rel=1e-9)
    np.testing.assert_allclose(R, R_true, atol=1e-8)
    np.testing.assert_allclose(t, t_true, atol=1e-7 * max(1.0, scale))


def test_reflection_case_returns_a_rotation():
    """dst is a mirror image of src: the best orthogonal matrix U V^T is a reflection
    (det -1); Umeyama's S = diag(1, 1, -1) turns it into the best proper rotation."""
    rng = np.random.default_rng(11)
    src = rng.normal(size=(30, 3)) * [3.0, 2.0, 0.5]
    mirror = np.diag([1.0, 1.0, -1.0])
    R0 = random_rotation(5)
    dst = src @ (R0 @ mirror).T + [1.0, -2.0, 0.5]
    # the naive solution (no sign fix) is a reflection ...
    Xc, Yc = src - src.mean(0), dst - dst.mean(0)
    U, _, Vt = np.linalg.svd(Yc.T @ Xc)
    assert np.linalg.det(U @ Vt) == pytest.approx(-1.0)
    # ... Umeyama's is a rotation, the same one scipy's (proper-rotation) solver finds
    R, t, s = umeyama(src, dst)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    R_sp, _ = Rotation.align_vectors(Yc, Xc)
    np.testing.assert_allclose(R, R_sp.as_matrix(), atol=1e-9)
    # and it is the optimum over rotations: no small rotation about it lowers the cost
    def cost(Rm):
        return np.sum((Yc - Xc @ Rm.T) ** 2)
    for k in range(20):
        dR = Rotation.from_rotvec(np.random.default_rng(k).normal(scale=1e-3, size=3)).as_matrix()
        assert cost(dR @ R) >= cost(R) - 1e-9


@pytest.mark.parametrize("with_scale", [False, True])
def test_agrees_with_evo_scipy_and_opencv_on_noisy_data(with_scale):
    rng = np.random.default_rng(3)
    src = rng.uniform(-5, 5, size=(200, 3))
    R_true = random_rotation(8)
    dst = 1.7 * src @ R_true.T + [4.0, 5.0, -6.0] + rng.normal(scale=0.2, size=src.shape)
    R, t, s = umeyama(src, dst, with_scale=with_scale)
    # evo: points as columns, umeyama_alignment(x, y) maps x onto y
    R_e, t_e, s_e = evo_geometry.umeyama_alignment(src.T, dst.T, with_scale)
    np.testing.assert_allclose(R, R_e, atol=1e-12)
    np.testing.assert_allclose(t, t_e, atol=1e-10)
    assert s == pytest.approx(s_e, rel=1e-12)
    # scipy: the rotation that takes the centred src onto the centred dst
    R_sp, _ = Rotation.align_vectors(dst - dst.mean(0), src - src.mean(0))
    np.testing.assert_allclose(R, R_sp.as_matrix(), atol=1e-9)
    # OpenCV's Umeyama (its matrix holds R; the scale comes separately)
    if with_scale:
        M, s_cv = cv2.estimateAffine3D(src, dst, force_rotation=True)
        np.testing.assert_allclose(R, M[:, :3], atol=1e-9)
        np.testing.assert_allclose(t, M[:, 3], atol=1e-8)
        assert s == pytest.approx(s_cv, rel=1e-9)


def test_weights_select_points_and_match_scipy():
    rng = np.random.default_rng(4)
    src = rng.normal(size=(40, 3))
    R_true = random_rotation(2)
    dst = src @ R_true.T + 1.0
    dst[30:] += rng.normal(scale=5.0, size=(10, 3))  # garbage the weights switch off
    w = np.r_[np.ones(30), np.zeros(10)]
    R, t, _ = umeyama(src, dst, weights=w)
    np.testing.assert_allclose(R, R_true, atol=1e-10)
    np.testing.assert_allclose(t, [1.0, 1.0, 1.0], atol=1e-10)
    # non-uniform weights: scipy's weighted Wahba solution on the weighted-centred points
    w = rng.uniform(0.1, 3.0, 40)
    R, t, _ = umeyama(src, dst, weights=w)
    mx, my = w @ src / w.sum(), w @ dst / w.sum()
    R_sp, _ = Rotation.align_vectors(dst - my, src - mx, weights=w)
    np.testing.assert_allclose(R, R_sp.as_matrix(), atol=1e-9)
    np.testing.assert_allclose(t, my - R @ mx, atol=1e-12)


def test_planar_points_work():
    """Three points or a coplanar cloud determine a 3-D rotation (rank 2 is enough)."""
    rng = np.random.default_rng(6)
    src = np.c_[rng.normal(size=(10, 2)), np.zeros(10)]
    R_true = random_rotation(9)
    R, t, _ = umeyama(src, src @ R_true.T)
    np.testing.assert_allclose(R, R_true, atol=1e-10)
    R, t, _ = umeyama(src[:3], src[:3] @ R_true.T)
    np.testing.assert_allclose(R, R_true, atol=1e-10)


def test_two_dimensional_points():
    rng = np.random.default_rng(1)
    src = rng.normal(size=(8, 2))
    th = 0.7
    R_true = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    R, t, s = umeyama(src, 2.0 * src @ R_true.T + [1, 2], with_scale=True)
    np.testing.assert_allclose(R, R_true, atol=1e-12)
    assert s == pytest.approx(2.0)


@pytest.mark.parametrize("src, dst, match", [
    (np.zeros((2, 3)), np.zeros((2, 3)), "at least 3"),
    (np.ones((5, 3)), np.ones((4, 3)), "mismatched shapes"),
    (np.ones((5, 3)), np.ones((5, 2)), r"dst: expected an \(N,3\)"),
    (np.ones(3), np.ones(3), r"src: expected"),
    (np.r_[np.zeros((1, 3)), np.ones((3, 3))] * [[1], [1], [1], [np.nan]], np.ones((4, 3)), "non-finite"),
    (np.ones((6, 3)), np.arange(18.0).reshape(6, 3), "coincident"),
    (np.outer(np.arange(6.0), [1, 2, 3]), np.outer(np.arange(6.0), [3, 1, 2]), "collinear"),
])
def test_bad_input_raises(src, dst, match):
    with pytest.raises(ValueError, match=match):
        umeyama(src, dst)


def test_bad_weights_raise():
    X = np.random.default_rng(0).normal(size=(5, 3))
    with pytest.raises(ValueError, match="weights: must be non-negative"):
        umeyama(X, X, weights=[1, 1, 1, 1, -1])
    with pytest.raises(ValueError, match="weights: all zero"):
        umeyama(X, X, weights=np.zeros(5))
    with pytest.raises(ValueError, match="weights"):
        umeyama(X, X, weights=np.ones(4))


# --------------------------------------------------------------------------------------------
# RANSAC
# --------------------------------------------------------------------------------------------

def outlier_problem(n: int, outlier_fraction: float, seed: int, noise: float = 0.0):
    rng = np.random.default_rng(seed)
    src = rng.uniform(-10, 10, size=(n, 3))
    R_true = random_rotation(seed + 100)
    t_true = rng.normal(scale=5.0, size=3)
    dst = src @ R_true.T + t_true + rng.normal(scale=noise, size=(n, 3))
    bad = rng.permutation(n)[: int(round(outlier_fraction * n))]
    dst[bad] = rng.uniform(-20, 20, size=(len(bad), 3))  # wrong correspondences
    truth = np.ones(n, bool)
    truth[bad] = False
    return src, dst, R_true, t_true, truth


@pytest.mark.parametrize("fraction", [0.3, 0.45, 0.6])
def test_ransac_recovers_transform_with_outliers(fraction):
    src, dst, R_true, t_true, truth = outlier_problem(150, fraction, seed=int(fraction * 100), noise=0.01)
    R, t, inliers = ransac_rigid(src, dst, threshold=0.1, iterations=300, seed=1)
    np.testing.assert_allclose(R, R_true, atol=2e-3)
    np.testing.assert_allclose(t, t_true, atol=2e-2)
    assert inliers.dtype == bool and inliers.shape == (150,)
    assert np.array_equal(inliers, truth)
    # plain Umeyama on the same data is far off
    R_ls, _, _ = umeyama(src, dst)
    assert np.abs(R_ls - R_true).max() > 0.01


def test_ransac_exact_inliers_give_exact_transform():
    src, dst, R_true, t_true, truth = outlier_problem(60, 0.5, seed=2)
    R, t, inliers = ransac_rigid(src, dst, threshold=1e-6, seed=0)
    np.testing.assert_allclose(R, R_true, atol=1e-10)
    np.testing.assert_allclose(t, t_true, atol=1e-9)
    assert np.array_equal(inliers, truth)


def test_ransac_is_deterministic_for_a_seed():
    src, dst, *_ = outlier_problem(80, 0.5, seed=3, noise=0.05)
    a = ransac_rigid(src, dst, 0.2, iterations=50, seed=42)
    b = ransac_rigid(src, dst, 0.2, iterations=50, seed=42)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    # the generator is np.random.default_rng(seed): a Generator works as a seed as well
    c = ransac_rigid(src, dst, 0.2, iterations=50, seed=np.random.default_rng(42))
    np.testing.assert_array_equal(a[0], c[0])


def test_ransac_adaptive_stop_still_finds_the_model():
    src, dst, R_true, _, truth = outlier_problem(100, 0.3, seed=4, noise=0.01)
    R, _, inliers = ransac_rigid(src, dst, 0.1, iterations=1000, seed=0, confidence=0.999)
    np.testing.assert_allclose(R, R_true, atol=2e-3)
    assert np.array_equal(inliers, truth)


@pytest.mark.parametrize("outliers, expected", [(0.05, 3), (0.10, 4), (0.20, 7), (0.25, 9),
                                                (0.30, 11), (0.40, 19), (0.50, 35)])
def test_ransac_iterations_matches_hartley_zisserman_table(outliers, expected):
    assert math.ceil(ransac_iterations(1 - outliers, 0.99, 3)) == expected


def test_ransac_iterations_edges_and_errors():
    assert ransac_iterations(1.0, 0.99) == 0.0
    assert ransac_iterations(0.0, 0.99) == float("inf")
    with pytest.raises(ValueError, match="confidence"):
        ransac_iterations(0.5, 1.0)
    with pytest.raises(ValueError, match="inlier_ratio"):
        ransac_iterations(1.5, 0.9)


def test_ransac_bad_input():
    X = np.random.default_rng(0).normal(size=(10, 3))
    with pytest.raises(ValueError, match="threshold"):
        ransac_rigid(X, X, threshold=0.0)
    with pytest.raises(ValueError, match="iterations"):
        ransac_rigid(X, X, threshold=0.1, iterations=0)
    with pytest.raises(ValueError, match="at least 3"):
        ransac_rigid(X[:2], X[:2], threshold=0.1)
    with pytest.raises(ValueError, match="mismatched"):
        ransac_rigid(X, X[:5], threshold=0.1)
    with pytest.raises(ValueError, match="confidence"):
        ransac_rigid(X, X, threshold=0.1, confidence=2.0)
    line = np.outer(np.arange(10.0), [1, 0, 0])
    with pytest.raises(ValueError, match="no sample"):
        ransac_rigid(line, line, threshold=0.1, iterations=20, seed=0)


# --------------------------------------------------------------------------------------------
# Trajectory alignment
# --------------------------------------------------------------------------------------------

def test_align_trajectory_undoes_a_rigid_and_a_similarity_transform():
    rng = np.random.default_rng(7)
    gt = np.cumsum(rng.normal(size=(100, 3)), axis=0)
    R = random_rotation(1)
    est = gt @ R.T + [10.0, -3.0, 2.0]
    np.testing.assert_allclose(align_trajectory(gt, est), gt, atol=1e-9)
    est_scaled = 0.25 * est
    assert np.abs(align_trajectory(gt, est_scaled) - gt).max() > 1.0
    np.testing.assert_allclose(align_trajectory(gt, est_scaled, with_scale=True), gt, atol=1e-9)


def test_align_trajectory_matches_evo_alignment():
    rng = np.random.default_rng(8)
    gt = np.cumsum(rng.normal(size=(50, 3)), axis=0)
    est = 1.3 * gt @ random_rotation(3).T + rng.normal(scale=0.3, size=gt.shape)
    R_e, t_e, s_e = evo_geometry.umeyama_alignment(est.T, gt.T, True)
    np.testing.assert_allclose(align_trajectory(gt, est, True), s_e * est @ R_e.T + t_e, atol=1e-10)


def test_align_trajectory_bad_input():
    with pytest.raises(ValueError, match="mismatched"):
        align_trajectory(np.zeros((5, 3)), np.zeros((4, 3)))
    with pytest.raises(ValueError, match="gt_xyz"):
        align_trajectory(np.zeros((5, 2)), np.zeros((5, 2)))
