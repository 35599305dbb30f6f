"""The m02 checks judge methods, not code: every correct method passes (SVD of either
cross-covariance, Kabsch's sign trick, Horn's quaternion method; RANSAC with other random draws,
tie rules or sampling), and the classic slips fail with the sentence that names them. All runs
here use the shortcut guard, as in a student's notebook.

The implementations below are written as students would write them (numpy only) and are
independent of odolib.alignment.
"""

from __future__ import annotations

import numpy as np
import pytest

from odolib.grading import CheckFailed, check
from odolib.grading.exercises import m02

SEEDS = (0, 7, 2024)


# --------------------------------------------------------------------------------------------
# Students' umeyama: three correct methods
# --------------------------------------------------------------------------------------------

def _validate(src, dst):
    X = np.asarray(src, dtype=float)
    Y = np.asarray(dst, dtype=float)
    if X.ndim != 2 or X.shape[1] != 3 or X.shape != Y.shape:
        raise ValueError(f"src, dst: expected two (N,3) arrays of the same shape, got {X.shape}, {Y.shape}")
    if len(X) < 3:
        raise ValueError("src: at least 3 point pairs are needed")
    if not (np.all(np.isfinite(X)) and np.all(np.isfinite(Y))):
        raise ValueError("src/dst: non-finite values")
    return X, Y


def _rank_ok(singular_values) -> bool:
    d = np.sort(singular_values)[::-1]
    return d[0] > 0 and d[1] > 1e-10 * d[0]


def umeyama_textbook(src, dst, with_scale=False):
    X, Y = _validate(src, dst)
    mx, my = X.mean(axis=0), Y.mean(axis=0)
    Xc, Yc = X - mx, Y - my
    cov = Yc.T @ Xc / len(X)
    U, D, Vt = np.linalg.svd(cov)
    if not _rank_ok(D):
        raise ValueError("src/dst: degenerate (collinear or coincident) points")
    S = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        S[2, 2] = -1
    R = U @ S @ Vt
    s = np.trace(np.diag(D) @ S) / np.mean(np.sum(Xc ** 2, axis=1)) if with_scale else 1.0
    return R, my - s * R @ mx, float(s)


def umeyama_kabsch(src, dst, with_scale=False):
    """Kabsch (1976): H = Σ x' y'ᵀ (the other cross-covariance), R = V diag(1, 1, d) Uᵀ."""
    X, Y = _validate(src, dst)
    Xc, Yc = X - X.mean(0), Y - Y.mean(0)
    H = Xc.T @ Yc
    U, D, Vt = np.linalg.svd(H)
    if not _rank_ok(D):
        raise ValueError("src/dst: rank-deficient cross-covariance")
    d = np.sign(np.linalg.det(Vt.T @ U.T))
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    s = 1.0
    if with_scale:
        s = float(np.sum(Yc * (Xc @ R.T)) / np.sum(Xc * Xc))
    t = Y.mean(0) - s * R @ X.mean(0)
    return R, t, s


def umeyama_horn(src, dst, with_scale=False):
    """Horn (1987): the unit quaternion is the top eigenvector of a symmetric 4x4 matrix."""
    X, Y = _validate(src, dst)
    Xc, Yc = X - X.mean(0), Y - Y.mean(0)
    M = Xc.T @ Yc
    if not _rank_ok(np.linalg.svd(M, compute_uv=False)):
        raise ValueError("src/dst: rank-deficient cross-covariance")
    (Sxx, Sxy, Sxz), (Syx, Syy, Syz), (Szx, Szy, Szz) = M
    N = np.array([
        [Sxx + Syy + Szz, Syz - Szy, Szx - Sxz, Sxy - Syx],
        [Syz - Szy, Sxx - Syy - Szz, Sxy + Syx, Szx + Sxz],
        [Szx - Sxz, Sxy + Syx, -Sxx + Syy - Szz, Syz + Szy],
        [Sxy - Syx, Szx + Sxz, Syz + Szy, -Sxx - Syy + Szz]])
    w, v = np.linalg.eigh(N)
    q0, qx, qy, qz = v[:, np.argmax(w)]
    R = np.array([
        [q0*q0 + qx*qx - qy*qy - qz*qz, 2*(qx*qy - q0*qz), 2*(qx*qz + q0*qy)],
        [2*(qy*qx + q0*qz), q0*q0 - qx*qx + qy*qy - qz*qz, 2*(qy*qz - q0*qx)],
        [2*(qz*qx - q0*qy), 2*(qz*qy + q0*qx), q0*q0 - qx*qx - qy*qy + qz*qz]])
    s = float(np.sum(Yc * (Xc @ R.T)) / np.sum(Xc * Xc)) if with_scale else 1.0
    return R, Y.mean(0) - s * R @ X.mean(0), s


@pytest.mark.parametrize("student", [umeyama_textbook, umeyama_kabsch, umeyama_horn])
@pytest.mark.parametrize("group", ["basic", "hidden"])
def test_every_correct_umeyama_method_passes(student, group):
    for seed in SEEDS:
        check("m02.umeyama", student, cases=group, seed=seed, quiet=True)


def _fails_with(exercise, fn, message, groups=("basic", "hidden")):
    texts = []
    for group in groups:
        try:
            check(exercise, fn, cases=group, seed=1, quiet=True)
        except CheckFailed as exc:
            texts.append(str(exc))
    assert texts, f"{fn.__name__} passed every group"
    assert any(message in t for t in texts), f"expected {message!r} in:\n" + "\n---\n".join(texts)
    return texts


def test_no_reflection_fix_is_diagnosed():
    def umeyama(src, dst, with_scale=False):
        X, Y = _validate(src, dst)
        U, D, Vt = np.linalg.svd((Y - Y.mean(0)).T @ (X - X.mean(0)))
        if not _rank_ok(D):
            raise ValueError("degenerate")
        R = U @ Vt
        s = D.sum() / np.sum((X - X.mean(0)) ** 2) * len(X) / len(X) if with_scale else 1.0
        return R, Y.mean(0) - s * R @ X.mean(0), s
    texts = _fails_with("m02.umeyama", umeyama, m02.REFLECTION, groups=("basic",))
    assert "det = -1" in texts[0] and "mirrored point set" in texts[0]


def test_kabsch_with_the_wrong_product_is_diagnosed_as_transposed():
    def umeyama(src, dst, with_scale=False):
        R, t, s = umeyama_kabsch(src, dst, with_scale)
        return R.T, np.mean(dst, 0) - R.T @ np.mean(src, 0), s
    _fails_with("m02.umeyama", umeyama, m02.TRANSPOSED, groups=("basic",))


def test_scale_slips_are_diagnosed():
    def no_scale_in_t(src, dst, with_scale=False):
        R, _, s = umeyama_textbook(src, dst, with_scale)
        return R, np.mean(dst, 0) - R @ np.mean(src, 0), s
    _fails_with("m02.umeyama", no_scale_in_t, "the translation ignores the scale")

    def scale_from_dst(src, dst, with_scale=False):
        X, Y = _validate(src, dst)
        R, _, s = umeyama_textbook(X, Y, with_scale)
        if with_scale:
            s = s * np.sum((X - X.mean(0)) ** 2) / np.sum((Y - Y.mean(0)) ** 2)
        return R, Y.mean(0) - s * R @ X.mean(0), s
    _fails_with("m02.umeyama", scale_from_dst, "divided by the spread of dst")


def test_missing_rank_check_fails_on_collinear_points():
    def umeyama(src, dst, with_scale=False):
        X, Y = _validate(src, dst)
        U, D, Vt = np.linalg.svd((Y - Y.mean(0)).T @ (X - X.mean(0)))
        S = np.diag([1.0, 1.0, np.linalg.det(U) * np.linalg.det(Vt)])
        R = U @ S @ Vt
        s = float(np.trace(np.diag(D) @ S) / np.sum((X - X.mean(0)) ** 2)) if with_scale else 1.0
        return R, Y.mean(0) - s * R @ X.mean(0), s
    texts = _fails_with("m02.umeyama", umeyama, "straight line", groups=("hidden",))
    assert "should raise ValueError" in texts[0]


@pytest.mark.parametrize("shortcut", ["cv2", "scipy", "procrustes", "evo"])
def test_umeyama_shortcuts_are_refused(shortcut):
    import cv2
    from evo.core.geometry import umeyama_alignment
    from scipy.linalg import orthogonal_procrustes
    from scipy.spatial.transform import Rotation

    def umeyama(src, dst, with_scale=False):
        X, Y = np.asarray(src, float), np.asarray(dst, float)
        if shortcut == "evo":
            return umeyama_alignment(X.T, Y.T, with_scale)
        if shortcut == "cv2":
            M, s = cv2.estimateAffine3D(X, Y, force_rotation=True)
            return M[:, :3], M[:, 3], s
        if shortcut == "scipy":
            rot, _ = Rotation.align_vectors(Y - Y.mean(0), X - X.mean(0))
            R = rot.as_matrix()
        else:
            R = orthogonal_procrustes(X - X.mean(0), Y - Y.mean(0))[0].T
        return R, Y.mean(0) - R @ X.mean(0), 1.0
    with pytest.raises(CheckFailed, match="your function called"):
        check("m02.umeyama", umeyama, cases="basic")


# --------------------------------------------------------------------------------------------
# Students' RANSAC
# --------------------------------------------------------------------------------------------

def _residuals(X, Y, R, t):
    return np.linalg.norm(Y - (X @ R.T + t), axis=1)


def ransac_permutation(src, dst, threshold, iterations=200, seed=None):
    """Samples by permutation, first hypothesis with the most inliers wins, mask of the refit."""
    X, Y = _validate(src, dst)
    if threshold <= 0:
        raise ValueError("threshold: must be positive")
    rng = np.random.default_rng(seed)
    best = None
    for _ in range(iterations):
        idx = rng.permutation(len(X))[:3]
        try:
            R, t, _ = umeyama_kabsch(X[idx], Y[idx])
        except ValueError:
            continue
        inl = _residuals(X, Y, R, t) < threshold
        if best is None or inl.sum() > best.sum():
            best = inl
    R, t, _ = umeyama_horn(X[best], Y[best])
    return R, t, _residuals(X, Y, R, t) < threshold


def ransac_legacy(src, dst, threshold, iterations=200, seed=None):
    """The legacy RandomState, integers without replacement by rejection, and the hypothesis'
    mask returned (the refit's would be the same on these data)."""
    X, Y = _validate(src, dst)
    if not threshold > 0:
        raise ValueError("threshold: must be positive")
    rs = np.random.RandomState(seed)
    best_count, best_mask = -1, None
    for _ in range(iterations):
        idx = rs.randint(0, len(X), 3)
        if len(set(idx)) < 3:
            continue
        try:
            R, t, _ = umeyama_textbook(X[idx], Y[idx])
        except ValueError:
            continue
        mask = _residuals(X, Y, R, t) < threshold
        if mask.sum() > best_count:
            best_count, best_mask = mask.sum(), mask
    R, t, _ = umeyama_textbook(X[best_mask], Y[best_mask])
    return R, t, best_mask


@pytest.mark.parametrize("student", [ransac_permutation, ransac_legacy])
@pytest.mark.parametrize("group", ["basic", "hidden"])
def test_every_correct_ransac_passes(student, group):
    for seed in SEEDS:
        check("m02.ransac_rigid", student, cases=group, seed=seed, quiet=True)


def test_ransac_without_refit_is_diagnosed_whatever_the_draws():
    def ransac_rigid(src, dst, threshold, iterations=200, seed=None):
        X, Y = _validate(src, dst)
        if threshold <= 0:
            raise ValueError("threshold")
        rng = np.random.default_rng(None if seed is None else seed + 1000)
        best = None
        for _ in range(iterations):
            idx = rng.permutation(len(X))[:3]
            R, t, _ = umeyama_textbook(X[idx], Y[idx])
            inl = _residuals(X, Y, R, t) < threshold
            if best is None or inl.sum() > best[2].sum():
                best = (R, t, inl)
        return best
    _fails_with("m02.ransac_rigid", ransac_rigid, m02.NO_REFIT, groups=("basic",))


def test_least_squares_on_all_points_is_diagnosed():
    def ransac_rigid(src, dst, threshold, iterations=200, seed=None):
        R, t, _ = umeyama_textbook(src, dst)
        return R, t, np.ones(len(src), dtype=bool)
    _fails_with("m02.ransac_rigid", ransac_rigid, m02.ALL_POINTS, groups=("basic",))


def test_indices_instead_of_a_mask_are_explained():
    def ransac_rigid(src, dst, threshold, iterations=200, seed=None):
        R, t, inl = ransac_permutation(src, dst, threshold, iterations, seed)
        return R, t, np.flatnonzero(inl)
    _fails_with("m02.ransac_rigid", ransac_rigid, "looks like indices", groups=("basic",))


def test_ransac_calling_the_reference_umeyama_is_refused():
    from odolib.alignment import umeyama as reference_umeyama

    def ransac_rigid(src, dst, threshold, iterations=200, seed=None):
        R, t, _ = reference_umeyama(src, dst)
        return R, t, _residuals(np.asarray(src), np.asarray(dst), R, t) < threshold
    with pytest.raises(CheckFailed, match="odolib.alignment.umeyama"):
        check("m02.ransac_rigid", ransac_rigid, cases="basic")


# --------------------------------------------------------------------------------------------
# Students' align_trajectory
# --------------------------------------------------------------------------------------------

def align_columns(gt_xyz, est_xyz, with_scale=False):
    R, t, s = umeyama_horn(est_xyz, gt_xyz, with_scale)
    return (s * R @ np.asarray(est_xyz, float).T).T + t


@pytest.mark.parametrize("group", ["basic", "hidden"])
def test_a_correct_alignment_passes(group):
    for seed in SEEDS:
        check("m02.align_trajectory", align_columns, cases=group, seed=seed, quiet=True)


def test_alignment_expected_values_are_evos_and_agree_with_odolib():
    from odolib.alignment import align_trajectory
    from odolib.grading import get_exercise
    ex = get_exercise("m02.align_trajectory")
    for group in ex.groups:
        for case in ex.cases(group, seed=5):
            if case.raises is None:
                np.testing.assert_allclose(case.expected, align_trajectory(*case.args, **case.kwargs),
                                           atol=1e-7, rtol=1e-10)


def test_row_vector_slip_is_diagnosed_with_the_ate():
    def align_trajectory(gt_xyz, est_xyz, with_scale=False):
        R, t, s = umeyama_textbook(est_xyz, gt_xyz, with_scale)
        return s * np.asarray(est_xyz) @ R + t
    texts = _fails_with("m02.align_trajectory", align_trajectory, "points are rows", groups=("basic",))
    assert "evo's after SE(3) alignment" in texts[0]


def test_a_reflecting_umeyama_is_named_in_the_alignment_message():
    """A correct align_trajectory on top of a umeyama without the sign correction fails on the
    flat drive, and the message sends the student back to umeyama."""
    def naive_umeyama(src, dst, with_scale=False):
        X, Y = _validate(src, dst)
        U, D, Vt = np.linalg.svd((Y - Y.mean(0)).T @ (X - X.mean(0)))
        if not _rank_ok(D):
            raise ValueError("degenerate")
        R = U @ Vt
        s = float(D.sum() / np.sum((X - X.mean(0)) ** 2)) if with_scale else 1.0
        return R, Y.mean(0) - s * R @ X.mean(0), s

    def align_trajectory(gt_xyz, est_xyz, with_scale=False):
        R, t, s = naive_umeyama(est_xyz, gt_xyz, with_scale)
        return s * np.asarray(est_xyz) @ R.T + t
    texts = _fails_with("m02.align_trajectory", align_trajectory, m02.UMEYAMA_REFLECTS, groups=("hidden",))
    assert "flat drive" in texts[0]
