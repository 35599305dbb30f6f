"""Exercises of module m03_icp: correspondence search, voxel sub-sampling, point-to-point and
point-to-plane ICP, normals, robust kernels, a LiDAR odometry graded against KISS-ICP, and deskewing.

The conventions the exercises state (and the references implement):

* ``nearest_neighbors(src, dst)``: for each src point the index of the closest dst point and the
  Euclidean (not squared) distance (:func:`odolib.correspondences.nearest_neighbors`).
* ``voxel_downsample(points, v)``: the centroid of the points of each occupied voxel
  ``floor(p / v)``, rows in any order (:func:`odolib.sampling.voxel_downsample`).
* ``icp_point_to_point``: ``T = T_dst_src`` (``dst ~ R src + t``); per iteration nearest
  neighbours of ``T src``, pairs farther than ``max_distance`` rejected, the SVD step composed on
  the left ``T <- dT T``; stop when the RMS of the kept pairs changes by less than ``tolerance``;
  ``info["iterations"]``, ``info["rms"]`` at the returned T (:func:`odolib.icp.icp_point_to_point`).
* ``estimate_normals(points, k)``: smallest eigenvector of the covariance of the k nearest
  points, the point itself included; unit length, either sign (:func:`odolib.normals.estimate_normals`).
* ``icp_point_to_plane``: as point-to-point, with Low's linearised step on the dst normals;
  ``info["rms"]`` is the RMS point-to-plane distance (:func:`odolib.icp.icp_point_to_plane`).
* ``kernel_weight(r, kernel, k)``: ``w = rho'(r) / r`` with ``u = r / k`` (table in
  :mod:`odolib.kernels`).
* ``lidar_odometry(scans)``: poses ``T_0_k`` (N,4,4) of every scan in the first scan's frame,
  graded by its drift on simulator sub-sequences against KISS-ICP's on the same scans.
* ``deskew_scan(points, times, delta_T, dt, t_ref)``: ``p_i* = exp((t_i - t_ref) log(delta_T) / dt) p_i``,
  the points in the sensor frame at the stated reference time t_ref (:func:`odolib.deskew.deskew_scan`).
"""

from __future__ import annotations

import functools
import itertools

import numpy as np
from scipy.spatial import cKDTree

from ... import geometry as g
from ...alignment import umeyama
from ...correspondences import nearest_neighbors
from ...deskew import deskew_scan
from ...icp import icp_point_to_plane, icp_point_to_point
from ...kernels import KERNELS, kernel_loss, kernel_weight
from ...normals import estimate_normals
from ...sampling import voxel_downsample
from ...shapes import outline_2d, random_pose, room_scene
from ..compare import Scans, compare_arrays, describe, result_array
from ..core import Case, Exercise, Mistake, register
from ..policy import policy

#: The reference modules of scan registration (odolib.geometry and odolib.alignment stay allowed).
REFERENCE = ["odolib.icp", "odolib.correspondences", "odolib.normals", "odolib.kernels", "odolib.sampling",
             "odolib.voxel_map", "odolib.lidar_odometry", "odolib.adaptive_threshold", "odolib.direct",
             "odolib.deskew"]


# ============================================================================================
# nearest_neighbors
# ============================================================================================

def _nn_not_nearest(got, exp, case) -> str | None:
    """Distances that fit the returned indices, but indices that are not the nearest points."""
    try:
        idx, dist = np.asarray(got[0]), np.asarray(got[1], dtype=float)
        S, D = (np.asarray(a, dtype=float) for a in case.args[:2])
        if idx.shape != (len(S),) or dist.shape != (len(S),) or idx.dtype.kind not in "iu":
            return None
        mine = np.linalg.norm(S - D[idx], axis=1)
    except (TypeError, ValueError, IndexError):
        return None
    nearest = np.asarray(exp[1], dtype=float)
    farther = mine > nearest + 1e-9 + 1e-9 * nearest
    if not farther.any():
        return None
    fits = np.allclose(dist, mine, rtol=1e-9, atol=1e-9)
    return (f"for {int(farther.sum())} of {len(S)} src points your index is not the nearest dst point "
            f"(e.g. src[{int(np.argmax(farther))}]: yours is {mine[farther][0]:.4g} away, the nearest "
            f"{nearest[farther][0]:.4g})" + (", and your distances fit your indices" if fits else "")
            + ": check the squared distances Σ (src_i − dst_j)² over the coordinates (a[:, None, :] − "
              "dst[None, :, :]) and the argmin over dst (axis 1)")


def _nn_compare(src, dst):
    """(indices, distances): distances as expected; each index must point at a dst point at that
    distance (any of several equally close points is right)."""
    S = np.asarray(src, dtype=float)
    D = np.asarray(dst, dtype=float)

    def compare(got, expected):
        if got is None:
            return "your function returned None (a missing `return`?)"
        if not isinstance(got, (tuple, list)) or len(got) != 2:
            return (f"expected a tuple (indices, distances), got {type(got).__name__}"
                    + (f" of length {len(got)}" if isinstance(got, (tuple, list)) else ""))
        idx, dist = got
        exp_idx, exp_dist = expected
        d, problem = result_array(dist, "distances")
        if problem:
            return problem
        if d.shape != np.shape(exp_dist):
            return (f"distances: shape {d.shape} instead of {np.shape(exp_dist)} (one distance per "
                    f"src point)")
        try:
            i = np.asarray(idx)
            if i.dtype.kind == "f" and np.all(np.isfinite(i)) and np.all(i == np.round(i)):
                i = i.astype(np.intp)
        except (TypeError, ValueError):
            return f"indices: {type(idx).__name__} is not an array of integers"
        if i.shape != np.shape(exp_idx):
            return f"indices: shape {i.shape} instead of {np.shape(exp_idx)} (one index per src point)"
        if i.dtype.kind not in "iu":
            return f"indices: expected integers, got dtype {i.dtype}"
        if np.any((i < 0) | (i >= len(D))):
            return f"indices: values must be in 0..{len(D) - 1} (indices into dst)"
        problem = compare_arrays(d, exp_dist, atol=1e-9, rtol=1e-9)
        if problem:
            return "distances: " + problem
        ei = np.asarray(exp_idx, dtype=np.intp)
        differ = i != ei
        if np.any(differ):
            # a different index is right only if that dst point is exactly as close (a tie)
            mine = np.linalg.norm(S[differ] - D[i[differ]], axis=1)
            theirs = np.linalg.norm(S[differ] - D[ei[differ]], axis=1)
            bad = np.abs(mine - theirs) > 1e-9 + 1e-9 * theirs
            if np.any(bad):
                k = int(np.flatnonzero(differ)[np.argmax(bad)])
                return (f"indices: the nearest dst point of src[{k}] is dst[{int(ei[k])}] "
                        f"({np.linalg.norm(S[k] - D[ei[k]]):.6g} away), you returned dst[{int(i[k])}] "
                        f"({np.linalg.norm(S[k] - D[i[k]]):.6g} away)")
        return None
    return compare


def _nn_case(description: str, src, dst, **extra) -> Case:
    return Case(description, (src, dst), compare=_nn_compare(src, dst), **extra)


def _nn_basic(rng):
    src = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [0.0, 5.0, 1.0]])
    dst = np.array([[3.0, 4.0, 0.0], [10.0, 0.0, 2.0], [0.5, 5.0, 1.0], [9.0, 9.0, 9.0]])
    a = rng.uniform(-2, 2, (40, 3))
    b = rng.uniform(-2, 2, (60, 3))
    return [
        _nn_case("three points, hand-checkable: distances 5, 2 and 0.5", src, dst),
        _nn_case("40 random src points, 60 random dst points in a 4 m cube", a, b),
        _nn_case("src is a subset of dst (every distance 0)", b[::3].copy(), b),
    ]


def _nn_brute(src, dst, metric="l2", squared=False, reverse=False, argmax=False):
    S, D = np.asarray(src, dtype=float), np.asarray(dst, dtype=float)
    if reverse:
        S, D = D, S
    diff = S[:, None, :] - D[None, :, :]
    if metric == "l1":
        dm = np.abs(diff).sum(axis=2)
    else:
        dm = np.sqrt((diff**2).sum(axis=2))
    idx = np.argmax(dm, axis=1) if argmax else np.argmin(dm, axis=1)
    dist = dm[np.arange(len(S)), idx]
    return idx, dist**2 if squared else dist


def _nn_imprecise(got, expected, case) -> bool:
    try:
        if np.abs(np.asarray(case.args[1], dtype=float)).max() < 1e5:   # not far from the origin
            return False
        d, e = np.asarray(got[1], dtype=float), np.asarray(expected[1], dtype=float)
        return d.shape == e.shape and bool(np.all(np.abs(d - e) <= 0.05))
    except Exception:
        return False


def _nn_swapped(got, expected, case) -> bool:
    try:
        return (np.allclose(np.asarray(got[0], dtype=float), expected[1])
                and np.array_equal(np.asarray(got[1], dtype=float), np.asarray(expected[0], dtype=float)))
    except Exception:
        return False


register(Exercise(
    id="m03.nearest_neighbors", function="nearest_neighbors",
    reference=lambda src, dst: nearest_neighbors(src, dst, method="brute"),
    signature="nearest_neighbors(src, dst) -> (indices (N,), distances (N,))",
    groups={"basic": _nn_basic},
    mistakes=[
        Mistake("the distances are squared: return the Euclidean distance |src_i - dst_j|, i.e. the "
                "square root of the sum of squared differences.",
                wrong=lambda s, d: _nn_brute(s, d, squared=True)),
        Mistake("these are the nearest src points of each dst point: the search goes the other way, "
                "one result per src point, indexing into dst.",
                wrong=lambda s, d: _nn_brute(s, d, reverse=True)),
        Mistake("argmax instead of argmin: this is the farthest point, not the nearest.",
                wrong=lambda s, d: _nn_brute(s, d, argmax=True)),
        Mistake("the distances are sums of absolute differences (L1); use the Euclidean norm.",
                wrong=lambda s, d: _nn_brute(s, d, metric="l1")),
        Mistake("the tuple is (distances, indices); return (indices, distances).", detect=_nn_swapped),
        Mistake("precision lost far from the origin: the expanded form |a|² - 2 a·b + |b|² "
                "cancels when |b|² ~ 1e12 m², so some nearest neighbours and "
                "distances are off; subtract a common origin (e.g. dst's mean) first, or use the "
                "differences src_i - dst_j directly.",
                detect=_nn_imprecise),
        Mistake("(indices that are not the nearest)", detect=_nn_not_nearest),
    ],
    policy=policy(modules=REFERENCE, jobs=["nearest neighbours"]),
    time_limit=30.0,
))


# ============================================================================================
# voxel_downsample
# ============================================================================================

def _rows_as_set_compare(atol: float = 1e-9):
    """(M,3) rows in any order: every expected row matched by exactly one row of the result."""
    def compare(got, expected):
        arr, problem = result_array(got)
        if problem:
            return problem
        exp = np.asarray(expected, dtype=float)
        if arr.ndim != 2 or arr.shape[1:] != (3,):
            return f"shape {arr.shape}: expected (M,3), one row per occupied voxel"
        if len(arr) != len(exp):
            return (f"{len(arr)} points instead of {len(exp)}: the cloud occupies {len(exp)} voxels, "
                    f"and each voxel gives exactly one point")
        if not np.all(np.isfinite(arr)):
            return "some values are NaN or infinite"
        if len(exp) == 0:
            return None
        dist, idx = cKDTree(arr).query(exp)
        bad = dist > atol + 1e-9 * np.abs(exp).max(axis=1)
        if np.any(bad) or len(np.unique(idx)) != len(idx):
            k = int(np.argmax(bad)) if np.any(bad) else 0
            return (f"{int(bad.sum())} of {len(exp)} expected points have no match in your result (rows "
                    f"may be in any order); e.g. expected {np.array2string(exp[k], precision=5)}, the "
                    f"closest of yours is {dist[k]:.3g} away")
        return None
    return compare


def _vd_basic(rng):
    four = np.array([[0.1, 0.2, 0.3], [0.3, 0.4, 0.5], [1.5, 0.5, 0.5], [1.9, 0.1, 0.9]])
    cloud = rng.uniform(0, 3, (300, 3))
    neg = np.array([[-0.2, 0.1, 0.1], [0.2, 0.1, 0.1], [-0.6, -0.4, 0.3], [-0.9, -0.1, 0.7]])
    return [
        Case("four points in two voxels of size 1 m: centroids (0.2, 0.3, 0.4) and (1.7, 0.3, 0.7)",
             (four, 1.0)),
        Case("300 random points in a 3 m cube, voxel size 0.5 m", (cloud, 0.5)),
        Case("negative coordinates: -0.2 lies in voxel floor(-0.2) = -1, not 0", (neg, 1.0)),
    ]


def _vd_keys(points, v, how):
    P = np.asarray(points, dtype=float)
    if how == "round":
        return np.round(P / v).astype(np.int64)
    if how == "trunc":
        return (P / v).astype(np.int64)
    if how == "min":
        return np.floor((P - P.min(axis=0)) / v).astype(np.int64)
    return np.floor(P / v).astype(np.int64)


def _vd_variant(points, voxel_size, how="floor", reduce="centroid"):
    P = np.asarray(points, dtype=float)
    keys = _vd_keys(P, voxel_size, how)
    uniq, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    if reduce == "centre":
        return (uniq + 0.5) * voxel_size
    if reduce == "sum":
        out = np.zeros((len(uniq), 3))
        np.add.at(out, inverse, P)
        return out
    out = np.zeros((len(uniq), 3))
    np.add.at(out, inverse, P)
    return out / np.bincount(inverse)[:, None]


register(Exercise(
    id="m03.voxel_downsample", function="voxel_downsample",
    reference=lambda points, voxel_size: voxel_downsample(points, voxel_size),
    signature="voxel_downsample(points, voxel_size) -> (M,3)",
    groups={"basic": _vd_basic},
    compare=_rows_as_set_compare(),
    mistakes=[
        Mistake("each voxel is represented by its first point; the exercise asks for the centroid (the "
                "mean of all points in the voxel).",
                wrong=lambda p, v: voxel_downsample(p, v, reduce="first")),
        Mistake("the voxel index was rounded (np.round(p / v)); it is floor(p / v): a voxel spans "
                "[i v, (i + 1) v).", wrong=lambda p, v: _vd_variant(p, v, how="round")),
        Mistake("the voxel index was truncated towards zero (int(p / v) / astype(int)): -0.2 m then falls "
                "into voxel 0 with +0.2 m; use np.floor.", wrong=lambda p, v: _vd_variant(p, v, how="trunc")),
        Mistake("the voxel centre (i + 1/2) v is returned, not the centroid of the points in the voxel.",
                wrong=lambda p, v: _vd_variant(p, v, reduce="centre")),
        Mistake("the voxel grid is anchored at the cloud's minimum; the course's voxels are floor(p / v), "
                "anchored at the origin (the same grid for every scan).",
                wrong=lambda p, v: _vd_variant(p, v, how="min")),
        Mistake("the points of a voxel were summed but not divided by their number.",
                wrong=lambda p, v: _vd_variant(p, v, reduce="sum")),
    ],
    policy=policy(modules=REFERENCE, jobs=["voxel filters"]),
    time_limit=20.0,
))


# ============================================================================================
# ICP (point-to-point and point-to-plane)
# ============================================================================================

def _pose_problem(T) -> tuple[np.ndarray | None, str | None]:
    arr, problem = result_array(T, "T")
    if problem:
        return None, problem
    if arr.shape != (4, 4):
        return None, f"T has shape {arr.shape}; expected the (4,4) homogeneous matrix T_dst_src"
    if not np.all(np.isfinite(arr)):
        return None, "T contains NaN or infinite values"
    if not np.allclose(arr[3], [0, 0, 0, 1], atol=1e-9):
        return None, f"the last row of T must be [0, 0, 0, 1], got {arr[3].tolist()}"
    R = arr[:3, :3]
    det = np.linalg.det(R)
    if det < 0:
        return None, (f"det(R) = {det:.3f}: T contains a reflection, not a rotation (flip the sign of "
                      f"the last singular vector when det(U Vᵀ) < 0, as in m02's Umeyama)")
    ortho = np.abs(R.T @ R - np.eye(3)).max()
    if ortho > 1e-6:
        return None, (f"the rotation block is not orthonormal (max |RᵀR − I| = {ortho:.2g}); a "
                      f"linearised rotation I + [a]x must be turned back into a rotation")
    return arr, None


def _pair_rms(T, src, dst, max_distance, normals=None):
    moved = g.transform_points(T, src)
    d, j = cKDTree(dst).query(moved, distance_upper_bound=max_distance)
    keep = np.isfinite(d)
    if not keep.any():
        return float("inf")
    if normals is None:
        return float(np.sqrt(np.mean(d[keep] ** 2)))
    res = np.einsum("ij,ij->i", moved[keep] - dst[j[keep]], normals[j[keep]])
    return float(np.sqrt(np.mean(res**2)))


def _icp_compare(max_iterations, t_tol, r_tol, plane=False, data=None):
    """(T, info): T within (t_tol [m], r_tol [rad]) of the expected; info a dict whose
    'iterations' is 1..max_iterations and whose 'rms' is the RMS of the kept pairs at the
    returned T (the expected one's, that of the last iteration's pairs before its update, or --
    given ``data`` = (src, dst, max_distance, normals) -- the one at the student's own T)."""

    def compare(got, expected):
        if got is None:
            return "your function returned None (a missing `return`?)"
        if not isinstance(got, (tuple, list)) or len(got) != 2:
            return (f"expected a tuple (T, info), got {type(got).__name__}"
                    + (f" of length {len(got)}" if isinstance(got, (tuple, list)) else ""))
        T, problem = _pose_problem(got[0])
        if problem:
            return problem
        T_exp = np.asarray(expected[0], dtype=float)
        E = g.invert_pose(T_exp) @ T
        dt = float(np.linalg.norm(E[:3, 3]))
        dr = g.rotation_angle(E[:3, :3])
        if dt > t_tol or dr > r_tol:
            return (f"T differs from the expected transform by {dt:.3g} m and {np.degrees(dr):.3g}° "
                    f"(tolerance {t_tol:g} m, {np.degrees(r_tol):.2g}°); expected T =\n"
                    f"{describe(T_exp)}")
        info = got[1]
        if not isinstance(info, dict):
            return f"info must be a dict with the keys 'iterations' and 'rms', got {type(info).__name__}"
        missing = [k for k in ("iterations", "rms") if k not in info]
        if missing:
            return f"info lacks the key(s) {missing}; it must hold 'iterations' and 'rms'"
        try:
            it = float(info["iterations"])
            rms = float(info["rms"])
        except (TypeError, ValueError):
            return "info['iterations'] and info['rms'] must be numbers"
        if it != int(it) or not 1 <= it <= max_iterations:
            return (f"info['iterations'] = {info['iterations']!r}: the number of iterations done, a "
                    f"whole number from 1 to max_iterations = {max_iterations}")
        exp_info = expected[1] if isinstance(expected[1], dict) else {}
        accepted = [float(exp_info.get("rms", np.nan))]
        if exp_info.get("rms_history"):
            accepted.append(float(exp_info["rms_history"][-1]))     # the RMS before the last update
        if data is not None:
            src, dst, max_distance, normals = data
            accepted.append(_pair_rms(T, src, dst, max_distance, normals))  # at the student's own T
        if not any(abs(rms - a) <= 1e-4 + 0.02 * a for a in accepted if np.isfinite(a)):
            what = "point-to-plane distances |(T p - q)·n|" if plane else "pair distances"
            return (f"info['rms'] = {rms:.6g}, but the RMS of the kept {what} at the returned T is "
                    f"{accepted[0]:.6g}")
        return None
    return compare


def _icp_what(plane: bool = False):
    """detect: what a wrong (T, info) of ICP shows -- a rotation block that is no rotation, a
    right T with a wrong info, or a T that leaves the kept pairs farther apart than the expected
    one (with the iterations each loop ran)."""
    def detect(got, exp, case) -> str | None:
        try:
            T = np.asarray(got[0], dtype=float)
            info = got[1] if isinstance(got[1], dict) else {}
        except (TypeError, ValueError, IndexError, KeyError):
            return None
        if T.shape != (4, 4) or not np.all(np.isfinite(T)) or not np.allclose(T[3], [0, 0, 0, 1], atol=1e-9):
            return None
        ortho = np.abs(T[:3, :3].T @ T[:3, :3] - np.eye(3)).max()
        if ortho > 1e-6 and np.linalg.det(T[:3, :3]) > 0:
            return (f"the rotation block of your T is no rotation (max |RᵀR − I| = {ortho:.2g}): is a translation "
                    f"written into a column of it (T[:3, k] for T[:3, 3]), or is a rotation of the step built "
                    f"wrong (an entry or a sign of Rx, Ry, Rz)?")
        if case.compare((T, exp[1]), exp) is None:
            return ("your T is right, but info is not: info['iterations'] is the number of iterations done, "
                    "info['rms'] the RMS distance of the kept pairs at the returned T (after the last update: "
                    "move src by T, find the nearest dst points, keep those within max_distance, then "
                    "sqrt(mean(d²)))")
        src, dst = np.asarray(case.args[0], float), np.asarray(case.args[1], float)
        normals = np.asarray(case.args[2], float) if plane else None
        max_distance = case.kwargs.get("max_distance", np.inf)
        mine = _pair_rms(T, src, dst, max_distance, normals)
        best = _pair_rms(np.asarray(exp[0], float), src, dst, max_distance, normals)
        if not mine > best * (1 + 1e-4) + 1e-9:
            return None
        loops = f"; your loop ran {info.get('iterations')!r} iterations, the expected {exp[1].get('iterations')!r}" \
            if info.get("iterations") != exp[1].get("iterations") else ""
        step = ("the linearised least-squares step (rows [(p × n)ᵀ, nᵀ], right-hand side −(p − q)·n) and the "
                "rotation built from it") if plane else \
            "the SVD step (centred pairs, R = U diag(1, 1, det(U Vᵀ)) Vᵀ, t = μ_q − R μ_p)"
        apart = f"RMS {mine:.4g} m" if np.isfinite(mine) else "no pair within max_distance"
        return (f"your T is not where ICP converges: it leaves the kept pairs farther apart ({apart}) "
                f"than the expected T ({best:.4g} m){loops}. Check {step}, the update T ← dT @ T, and the loop "
                f"(all iterations from 1 to max_iterations, stopping when the RMS changes by less than tolerance)")
    return detect


def _icp_case(description, src, dst, T_init=None, max_iterations=60, tolerance=1e-9,
              max_distance=np.inf, t_tol=1e-5, r_tol=1e-5, defaults=False, **extra) -> Case:
    kwargs = {} if defaults else {"max_iterations": max_iterations, "tolerance": tolerance}
    if T_init is not None:
        kwargs["T_init"] = T_init
    if np.isfinite(max_distance):
        kwargs["max_distance"] = max_distance
    iters = max_iterations if not defaults else 10_000
    data = (np.asarray(src, float), np.asarray(dst, float), max_distance, None)
    return Case(description, (src, dst), kwargs,
                compare=_icp_compare(iters, t_tol, r_tol, data=data), **extra)


def _moved(dst_points, T_dst_src):
    """The src cloud: dst points expressed in the src frame (src = T^-1 dst)."""
    return g.transform_points(g.invert_pose(T_dst_src), dst_points)


def _outlier_points(rng, n, height=5.0):
    return rng.uniform(-2, 2, (n, 3)) + [0.0, 0.0, height]


def _p2p_basic(rng):
    ring = outline_2d(240, seed=rng)
    T1 = g.se3(g.rot_z(np.radians(10)), [0.3, -0.2, 0.0])
    room = room_scene(900, seed=rng)
    T2 = random_pose(np.radians(8), 0.25, seed=rng)
    T3 = random_pose(np.radians(120), 2.0, seed=rng)
    guess3 = T3 @ random_pose(np.radians(3), 0.1, seed=rng)
    T4 = random_pose(np.radians(5), 0.2, seed=rng)
    src4 = np.vstack([_moved(room[::2], T4), _outlier_points(rng, 90)])
    return [
        _icp_case("a planar outline (all z = 0) turned by 10° and shifted 0.36 m; src = every 2nd dst "
                  "point", _moved(ring[::2], T1), ring),
        _icp_case("a room scene moved by 8° and 0.25 m, called with the default arguments",
                  _moved(room[::2], T2), room, defaults=True),
        _icp_case("a large motion (120°, 2 m) with an initial guess T_init 3° / 0.1 m from it",
                  _moved(room[::3], T3), room, T_init=guess3),
        _icp_case("20 % of src are points 5 m above the scene (no counterpart): max_distance = 0.5 m",
                  src4, room, max_distance=0.5),
    ]


def _icp_variant(src, dst, T_init=None, max_iterations=50, tolerance=1e-6, max_distance=np.inf,
                 compose="left", reflection_fix=True, squared_rejection=False):
    """A point-to-point ICP loop with selectable slips (the mistake models)."""
    S = np.asarray(src, dtype=float)
    D = np.asarray(dst, dtype=float)
    T = np.eye(4) if T_init is None else np.asarray(T_init, dtype=float).copy()
    tree = cKDTree(D)
    prev = None
    it = 0
    for it in range(1, max_iterations + 1):
        moved = S @ T[:3, :3].T + T[:3, 3]
        d, j = tree.query(moved)
        keep = d**2 <= max_distance if squared_rejection else d <= max_distance
        p, q = moved[keep], D[j[keep]]
        mp, mq = p.mean(axis=0), q.mean(axis=0)
        U, _, Vt = np.linalg.svd((q - mq).T @ (p - mp))
        Sd = np.diag([1.0, 1.0, np.linalg.det(U @ Vt) if reflection_fix else 1.0])
        R = U @ Sd @ Vt
        dT = _raw(R, mq - R @ mp)
        T = dT @ T if compose == "left" else T @ dT
        rms = float(np.sqrt(np.mean(d[keep] ** 2)))
        if prev is not None and abs(prev - rms) < tolerance:
            break
        prev = rms
    d, _ = tree.query(S @ T[:3, :3].T + T[:3, 3])
    keep = d <= max_distance
    return T, {"iterations": it, "rms": float(np.sqrt(np.mean(d[keep] ** 2)))}


def _raw(R, t):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def _p2p_kwargs(kw: dict) -> dict:
    return {k: v for k, v in kw.items() if k in ("T_init", "max_iterations", "tolerance", "max_distance")}


def _p2p_ref(src, dst, T_init=None, max_iterations=50, tolerance=1e-6, max_distance=np.inf):
    return icp_point_to_point(src, dst, T_init=T_init, max_iterations=max_iterations, tolerance=tolerance,
                              max_distance=max_distance)


def _with(**changes):
    """A mistake model: the reference with some arguments replaced."""
    def wrong(src, dst, T_init=None, max_iterations=50, tolerance=1e-6, max_distance=np.inf):
        args = dict(T_init=T_init, max_iterations=max_iterations, tolerance=tolerance,
                    max_distance=max_distance)
        args.update(changes)
        if callable(args.get("max_distance")):
            args["max_distance"] = args["max_distance"](max_distance)
        return _p2p_ref(src, dst, **args)
    return wrong


def _det_negative(got, expected, case) -> bool:
    try:
        return float(np.linalg.det(np.asarray(got[0], dtype=float)[:3, :3])) < 0
    except Exception:
        return False


def _inverse(src, dst, **kw):
    T, info = _p2p_ref(src, dst, **kw)
    return g.invert_pose(T), info


register(Exercise(
    id="m03.icp_point_to_point", function="icp_point_to_point", reference=_p2p_ref,
    signature="icp_point_to_point(src, dst, T_init=eye(4), max_iterations=..., tolerance=..., "
              "max_distance=inf) -> (T (4,4), info)",
    groups={"basic": _p2p_basic},
    mistakes=[
        Mistake("no outlier rejection: pairs farther apart than max_distance must be left out of the "
                "SVD step (they have no true counterpart and pull the estimate).",
                wrong=_with(max_distance=np.inf)),
        Mistake("the rejection compares squared distances with max_distance (d² ≤ max_distance); "
                "compare the distance itself, d ≤ max_distance.",
                wrong=lambda s, d, **kw: _icp_variant(s, d, **kw, squared_rejection=True)),
        Mistake("T_init is ignored: the first association must use the initial guess, src moved by "
                "T_init.", wrong=_with(T_init=None)),
        Mistake("the increment is composed on the wrong side: the step dT is estimated between T·src and "
                "dst, so the update is T ← dT @ T, not T @ dT.",
                wrong=lambda s, d, **kw: _icp_variant(s, d, **kw, compose="right")),
        Mistake("T maps the wrong way: the result must map src into dst (dst ≈ R src + t), yours is "
                "its inverse.", wrong=_inverse),
        Mistake("only one iteration is done: ICP repeats associate / estimate until the RMS changes "
                "by less than `tolerance` or max_iterations is reached.",
                wrong=_with(max_iterations=1)),
        Mistake("the SVD step has no reflection fix: with coplanar points U Vᵀ can have det = -1 "
                "(m02): use R = U diag(1, 1, det(U Vᵀ)) Vᵀ.", detect=_det_negative),
        Mistake("(what T and info show)", detect=_icp_what()),
    ],
    policy=policy(modules=REFERENCE, jobs=["point cloud registration"]),
    time_limit=60.0,
))


# ============================================================================================
# estimate_normals
# ============================================================================================

def _normals_compare(got, expected):
    arr, problem = result_array(got)
    if problem:
        return problem
    exp = np.asarray(expected, dtype=float)
    if arr.shape != exp.shape:
        return f"shape {arr.shape} instead of {exp.shape} (one normal per point)"
    if not np.all(np.isfinite(arr)):
        return "some normals are NaN or infinite"
    norms = np.linalg.norm(arr, axis=1)
    if np.any(np.abs(norms - 1.0) > 1e-6):
        k = int(np.argmax(np.abs(norms - 1.0)))
        return f"normal {k} has length {norms[k]:.6g}; normals must be unit vectors"
    cos = np.abs(np.einsum("ij,ij->i", arr, exp))
    bad = cos < 1.0 - 1e-6
    if np.any(bad):
        k = int(np.argmax(bad))
        ang = np.degrees(np.arccos(np.clip(cos[k], -1, 1)))
        return (f"{int(bad.sum())} of {len(exp)} normals point elsewhere (either sign is accepted); "
                f"e.g. normal {k}: got {np.array2string(arr[k], precision=4)}, expected ±"
                f"{np.array2string(exp[k], precision=4)} ({ang:.3g}° apart)")
    return None


def _plane(rng, n, normal, noise):
    normal = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
    u = np.cross(normal, [0.3, -0.5, 0.8])
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    ab = rng.uniform(-2, 2, (n, 2))
    return ab[:, :1] * u + ab[:, 1:] * v + rng.normal(0, noise, (n, 1)) * normal + rng.uniform(-5, 5, 3)


def _sphere(rng, n, radius=1.5):
    p = rng.normal(size=(n, 3))
    return radius * p / np.linalg.norm(p, axis=1, keepdims=True)


def _en_basic(rng):
    return [
        Case("a tilted plane with normal (1, 2, 2)/3 and 1 mm noise, k = 10",
             (_plane(rng, 300, [1.0, 2.0, 2.0], 0.001),), {"k": 10}),
        Case("points on a sphere of radius 1.5 m (normals radial), k = 8", (_sphere(rng, 400),), {"k": 8}),
        Case("the room scene (floor, walls, box, pillar), k = 12", (room_scene(600, seed=rng),), {"k": 12}),
    ]


def _en_variant(points, k=10, which="smallest", centred=True, self_included=True):
    P = np.asarray(points, dtype=float)
    if self_included:
        _, nbr = cKDTree(P).query(P, k=k)
    else:
        _, nbr = cKDTree(P).query(P, k=k + 1)
        nbr = nbr[:, 1:]
    Q = P[nbr]
    if centred:
        Q = Q - Q.mean(axis=1, keepdims=True)
    C = np.einsum("nki,nkj->nij", Q, Q)
    _, V = np.linalg.eigh(C)
    col = {"smallest": 0, "largest": 2, "middle": 1}[which]
    return V[:, :, col]


def _en_not_eigenvectors(got, exp, case) -> str | None:
    """Unit normals that are no eigenvectors of their neighbourhood's covariance at all (the
    wrong eigenvector, of the largest or middle eigenvalue, is a mistake of its own)."""
    n = np.asarray(got, dtype=float) if got is not None else None
    P = np.asarray(case.args[0], dtype=float)
    if n is None or n.shape != P.shape or not np.all(np.isfinite(n)) or \
            not np.allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-6):
        return None
    k = case.kwargs.get("k", case.args[1] if len(case.args) > 1 else 10)
    Q = P[cKDTree(P).query(P, k=k)[1]]
    Q = Q - Q.mean(axis=1, keepdims=True)
    C = np.einsum("nki,nkj->nij", Q, Q) / k
    Cn = np.einsum("nij,nj->ni", C, n)
    off = np.linalg.norm(Cn - np.einsum("ni,ni->n", Cn, n)[:, None] * n, axis=1)
    bad = off > 1e-6 * np.linalg.norm(C, axis=(1, 2)) + 1e-15
    if not bad.any():
        return None
    return (f"{int(bad.sum())} of {len(P)} of your normals are no eigenvectors of their neighbourhood's "
            f"covariance C = (1/k) Σ (p_j − μ)(p_j − μ)ᵀ at all (C n is not parallel to n): check the "
            f"neighbourhood (the k nearest points, the point itself included), the centring (μ = the mean of "
            f"each neighbourhood: axis 1 of the (N, k, 3) array, subtracted) and the product")


register(Exercise(
    id="m03.estimate_normals", function="estimate_normals",
    reference=lambda points, k=10: estimate_normals(points, k=k),
    signature="estimate_normals(points, k=10) -> (N,3) unit normals",
    groups={"basic": _en_basic},
    compare=_normals_compare,
    mistakes=[
        Mistake("this is the eigenvector of the LARGEST eigenvalue, the direction in which the "
                "neighbourhood spreads most; the normal is the one of the smallest (np.linalg.eigh sorts "
                "eigenvalues in ascending order: take column 0).",
                wrong=lambda p, k=10: _en_variant(p, k, which="largest")),
        Mistake("the eigenvector of the middle eigenvalue: the normal belongs to the smallest one "
                "(column 0 of np.linalg.eigh).", wrong=lambda p, k=10: _en_variant(p, k, which="middle")),
        Mistake("the neighbourhood's mean was not subtracted: the covariance is the sum of "
                "(p_j - mu)(p_j - mu)ᵀ, not of p_j p_jᵀ.",
                wrong=lambda p, k=10: _en_variant(p, k, centred=False)),
        Mistake("the k neighbours exclude the point itself; the exercise counts the point itself among "
                "its k nearest points.", wrong=lambda p, k=10: _en_variant(p, k, self_included=False)),
        Mistake("(normals that are no eigenvectors)", detect=_en_not_eigenvectors),
    ],
    policy=policy(modules=REFERENCE, jobs=["normals"]),
    time_limit=30.0,
))


# ============================================================================================
# icp_point_to_plane
# ============================================================================================

def _p2l_ref(src, dst, dst_normals, T_init=None, max_iterations=30, tolerance=1e-6, max_distance=np.inf):
    return icp_point_to_plane(src, dst, dst_normals, T_init=T_init, max_iterations=max_iterations,
                              tolerance=tolerance, max_distance=max_distance)


def _p2l_case(description, src, dst, normals, T_init=None, max_iterations=30, tolerance=1e-10,
              max_distance=np.inf, t_tol=1e-4, r_tol=1e-4) -> Case:
    kwargs = {"max_iterations": max_iterations, "tolerance": tolerance}
    if T_init is not None:
        kwargs["T_init"] = T_init
    if np.isfinite(max_distance):
        kwargs["max_distance"] = max_distance
    data = (np.asarray(src, float), np.asarray(dst, float), max_distance, np.asarray(normals, float))
    return Case(description, (src, dst, normals), kwargs,
                compare=_icp_compare(max_iterations, t_tol, r_tol, plane=True, data=data))


def _independent(rng, n, angle, shift, noise=0.0):
    dst = room_scene(n, seed=rng, noise=noise)
    T = random_pose(angle, shift, seed=rng)
    src = _moved(room_scene(n, seed=rng, noise=noise), T)
    return src, dst, estimate_normals(dst, k=10)


def _p2l_basic(rng):
    src, dst, n = _independent(rng, 1200, 0.1, 0.3)
    room = room_scene(1000, seed=rng)
    nr = estimate_normals(room, k=10)
    T = random_pose(np.radians(100), 1.5, seed=rng)
    return [
        _p2l_case("two independent samplings of the room scene, 6° and 0.3 m apart (the point-to-plane "
                  "result differs from point-to-point here)", src, dst, n, max_distance=1.0),
        _p2l_case("src = every 2nd dst point, moved by 100° and 1.5 m, T_init 3° / 0.1 m from the truth",
                  _moved(room[::2], T), room, nr, T_init=T @ random_pose(0.05, 0.1, seed=rng)),
    ]


def _p2l_as_p2p(src, dst, dst_normals, T_init=None, max_iterations=30, tolerance=1e-6, max_distance=np.inf):
    T, info = icp_point_to_point(src, dst, T_init=T_init, max_iterations=max_iterations,
                                 tolerance=tolerance, max_distance=max_distance)
    info = dict(info)
    info["rms"] = _pair_rms(T, np.asarray(src, float), np.asarray(dst, float), max_distance,
                            np.asarray(dst_normals, float))
    return T, info


def _p2l_with(**changes):
    def wrong(src, dst, dst_normals, T_init=None, max_iterations=30, tolerance=1e-6, max_distance=np.inf):
        args = dict(T_init=T_init, max_iterations=max_iterations, tolerance=tolerance, max_distance=max_distance)
        args.update(changes)
        return _p2l_ref(src, dst, dst_normals, **args)
    return wrong


register(Exercise(
    id="m03.icp_point_to_plane", function="icp_point_to_plane", reference=_p2l_ref,
    signature="icp_point_to_plane(src, dst, dst_normals, T_init=eye(4), max_iterations=..., tolerance=..., "
              "max_distance=inf) -> (T (4,4), info)",
    groups={"basic": _p2l_basic},
    mistakes=[
        Mistake("this is the point-to-point result: the step must minimise the point-to-plane residuals "
                "((R p + t - q) · n), i.e. solve A x = b with rows A_i = [(p_i × n_i)ᵀ, n_iᵀ] and "
                "b_i = n_iᵀ (q_i - p_i) (Low 2004).", wrong=_p2l_as_p2p),
        Mistake("no outlier rejection: pairs farther apart than max_distance must be left out of the step.",
                wrong=_p2l_with(max_distance=np.inf)),
        Mistake("T_init is ignored: the first association must use src moved by T_init.",
                wrong=_p2l_with(T_init=None)),
        Mistake("only one iteration is done: ICP repeats associate / solve until the RMS changes by less "
                "than `tolerance` or max_iterations is reached.", wrong=_p2l_with(max_iterations=1)),
        Mistake("(what T and info show)", detect=_icp_what(plane=True)),
    ],
    policy=policy(modules=REFERENCE, jobs=["point cloud registration"]),
    time_limit=60.0,
))


# ============================================================================================
# kernel_weight
# ============================================================================================

_KERNEL_NAMES = {"l2": "L2", "huber": "Huber", "cauchy": "Cauchy", "geman_mcclure": "Geman-McClure",
                 "welsch": "Welsch", "tukey": "Tukey"}


def _kw_residuals(k):
    return np.array([-3.0, -1.5, -1.0, -0.5, 0.0, 0.3, 1.0, 2.0, 4.0]) * k


def _kw_basic(rng):
    k = 0.5
    return [Case(f"{_KERNEL_NAMES[name]}, k = {k}: residuals on both sides of ±k, at 0 and at ±k",
                 (_kw_residuals(k), name, k)) for name in KERNELS]


def _kw_range(got, exp, case) -> str | None:
    """Weights outside 0 <= w <= 1, or w(0) != 1: a property every kernel of the course has."""
    w = np.asarray(got, dtype=float) if got is not None else None
    r = np.asarray(case.args[0], dtype=float)
    if w is None or w.shape != r.shape or not np.all(np.isfinite(w)):
        return None
    name = _KERNEL_NAMES.get(case.args[1], case.args[1])
    if w.max() > 1 + 1e-9 or w.min() < -1e-9:
        k = int(np.argmax(np.maximum(w - 1, -w)))
        return (f"{name}: every weight lies in [0, 1] (w(0) = 1, falling with |r|), yours is {w.flat[k]:.4g} at "
                f"r = {r.flat[k]:.4g}: a sign in an exponent or a bracket (exp(−u²), 1 − u², 1 + u²), or the "
                f"arguments of np.where in the wrong order?")
    zero = r == 0
    if zero.any() and np.abs(w[zero] - 1).max() > 1e-9:
        return (f"{name}: the weight at r = 0 must be 1 (a residual of zero is an inlier), yours is "
                f"{w[zero].flat[0]:.4g}: is the case |r| <= k (or the branch for small r) right?")
    return None


def _kw_slip(target: str, formula):
    """A mistake model: ``formula(abs_r, u)`` for kernel ``target``, the reference otherwise."""
    def wrong(residuals, kernel, k):
        if kernel != target:
            return kernel_weight(residuals, kernel, k)
        r = np.asarray(residuals, dtype=float)
        return formula(r, np.abs(r) / k, k)
    return wrong


register(Exercise(
    id="m03.kernel_weight", function="kernel_weight",
    reference=kernel_weight,
    signature="kernel_weight(residuals, kernel, k) -> weights (same shape)",
    groups={"basic": _kw_basic},
    compare=lambda got, exp: compare_arrays(got, exp, atol=1e-10, rtol=1e-8),
    mistakes=[
        Mistake("these are the losses ρ(r), not the weights: IRLS needs w(r) = ρ'(r) / r.",
                wrong=kernel_loss),
        Mistake("this is the influence ρ'(r), not the weight w(r) = ρ'(r) / r (divide by r; w(0) = 1).",
                wrong=lambda r, kernel, k: kernel_weight(r, kernel, k) * np.asarray(r, dtype=float)),
        Mistake("the scale enters upside down: the kernels use u = r / k, not r · k.",
                wrong=lambda r, kernel, k: kernel_weight(r, kernel, 1.0 / k)),
        Mistake("Huber beyond k: the weight is k / |r| (with the absolute value), so negative residuals "
                "get positive weights too.",
                wrong=_kw_slip("huber", lambda r, u, k: np.where(np.abs(r) <= k, 1.0, k / np.where(r == 0, 1, r)))),
        Mistake("Cauchy: the square is missing: w = 1 / (1 + (r/k)²), not 1 / (1 + |r|/k).",
                wrong=_kw_slip("cauchy", lambda r, u, k: 1.0 / (1.0 + u))),
        Mistake("Cauchy: w = 1 / (1 + (r/k)²) in this course (yours has (r/k)²/2, another convention).",
                wrong=_kw_slip("cauchy", lambda r, u, k: 1.0 / (1.0 + 0.5 * u**2))),
        Mistake("Geman-McClure: the outer square is missing: w = 1 / (1 + (r/k)²)², yours is the "
                "Cauchy weight 1 / (1 + (r/k)²).",
                wrong=_kw_slip("geman_mcclure", lambda r, u, k: 1.0 / (1.0 + u**2))),
        Mistake("Geman-McClure: the square inside is missing: w = 1 / (1 + (r/k)²)², not 1 / (1 + |r|/k)².",
                wrong=_kw_slip("geman_mcclure", lambda r, u, k: 1.0 / (1.0 + u) ** 2)),
        Mistake("Welsch: the square is missing: w = exp(-(r/k)²), not exp(-|r|/k).",
                wrong=_kw_slip("welsch", lambda r, u, k: np.exp(-u))),
        Mistake("Welsch: w = exp(-(r/k)²) in this course (yours has exp(-(r/k)²/2), another convention).",
                wrong=_kw_slip("welsch", lambda r, u, k: np.exp(-0.5 * u**2))),
        Mistake("Tukey does not vanish beyond k: w = (1 - (r/k)²)² for |r| <= k and exactly 0 for |r| > k "
                "(without the cut, (1 - u²)² grows again for large u).",
                wrong=_kw_slip("tukey", lambda r, u, k: (1.0 - u**2) ** 2)),
        Mistake("Tukey: the outer square is missing: w = (1 - (r/k)²)² inside |r| <= k.",
                wrong=_kw_slip("tukey", lambda r, u, k: np.where(u <= 1, 1.0 - u**2, 0.0))),
        Mistake("(weights outside [0, 1])", detect=_kw_range),
    ],
    policy=policy(modules=REFERENCE, functions=["statsmodels.robust"]),
    time_limit=20.0,
))


# ============================================================================================
# lidar_odometry: graded on its drift against KISS-ICP's on the same scans
# ============================================================================================

#: The public scans of the visible test: (sequence, first scan, end scan) of the simulator, a
#: straight stretch over the hill. The hidden test drives through a town generated from the
#: course secret (odolib.sim.drives.lidar_drive; course/hidden/m03.py).
LIDAR_SEGMENTS = {"basic": ("campus-drive", 100, 160)}
#: Segment lengths [m] of the KITTI-style drift on these ~50 m sub-sequences, first frames every 5.
DRIFT_LENGTHS = (10.0, 20.0, 30.0, 40.0)
DRIFT_STEP = 5
#: The accuracy goal: drift <= RATIO x KISS-ICP's + SLACK percentage points.
DRIFT_RATIO = 1.5
DRIFT_SLACK = 0.1


def segment_drift(gt, est) -> float:
    """KITTI-style relative translation error [%] over DRIFT_LENGTHS (first frames every
    DRIFT_STEP) of (N,4,4) poses, both in the first scan's frame."""
    from ...metrics import kitti_drift
    return kitti_drift(gt, est, lengths=DRIFT_LENGTHS, step=DRIFT_STEP).trans_pct


@functools.lru_cache(maxsize=2)
def _segment(group: str):
    from ...sim.sequences import load_sequence
    name, first, end = LIDAR_SEGMENTS[group]
    lidar = load_sequence(name).lidar
    scans = tuple(lidar.points(i) for i in range(first, end))
    for s in scans:
        s.flags.writeable = False
    gt = lidar.lidar_poses.poses[first:end]
    gt = g.invert_pose(gt[0]) @ gt
    gt.flags.writeable = False
    return scans, gt


def lidar_segment(group: str = "basic") -> tuple[list, np.ndarray]:
    """The scans (a list of (M,3) float arrays in the LiDAR frame [m]) and the ground-truth poses
    T_0_k (N,4,4) of the public graded sub-sequence (``group``: "basic")."""
    if group not in LIDAR_SEGMENTS:
        raise ValueError(f"group: expected one of {sorted(LIDAR_SEGMENTS)}, got {group!r}")
    scans, gt = _segment(group)
    return [s.copy() for s in scans], gt.copy()


def kiss_icp_poses(scans) -> np.ndarray:
    """KISS-ICP's poses on a list of scans (``odolib.lidar_odometry.kiss_icp_odometry``)."""
    from ...lidar_odometry import kiss_icp_odometry
    return kiss_icp_odometry(scans)


def _kiss_cache_file(group: str):
    import hashlib
    import json
    try:
        import kiss_icp
        from ...sim.sequences import sequence_path
        name, first, end = LIDAR_SEGMENTS[group]
        stamp = (sequence_path(name) / ".odolib-sequence.json").read_text()
        key = json.dumps([stamp, first, end, getattr(kiss_icp, "__version__", "?"), DRIFT_LENGTHS, DRIFT_STEP])
        digest = hashlib.sha1(key.encode()).hexdigest()[:16]
        return sequence_path(name).parent / ".grading-cache" / f"m03-kiss-{name}-{first}-{end}-{digest}.json"
    except Exception:
        return None


@functools.lru_cache(maxsize=2)
def kiss_icp_drift(group: str) -> float:
    """KISS-ICP's drift [%] on the public sub-sequence of ``group`` (cached in memory and, where
    the data folder is writable, next to the sequence)."""
    import json
    path = _kiss_cache_file(group)
    if path is not None and path.is_file():
        try:
            return float(json.loads(path.read_text())["drift_pct"])
        except (OSError, ValueError, KeyError):
            pass
    scans, gt = _segment(group)
    drift = segment_drift(gt, kiss_icp_poses(scans))
    if path is not None:
        try:
            path.parent.mkdir(exist_ok=True)
            tmp = path.with_suffix(".tmp")
            tmp.write_text(json.dumps({"drift_pct": drift}))
            tmp.replace(path)
        except OSError:
            pass        # a read-only data folder (the grading sandbox): recompute next time
    return drift


def held_back_drive(seed: int, cache_dir) -> tuple[list, np.ndarray, float, str]:
    """A drive of :func:`odolib.sim.drives.lidar_drive` with KISS-ICP's drift on it, cached in
    ``cache_dir`` (the grader's own folder): (scans, T_0_k (N,4,4), KISS-ICP drift [%], words)."""
    import json
    from pathlib import Path

    from ...sim.drives import DRIVE_VERSION, lidar_drive
    folder = Path(cache_dir)
    path = folder / f"m03-drive-{int(seed)}-v{DRIVE_VERSION}.npz"
    if path.is_file():
        with np.load(path, allow_pickle=False) as data:
            points, counts = data["points"], data["counts"]
            meta = json.loads(str(data["meta"]))
            scans = [p.astype(np.float64) for p in np.split(points, np.cumsum(counts)[:-1])]
            return scans, data["poses"].copy(), float(meta["kiss_drift"]), meta["description"]
    drive = lidar_drive(int(seed), workers=2)
    kiss = segment_drift(drive.poses, kiss_icp_poses(drive.scans))
    folder.mkdir(parents=True, exist_ok=True)
    tmp = folder / f".{path.name}.{np.random.default_rng().integers(1 << 30)}.tmp.npz"
    np.savez(tmp, points=np.concatenate(drive.scans).astype(np.float32),
             counts=np.array([len(s) for s in drive.scans]), poses=drive.poses,
             meta=json.dumps({"kiss_drift": kiss, "description": drive.description}))
    tmp.replace(path)
    return held_back_drive(seed, cache_dir)


def warm_cache() -> None:
    """Compute and store KISS-ICP's drift on the public graded segment (``odolib.autograde.warm``)."""
    for group in LIDAR_SEGMENTS:
        kiss_icp_drift(group)


def _lo_verify(gt: np.ndarray, kiss: float):
    def verify(got):
        n = len(gt)
        arr, problem = result_array(got)
        if problem:
            return problem
        if arr.shape != (n, 4, 4):
            if arr.shape == (n - 1, 4, 4):
                return f"shape {arr.shape}: one pose per scan is expected ({n}), the first being the identity"
            return f"shape {arr.shape} instead of ({n}, 4, 4): one (4,4) pose T_0_k per scan"
        if not np.all(np.isfinite(arr)):
            k = int(np.argmax(~np.all(np.isfinite(arr), axis=(1, 2))))
            return f"pose {k} contains NaN or infinite values"
        if not np.allclose(arr[:, 3], [0, 0, 0, 1], atol=1e-9):
            return "every pose needs the last row [0, 0, 0, 1]"
        if np.abs(arr[0] - np.eye(4)).max() > 1e-6:
            return ("the first pose is not the identity: the poses are those of the scans in the "
                    "first scan's frame, T_0_k, so T_0_0 = I")
        R = arr[:, :3, :3]
        ortho = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max()
        if ortho > 1e-5 or np.any(np.linalg.det(R) < 0):
            return f"the rotation blocks are not rotations (max |RᵀR − I| = {ortho:.2g} or det < 0)"
        mine = segment_drift(gt, arr)
        limit = DRIFT_RATIO * kiss + DRIFT_SLACK
        print(f"  lidar_odometry on {n} scans: drift {mine:.3f} % (KISS-ICP {kiss:.3f} %, limit {limit:.3f} %)")
        if mine <= limit:
            return None
        hint = ""
        inv = segment_drift(gt, g.invert_pose(arr))
        if inv < 0.5 * mine:
            hint = " Your poses look inverted: return T_0_k (scan k into the first frame), not T_k_0."
        else:
            steps = np.linalg.norm(np.diff(arr[:, :3, 3], axis=0), axis=1).sum()
            true = np.linalg.norm(np.diff(gt[:, :3, 3], axis=0), axis=1).sum()
            if steps < 0.8 * true:
                hint = (f" Your trajectory is {steps:.1f} m long, the true one {true:.1f} m: it "
                        f"undershoots (check the prediction, the threshold and the map update).")
        return (f"drift {mine:.3f} % over {DRIFT_LENGTHS[0]:g}-{DRIFT_LENGTHS[-1]:g} m segments is above "
                f"the limit {limit:.3f} % ({DRIFT_RATIO:g} x KISS-ICP's {kiss:.3f} % + {DRIFT_SLACK:g}); "
                f"end-point error {np.linalg.norm(arr[-1, :3, 3] - gt[-1, :3, 3]):.2f} m.{hint}")
    return verify


def lidar_case(description: str, scans, gt: np.ndarray, kiss: float) -> Case:
    """The case of ``lidar_odometry`` on ``scans`` (ground truth and KISS-ICP's drift stay here)."""
    return Case(description, (Scans(scans),), verify=_lo_verify(np.asarray(gt), kiss))


def _lo_basic(rng):
    name, first, end = LIDAR_SEGMENTS["basic"]
    scans, gt = _segment("basic")
    return [lidar_case(f"{end - first} scans of {name} (scans {first}-{end - 1}): a straight street over "
                       f"the hill at up to 40 km/h", list(scans), gt, kiss_icp_drift("basic"))]


def _lo_reference(scans):
    from ...lidar_odometry import lidar_odometry
    return lidar_odometry(scans)


register(Exercise(
    id="m03.lidar_odometry", function="lidar_odometry", reference=_lo_reference,
    signature="lidar_odometry(scans, ...) -> (N,4,4) poses T_0_k",
    groups={"basic": _lo_basic},
    mistakes=[],
    policy=policy(modules=REFERENCE, jobs=["point cloud registration", "voxel filters"]),
    time_limit=120.0,
))


# ============================================================================================
# deskew_scan: motion compensation of a sweep to a stated reference time
# ============================================================================================

#: The words of the stub's docstring that state the behaviours some cases check (Case.rule).
DS_ANY_ORDER = "in any order"
DS_SPAN = "their span need not equal dt"
DS_T_REF = "inside the sweep or not"
DS_PURE = "a pure translation, R = I, is fine"
DS_AT_REF = "a point with t_i = t_ref stays as it is"
DS_POINTS = "points is not (N,3)"
DS_TIMES = "times does not hold one time per point"
DS_DELTA = "delta_T is not (4,4)"
DS_DT = "dt <= 0"


def _ds_rows(phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R, J) (N,3,3) of the rotation vectors ``phi`` (N,3): Rodrigues and the left Jacobian of
    SO(3), with their Taylor series near 0 (the mistake models' own exponential)."""
    theta = np.linalg.norm(phi, axis=1)
    small = theta < 1e-6
    th = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta**2 / 6.0, np.sin(th) / th)
    b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(th)) / th**2)
    c = np.where(small, 1.0 / 6.0 - theta**2 / 120.0, (th - np.sin(th)) / th**3)
    K = np.zeros((len(phi), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -phi[:, 2], phi[:, 1], -phi[:, 0]
    K = K - K.transpose(0, 2, 1)
    K2 = K @ K
    eye = np.eye(3)
    return (eye + a[:, None, None] * K + b[:, None, None] * K2,
            eye + b[:, None, None] * K + c[:, None, None] * K2)


def _ds_parts(points, times, delta_T, dt, t_ref):
    """P (N,3), s = t_i - t_ref (N,), the twist (v, w) per second, delta_T's (R, t)."""
    P = np.asarray(points, dtype=float)
    s = np.asarray(times, dtype=float) - float(t_ref)
    D = np.asarray(delta_T, dtype=float)
    xi = g.se3_log(D) / float(dt)
    return P, s, xi[:3], xi[3:], D


def _ds_variant(points, times, delta_T, dt, t_ref, how: str):
    """deskew_scan with one slip ``how`` (the mistake models that the reference cannot express
    with changed arguments)."""
    deskew_scan(points, times, delta_T, dt, t_ref)              # the same ValueErrors as the reference
    P, s, v, w, D = _ds_parts(points, times, delta_T, dt, t_ref)
    R, J = _ds_rows(s[:, None] * w)
    rotated = np.einsum("nij,nj->ni", R, P)
    moved = np.einsum("nij,nj->ni", J, s[:, None] * v)          # the translation of exp(s xi)
    if how == "rotation only":
        return rotated
    if how == "translation only":
        return P + moved
    if how == "decoupled":                                      # LOAM: rotation and translation apart
        return rotated + (s / float(dt))[:, None] * D[:3, 3]
    if how == "no jacobian":                                    # t(s) = s v
        return rotated + s[:, None] * v
    if how == "transposed":                                     # R(s)^T p + t(s)
        return np.einsum("nji,nj->ni", R, P) + moved
    if how == "whole delta":                                    # the whole delta_T for every point
        return P @ D[:3, :3].T + D[:3, 3]
    raise ValueError(how)


def _ds_span(points, times, delta_T, dt, t_ref, end=False):
    """KISS-ICP's normalisation: times mapped to [0, 1] by their own min and max, the motion
    over them taken to be delta_T (its log not divided by dt); ``end``: deskewed to s = 1."""
    t = np.asarray(times, dtype=float)
    lo, span = t.min(), t.max() - t.min()
    return deskew_scan(points, (t - lo) / span, delta_T, 1.0, 1.0 if end else (float(t_ref) - lo) / span)


def _ds_rigid(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, float]:
    """The rigid motion T (4,4) with B ~ A R^T + t (m02's Umeyama) and the largest residual [m]."""
    R, t, _ = umeyama(A, B)
    return g.se3(R, t), float(np.abs(A @ R.T + t - B).max())


def _ds_other_time(got, exp, case) -> str | None:
    """The expected points all moved by one rigid motion exp(c xi): deskewed to the time
    t_ref - c instead of t_ref (which one, in words)."""
    try:
        G, E = np.asarray(got, dtype=float), np.asarray(exp, dtype=float)
        points, times, delta_T, dt, t_ref = case.args[:5]
    except (TypeError, ValueError):
        return None
    if G.shape != E.shape or G.ndim != 2 or len(G) < 3 or not np.all(np.isfinite(G)):
        return None
    A, resid = _ds_rigid(E, G)
    if resid > 1e-6 + 1e-9 * np.abs(E).max():
        return None
    a = g.se3_log(A)
    xi = g.se3_log(np.asarray(delta_T, dtype=float)) / float(dt)
    c = float(a @ xi / (xi @ xi))
    if np.linalg.norm(a - c * xi) > 1e-6 * (1.0 + np.linalg.norm(a)) or abs(c) < 1e-9:
        return None
    t = np.asarray(times, dtype=float)
    wrong = float(t_ref) - c
    names = [(t.min(), "the start of the sweep, min(times)"), (t.max(), "the end of the sweep, max(times)"),
             (float(t[0]), "times[0], the first entry of times (which is not the earliest: times are not sorted)"),
             (float(t[-1]), "times[-1], the last entry of times (which is not the latest: times are not sorted)"),
             (t.mean(), "the mean of the times"), (0.5 * (t.min() + t.max()), "the middle of the sweep"),
             (0.0, "t = 0"), (float(t_ref) + float(dt), "t_ref + dt"), (float(t_ref) - float(dt), "t_ref - dt")]
    which = next((words for value, words in names if abs(value - wrong) <= 1e-6 * (1.0 + abs(value))), None)
    return (f"your points are the expected ones all moved by one rigid motion, exp({c:.6g} s · ξ): they are in the "
            f"sensor frame at t = {wrong:.6g} s" + (f" ({which})" if which else "") + f", not at t_ref = "
            f"{float(t_ref):.6g} s. The offset of point i is t_i − t_ref, with the t_ref passed in")


def _ds_other_twist(got, exp, case) -> str | None:
    """Points that are exactly exp(s_i ξ') p_i for a constant twist ξ' other than
    log(delta_T) / dt (fitted by least squares): the logarithm of delta_T is wrong (which part)."""
    from scipy.optimize import least_squares
    try:
        G = np.asarray(got, dtype=float)
        points, times, delta_T, dt, t_ref = case.args[:5]
        P = np.asarray(points, dtype=float)
        s = np.asarray(times, dtype=float) - float(t_ref)
        xi = g.se3_log(np.asarray(delta_T, dtype=float)) / float(dt)
    except (TypeError, ValueError):
        return None
    if G.shape != P.shape or len(P) < 6 or not np.all(np.isfinite(G)) or np.ptp(s) == 0:
        return None

    def residuals(x):
        R, J = _ds_rows(s[:, None] * x[3:])
        return (np.einsum("nij,nj->ni", R, P) + np.einsum("nij,nj->ni", J, s[:, None] * x[:3]) - G).ravel()

    tol = 1e-6 + 1e-9 * np.abs(G).max()
    for signs in itertools.product((1.0, -1.0), repeat=3):
        fit = least_squares(residuals, np.concatenate([xi[:3], np.array(signs) * xi[3:]]), method="lm",
                            xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=600)
        if np.abs(fit.fun).max() <= tol:
            break
    else:
        return None
    x = fit.x
    fmt = lambda a: np.array2string(a, precision=4, suppress_small=True)
    rot_ok = np.allclose(x[3:], xi[3:], atol=1e-6, rtol=1e-6)
    part = ("ω is right, v is not: check ρ = J(φ)⁻¹ t of the logarithm (J the left Jacobian at φ = log R)"
            if rot_ok else "ω is wrong: check the rotation vector of the logarithm, φ = θ / (2 sin θ) · "
            "(R − Rᵀ)^∨ with (R − Rᵀ)^∨ = (R[2,1] − R[1,2], R[0,2] − R[2,0], R[1,0] − R[0,1]) and θ = "
            "atan2(|(R − Rᵀ)^∨| / 2, (tr R − 1) / 2), the division by dt, and the entries and signs of the "
            "cross-product matrix [φ]×")
    return (f"your points are exactly exp((t_i − t_ref) ξ') p_i for a constant twist, but another one: ξ' = (v "
            f"{fmt(x[:3])} m/s, ω {fmt(x[3:])} rad/s) instead of ξ = log(delta_T) / dt = (v {fmt(xi[:3])}, ω "
            f"{fmt(xi[3:])}); {part}")


def _ds_unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def ds_sweep(rng, n: int, t0: float, duration: float) -> tuple[np.ndarray, np.ndarray]:
    """A spinning LiDAR's sweep: n points at 3-40 m, elevations -15..15°, each column's firing
    time t0 + duration (azimuth + π) / 2π, sorted by time: (points (n,3) [m], times (n,) [s])."""
    az = np.sort(rng.uniform(-np.pi, np.pi, n))
    el = np.radians(rng.uniform(-15.0, 15.0, n))
    r = rng.uniform(3.0, 40.0, n)
    points = r[:, None] * np.column_stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    return points, t0 + duration * (az + np.pi) / (2.0 * np.pi)


def ds_drive(speed: float, yaw_rate: float, dt: float, rng=None) -> np.ndarray:
    """delta_T (4,4) of a car at ``speed`` [m/s] and ``yaw_rate`` [rad/s] over ``dt`` [s] (with
    ``rng``: a little side slip, heave, roll and pitch rate too)."""
    wobble = np.zeros(4) if rng is None else rng.normal(0.0, [0.3, 0.1, 0.05, 0.05])
    xi = np.array([speed, wobble[0], wobble[1], wobble[2], wobble[3], yaw_rate])
    return g.se3_exp(xi * dt)


def ds_case(description: str, points, times, delta_T, dt: float, t_ref: float, **extra) -> Case:
    return Case(description, (points, times, delta_T, float(dt), float(t_ref)), **extra)


def _ds_basic(rng):
    four = np.array([[10.0, 0.0, 0.0], [0.0, 10.0, 0.0], [-10.0, 0.0, 0.0], [0.0, -10.0, 0.0]])
    forward = g.se3(np.eye(3), [1.0, 0.0, 0.0])
    points, times = ds_sweep(rng, 300, 12.0, 0.1)
    car = ds_drive(10.0, 0.5, 0.1)
    turn = g.se3(g.so3_exp(np.radians(120.0) * _ds_unit([0.3, -0.2, 1.0])), [2.0, 1.0, 0.5])
    big, big_times = ds_sweep(rng, 200, 3.0, 1.0)
    half, half_times = ds_sweep(rng, 200, 40.0, 0.05)
    return [
        ds_case("hand-checkable: a pure translation of 1 m along x in dt = 0.1 s (10 m/s), four points fired at "
                "t = 2.0, 2.01, 2.05, 2.08 s, t_ref = 2.05 s: point i moves by (t_i − t_ref) · 10 m/s along x "
                "(by −0.5, −0.4, 0 and +0.3 m)", four, np.array([2.0, 2.01, 2.05, 2.08]), forward, 0.1, 2.05),
        ds_case("a 10 Hz sweep of 300 points from t = 12.0 s to 12.1 s, the car at 10 m/s turning at 0.5 rad/s "
                "(delta_T over dt = 0.1 s), deskewed to the end of the sweep (t_ref = 12.1 s, KISS-ICP's choice)",
                points, times, car, 0.1, 12.1),
        ds_case("the same sweep deskewed to t_ref = 12.03 s (30 % into the sweep: neither its start, middle nor end)",
                points, times, car, 0.1, 12.03),
        ds_case("a sharp turn: delta_T turns by 120° about a tilted axis and moves 2.3 m in dt = 1 s, a 1 s sweep "
                "from t = 3 s, t_ref = 3.25 s (rotation and translation move together: the SE(3) exponential)",
                big, big_times, turn, 1.0, 3.25),
        ds_case("half a sweep: the times span 0.05 s (t = 40.0 to 40.05 s), delta_T is the motion over dt = 0.1 s, "
                "t_ref = 40.02 s", half, half_times, ds_drive(12.0, -0.6, 0.1), 0.1, 40.02, rule=DS_SPAN),
    ]


def _ds_reference(points, times, delta_T, dt, t_ref):
    return deskew_scan(points, times, delta_T, dt, t_ref)


register(Exercise(
    id="m03.deskew_scan", function="deskew_scan", reference=_ds_reference,
    signature="deskew_scan(points, times, delta_T, dt, t_ref) -> (N,3)",
    groups={"basic": _ds_basic},
    compare=lambda got, exp: compare_arrays(got, exp, atol=1e-6, rtol=1e-9),
    mistakes=[
        Mistake("the points are deskewed to the start of the sweep (min(times)), not to t_ref: the offset of point "
                "i is t_i − t_ref, with the t_ref passed in (the output is in the sensor frame at t_ref).",
                wrong=lambda p, t, D, dt, t_ref: deskew_scan(p, t, D, dt, float(np.min(t)))),
        Mistake("the points are deskewed to the end of the sweep (max(times), KISS-ICP's choice), not to t_ref: "
                "the offset of point i is t_i − t_ref, with the t_ref passed in.",
                wrong=lambda p, t, D, dt, t_ref: deskew_scan(p, t, D, dt, float(np.max(t)))),
        Mistake("the times are used as they are (exp(t_i ξ) instead of exp((t_i − t_ref) ξ)): the points are "
                "deskewed to time 0, not to t_ref; subtract t_ref from every time.",
                wrong=lambda p, t, D, dt, t_ref: deskew_scan(p, t, D, dt, 0.0)),
        Mistake("the points are deskewed to the mean of the times, not to t_ref: the offset of point i is "
                "t_i − t_ref, with the t_ref passed in.",
                wrong=lambda p, t, D, dt, t_ref: deskew_scan(p, t, D, dt, float(np.mean(t)))),
        Mistake("the points are deskewed to the middle of the sweep ((min + max) / 2 of the times), not to t_ref: "
                "the offset of point i is t_i − t_ref, with the t_ref passed in.",
                wrong=lambda p, t, D, dt, t_ref: deskew_scan(p, t, D, dt, 0.5 * float(np.min(t) + np.max(t)))),
        Mistake("the motion goes the wrong way: your points are moved by exp(−(t_i − t_ref) ξ), the inverse of "
                "exp((t_i − t_ref) ξ) -- the sign of t_i − t_ref is flipped, or the inverse transform "
                "Rᵀ (p − t) is applied -- so the distortion is doubled instead of removed. The point seen at t_i "
                "is at T(t_ref)⁻¹ T(t_i) p_i = exp((t_i − t_ref) ξ) p_i in the frame at t_ref.",
                wrong=lambda p, t, D, dt, t_ref: deskew_scan(p, 2.0 * t_ref - np.asarray(t, float), D, dt, t_ref)),
        Mistake("the twist is not divided by dt: ξ = log(delta_T) / dt is the velocity per second (delta_T is "
                "the motion over dt seconds, the times are in seconds).",
                wrong=lambda p, t, D, dt, t_ref: deskew_scan(p, t, D, 1.0, t_ref)),
        Mistake("the twist is multiplied by dt instead of divided by it: ξ = log(delta_T) / dt.",
                wrong=lambda p, t, D, dt, t_ref: deskew_scan(p, t, D, 1.0 / dt, t_ref)),
        Mistake("the times are normalised by their own span ((t_i − min) / (max − min), as KISS-ICP does) and "
                "delta_T is taken as the motion over that span: here delta_T is the motion over dt, which need "
                "not be the span of the times; use (t_i − t_ref) in seconds and ξ = log(delta_T) / dt.",
                wrong=_ds_span),
        Mistake("the times are normalised by their own span and the points deskewed to its end (KISS-ICP's "
                "exp((s_i − 1) log(delta_T))): here delta_T is the motion over dt, which need not be the span of "
                "the times, and the output is in the frame at t_ref; use exp((t_i − t_ref) log(delta_T) / dt).",
                wrong=lambda p, t, D, dt, t_ref: _ds_span(p, t, D, dt, t_ref, end=True)),
        Mistake("only the rotation of exp((t_i − t_ref) ξ) is applied: the sensor also translates during the "
                "sweep, p* = R(s) p + t(s).",
                wrong=lambda p, t, D, dt, t_ref: _ds_variant(p, t, D, dt, t_ref, "rotation only")),
        Mistake("only the translation of exp((t_i − t_ref) ξ) is applied: the sensor also turns during the "
                "sweep, so the points must be rotated too, p* = R(s) p + t(s).",
                wrong=lambda p, t, D, dt, t_ref: _ds_variant(p, t, D, dt, t_ref, "translation only")),
        Mistake("rotation and translation are interpolated separately (the rotation by exp(s ω), the translation "
                "as the fraction s / dt of delta_T's, as LOAM does): under a constant twist the translation of "
                "exp(s ξ) is J(s ω) s v, which differs from (s / dt) t when the sensor turns; use the SE(3) "
                "exponential of s ξ.",
                wrong=lambda p, t, D, dt, t_ref: _ds_variant(p, t, D, dt, t_ref, "decoupled")),
        Mistake("the translation is s v, without the left Jacobian: the translation of exp(s ξ) is J(s ω) s v "
                "with J = I + (1 − cos θ)/θ² [φ]× + (θ − sin θ)/θ³ [φ]×², φ = s ω.",
                wrong=lambda p, t, D, dt, t_ref: _ds_variant(p, t, D, dt, t_ref, "no jacobian")),
        Mistake("the rotation is applied transposed (R(s)ᵀ p + t(s)): p* = R(s) p + t(s), in numpy "
                "with row points p @ R.T.", wrong=lambda p, t, D, dt, t_ref: _ds_variant(p, t, D, dt, t_ref, "transposed")),
        Mistake("the whole delta_T is applied to every point: each point needs its own share of the motion, "
                "exp((t_i − t_ref) ξ) with ξ = log(delta_T) / dt.",
                wrong=lambda p, t, D, dt, t_ref: _ds_variant(p, t, D, dt, t_ref, "whole delta")),
        Mistake("(deskewed to another time)", detect=_ds_other_time),
        Mistake("(another twist)", detect=_ds_other_twist),
    ],
    policy=policy(modules=REFERENCE, jobs=["motion compensation"]),
    time_limit=20.0,
))
