"""Trajectory error metrics.

Definitions follow Sturm et al., "A Benchmark for the Evaluation of RGB-D SLAM Systems"
(IROS 2012) and evo's ``metrics.py``; the KITTI drift follows Geiger et al. (CVPR 2012).

* :func:`relative_pose_error` -- translation RPE over every (i, i+delta) pair (graded in m00).
* :func:`ate` -- absolute trajectory error after an alignment (none / se3 / sim3 / origin).
* :func:`rpe` -- relative pose error, translation [m] and rotation [rad], delta in frames or m.
* :func:`kitti_drift` -- the KITTI devkit's relative translation [%] and rotation [deg/m] error.

All of them compare pose i of the ground truth with pose i of the estimate: associate the
timestamps first (:func:`odolib.trajectory.associate`, or :func:`odolib.evaluation.evaluate`).
Rotation errors are in radians; the result objects offer degrees where they print.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .alignment import umeyama
from .geometry import invert_pose
from .trajectory import Trajectory
from .validation import as_array, as_points, as_poses, same_length

__all__ = [
    "relative_pose_error", "ate", "rpe", "kitti_drift",
    "path_length", "segment_lengths", "ATEResult", "RPEResult", "DriftResult", "ErrorStats", "ALIGNMENTS",
    "KITTI_LENGTHS",
]


def relative_pose_error(T_gt, T_est, delta: int = 1) -> np.ndarray:
    """Translation part [m] of the relative pose error over ``delta`` frames.

    T_gt, T_est: (N,4,4) or (N,3,3) poses ``T_w_i`` of the same N instants (ground truth, estimate).
    delta: frame offset d >= 1.

    ``E_i = (G_i^-1 G_{i+d})^-1 (P_i^-1 P_{i+d})`` for i = 0 .. N-d-1, returns ``|trans(E_i)|``
    with shape (N-d,). The motion *between* two instants is compared, so a constant offset or
    an error made once and carried along contributes only where it is made.
    """
    T_gt = np.asarray(T_gt, dtype=float)
    size = T_gt.shape[-1] if T_gt.ndim == 3 else 4
    G = as_poses("T_gt", T_gt, size=size)
    P = as_poses("T_est", T_est, size=size)
    same_length(T_gt=G, T_est=P)
    if int(delta) != delta or delta < 1:
        raise ValueError(f"delta: expected an integer >= 1, got {delta!r}")
    delta = int(delta)
    if delta >= len(G):
        raise ValueError(f"delta: {delta} must be smaller than the number of poses ({len(G)})")
    rel_gt = invert_pose(G[:-delta]) @ G[delta:]
    rel_est = invert_pose(P[:-delta]) @ P[delta:]
    E = invert_pose(rel_gt) @ rel_est
    return np.linalg.norm(E[:, : size - 1, size - 1], axis=1)


# --------------------------------------------------------------------------------------------
# Shared pieces: inputs, statistics, rotation angles, alignment
# --------------------------------------------------------------------------------------------

ALIGNMENTS = ("none", "se3", "sim3", "origin")


@dataclass(frozen=True)
class ErrorStats:
    """Summary of an error array: ``rmse = sqrt(mean(e^2))``, mean, median, ``std`` (population
    standard deviation, ``numpy.std``), min, max, and the number of errors ``count``."""

    rmse: float
    mean: float
    median: float
    std: float
    min: float
    max: float
    count: int

    @classmethod
    def of(cls, errors: np.ndarray) -> "ErrorStats":
        e = np.asarray(errors, dtype=float)
        if e.size == 0:
            raise ValueError("errors: no values to summarise")
        return cls(rmse=float(np.sqrt(np.mean(e * e))), mean=float(np.mean(e)),
                   median=float(np.median(e)), std=float(np.std(e)), min=float(np.min(e)),
                   max=float(np.max(e)), count=int(e.size))

    def scaled(self, factor: float) -> "ErrorStats":
        """The same statistics in another unit (e.g. ``np.degrees(1.0)`` for rad -> deg)."""
        f = float(factor)
        return ErrorStats(self.rmse * f, self.mean * f, self.median * f, self.std * f,
                          self.min * f, self.max * f, self.count)


def _as_pose_stack(name: str, value) -> np.ndarray:
    """A Trajectory, (N,4,4) poses or (N,3) positions (identity rotations) -> (N,4,4) poses."""
    if isinstance(value, Trajectory):
        return value.poses
    arr = np.asarray(value, dtype=float) if not isinstance(value, np.ndarray) else value
    if arr.ndim == 2 and arr.shape[1] == 3:
        xyz = as_points(name, arr)
        P = np.tile(np.eye(4), (len(xyz), 1, 1))
        P[:, :3, 3] = xyz
        return P
    if arr.ndim == 3:
        return as_poses(name, arr, size=4)
    raise ValueError(f"{name}: expected a Trajectory, (N,4,4) poses or (N,3) positions, got shape "
                     f"{arr.shape}")


def _pair_inputs(gt, est, min_count: int = 1) -> tuple[np.ndarray, np.ndarray]:
    G = _as_pose_stack("gt", gt)
    P = _as_pose_stack("est", est)
    if len(G) != len(P):
        raise ValueError(f"gt and est: mismatched lengths ({len(G)} and {len(P)} poses); the "
                         f"metrics compare pose i with pose i -- associate the timestamps first "
                         f"(odolib.trajectory.associate or odolib.evaluation.evaluate)")
    if len(G) < min_count:
        raise ValueError(f"gt: needs at least {min_count} poses, got {len(G)}")
    return G, P


def _rotation_angles(R: np.ndarray) -> np.ndarray:
    """(N,3,3) rotations -> (N,) angles [rad] in [0, pi]:
    ``theta = atan2(|vee(R - R^T)| / 2, (tr R - 1) / 2)``, accurate for small and large angles
    (the arccos of the trace alone loses half the digits near 0)."""
    w = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=1)
    return np.arctan2(0.5 * np.linalg.norm(w, axis=1), 0.5 * (np.trace(R, axis1=1, axis2=2) - 1.0))


def _align(G: np.ndarray, P: np.ndarray, align: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Aligned copy of the estimate P onto G, and the alignment (R, t, s).

    none: identity. se3 / sim3: Umeyama on the positions, ``p' = s R p + t``, ``R_i' = R R_i``.
    origin: ``T = G_0 P_0^-1`` applied to every pose, so the first poses coincide (evo's
    ``--align_origin``).
    """
    if align not in ALIGNMENTS:
        raise ValueError(f"align: unknown {align!r}; use one of {ALIGNMENTS}")
    if align == "none":
        return P.copy(), np.eye(3), np.zeros(3), 1.0
    if align == "origin":
        T = G[0] @ invert_pose(P[0])
        R, t, s = T[:3, :3], T[:3, 3], 1.0
    else:
        R, t, s = umeyama(P[:, :3, 3], G[:, :3, 3], with_scale=(align == "sim3"))
    A = np.empty_like(P)
    A[:, :3, :3] = R @ P[:, :3, :3]
    A[:, :3, 3] = s * P[:, :3, 3] @ R.T + t
    A[:, 3] = P[:, 3]
    return A, R, t, s


# --------------------------------------------------------------------------------------------
# ATE
# --------------------------------------------------------------------------------------------

@dataclass(eq=False)
class ATEResult:
    """Absolute trajectory error. ``errors`` [m] are the position errors, ``rot_errors`` [rad] the
    rotation angles of ``E_i``; ``rmse ... max`` summarise ``errors``, ``rot`` summarises
    ``rot_errors``; ``aligned`` (N,4,4) is the aligned estimate; the estimate was mapped by
    ``p -> s R p + t`` (align = "origin": ``T = G_0 P_0^-1``, s = 1)."""

    rmse: float
    mean: float
    median: float
    std: float
    min: float
    max: float
    errors: np.ndarray
    rot_errors: np.ndarray
    rot: ErrorStats
    aligned: np.ndarray
    R: np.ndarray
    t: np.ndarray
    s: float
    align: str

    @property
    def stats(self) -> ErrorStats:
        """The translation statistics as an ErrorStats [m]."""
        return ErrorStats(self.rmse, self.mean, self.median, self.std, self.min, self.max,
                          len(self.errors))


def ate(gt, est, align: str = "se3") -> ATEResult:
    """Absolute trajectory error after aligning the estimate onto the ground truth.

    gt: Trajectory, (N,4,4) poses ``T_w_b`` or (N,3) positions [m] of the ground truth.
    est: the estimate at the same N instants (associate timestamps first), same kinds.
    align: "none" (compare as given), "se3" (Umeyama rigid fit of the positions), "sim3"
        (Umeyama with scale, for monocular estimates), "origin" (map the first estimated pose
        onto the first ground-truth pose).

    With the aligned estimate ``P_i' = S P_i`` (S the alignment, a Sim(3)), the error pose is
    ``E_i = P_i'^-1 G_i`` (evo's APE, after Kuemmerle et al., Auton. Robots 27, 2009), and
    ``errors[i] = |trans(P_i') - trans(G_i)|`` [m], ``rot_errors[i] = angle(rot(E_i))`` [rad];
    ``rmse = sqrt(1/N sum errors_i^2)`` is the ATE of Sturm et al. (IROS 2012, eq. 3).
    Equal to ``evo_ape -a`` (se3), ``-as`` (sim3), ``--align_origin`` and no flag (none).
    """
    G, P = _pair_inputs(gt, est, min_count=1)
    A, R, t, s = _align(G, P, align)
    errors = np.linalg.norm(A[:, :3, 3] - G[:, :3, 3], axis=1)
    rot_errors = _rotation_angles(np.transpose(A[:, :3, :3], (0, 2, 1)) @ G[:, :3, :3])
    st = ErrorStats.of(errors)
    return ATEResult(st.rmse, st.mean, st.median, st.std, st.min, st.max, errors, rot_errors,
                     ErrorStats.of(rot_errors), A, R, t, s, align)


# --------------------------------------------------------------------------------------------
# RPE
# --------------------------------------------------------------------------------------------

@dataclass(eq=False)
class RPEResult:
    """Relative pose error over the index pairs ``pairs`` (K,2) = (i, j).

    trans_errors: (K,) |trans(E_k)| [m]; rot_errors: (K,) angle(rot(E_k)) [rad];
    trans: statistics of trans_errors [m]; rot: statistics of rot_errors [rad] (``rot_deg``
    in degrees); delta, unit, all_pairs: how the pairs were chosen.
    """

    trans_errors: np.ndarray
    rot_errors: np.ndarray
    trans: ErrorStats
    rot: ErrorStats
    pairs: np.ndarray
    delta: float
    unit: str
    all_pairs: bool

    @property
    def rot_deg(self) -> ErrorStats:
        """Rotation statistics in degrees."""
        return self.rot.scaled(np.degrees(1.0))

    @property
    def rmse(self) -> float:
        """RMSE of the translation errors [m]."""
        return self.trans.rmse


def _pairs_by_frames(n: int, delta: int, all_pairs: bool) -> np.ndarray:
    if all_pairs:
        i = np.arange(n - delta)
        return np.stack([i, i + delta], axis=1)
    ids = np.arange(0, n, delta)
    return np.stack([ids[:-1], ids[1:]], axis=1)


def _pairs_by_path(positions: np.ndarray, delta: float, all_pairs: bool, tol: float) -> np.ndarray:
    """Index pairs by ground-truth path length (evo's ``filter_pairs_by_path``).

    Consecutive: start at 0; j is the first index where the path length accumulated since i
    reaches ``>= delta``; then i = j. All pairs: for each i, the j > i whose path length from i is
    closest to delta (the first one on ties), kept if within ``tol`` of delta.
    """
    steps = np.linalg.norm(np.diff(positions, axis=0), axis=1)
    if not all_pairs:
        ids = [0]
        acc = 0.0
        for k, step in enumerate(steps, start=1):
            acc += float(step)
            if acc >= delta:
                ids.append(k)
                acc = 0.0
        ids = np.array(ids)
        return np.stack([ids[:-1], ids[1:]], axis=1)
    d = np.concatenate([[0.0], np.cumsum(steps)])
    margin = 1e-9 * max(1.0, float(d[-1])) + tol
    lo_all = np.searchsorted(d, d + delta - margin, side="left")
    hi_all = np.searchsorted(d, d + delta + margin, side="right") + 2
    out = []
    for i in range(len(d) - 1):
        lo = max(int(lo_all[i]), i + 1)
        hi = min(int(hi_all[i]), len(d))
        if lo >= hi:
            continue
        dev = np.abs(d[lo:hi] - d[i] - delta)
        c = int(np.argmin(dev))
        if dev[c] <= tol:
            out.append((i, lo + c))
    return np.array(out, dtype=int).reshape(-1, 2)


def rpe(gt, est, delta: float = 1, unit: str = "frames", all_pairs: bool = False,
        rel_delta_tol: float = 0.1, align: str = "none") -> RPEResult:
    """Relative pose error: the error of the motion between pose pairs (i, j).

    gt, est: Trajectory, (N,4,4) poses or (N,3) positions of the same N instants.
    delta: the pair distance, in frames (an integer >= 1) or in metres of ground-truth path.
    unit: "frames" or "m".
    all_pairs: False (default, as evo): consecutive, non-overlapping pairs; True: a pair from
        every index i (overlapping; for frames this is ``relative_pose_error``'s (i, i+delta)).
    rel_delta_tol: with unit "m" and all_pairs, a pair is kept when its path length is within
        ``rel_delta_tol * delta`` of delta (evo's ``--delta_tol``).
    align: alignment applied to the estimate first, as in :func:`ate` (only "sim3" changes the
        RPE, by fixing the scale of a monocular estimate; rigid alignments cancel out).

    ``E_ij = (G_i^-1 G_j)^-1 (P_i^-1 P_j)`` (Sturm et al., IROS 2012, eq. 1), trans_errors =
    ``|trans(E_ij)|`` [m], rot_errors = ``angle(rot(E_ij))`` [rad].

    Pairs (always chosen on the ground truth, evo's ``--pairs_from_reference``):

    * frames, consecutive: (0, d), (d, 2d), ... ; frames, all pairs: (i, i + d) for every i.
    * metres, consecutive: from i = 0, j is the first index at which the ground-truth path
      length accumulated since i reaches ``>= delta``; the next pair starts at j.
    * metres, all pairs: for every i, the j whose path length from i is closest to delta,
      kept when within ``rel_delta_tol * delta``.

    This is exactly ``evo.main_rpe.rpe(..., delta, delta_unit, all_pairs=..., rel_delta_tol=...,
    pairs_from_reference=True)`` with the translation_part and rotation_angle_rad relations.
    """
    G, P = _pair_inputs(gt, est, min_count=2)
    if unit not in ("frames", "m"):
        raise ValueError(f"unit: expected 'frames' or 'm', got {unit!r}")
    if not np.isfinite(delta) or delta <= 0:
        raise ValueError(f"delta: expected a positive number, got {delta!r}")
    if unit == "frames":
        if int(delta) != delta:
            raise ValueError(f"delta: must be an integer number of frames, got {delta!r}")
        delta = int(delta)
        if delta >= len(G):
            raise ValueError(f"delta: {delta} frames must be smaller than the number of poses "
                             f"({len(G)})")
        pairs = _pairs_by_frames(len(G), delta, all_pairs)
    else:
        delta = float(delta)
        pairs = _pairs_by_path(G[:, :3, 3], delta, all_pairs, rel_delta_tol * delta)
        if len(pairs) == 0:
            raise ValueError(f"delta: no pose pair {delta} m apart along the ground truth "
                             f"(path length {path_length(G):.3f} m); use a smaller delta")
    A = _align(G, P, align)[0] if align != "none" else P
    i, j = pairs[:, 0], pairs[:, 1]
    rel_gt = invert_pose(G[i]) @ G[j]
    rel_est = invert_pose(A[i]) @ A[j]
    E = invert_pose(rel_gt) @ rel_est
    trans_errors = np.linalg.norm(E[:, :3, 3], axis=1)
    rot_errors = _rotation_angles(E[:, :3, :3])
    return RPEResult(trans_errors, rot_errors, ErrorStats.of(trans_errors),
                     ErrorStats.of(rot_errors), pairs, delta, unit, bool(all_pairs))


# --------------------------------------------------------------------------------------------
# KITTI drift
# --------------------------------------------------------------------------------------------

KITTI_LENGTHS = (100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0)


def path_length(poses) -> float:
    """Length [m] of the path through the positions of a Trajectory, (N,4,4) poses or (N,3)
    positions: the sum of the distances between consecutive positions."""
    P = _as_pose_stack("poses", poses)
    return float(np.sum(np.linalg.norm(np.diff(P[:, :3, 3], axis=0), axis=1)))


def segment_lengths(path_length: float) -> tuple[float, ...]:
    """Drift segment lengths [m] for a ground-truth path of ``path_length`` metres: KITTI's
    100..800 m when the path is longer than 850 m, else eight equal steps of
    ``floor(path_length / 9)`` m (at least 1 m), so that even the longest segment fits a few
    times. Figures over shorter segments are not comparable with KITTI's: say so with them."""
    if not np.isfinite(path_length) or path_length <= 0:
        raise ValueError(f"path_length: expected a positive length [m], got {path_length!r}")
    if path_length > 850.0:
        return KITTI_LENGTHS
    step = max(1.0, float(np.floor(path_length / 9.0)))
    return tuple(step * k for k in range(1, 9))


@dataclass(eq=False)
class DriftResult:
    """KITTI odometry drift.

    trans_pct: mean relative translation error over all segments [%];
    rot_deg_per_m: mean relative rotation error over all segments [deg/m];
    lengths: (L,) the segment lengths [m]; trans_pct_per_length, rot_deg_per_m_per_length: (L,)
    the same means per length (NaN where the sequence has no segment of that length);
    counts: (L,) number of segments per length; segments: (K,4) rows
    ``(first frame, last frame, length [m], t_err/length)``, rot_err_per_m: (K,) [rad/m].
    """

    trans_pct: float
    rot_deg_per_m: float
    lengths: np.ndarray
    trans_pct_per_length: np.ndarray
    rot_deg_per_m_per_length: np.ndarray
    counts: np.ndarray
    segments: np.ndarray
    rot_err_per_m: np.ndarray


def kitti_drift(gt, est, lengths=KITTI_LENGTHS, step: int = 10) -> DriftResult:
    """Relative translation [%] and rotation [deg/m] error of the KITTI odometry benchmark.

    gt, est: Trajectory, (N,4,4) poses or (N,3) positions of the same N instants.
    lengths: segment lengths [m] of ground-truth path (KITTI: 100, 200, ..., 800 m). Short
        sequences (a lab robot, a hand-held camera) have no 100 m segment: pass shorter ones,
        e.g. ``lengths=(10, 20, ..., 80)`` or ``(1, 2, ..., 8)``, and say so with the numbers.
    step: a segment starts at every ``step``-th frame (the devkit: 10, one second of KITTI).

    For every first frame f = 0, step, 2 step, ... and every length L: the last frame l is the
    first index with ``dist[l] > dist[f] + L`` (dist: cumulative ground-truth path length;
    segments that run past the end are skipped); ``E = (P_f^-1 P_l)^-1 (G_f^-1 G_l)``,
    ``t_err = |trans(E)| / L``, ``r_err = arccos((tr(rot E) - 1) / 2) / L`` (clipped to [-1, 1]).
    trans_pct = 100 mean(t_err), rot_deg_per_m = mean(r_err) * 180 / pi, both averaged over all
    segments of all lengths, as ``evaluate_odometry.cpp`` of the KITTI devkit (Geiger et al.,
    CVPR 2012) and KISS-ICP's ``metrics.sequence_error`` compute them (KISS-ICP converts with
    180 / 3.14 instead of 180 / pi and returns single-precision floats).
    Raises a ValueError when the ground-truth path is shorter than every segment length.
    """
    G, P = _pair_inputs(gt, est, min_count=2)
    L = as_array("lengths", lengths, ndim=1)
    if L.size == 0 or np.any(L <= 0):
        raise ValueError(f"lengths: expected positive segment lengths [m], got {L.tolist()}")
    if int(step) != step or step < 1:
        raise ValueError(f"step: expected an integer >= 1, got {step!r}")
    # cumulative path length, summed as the devkit does (sqrt(dx^2 + dy^2 + dz^2) per step)
    dxyz = np.diff(G[:, :3, 3], axis=0)
    dist = np.concatenate([[0.0], np.cumsum(np.sqrt(np.sum(dxyz * dxyz, axis=1)))])
    if dist[-1] <= L.min():
        raise ValueError(f"gt: the path is {dist[-1]:.2f} m long, shorter than every segment length "
                         f"({L.min():g} m and up); pass shorter lengths, e.g. "
                         f"lengths={tuple(round(dist[-1] / 10 * k, 1) for k in range(1, 9))}")
    firsts = np.arange(0, len(G), int(step))
    f_all, l_all, len_all = [], [], []
    for f in firsts:
        last = np.searchsorted(dist, dist[f] + L, side="right")  # first index with dist > target
        ok = last < len(G)
        f_all.append(np.full(int(ok.sum()), f))
        l_all.append(last[ok])
        len_all.append(L[ok])
    f_idx = np.concatenate(f_all).astype(int)
    l_idx = np.concatenate(l_all).astype(int)
    seg_len = np.concatenate(len_all)
    delta_gt = invert_pose(G[f_idx]) @ G[l_idx]
    delta_est = invert_pose(P[f_idx]) @ P[l_idx]
    E = invert_pose(delta_est) @ delta_gt
    t_err = np.linalg.norm(E[:, :3, 3], axis=1) / seg_len
    cos_r = 0.5 * (E[:, 0, 0] + E[:, 1, 1] + E[:, 2, 2] - 1.0)
    r_err = np.arccos(np.clip(cos_r, -1.0, 1.0)) / seg_len
    counts = np.array([np.sum(seg_len == x) for x in L])
    with np.errstate(invalid="ignore"):
        t_per = np.array([100.0 * t_err[seg_len == x].mean() if c else np.nan for x, c in zip(L, counts)])
        r_per = np.array([np.degrees(r_err[seg_len == x].mean()) if c else np.nan
                          for x, c in zip(L, counts)])
    segments = np.stack([f_idx, l_idx, seg_len, t_err], axis=1)
    return DriftResult(trans_pct=float(100.0 * t_err.mean()),
                       rot_deg_per_m=float(r_err.mean() * 180.0 / np.pi),
                       lengths=L, trans_pct_per_length=t_per, rot_deg_per_m_per_length=r_per,
                       counts=counts, segments=segments, rot_err_per_m=r_err)
