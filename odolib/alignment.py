"""Rigid and similarity alignment of point sets with known correspondences (module m02).

* :func:`umeyama` -- the closed-form least-squares rotation, translation and scale between two
  point sets (Umeyama, "Least-squares estimation of transformation parameters between two point
  patterns", IEEE TPAMI 13(4), 1991; without scale it is the method of Arun, Huang & Blostein,
  IEEE TPAMI 9(5), 1987, and of Kabsch, Acta Cryst. A32, 1976).
* :func:`ransac_rigid` -- the same fit made robust to wrong correspondences by RANSAC (Fischler &
  Bolles, Comm. ACM 24(6), 1981) over minimal three-point samples.
* :func:`align_trajectory` -- an estimated trajectory mapped onto the ground truth, as the ATE does.

Points are rows: ``src``, ``dst`` are (N,d) arrays with d = 3 (d = 2 also works), and the
transform maps source points onto destination points: ``dst_i ~ s R src_i + t``.
"""

from __future__ import annotations

import numpy as np

from .validation import as_array, as_points

__all__ = ["umeyama", "ransac_rigid", "align_trajectory", "ransac_iterations"]

#: Relative size below which a singular value of the cross-covariance counts as zero.
_RANK_TOL = 1e-10


def umeyama(src, dst, with_scale: bool = False, *, weights=None
            ) -> tuple[np.ndarray, np.ndarray, float]:
    """Least-squares ``(R, t, s)`` minimising ``sum_i w_i |dst_i - (s R src_i + t)|^2``.

    src: (N,d) source points (d = 3, or 2 for planar data), N >= d.
    dst: (N,d) destination points, ``dst[i]`` corresponds to ``src[i]``.
    with_scale: also estimate the scale s > 0 (a similarity, Sim(d)); otherwise s = 1 (SE(d)).
    weights: optional (N,) non-negative weights w_i (default: all 1), normalised to sum 1.

    Returns R: (d,d) proper rotation (det = +1), t: (d,) translation, s: float scale.

    Umeyama (1991), with means ``mu_x = sum w_i x_i``, ``mu_y = sum w_i y_i`` (eq. 34-35):

    * ``sigma_x^2 = sum w_i |x_i - mu_x|^2``                                        (eq. 36)
    * ``Sigma_xy = sum w_i (y_i - mu_y)(x_i - mu_x)^T = U D V^T`` (SVD)              (eq. 38)
    * ``S = diag(1, ..., 1, det(U) det(V))``                                        (eq. 39, 43)
    * ``R = U S V^T``                                                               (eq. 40)
    * ``s = tr(D S) / sigma_x^2`` (or 1)                                            (eq. 42)
    * ``t = mu_y - s R mu_x``                                                       (eq. 41)

    The sign fix in S is what makes R a rotation: without it, noisy or mirrored data give the
    best *orthogonal* matrix, a reflection with det = -1. Raises a ValueError for fewer than d
    points, mismatched shapes, non-finite values, negative or all-zero weights, and for a
    degenerate configuration (rank of Sigma_xy below d-1: all points coincident or, in 3-D,
    collinear), where the rotation is not determined.
    """
    X = as_points("src", src, dim=np.shape(src)[-1] if np.ndim(src) == 2 else 3)
    d = X.shape[1]
    if d not in (2, 3):
        raise ValueError(f"src: expected (N,3) (or (N,2)) points, got shape {X.shape}")
    Y = as_points("dst", dst, dim=d)
    if X.shape != Y.shape:
        raise ValueError(f"src and dst: mismatched shapes {X.shape} and {Y.shape}; dst[i] must "
                         f"correspond to src[i]")
    n = len(X)
    if n < d:
        raise ValueError(f"src: needs at least {d} point pairs to fix a {d}-D rotation, got {n}")
    if weights is None:
        w = np.full(n, 1.0 / n)
    else:
        w = as_array("weights", weights, shape=(n,))
        if np.any(w < 0):
            raise ValueError("weights: must be non-negative")
        if w.sum() <= 0:
            raise ValueError("weights: all zero; at least d points need a positive weight")
        w = w / w.sum()

    mu_x = w @ X                                           # eq. 34
    mu_y = w @ Y                                           # eq. 35
    Xc, Yc = X - mu_x, Y - mu_y
    sigma2_x = float(w @ np.sum(Xc * Xc, axis=1))          # eq. 36
    cov = (Yc * w[:, None]).T @ Xc                         # eq. 38: Sigma_xy (d,d)
    U, D, Vt = np.linalg.svd(cov)
    if D[0] <= 0 or D[d - 2] <= _RANK_TOL * D[0]:
        rank = int(np.sum(D > _RANK_TOL * max(D[0], np.finfo(float).tiny)))
        raise ValueError(f"src/dst: degenerate configuration (rank of the cross-covariance is "
                         f"{rank}, needs >= {d - 1}): the points are coincident"
                         f"{' or collinear' if d == 3 else ''}, so the rotation is not determined")
    S = np.ones(d)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:           # eq. 43: reflection -> flip the last axis
        S[-1] = -1.0
    R = (U * S) @ Vt                                       # eq. 40: U S V^T
    s = float(np.sum(D * S) / sigma2_x) if with_scale else 1.0   # eq. 42
    t = mu_y - s * R @ mu_x                                # eq. 41
    return R, t, s


def ransac_iterations(inlier_ratio: float, confidence: float, sample_size: int = 3) -> float:
    """Number of random samples needed to draw at least one all-inlier sample with probability
    ``confidence``: ``N = log(1 - p) / log(1 - w^m)`` (Fischler & Bolles 1981; Hartley &
    Zisserman, *Multiple View Geometry*, 2nd ed., eq. 4.18), w the inlier ratio, m the sample size.
    Returns 0 for w = 1 and inf for w = 0."""
    w, p = float(inlier_ratio), float(confidence)
    if not 0.0 <= w <= 1.0:
        raise ValueError(f"inlier_ratio: expected a value in [0, 1], got {inlier_ratio!r}")
    if not 0.0 < p < 1.0:
        raise ValueError(f"confidence: expected a probability in (0, 1), got {confidence!r}")
    good = w ** sample_size
    if good >= 1.0:
        return 0.0
    if good <= 0.0:
        return float("inf")
    return float(np.log(1.0 - p) / np.log(1.0 - good))


def ransac_rigid(src, dst, threshold: float, iterations: int = 200, seed=None,
                 confidence: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rigid transform ``dst ~ R src + t`` robust to wrong correspondences (RANSAC + Umeyama).

    src, dst: (N,3) corresponding points, N >= 3 (some pairs may be wrong).
    threshold: inlier distance [same unit as the points]: pair i is an inlier of (R, t) when
        ``|dst_i - (R src_i + t)| < threshold``.
    iterations: the largest number of random minimal samples (3 pairs each).
    seed: seed of ``np.random.default_rng``; the same seed gives the same result.
    confidence: None for a fixed number of iterations; a probability p in (0,1) to stop early
        once ``N = log(1 - p) / log(1 - w^3)`` samples are drawn, w being the inlier ratio of the
        best hypothesis so far (see :func:`ransac_iterations`).

    Steps: (1) draw 3 distinct pairs; (2) fit them with :func:`umeyama` (degenerate, collinear
    samples are skipped); (3) count the inliers; keep the hypothesis with the most inliers (ties:
    the smaller sum of squared inlier residuals); (4) refit on all inliers of the best one; the
    returned ``inliers`` (N,) bool mask is that of the refitted transform.
    Raises a ValueError when no sample gives a transform with at least 3 inliers.
    """
    X = as_points("src", src, dim=3)
    Y = as_points("dst", dst, dim=3)
    if X.shape != Y.shape:
        raise ValueError(f"src and dst: mismatched shapes {X.shape} and {Y.shape}")
    n = len(X)
    if n < 3:
        raise ValueError(f"src: needs at least 3 point pairs, got {n}")
    threshold = float(threshold)
    if not np.isfinite(threshold) or threshold <= 0:
        raise ValueError(f"threshold: expected a positive inlier distance, got {threshold!r}")
    if int(iterations) != iterations or iterations < 1:
        raise ValueError(f"iterations: expected an integer >= 1, got {iterations!r}")
    if confidence is not None:
        ransac_iterations(0.5, confidence)  # validates the probability
    rng = np.random.default_rng(seed)

    def residuals(R, t):
        return np.linalg.norm(Y - (X @ R.T + t), axis=1)

    best = None  # (count, cost, inliers)
    needed = float(iterations)
    k = 0
    while k < min(int(iterations), needed):
        k += 1
        sample = rng.choice(n, size=3, replace=False)
        try:
            R, t, _ = umeyama(X[sample], Y[sample])
        except ValueError:
            continue  # collinear or coincident sample
        r = residuals(R, t)
        inl = r < threshold
        count = int(inl.sum())
        cost = float(np.sum(r[inl] ** 2))
        if best is None or count > best[0] or (count == best[0] and cost < best[1]):
            best = (count, cost, inl)
            if confidence is not None:
                needed = ransac_iterations(count / n, confidence)
    if best is None or best[0] < 3:
        raise ValueError("src/dst: no sample gave a transform with at least 3 inliers; increase "
                         "threshold or iterations, or check the correspondences")
    R, t, _ = umeyama(X[best[2]], Y[best[2]])
    inliers = residuals(R, t) < threshold
    return R, t, inliers


def align_trajectory(gt_xyz, est_xyz, with_scale: bool = False) -> np.ndarray:
    """The estimated positions mapped onto the ground truth by the best rigid (or similarity)
    transform: ``s R est_i + t`` with ``(R, t, s) = umeyama(est_xyz, gt_xyz, with_scale)``.

    gt_xyz: (N,3) ground-truth positions [m]; est_xyz: (N,3) estimated positions of the same
    instants [m], in any frame (and, with ``with_scale``, any scale). Returns (N,3) [m] in the
    ground-truth frame. This is the alignment of the ATE (Sturm et al. 2012; Zhang & Scaramuzza,
    IROS 2018): it removes the arbitrary choice of the estimate's world frame before comparing.
    """
    gt = as_points("gt_xyz", gt_xyz, dim=3)
    est = as_points("est_xyz", est_xyz, dim=3)
    if gt.shape != est.shape:
        raise ValueError(f"gt_xyz and est_xyz: mismatched shapes {gt.shape} and {est.shape}")
    R, t, s = umeyama(est, gt, with_scale)
    return s * est @ R.T + t
