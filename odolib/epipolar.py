"""Two-view geometry of a calibrated camera: the essential matrix, its decomposition, cheirality
and triangulation (2D-2D motion estimation, the monocular case of visual odometry).

Conventions. ``x1``, ``x2`` are (N,2) *normalised* image coordinates of the same scene points
in camera 1 (the reference) and camera 2 (the current one): ``x = (X/Z, Y/Z)`` in the optical
frame, i.e. ``K^-1 [u, v, 1]^T`` without its last entry (``odolib.camera.undistort_points``
gives them for a distorted camera). The motion ``T_2_1 = [R | t]`` maps camera-1 coordinates
into camera 2: ``X_2 = R X_1 + t``. Then the epipolar constraint (Longuet-Higgins, Nature 293,
1981) holds for homogeneous ``x~ = [x, y, 1]``:

    x2~^T E x1~ = 0,      E = [t]x R                                                     (1)

- the convention of ``cv2.findEssentialMat(points1, points2)`` and ``cv2.recoverPose``. An
essential matrix has rank 2 and two equal non-zero singular values (Huang & Faugeras 1989;
Hartley & Zisserman, *Multiple View Geometry*, 2nd ed. 2004, result 9.17); it is defined up to
scale and sign, and the translation only up to scale: a single camera cannot tell a small
motion near a small scene from a large motion near a large one (the scale ambiguity).

Functions: :func:`essential_eight_point` (the normalised eight-point algorithm, HZ alg. 11.1
adapted to E), :func:`sampson_distance`, :func:`essential_ransac`, :func:`decompose_essential`
(the four (R, t) of HZ result 9.19), :func:`triangulate` (linear DLT, HZ sec. 12.2) and
:func:`recover_pose` (the cheirality test: the right candidate puts the points in front of
both cameras, HZ sec. 9.6.3).
"""

from __future__ import annotations

import numpy as np

from .validation import as_array, as_points

__all__ = [
    "essential_eight_point",
    "essential_from_pose",
    "sampson_distance",
    "essential_ransac",
    "refine_essential",
    "decompose_essential",
    "triangulate",
    "recover_pose",
    "hartley_normalization",
]


def _pair(x1, x2, min_count: int) -> tuple[np.ndarray, np.ndarray]:
    a = as_points("x1", x1, dim=2)
    b = as_points("x2", x2, dim=2)
    if a.shape != b.shape:
        raise ValueError(f"x1 and x2: mismatched shapes {a.shape} and {b.shape}; x2[i] must be "
                         f"the same scene point as x1[i]")
    if len(a) < min_count:
        raise ValueError(f"x1: needs at least {min_count} correspondences, got {len(a)}")
    return a, b


def hartley_normalization(x) -> np.ndarray:
    """The (3,3) similarity ``T`` that moves the centroid of (N,2) points to the origin and
    scales their mean distance from it to sqrt(2) (Hartley, "In defense of the eight-point
    algorithm", IEEE TPAMI 19(6), 1997): ``x' = T [x, 1]``. Coincident points raise."""
    x = as_points("x", x, dim=2)
    c = x.mean(axis=0)
    d = np.linalg.norm(x - c, axis=1).mean()
    if not d > 0:
        raise ValueError("x: all points coincide; the normalisation is undefined")
    s = np.sqrt(2.0) / d
    return np.array([[s, 0.0, -s * c[0]], [0.0, s, -s * c[1]], [0.0, 0.0, 1.0]])


def _enforce_essential(E: np.ndarray) -> np.ndarray:
    """The closest essential matrix in the Frobenius norm: singular values (s1, s2, s3) ->
    ((s1 + s2)/2, (s1 + s2)/2, 0) (HZ result 11.1 / sec. 11.7.3); scaled to (1, 1, 0)."""
    U, _, Vt = np.linalg.svd(E)
    return U @ np.diag([1.0, 1.0, 0.0]) @ Vt


def _sign_normalise(E: np.ndarray) -> np.ndarray:
    """E and -E are the same essential matrix: make the largest-magnitude entry positive."""
    k = np.argmax(np.abs(E))
    return E if E.flat[k] >= 0 else -E


def essential_eight_point(x1, x2) -> np.ndarray:
    """The essential matrix of N >= 8 correspondences by the normalised eight-point algorithm.

    x1: (N,2) normalised image coordinates in camera 1 (reference).
    x2: (N,2) normalised image coordinates of the same points in camera 2 (current).

    Steps (Longuet-Higgins 1981; Hartley 1997; HZ alg. 11.1):

    1. normalise each point set with :func:`hartley_normalization` (``T1``, ``T2``), which
       conditions the linear system;
    2. every correspondence gives one linear equation in the 9 entries of E (eq. 1):
       ``kron(x2~, x1~) . vec(E) = 0``; stack them into A (N,9) and take vec(E) as the right
       singular vector of A with the smallest singular value (least squares with |E| = 1);
    3. undo the normalisation: ``E = T2^T E' T1``;
    4. enforce the essential structure: with ``E = U diag(s1, s2, s3) V^T``, return
       ``U diag(1, 1, 0) V^T`` - rank 2 *and* two equal singular values (without this step,
       noise gives a full-rank matrix that is no essential matrix at all).

    Returns (3,3) E with singular values (1, 1, 0), ``x2~^T E x1~ ~ 0``; the sign is fixed so
    that the largest-magnitude entry is positive (E and -E describe the same geometry).
    Raises a ValueError for mismatched shapes, fewer than 8 points, or a degenerate
    configuration (a rank of A below 8, e.g. duplicated points or all points on one plane
    without noise), where E is not determined.
    """
    a, b = _pair(x1, x2, 8)
    T1 = hartley_normalization(a)
    T2 = hartley_normalization(b)
    h1 = np.column_stack([a, np.ones(len(a))]) @ T1.T
    h2 = np.column_stack([b, np.ones(len(b))]) @ T2.T
    A = (h2[:, :, None] * h1[:, None, :]).reshape(len(a), 9)      # rows kron(x2~, x1~)
    _, s, Vt = np.linalg.svd(A, full_matrices=len(a) < 9)      # Vt (9,9); U not needed in full
    if len(s) < 8 or s[7] <= 1e-10 * s[0]:
        raise ValueError("x1/x2: degenerate configuration (the linear system has rank < 8: "
                         "repeated points, or all points on one plane / a pure rotation), so "
                         "the essential matrix is not determined")
    En = Vt[-1].reshape(3, 3)
    E = T2.T @ En @ T1
    return _sign_normalise(_enforce_essential(E))


def essential_from_pose(T_2_1) -> np.ndarray:
    """``E = [t]x R`` of a relative pose ``T_2_1`` (4,4), scaled to singular values (1, 1, 0)
    (the ground-truth E used by tests and exercises). A zero translation raises (no E)."""
    T = as_array("T_2_1", T_2_1, shape=(4, 4))
    t = T[:3, 3]
    n = np.linalg.norm(t)
    if n < 1e-12:
        raise ValueError("T_2_1: zero translation (a pure rotation) has no essential matrix")
    t = t / n
    tx = np.array([[0.0, -t[2], t[1]], [t[2], 0.0, -t[0]], [-t[1], t[0], 0.0]])
    return _sign_normalise(tx @ T[:3, :3])


def sampson_distance(E, x1, x2) -> np.ndarray:
    """First-order geometric error of each correspondence under E (HZ eq. 11.9):
    ``(x2~^T E x1~)^2 / ((E x1~)_1^2 + (E x1~)_2^2 + (E^T x2~)_1^2 + (E^T x2~)_2^2)``
    [squared normalised units; multiply by f^2 for px^2]. Returns (N,)."""
    E = as_array("E", E, shape=(3, 3))
    a, b = _pair(x1, x2, 1)
    h1 = np.column_stack([a, np.ones(len(a))])
    h2 = np.column_stack([b, np.ones(len(b))])
    Ex1 = h1 @ E.T
    Etx2 = h2 @ E
    num = np.sum(h2 * Ex1, axis=1) ** 2
    den = Ex1[:, 0] ** 2 + Ex1[:, 1] ** 2 + Etx2[:, 0] ** 2 + Etx2[:, 1] ** 2
    return num / np.maximum(den, 1e-300)


def _eight_point_batch(h1: np.ndarray, h2: np.ndarray) -> np.ndarray:
    """Unnormalised eight-point on (B,8,3) homogeneous samples (for RANSAC hypotheses):
    (B,3,3) essential matrices (constraints enforced)."""
    B = h1.shape[0]
    A = (h2[:, :, :, None] * h1[:, :, None, :]).reshape(B, 8, 9)
    _, _, Vt = np.linalg.svd(A, full_matrices=True)
    E = Vt[:, -1].reshape(B, 3, 3)
    U, _, Vt2 = np.linalg.svd(E)
    return U @ np.diag([1.0, 1.0, 0.0]) @ Vt2


def _sampson_residuals(E, h1, h2):
    """Signed square roots of the Sampson distances (the residuals whose squares it sums)."""
    Ex1 = h1 @ E.T
    Etx2 = h2 @ E
    den = Ex1[:, 0] ** 2 + Ex1[:, 1] ** 2 + Etx2[:, 0] ** 2 + Etx2[:, 1] ** 2
    return np.sum(h2 * Ex1, axis=1) / np.sqrt(np.maximum(den, 1e-300))


def refine_essential(E, x1, x2, iterations: int = 10) -> np.ndarray:
    """Minimise the Sampson error of an essential matrix over the essential manifold.

    E: (3,3) initial essential matrix (e.g. from :func:`essential_eight_point`); x1, x2: (N,2)
    normalised coordinates of inliers (N >= 6).
    iterations: Levenberg-Marquardt steps at most.

    The linear eight-point minimises an *algebraic* error, which weighs the correspondences
    unequally and degrades when the parallax is small; the Sampson distance is a first-order
    approximation of the geometric (reprojection) error (HZ sec. 11.4.3). E is parametrised as
    ``[t]x R`` with ``R = exp([w]x) R0`` and ``t`` moved in the tangent plane of the unit sphere
    (5 degrees of freedom); the Jacobian is taken by central differences. Returns the refined
    (3,3) E (singular values (1, 1, 0), sign as :func:`essential_eight_point`); a step that does
    not lower the error is rejected, so the result is never worse than E.
    """
    from .geometry import skew, so3_exp
    a, b = _pair(x1, x2, 6)
    h1 = np.column_stack([a, np.ones(len(a))])
    h2 = np.column_stack([b, np.ones(len(b))])
    R0, t0, _ = recover_pose(E, a, b)
    # basis of the tangent plane at t0
    e = np.eye(3)[np.argmin(np.abs(t0))]
    b1 = np.cross(t0, e)
    b1 /= np.linalg.norm(b1)
    b2 = np.cross(t0, b1)

    def make(p):
        t = t0 + p[3] * b1 + p[4] * b2
        t = t / np.linalg.norm(t)
        return skew(t) @ so3_exp(p[:3]) @ R0

    def cost(E_):
        r = _sampson_residuals(E_, h1, h2)
        return r, float(r @ r)

    params = np.zeros(5)
    r, c = cost(make(params))
    lam = 1e-3
    for _ in range(int(iterations)):
        J = np.empty((len(r), 5))
        for k in range(5):
            d = np.zeros(5)
            d[k] = 1e-7
            J[:, k] = (cost(make(params + d))[0] - cost(make(params - d))[0]) / 2e-7
        H = J.T @ J
        g = J.T @ r
        step = -np.linalg.solve(H + lam * np.diag(np.diag(H) + 1e-12), g)
        r_new, c_new = cost(make(params + step))
        if c_new < c:
            params, r, c = params + step, r_new, c_new
            lam *= 0.3
            if np.linalg.norm(step) < 1e-10:
                break
        else:
            lam *= 10.0
            if lam > 1e8:
                break
    return _sign_normalise(_enforce_essential(make(params)))


def essential_ransac(x1, x2, threshold: float, iterations: int = 1000,
                     confidence: float = 0.999, seed=None) -> tuple[np.ndarray, np.ndarray]:
    """Essential matrix robust to wrong correspondences: RANSAC over 8-point samples.

    x1, x2: (N,2) normalised coordinates (N >= 8), some pairs possibly wrong.
    threshold: inlier threshold on the Sampson distance's square root [normalised units]; a
        pixel threshold p of a camera with focal length f is ``p / f``.
    iterations: the largest number of samples; confidence: stop early once
        ``log(1 - p) / log(1 - w^8)`` samples are drawn (w the best inlier ratio so far).
    seed: seed of ``np.random.default_rng``.

    Hypotheses are scored in batches of 32 (vectorised SVDs); each new best one is refit on its
    inliers at once (LO-RANSAC); the final best is refit on its inliers with
    :func:`essential_eight_point` and refined on the Sampson error (:func:`refine_essential`),
    which matters when the parallax is small and the linear fit is poorly conditioned. Returns ``(E (3,3), inliers (N,)
    bool)``. (OpenCV's ``findEssentialMat`` uses Nister's five-point solver instead, which
    needs fewer samples; the result is the same model.)
    """
    a, b = _pair(x1, x2, 8)
    if not np.isfinite(float(threshold)) or float(threshold) <= 0:
        raise ValueError(f"threshold: expected a positive distance, got {threshold!r}")
    thr2 = float(threshold) ** 2
    rng = np.random.default_rng(seed)
    n = len(a)
    h1 = np.column_stack([a, np.ones(n)])
    h2 = np.column_stack([b, np.ones(n)])
    best_count, best_mask, best_E = -1, None, None
    needed, drawn = float(iterations), 0
    batch = 32
    while drawn < min(int(iterations), needed):
        m = int(min(batch, int(iterations) - drawn))
        idx = np.argsort(rng.random((m, n)), axis=1)[:, :8]
        drawn += m
        Es = _eight_point_batch(h1[idx], h2[idx])                     # (m,3,3)
        Ex1 = np.einsum("bij,nj->bni", Es, h1)
        Etx2 = np.einsum("bji,nj->bni", Es, h2)
        num = np.einsum("ni,bni->bn", h2, Ex1) ** 2
        den = Ex1[..., 0] ** 2 + Ex1[..., 1] ** 2 + Etx2[..., 0] ** 2 + Etx2[..., 1] ** 2
        inl = num < thr2 * den
        counts = inl.sum(axis=1)
        k = int(np.argmax(counts))
        if counts[k] > best_count:
            best_count, best_mask, best_E = int(counts[k]), inl[k], Es[k]
            if best_count >= 8:
                # local optimisation (Chum, Matas & Kittler, "Locally optimized RANSAC", 2003):
                # a least-squares refit on the inliers of a new best hypothesis is far more
                # accurate than its noisy 8-point sample, so it finds more of the inliers and
                # the adaptive stopping rule ends the search much earlier
                try:
                    E_lo = essential_eight_point(a[best_mask], b[best_mask])
                    inl_lo = sampson_distance(E_lo, a, b) < thr2
                    if inl_lo.sum() > best_count:
                        best_count, best_mask, best_E = int(inl_lo.sum()), inl_lo, E_lo
                except ValueError:
                    pass
            w = best_count / n
            good = w ** 8
            needed = np.inf if good <= 0 else (0 if good >= 1 else
                                               np.log(1 - confidence) / np.log(1 - good))
    if best_count < 8:
        raise ValueError("x1/x2: no hypothesis had 8 inliers; raise threshold or check the matches")
    # final estimate: the linear fit of the inliers refined on the Sampson error, re-selected;
    # a refit that explains fewer correspondences than the best hypothesis is not taken
    E, inliers = best_E, best_mask
    try:
        E_fit = refine_essential(essential_eight_point(a[best_mask], b[best_mask]),
                                 a[best_mask], b[best_mask])
        for _ in range(2):
            inl_fit = sampson_distance(E_fit, a, b) < thr2
            if inl_fit.sum() < inliers.sum():
                break
            E, inliers = E_fit, inl_fit
            E_fit = refine_essential(E_fit, a[inl_fit], b[inl_fit])
    except ValueError:
        pass
    return _sign_normalise(E), inliers


def decompose_essential(E) -> list[tuple[np.ndarray, np.ndarray]]:
    """The four motions ``(R, t)`` compatible with an essential matrix (HZ result 9.19).

    E: (3,3) essential matrix (any scale or sign).

    With ``E = U diag(1, 1, 0) V^T`` (U and V made proper rotations by flipping the sign of
    E's decomposition where det < 0) and ``W = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]``:
    ``R in {U W V^T, U W^T V^T}``, ``t = +-u3`` (the last column of U, unit length). Only one
    of the four puts the scene in front of both cameras (:func:`recover_pose`).
    Returns a list of four (R (3,3), t (3,)).
    """
    E = as_array("E", E, shape=(3, 3))
    U, _, Vt = np.linalg.svd(E)
    if np.linalg.det(U) < 0:
        U = -U
    if np.linalg.det(Vt) < 0:
        Vt = -Vt
    W = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    R1 = U @ W @ Vt
    R2 = U @ W.T @ Vt
    t = U[:, 2]
    return [(R1, t), (R1, -t), (R2, t), (R2, -t)]


def triangulate(T_2_1, x1, x2) -> np.ndarray:
    """3-D points in camera 1 from two views by the linear (DLT) method (HZ sec. 12.2).

    T_2_1: (4,4) pose of camera 1 in camera 2 (``X_2 = R X_1 + t``).
    x1, x2: (N,2) normalised coordinates of the points in the two cameras.

    With ``P1 = [I | 0]``, ``P2 = [R | t]``, each point solves ``A X~ = 0`` for the 4x4 matrix
    of rows ``x P^3 - P^1, y P^3 - P^2`` of both cameras (smallest right singular vector).
    Returns (N,3) points in camera 1's frame (in the unit of t); points at infinity (X~_4 ~ 0)
    come back as NaN rows.
    """
    T = as_array("T_2_1", T_2_1, shape=(4, 4))
    a, b = _pair(x1, x2, 0)
    P1 = np.hstack([np.eye(3), np.zeros((3, 1))])
    P2 = T[:3, :]
    A = np.stack([a[:, 0, None] * P1[2] - P1[0], a[:, 1, None] * P1[2] - P1[1],
                  b[:, 0, None] * P2[2] - P2[0], b[:, 1, None] * P2[2] - P2[1]], axis=1)
    if len(a) == 0:
        return np.zeros((0, 3))
    _, _, Vt = np.linalg.svd(A)
    Xh = Vt[:, -1, :]
    w = Xh[:, 3]
    out = np.full((len(a), 3), np.nan)
    ok = np.abs(w) > 1e-12 * np.linalg.norm(Xh, axis=1)
    out[ok] = Xh[ok, :3] / w[ok, None]
    return out


def recover_pose(E, x1, x2, max_depth: float = 100.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The motion ``T_2_1`` (unit translation) encoded by E that passes the cheirality test.

    E: (3,3) essential matrix of the correspondences; x1, x2: (N,2) normalised coordinates
    (usually the inliers of :func:`essential_ransac`).
    max_depth: triangulated points farther than this (in units of the baseline) count as
        "at infinity" and vote for no candidate (as ``cv2.recoverPose``'s distanceThresh).

    Each of the four candidates of :func:`decompose_essential` triangulates the points; the
    right one has the most points with positive depth in *both* cameras (Longuet-Higgins 1981;
    HZ sec. 9.6.3) - a point behind a camera cannot have been seen by it.
    Returns ``(R (3,3), t (3,) with |t| = 1, mask (N,) bool of the points in front of both)``.
    """
    a, b = _pair(x1, x2, 1)
    best = None
    for R, t in decompose_essential(E):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, t
        X1 = triangulate(T, a, b)
        X2 = X1 @ R.T + t
        with np.errstate(invalid="ignore"):
            good = (X1[:, 2] > 0) & (X2[:, 2] > 0) & (X1[:, 2] < max_depth)
        count = int(np.count_nonzero(good))
        if best is None or count > best[0]:
            best = (count, R, t, good)
    _, R, t, good = best
    return R, t / np.linalg.norm(t), good
