"""The m03 exercise registry against independent correct implementations (written differently
from the references: cdist, a dictionary, Horn's quaternion method, per-point SVD, Gauss-Newton on
SE(3), np.piecewise, scipy's matrix exponential), the shortcut guard, the drift grading of
lidar_odometry, and the diagnosis of deskewing to the wrong time."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.distance import cdist

from odolib import geometry as g
from odolib.grading import CheckFailed, check


def nn_cdist(src, dst):
    S, T = np.asarray(src, dtype=float), np.asarray(dst, dtype=float)
    idx = np.argmin(cdist(S, T), axis=1)
    return idx, np.sqrt(np.sum((S - T[idx]) ** 2, axis=1))


def test_expanded_distances_far_from_the_origin_are_diagnosed():
    def expanded(src, dst):
        S, T = np.asarray(src, dtype=float), np.asarray(dst, dtype=float)
        d2 = np.sum(S**2, 1)[:, None] - 2 * S @ T.T + np.sum(T**2, 1)[None, :]
        idx = np.argmin(d2, axis=1)
        return idx, np.sqrt(np.maximum(d2[np.arange(len(idx)), idx], 0.0))
    with pytest.raises(CheckFailed, match="precision lost far from the origin"):
        check("m03.nearest_neighbors", expanded, cases="hidden", seed=1)


def voxel_dict(points, voxel_size):
    groups: dict[tuple, list] = {}
    for p in np.asarray(points, dtype=float):
        groups.setdefault(tuple(np.floor(p / voxel_size).astype(int)), []).append(p)
    return np.array([np.mean(v, axis=0) for v in groups.values()])


def _horn(p, q):
    """Horn (1987): the rotation from the largest eigenvector of the 4x4 quaternion matrix."""
    mp, mq = p.mean(axis=0), q.mean(axis=0)
    S = (p - mp).T @ (q - mq)
    (Sxx, Sxy, Sxz), (Syx, Syy, Syz), (Szx, Szy, Szz) = S
    N = np.array([[Sxx + Syy + Szz, Syz - Szy, Szx - Sxz, Sxy - Syx],
                  [Syz - Szy, Sxx - Syy - Szz, Sxy + Syx, Szx + Sxz],
                  [Szx - Sxz, Sxy + Syx, -Sxx + Syy - Szz, Syz + Szy],
                  [Sxy - Syx, Szx + Sxz, Syz + Szy, -Sxx - Syy + Szz]])
    _, V = np.linalg.eigh(N)
    R = g.quat_to_matrix(V[:, -1])
    return g.se3(R, mq - R @ mp)


def icp_horn(src, dst, T_init=np.eye(4), max_iterations=50, tolerance=1e-6, max_distance=np.inf):
    S, D = np.asarray(src, dtype=float), np.asarray(dst, dtype=float)
    tree = cKDTree(D)
    T = np.array(T_init, dtype=float)
    errors = []
    n = 0
    for n in range(1, max_iterations + 1):
        moved = S @ T[:3, :3].T + T[:3, 3]
        d, j = tree.query(moved)
        ok = d <= max_distance
        errors.append(np.sqrt(np.mean(d[ok] ** 2)))
        T = _horn(moved[ok], D[j[ok]]) @ T
        if len(errors) >= 2 and abs(errors[-1] - errors[-2]) < tolerance:
            break
    d, _ = tree.query(S @ T[:3, :3].T + T[:3, 3])
    return T, {"iterations": n, "rms": float(np.sqrt(np.mean(d[d <= max_distance] ** 2))), "extra": 1}


def normals_svd(points, k=10):
    P = np.asarray(points, dtype=float)
    if k > len(P):
        raise ValueError("k: more neighbours than points")
    _, nbr = cKDTree(P).query(P, k=k)
    out = np.empty_like(P)
    for i, nb in enumerate(nbr):
        Q = P[nb] - P[nb].mean(axis=0)
        out[i] = np.linalg.svd(Q)[2][-1]
    return out


def icp_plane_gn(src, dst, dst_normals, T_init=np.eye(4), max_iterations=30, tolerance=1e-6,
                 max_distance=np.inf):
    """Gauss-Newton on SE(3) with the exponential map (not Low's Euler angles)."""
    S, D, N = (np.asarray(a, dtype=float) for a in (src, dst, dst_normals))
    tree = cKDTree(D)
    T = np.array(T_init, dtype=float)

    def residuals(T):
        moved = S @ T[:3, :3].T + T[:3, 3]
        d, j = tree.query(moved)
        ok = d <= max_distance
        p, q, n = moved[ok], D[j[ok]], N[j[ok]]
        return p, n, np.einsum("ij,ij->i", p - q, n)

    last = None
    it = 0
    for it in range(1, max_iterations + 1):
        p, n, r = residuals(T)
        J = np.hstack([n, np.cross(p, n)])            # d r / d [rho, phi] under exp(xi) p
        xi = np.linalg.solve(J.T @ J, -J.T @ r)
        T = g.se3_exp(xi) @ T
        rms = np.sqrt(np.mean(r**2))
        if last is not None and abs(last - rms) < tolerance:
            break
        last = rms
    r = residuals(T)[2]
    return T, {"iterations": it, "rms": float(np.sqrt(np.mean(r**2)))}


def kernel_piecewise(residuals, kernel, k):
    r = np.asarray(residuals, dtype=float)
    a = np.abs(r)
    formulas = {
        "l2": lambda: np.ones_like(a),
        "huber": lambda: np.piecewise(a, [a <= k, a > k], [1.0, lambda x: k / x]),
        "cauchy": lambda: k**2 / (k**2 + a**2),
        "geman_mcclure": lambda: k**4 / (k**2 + a**2) ** 2,
        "welsch": lambda: np.exp(-(a**2) / k**2),
        "tukey": lambda: np.piecewise(a, [a <= k, a > k], [lambda x: (1 - x**2 / k**2) ** 2, 0.0]),
    }
    if kernel not in formulas:
        raise ValueError(kernel)
    return formulas[kernel]()


def deskew_expm(points, times, delta_T, dt, t_ref):
    """The twist from scipy's matrix logarithm; per point the rotation exp(s ω) from scipy's
    rotation vectors and the translation as the integral of R(u) v over [0, s] (Gauss-Legendre),
    not the closed-form left Jacobian."""
    from scipy.linalg import logm
    from scipy.spatial.transform import Rotation
    P, t, D = (np.asarray(a, dtype=float) for a in (points, times, delta_T))
    if P.ndim != 2 or P.shape[1] != 3:
        raise ValueError("points: not (N,3)")
    if t.shape != (len(P),):
        raise ValueError("times: one per point")
    if D.shape != (4, 4):
        raise ValueError("delta_T: not (4,4)")
    if not dt > 0:
        raise ValueError("dt: must be > 0")
    X = np.real(logm(D)) / dt
    omega = np.array([X[2, 1], X[0, 2], X[1, 0]])
    v = X[:3, 3]
    s = t - t_ref
    nodes, weights = np.polynomial.legendre.leggauss(24)
    u = 0.5 * (nodes + 1.0)                                     # on [0, 1]
    along = Rotation.from_rotvec((s[:, None, None] * u[None, :, None] * omega).reshape(-1, 3)).apply(v)
    trans = s[:, None] * (0.5 * weights[None, :, None] * along.reshape(len(s), len(u), 3)).sum(axis=1)
    return Rotation.from_rotvec(s[:, None] * omega).apply(P) + trans


ALTERNATIVES = [
    ("m03.deskew_scan", deskew_expm),
    ("m03.nearest_neighbors", nn_cdist),
    ("m03.voxel_downsample", voxel_dict),
    ("m03.icp_point_to_point", icp_horn),
    ("m03.estimate_normals", normals_svd),
    ("m03.icp_point_to_plane", icp_plane_gn),
    ("m03.kernel_weight", kernel_piecewise),
]


@pytest.mark.parametrize("exercise_id, fn", ALTERNATIVES, ids=[a[0] for a in ALTERNATIVES])
def test_independent_correct_implementations_pass(exercise_id, fn):
    for group in ("basic", "hidden"):
        check(exercise_id, fn, cases=group, seed=987, quiet=True)


def test_a_k_d_tree_is_refused_in_nearest_neighbors():
    def nn_tree(src, dst):
        d, i = cKDTree(dst).query(src)
        return i, d
    with pytest.raises(CheckFailed, match="cKDTree"):
        check("m03.nearest_neighbors", nn_tree, cases="basic")


def test_odolib_and_kiss_icp_shortcuts_are_refused():
    from kiss_icp.voxelization import voxel_down_sample

    from odolib.icp import icp_point_to_point
    with pytest.raises(CheckFailed, match="odolib.icp.icp_point_to_point"):
        check("m03.icp_point_to_point", lambda s, d, **kw: icp_point_to_point(s, d, **kw), cases="basic")
    with pytest.raises(CheckFailed, match="voxel_down_sample"):
        check("m03.voxel_downsample", lambda p, v: voxel_down_sample(np.asarray(p, float), v), cases="basic")


def test_wrong_normals_are_diagnosed():
    def largest(points, k=10):
        P = np.asarray(points, dtype=float)
        _, nbr = cKDTree(P).query(P, k=k)
        Q = P[nbr] - P[nbr].mean(axis=1, keepdims=True)
        return np.linalg.eigh(np.einsum("nki,nkj->nij", Q, Q))[1][:, :, 2]
    with pytest.raises(CheckFailed, match="LARGEST eigenvalue"):
        check("m03.estimate_normals", largest, cases="basic")


def test_a_point_to_point_step_posing_as_point_to_plane_is_diagnosed():
    def p2p(src, dst, dst_normals, **kw):
        return icp_horn(src, dst, **kw)
    with pytest.raises(CheckFailed, match="point-to-point result"):
        check("m03.icp_point_to_plane", p2p, cases="basic")


@pytest.mark.slow
def test_lidar_odometry_grading_rejects_bad_trajectories():
    """Zero motion and inverted poses fail with their hints; the reference passes (drift)."""
    from odolib.grading.exercises.m03 import kiss_icp_drift, lidar_segment, segment_drift
    from odolib.lidar_odometry import lidar_odometry
    scans, gt = lidar_segment("basic")
    kiss = kiss_icp_drift("basic")
    assert 0.0 < kiss < 2.0                          # KISS-ICP works on these scans
    with pytest.raises(CheckFailed, match="undershoots"):
        check("m03.lidar_odometry", lambda s: np.tile(np.eye(4), (len(s), 1, 1)), cases="basic")
    with pytest.raises(CheckFailed, match="inverted"):
        check("m03.lidar_odometry", lambda s: g.invert_pose(gt.copy()),
              cases="basic")
    with pytest.raises(CheckFailed, match="first pose is not the identity"):
        check("m03.lidar_odometry", lambda s: gt[None, 1] @ gt, cases="basic")
    ours = lidar_odometry(scans)
    assert segment_drift(gt, ours) <= 1.5 * kiss + 0.1


def test_deskew_shortcuts_are_refused():
    from kiss_icp.preprocess import Preprocessor

    from odolib.deskew import deskew_scan

    def kiss(points, times, delta_T, dt, t_ref):
        pre = Preprocessor(max_range=1e3, min_range=0.0, deskew=True, max_num_threads=1)
        t = np.asarray(times, float)
        return pre.preprocess(np.asarray(points, float), (t - t.min()) / np.ptp(t), delta_T)
    with pytest.raises(CheckFailed, match="odolib.deskew.deskew_scan"):
        check("m03.deskew_scan", lambda *a: deskew_scan(*a), cases="basic")
    with pytest.raises(CheckFailed, match="kiss_icp"):
        check("m03.deskew_scan", kiss, cases="basic")


def _deskew_to(which):
    def wrong(points, times, delta_T, dt, t_ref):
        return deskew_expm(points, times, delta_T, dt, which(np.asarray(times, float), t_ref))
    return wrong


@pytest.mark.parametrize("which, words", [
    (lambda t, r: t.min(), "start of the sweep"), (lambda t, r: t.max(), "end of the sweep"),
    (lambda t, r: 0.0, "deskewed to time 0"), (lambda t, r: t.mean(), "mean of the times"),
    (lambda t, r: 0.5 * (t.min() + t.max()), "middle of the sweep"),
    (lambda t, r: r + 0.0123, "one rigid motion, exp(-0.0123 s · ξ)"),
])
def test_deskewing_to_the_wrong_time_is_diagnosed(which, words):
    with pytest.raises(CheckFailed) as info:
        for group, seed in (("basic", None), ("hidden", 5)):
            check("m03.deskew_scan", _deskew_to(which), cases=group, seed=seed, quiet=True)
    text = str(info.value)
    assert "probable cause" in text and words in text.split("probable cause:", 1)[1], text


def test_a_value_error_must_name_the_argument():
    def vague(points, times, delta_T, dt, t_ref):
        if not dt > 0 or np.shape(delta_T) != (4, 4) or np.shape(points)[-1] != 3 or len(times) != len(points):
            raise ValueError("bad input")
        return deskew_expm(points, times, delta_T, dt, t_ref)
    with pytest.raises(CheckFailed, match="does not name the argument `points`"):
        check("m03.deskew_scan", vague, cases="hidden", seed=5)
