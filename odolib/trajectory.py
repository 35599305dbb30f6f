"""Trajectories: a timed sequence of poses, the KITTI / TUM / EuRoC file formats, and the
association of two trajectories by their timestamps.

A :class:`Trajectory` holds ``timestamps`` (N,) [s] and ``poses`` (N,4,4) ``T_w_b``, the pose of
the body *b* in the world *w* at each instant (``p_w = T_w_b @ p_b``).

File formats (written so that evo, the KITTI devkit and the TUM tools read them unchanged):

* **KITTI odometry** poses: one pose a line, the first three rows of ``T_w_b`` row-major,
  12 numbers separated by spaces. Times live in a separate ``times.txt`` (one number [s] a line).
* **TUM RGB-D**: ``timestamp tx ty tz qx qy qz qw`` a line (the quaternion scalar *last*), lines
  starting with ``#`` are comments (Sturm et al., IROS 2012, and vision.in.tum.de file formats).
* **EuRoC MAV** ground truth ``state_groundtruth_estimate0/data.csv``: comma separated
  ``timestamp [ns], p_RS_R_x, p_RS_R_y, p_RS_R_z [m], q_RS_w, q_RS_x, q_RS_y, q_RS_z, v_RS_R_x,
  v_RS_R_y, v_RS_R_z [m/s], b_w_RS_S_x..z [rad/s], b_a_RS_S_x..z [m/s^2]`` (the quaternion scalar
  *first*), a ``#`` header line (Burri et al., IJRR 2016). The reader accepts files with or
  without the velocity and bias columns.

Every reader reports a bad file with its path and line number.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from .validation import as_array, as_poses

__all__ = [
    "Trajectory",
    "read_kitti_poses", "write_kitti_poses", "read_kitti_times", "write_kitti_times",
    "read_tum", "write_tum",
    "read_euroc_groundtruth", "write_euroc_groundtruth",
    "read_trajectory", "detect_format", "associate", "interpolate_poses",
    "FORMATS", "ROTATION_TOLERANCE",
]

PathLike = str | os.PathLike

#: Formats understood by :func:`read_trajectory`.
FORMATS = ("kitti", "tum", "euroc")

#: Largest accepted ``max |R^T R - I|`` of a pose's rotation. Files print a limited number of
#: digits (KITTI's ground truth has 6 significant digits, i.e. errors of about 1e-6), so the check
#: is loose enough for real files and tight enough to catch a wrong column order.
ROTATION_TOLERANCE = 1e-4

_EUROC_HEADER = ("#timestamp [ns], p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], "
                 "q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z []")
_EUROC_VEL_HEADER = ", v_RS_R_x [m s^-1], v_RS_R_y [m s^-1], v_RS_R_z [m s^-1]"
_TUM_HEADER = "# timestamp tx ty tz qx qy qz qw"


# --------------------------------------------------------------------------------------------
# Quaternion <-> matrix for whole stacks (vectorised forms of geometry.quat_to_matrix and
# geometry.matrix_to_quat; the formulas and their sources are documented there)
# --------------------------------------------------------------------------------------------

def _quats_to_matrices(q: np.ndarray) -> np.ndarray:
    """(N,4) quaternions [w, x, y, z] of norm > 0 -> (N,3,3) rotations (normalised first)."""
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    R = np.empty((len(q), 3, 3))
    R[:, 0, 0] = 1 - 2 * (y * y + z * z)
    R[:, 0, 1] = 2 * (x * y - w * z)
    R[:, 0, 2] = 2 * (x * z + w * y)
    R[:, 1, 0] = 2 * (x * y + w * z)
    R[:, 1, 1] = 1 - 2 * (x * x + z * z)
    R[:, 1, 2] = 2 * (y * z - w * x)
    R[:, 2, 0] = 2 * (x * z - w * y)
    R[:, 2, 1] = 2 * (y * z + w * x)
    R[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def _matrices_to_quats(R: np.ndarray) -> np.ndarray:
    """(N,3,3) rotations -> (N,4) unit quaternions [w, x, y, z] with w >= 0 (Shepperd 1978)."""
    tr = np.trace(R, axis1=1, axis2=2)
    cands = np.stack([tr, R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]], axis=1)
    k = np.argmax(cands, axis=1)
    q = np.empty((len(R), 4))
    d21, d02, d10 = R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]
    s01, s02, s12 = R[:, 0, 1] + R[:, 1, 0], R[:, 0, 2] + R[:, 2, 0], R[:, 1, 2] + R[:, 2, 1]
    with np.errstate(invalid="ignore", divide="ignore"):
        for case in range(4):
            m = k == case
            if not np.any(m):
                continue
            if case == 0:
                s = 2.0 * np.sqrt(1.0 + tr[m])
                q[m] = np.stack([0.25 * s, d21[m] / s, d02[m] / s, d10[m] / s], axis=1)
            elif case == 1:
                s = 2.0 * np.sqrt(1.0 + 2 * R[m, 0, 0] - tr[m])
                q[m] = np.stack([d21[m] / s, 0.25 * s, s01[m] / s, s02[m] / s], axis=1)
            elif case == 2:
                s = 2.0 * np.sqrt(1.0 + 2 * R[m, 1, 1] - tr[m])
                q[m] = np.stack([d02[m] / s, s01[m] / s, 0.25 * s, s12[m] / s], axis=1)
            else:
                s = 2.0 * np.sqrt(1.0 + 2 * R[m, 2, 2] - tr[m])
                q[m] = np.stack([d10[m] / s, s02[m] / s, s12[m] / s, 0.25 * s], axis=1)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 0] < 0] *= -1.0
    return q


# --------------------------------------------------------------------------------------------
# The Trajectory object
# --------------------------------------------------------------------------------------------

def _check_poses_and_times(t: np.ndarray, poses: np.ndarray, where: Callable[[int], str],
                           tol: float = ROTATION_TOLERANCE) -> None:
    """Raise a ValueError naming ``where(i)`` for the first bad timestamp or rotation."""
    if len(t) >= 2:
        bad = np.flatnonzero(np.diff(t) <= 0)
        if bad.size:
            i = int(bad[0]) + 1
            raise ValueError(f"{where(i)}: timestamps must increase strictly, but {t[i]!r} follows "
                             f"{t[i - 1]!r} ({where(i - 1)})")
    if len(poses):
        R = poses[:, :3, :3]
        orth = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max(axis=(1, 2))
        bad = np.flatnonzero(orth > tol)
        if bad.size:
            i = int(bad[0])
            raise ValueError(f"{where(i)}: the rotation is not orthonormal (max |R^T R - I| = "
                             f"{orth[i]:.2e} > {tol:.0e}); is this really a pose?")
        det = np.linalg.det(R)
        bad = np.flatnonzero(det <= 0)
        if bad.size:
            i = int(bad[0])
            raise ValueError(f"{where(i)}: det(R) = {det[i]:.3f}; a rotation needs det = +1 "
                             f"(this is a reflection)")


@dataclass(eq=False)
class Trajectory:
    """Poses ``T_w_b`` of a body at increasing instants.

    timestamps: (N,) strictly increasing times [s].
    poses: (N,4,4) homogeneous poses ``T_w_b`` (body frame -> world frame); rotations must be
        proper (orthonormal within ``ROTATION_TOLERANCE``, det = +1).
    velocities: optional (N,3) linear velocities of the body in the world frame [m/s] (as the
        EuRoC ground truth stores them); None when unknown.

    Indexing with an int, a slice, an index array or a boolean mask returns a Trajectory
    (``traj[5]`` has one pose, ``traj[::10]`` every tenth).
    """

    timestamps: np.ndarray
    poses: np.ndarray
    velocities: np.ndarray | None = None

    def __post_init__(self) -> None:
        t = as_array("timestamps", self.timestamps)
        if t.ndim != 1:
            raise ValueError(f"timestamps: expected a 1-D array of times [s], got shape {t.shape}")
        P = np.asarray(self.poses, dtype=float) if not isinstance(self.poses, np.ndarray) else self.poses
        if P.ndim == 3 and P.shape[0] == 0:
            P = np.empty((0, 4, 4))
        P = as_poses("poses", P, size=4).astype(float, copy=False)
        if len(t) != len(P):
            raise ValueError(f"timestamps and poses: mismatched lengths ({len(t)} timestamps, "
                             f"{len(P)} poses); they need one timestamp per pose")
        _check_poses_and_times(t, P, lambda i: f"poses[{i}] (t = {t[i]!r})")
        self.timestamps = t
        self.poses = P
        if self.velocities is not None:
            self.velocities = as_array("velocities", self.velocities, shape=(len(t), 3))

    # -- constructors ---------------------------------------------------------------------------
    @classmethod
    def from_xyz_quat(cls, timestamps, xyz, quat_wxyz, velocities=None) -> "Trajectory":
        """A Trajectory from positions and orientations.

        timestamps: (N,) [s]; xyz: (N,3) positions of the body in the world [m];
        quat_wxyz: (N,4) quaternions [w, x, y, z] of ``R_w_b`` (any norm > 0; normalised here).
        """
        xyz = as_array("xyz", xyz, shape=(None, 3))
        q = as_array("quat_wxyz", quat_wxyz, shape=(len(xyz), 4))
        norms = np.linalg.norm(q, axis=1)
        if np.any(norms < 1e-12):
            i = int(np.argmax(norms < 1e-12))
            raise ValueError(f"quat_wxyz[{i}]: a quaternion of norm 0 does not represent a rotation")
        poses = np.tile(np.eye(4), (len(xyz), 1, 1))
        poses[:, :3, :3] = _quats_to_matrices(q)
        poses[:, :3, 3] = xyz
        return cls(timestamps, poses, velocities)

    @classmethod
    def from_positions(cls, timestamps, xyz) -> "Trajectory":
        """A Trajectory of (N,3) positions [m] with identity orientations (position-only data)."""
        xyz = as_array("xyz", xyz, shape=(None, 3))
        poses = np.tile(np.eye(4), (len(xyz), 1, 1))
        poses[:, :3, 3] = xyz
        return cls(timestamps, poses)

    # -- derived quantities ---------------------------------------------------------------------
    @property
    def positions(self) -> np.ndarray:
        """(N,3) positions of the body in the world [m] (a copy)."""
        return self.poses[:, :3, 3].copy()

    @property
    def rotations(self) -> np.ndarray:
        """(N,3,3) rotations ``R_w_b`` (a copy)."""
        return self.poses[:, :3, :3].copy()

    @property
    def quaternions(self) -> np.ndarray:
        """(N,4) unit quaternions [w, x, y, z] (w >= 0) of the rotations."""
        return _matrices_to_quats(self.poses[:, :3, :3])

    @property
    def distances(self) -> np.ndarray:
        """(N,) path length [m] travelled from the first pose: ``d_0 = 0``,
        ``d_i = d_{i-1} + |p_i - p_{i-1}|``."""
        if len(self) == 0:
            return np.zeros(0)
        steps = np.linalg.norm(np.diff(self.poses[:, :3, 3], axis=0), axis=1)
        return np.concatenate([[0.0], np.cumsum(steps)])

    @property
    def path_length(self) -> float:
        """Total path length [m] (sum of the distances between consecutive positions)."""
        return float(self.distances[-1]) if len(self) else 0.0

    @property
    def duration(self) -> float:
        """``t_last - t_first`` [s] (0 for fewer than two poses)."""
        return float(self.timestamps[-1] - self.timestamps[0]) if len(self) >= 2 else 0.0

    # -- container protocol ---------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.timestamps)

    def __getitem__(self, key) -> "Trajectory":
        if isinstance(key, (int, np.integer)):
            n = len(self)
            if not -n <= key < n:
                raise IndexError(f"pose index {key} out of range for a trajectory of {n} poses")
            key = [int(key) % n]
        vel = None if self.velocities is None else self.velocities[key]
        return Trajectory(self.timestamps[key], self.poses[key], vel)

    def copy(self) -> "Trajectory":
        """A deep copy (arrays copied)."""
        vel = None if self.velocities is None else self.velocities.copy()
        return Trajectory(self.timestamps.copy(), self.poses.copy(), vel)

    def __repr__(self) -> str:
        if len(self) == 0:
            return "Trajectory(0 poses)"
        return (f"Trajectory({len(self)} poses, t = {self.timestamps[0]:.3f} .. "
                f"{self.timestamps[-1]:.3f} s, path length {self.path_length:.3f} m"
                f"{', with velocities' if self.velocities is not None else ''})")


# --------------------------------------------------------------------------------------------
# Reading text files, with file and line in every error
# --------------------------------------------------------------------------------------------

def _open_text(path: PathLike, what: str) -> tuple[Path, list[str]]:
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"{p}: no such {what} file")
    if p.is_dir():
        raise ValueError(f"{p}: is a directory, expected a {what} file")
    try:
        text = p.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{p}: not a text file ({exc.reason} at byte {exc.start})") from None
    return p, text.splitlines()


def _parse_rows(path: PathLike, what: str, columns: int | tuple[int, ...], describe: str,
                delimiter: str | None = None, int_first: bool = False
                ) -> tuple[Path, np.ndarray, np.ndarray]:
    """Numeric rows of a text file, skipping blank lines and ``#`` comments.

    columns: the accepted number(s) of columns; describe: what a line holds (for errors);
    delimiter: None splits on white space (commas also accepted), "," for CSV.
    int_first: parse the first column as an integer where possible (EuRoC nanoseconds, which
        exceed the 53-bit mantissa of a float) and return it divided by 1e9.
    Returns (path, (M, C) float array, (M,) 1-based line numbers).
    """
    p, lines = _open_text(path, what)
    accepted = (columns,) if isinstance(columns, int) else tuple(columns)
    rows, numbers = [], []
    ncols = None
    for lineno, raw in enumerate(lines, start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        if delimiter is None:
            tokens = line.replace(",", " ").split()
        else:
            tokens = [tok.strip() for tok in line.split(delimiter)]
        if len(tokens) not in accepted:
            want = " or ".join(str(c) for c in accepted)
            raise ValueError(f"{p}, line {lineno}: expected {want} numbers ({describe}), got "
                             f"{len(tokens)}; is the file truncated or in another format?")
        if ncols is not None and len(tokens) != ncols:
            raise ValueError(f"{p}, line {lineno}: has {len(tokens)} columns but the lines above "
                             f"have {ncols}")
        ncols = len(tokens)
        values = []
        for k, tok in enumerate(tokens):
            try:
                if k == 0 and int_first:
                    try:
                        v = int(tok) / 1e9
                    except ValueError:
                        v = float(tok) / 1e9
                else:
                    v = float(tok)
            except ValueError:
                raise ValueError(f"{p}, line {lineno}, column {k + 1}: {tok!r} is not a number") from None
            if not np.isfinite(v):
                raise ValueError(f"{p}, line {lineno}, column {k + 1}: non-finite value {tok!r}")
            values.append(v)
        rows.append(values)
        numbers.append(lineno)
    if not rows:
        raise ValueError(f"{p}: no data lines (the file is empty or holds only comments); "
                         f"expected {describe}")
    return p, np.array(rows, dtype=float), np.array(numbers)


def _where(p: Path, linenos: np.ndarray) -> Callable[[int], str]:
    return lambda i: f"{p}, line {int(linenos[i])}"


def _from_xyz_quat_rows(p: Path, linenos: np.ndarray, t: np.ndarray, xyz: np.ndarray,
                        q_wxyz: np.ndarray, velocities=None) -> Trajectory:
    norms = np.linalg.norm(q_wxyz, axis=1)
    if np.any(norms < 1e-12):
        i = int(np.argmax(norms < 1e-12))
        raise ValueError(f"{p}, line {int(linenos[i])}: the quaternion has norm 0")
    poses = np.tile(np.eye(4), (len(t), 1, 1))
    poses[:, :3, :3] = _quats_to_matrices(q_wxyz)
    poses[:, :3, 3] = xyz
    _check_poses_and_times(t, poses, _where(p, linenos))
    return Trajectory(t, poses, velocities)


# --------------------------------------------------------------------------------------------
# KITTI
# --------------------------------------------------------------------------------------------

def interpolate_poses(timestamps, poses, query) -> np.ndarray:
    """(M,4,4) poses at the ``query`` times (M,) [s], each on the geodesic between the two
    samples around it: ``T_j exp(s log(T_j^-1 T_j+1))``, ``s = (q - t_j) / (t_j+1 - t_j)``.

    timestamps: (N,) strictly increasing [s], N >= 2; poses: (N,4,4). Query times outside
    [t_0, t_N-1] are extrapolated from the first or last pair (ValueError if more than one
    sample interval outside, which is not interpolation any more).
    """
    from .geometry import invert_pose, se3_exp, se3_log
    from .validation import as_timestamps

    t = as_timestamps("timestamps", timestamps)
    T = as_poses("poses", poses, min_count=2)
    if len(T) != len(t):
        raise ValueError(f"poses: expected one pose per timestamp ({len(t)}), got {len(T)}")
    q = np.atleast_1d(as_array("query", query))
    if q.ndim != 1:
        raise ValueError(f"query: expected a 1-D array of times, got shape {q.shape}")
    step = float(np.max(np.diff(t)))
    if q.size and (q.min() < t[0] - step or q.max() > t[-1] + step):
        raise ValueError(f"query: times must lie within [{t[0]}, {t[-1]}] (one sample interval "
                         f"outside at most), got [{q.min()}, {q.max()}]")
    out = np.empty((len(q), 4, 4))
    for i, tk in enumerate(q):
        j = int(np.clip(np.searchsorted(t, tk) - 1, 0, len(t) - 2))
        s = (tk - t[j]) / (t[j + 1] - t[j])
        out[i] = T[j] @ se3_exp(s * se3_log(invert_pose(T[j]) @ T[j + 1]))
    return out


def read_kitti_times(path: PathLike) -> np.ndarray:
    """The (N,) timestamps [s] of a KITTI ``times.txt`` (one number a line)."""
    p, rows, linenos = _parse_rows(path, "KITTI times", 1, "one timestamp [s]")
    t = rows[:, 0]
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise ValueError(f"{p}, line {int(linenos[i])}: timestamps must increase strictly, but "
                         f"{t[i]!r} follows {t[i - 1]!r}")
    return t


def write_kitti_times(path: PathLike, timestamps) -> None:
    """Write (N,) timestamps [s] as a KITTI ``times.txt`` (one number a line, full precision)."""
    t = as_array("timestamps", timestamps, ndim=1)
    p = _prepare_output(path)
    p.write_text("".join(f"{_num(v)}\n" for v in t))


def read_kitti_poses(path: PathLike, timestamps: np.ndarray | PathLike | None = None) -> Trajectory:
    """Read a KITTI odometry pose file: 12 numbers a line, the row-major 3x4 ``[R | t]`` of
    ``T_w_b`` (for the KITTI ground truth: the left camera in the first camera frame).

    path: the pose file (e.g. ``poses/00.txt``).
    timestamps: None (then the frame index 0, 1, 2, ... serves as time [s]), an (N,) array [s],
        or the path of a ``times.txt``.
    """
    p, rows, linenos = _parse_rows(path, "KITTI poses", 12, "a row-major 3x4 pose [R | t]")
    poses = np.tile(np.eye(4), (len(rows), 1, 1))
    poses[:, :3, :] = rows.reshape(-1, 3, 4)
    if timestamps is None:
        t = np.arange(len(rows), dtype=float)
    elif isinstance(timestamps, (str, os.PathLike)):
        t = read_kitti_times(timestamps)
        if len(t) != len(rows):
            raise ValueError(f"{timestamps}: has {len(t)} timestamps but {p} has {len(rows)} poses; "
                             f"they need one timestamp per pose")
    else:
        t = as_array("timestamps", timestamps, ndim=1)
        if len(t) != len(rows):
            raise ValueError(f"timestamps: {len(t)} given but {p} has {len(rows)} poses")
    _check_poses_and_times(t, poses, _where(p, linenos))
    return Trajectory(t, poses)


def write_kitti_poses(path: PathLike, traj: Trajectory | np.ndarray) -> None:
    """Write poses (a Trajectory or an (N,4,4) array) as a KITTI pose file (12 numbers a line,
    shortest round-trip decimal form). Times are not part of the format: see write_kitti_times."""
    poses = traj.poses if isinstance(traj, Trajectory) else as_poses("traj", traj, size=4)
    p = _prepare_output(path)
    p.write_text("".join(" ".join(_num(v) for v in T[:3, :].ravel()) + "\n" for T in poses))


# --------------------------------------------------------------------------------------------
# TUM
# --------------------------------------------------------------------------------------------

def read_tum(path: PathLike) -> Trajectory:
    """Read a TUM trajectory file: ``timestamp tx ty tz qx qy qz qw`` a line, ``#`` comments.

    The quaternion is stored scalar-last in the file and converted to the course's [w, x, y, z];
    it is normalised (files often print 4 decimals only).
    """
    p, rows, linenos = _parse_rows(path, "TUM trajectory", 8, "t tx ty tz qx qy qz qw")
    return _from_xyz_quat_rows(p, linenos, rows[:, 0], rows[:, 1:4], rows[:, [7, 4, 5, 6]])


def write_tum(path: PathLike, traj: Trajectory, header: bool = True) -> None:
    """Write a Trajectory as a TUM file (``t tx ty tz qx qy qz qw``, single spaces, full precision).

    header: start with the comment line ``# timestamp tx ty tz qx qy qz qw``.
    """
    _check_trajectory("traj", traj)
    q = traj.quaternions
    xyz = traj.poses[:, :3, 3]
    p = _prepare_output(path)
    lines = [_TUM_HEADER + "\n"] if header else []
    for t, (x, y, z), (qw, qx, qy, qz) in zip(traj.timestamps, xyz, q):
        lines.append(" ".join(_num(v) for v in (t, x, y, z, qx, qy, qz, qw)) + "\n")
    p.write_text("".join(lines))


# --------------------------------------------------------------------------------------------
# EuRoC
# --------------------------------------------------------------------------------------------

def read_euroc_groundtruth(path: PathLike) -> Trajectory:
    """Read a EuRoC ground-truth CSV (``state_groundtruth_estimate0/data.csv``).

    Columns: timestamp [ns], position p_RS_R [m], quaternion q_RS [w, x, y, z], and optionally
    velocity v_RS_R [m/s] (columns 9-11), gyro bias and accelerometer bias (columns 12-17, read but
    not kept). 8, 11 or 17 columns are accepted; the timestamps become seconds.
    """
    p, rows, linenos = _parse_rows(path, "EuRoC ground-truth", (8, 11, 17),
                                   "timestamp [ns], p_x, p_y, p_z, q_w, q_x, q_y, q_z[, v_x, v_y, v_z"
                                   "[, 6 biases]]", delimiter=",", int_first=True)
    vel = rows[:, 8:11] if rows.shape[1] >= 11 else None
    return _from_xyz_quat_rows(p, linenos, rows[:, 0], rows[:, 1:4], rows[:, 4:8], vel)


def write_euroc_groundtruth(path: PathLike, traj: Trajectory) -> None:
    """Write a Trajectory as a EuRoC ground-truth CSV: header line, then ``timestamp [ns]``,
    position, quaternion [w, x, y, z], and the velocity columns when ``traj.velocities`` is set.

    Timestamps are rounded to whole nanoseconds.
    """
    _check_trajectory("traj", traj)
    q = traj.quaternions
    xyz = traj.poses[:, :3, 3]
    with_vel = traj.velocities is not None
    p = _prepare_output(path)
    lines = [_EUROC_HEADER + (_EUROC_VEL_HEADER if with_vel else "") + "\n"]
    for i, t in enumerate(traj.timestamps):
        vals = [*xyz[i], *q[i]] + (list(traj.velocities[i]) if with_vel else [])
        lines.append(f"{int(round(t * 1e9))}," + ",".join(_num(v) for v in vals) + "\n")
    p.write_text("".join(lines))


# --------------------------------------------------------------------------------------------
# Any format
# --------------------------------------------------------------------------------------------

def detect_format(path: PathLike) -> str:
    """Guess the format of a trajectory file from its first data line: comma-separated -> "euroc",
    12 numbers -> "kitti", 8 numbers -> "tum"; raises a ValueError when none fits."""
    p, lines = _open_text(path, "trajectory")
    for lineno, raw in enumerate(lines, start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        if "," in line:
            return "euroc"
        n = len(line.split())
        if n == 12:
            return "kitti"
        if n == 8:
            return "tum"
        raise ValueError(f"{p}, line {lineno}: {n} numbers fit none of the formats (KITTI 12, "
                         f"TUM 8, EuRoC comma-separated); pass the format explicitly")
    raise ValueError(f"{p}: no data lines (the file is empty or holds only comments)")


def read_trajectory(path: PathLike, format: str | None = None, **kwargs) -> Trajectory:
    """Read a trajectory file in ``format`` ("kitti", "tum", "euroc"; None: detect from content).

    kwargs go to the format's reader (e.g. ``timestamps=`` for KITTI).
    """
    if format is None:
        format = detect_format(path)
    fmt = str(format).lower()
    if fmt == "kitti":
        return read_kitti_poses(path, **kwargs)
    if fmt == "tum":
        return read_tum(path, **kwargs)
    if fmt == "euroc":
        return read_euroc_groundtruth(path, **kwargs)
    raise ValueError(f"format: unknown {format!r}; use one of {FORMATS} or None to detect it")


# --------------------------------------------------------------------------------------------
# Timestamp association
# --------------------------------------------------------------------------------------------

def associate(t_a, t_b, max_difference: float = 0.02, offset: float = 0.0
              ) -> tuple[np.ndarray, np.ndarray]:
    """Match the timestamps of two sequences one to one, nearest first, within a tolerance.

    t_a: (N,) timestamps [s]; t_b: (M,) timestamps [s]; offset: added to t_b before matching [s];
    max_difference: largest accepted ``|t_a[i] - (t_b[j] + offset)|`` [s].

    The rule of TUM's ``associate.py`` (Sturm et al. 2012): collect every pair within the tolerance,
    sort by the time difference, and accept a pair when neither of its stamps is used yet. Returns
    (idx_a, idx_b), (K,) int arrays sorted by idx_a. Where every stamp has at most one partner
    within the tolerance (e.g. max_difference below half of both sampling periods) and where each
    stamp of the sparser sequence has its own nearest neighbour, this equals evo's
    ``sync.associate_trajectories`` (which matches each stamp of the shorter trajectory to its
    nearest stamp in the longer one and, unlike this function, may use a stamp twice). Pairs at
    exactly ``max_difference`` are accepted, as in evo.
    """
    a = as_array("t_a", t_a, ndim=1)
    b = as_array("t_b", t_b, ndim=1) + float(offset)
    if not np.isfinite(max_difference) or max_difference < 0:
        raise ValueError(f"max_difference: expected a finite value >= 0 [s], got {max_difference!r}")
    order_b = np.argsort(b, kind="stable")
    bs = b[order_b]
    lo = np.searchsorted(bs, a - max_difference, side="left")
    hi = np.searchsorted(bs, a + max_difference, side="right")
    counts = hi - lo
    ia = np.repeat(np.arange(len(a)), counts)
    starts = np.repeat(lo - np.concatenate([[0], np.cumsum(counts)[:-1]]), counts)
    jb_sorted = np.arange(len(ia)) + starts
    jb = order_b[jb_sorted]
    diff = np.abs(a[ia] - b[jb])
    keep = diff <= max_difference
    ia, jb, diff = ia[keep], jb[keep], diff[keep]
    order = np.lexsort((jb, ia, diff))
    used_a = np.zeros(len(a), bool)
    used_b = np.zeros(len(b), bool)
    out_a, out_b = [], []
    for k in order:
        i, j = ia[k], jb[k]
        if not used_a[i] and not used_b[j]:
            used_a[i] = used_b[j] = True
            out_a.append(i)
            out_b.append(j)
    out_a = np.array(out_a, dtype=int)
    out_b = np.array(out_b, dtype=int)
    srt = np.argsort(out_a, kind="stable")
    return out_a[srt], out_b[srt]


# --------------------------------------------------------------------------------------------
# Small helpers of this module
# --------------------------------------------------------------------------------------------

def _num(v: float) -> str:
    """Shortest decimal text that reads back to the same float (Python's repr)."""
    return repr(float(v))


def _prepare_output(path: PathLike) -> Path:
    p = Path(path)
    if p.is_dir():
        raise ValueError(f"{p}: is a directory, expected a file name to write")
    p.parent.mkdir(parents=True, exist_ok=True)
    return p


def _check_trajectory(name: str, traj) -> None:
    if not isinstance(traj, Trajectory):
        raise TypeError(f"{name}: expected a Trajectory, got {type(traj).__name__}")
