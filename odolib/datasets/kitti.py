"""KITTI odometry: LiDAR scans, timestamps, calibration and poses, read lazily (a scan at a time).

Where to get the real data: the KITTI Vision Benchmark Suite, odometry benchmark
(https://www.cvlibs.net/datasets/kitti/eval_odometry.php), "velodyne laser data" (80 GB),
"calibration files" and "ground truth poses" (sequences 00-10). Unpacked, they give::

    dataset/
      sequences/00/velodyne/000000.bin ...   float32 x, y, z, reflectance per point [m]
      sequences/00/times.txt                 one time [s] per scan
      sequences/00/calib.txt                 P0..P3 (3x4 projections), Tr (3x4 velodyne -> cam0)
      poses/00.txt                           12 numbers a line: T_cam0_0 ^-1 T_cam0_i (3x4)

Pass the *sequence* folder (``dataset/sequences/00``) to :class:`KittiOdometrySequence`; the
poses are looked up as ``poses.txt`` inside it (the simulator's layout) or as
``../../poses/00.txt`` (the benchmark's layout), or given explicitly.

Frames: KITTI's poses are those of the left grey camera ``cam0`` (x right, y down, z forward)
relative to the first frame's ``cam0``. ``Tr`` is ``T_cam0_velo`` (velodyne coordinates into
cam0), so the LiDAR poses in the first scan's LiDAR frame are
``T_l0_li = Tr^-1 @ P_i @ Tr`` (:attr:`KittiOdometrySequence.lidar_poses`), the frame that
LiDAR odometry such as KISS-ICP estimates.

The simulator writes the same layout with ``Tr`` placing a virtual cam0 (optical axes, 0.27 m
ahead of and 0.08 m below the LiDAR, as on KITTI's car) so that the real conventions hold.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..trajectory import Trajectory, read_kitti_poses, read_kitti_times, write_kitti_poses, write_kitti_times

__all__ = [
    "KittiOdometrySequence", "read_velodyne_bin", "write_velodyne_bin", "read_kitti_calib",
    "write_kitti_calib", "read_point_times", "write_point_times",
]

PathLike = str | os.PathLike


def read_velodyne_bin(path: PathLike) -> np.ndarray:
    """One scan: (M,4) float32 rows ``x, y, z, intensity`` (LiDAR frame [m]).

    Raises FileNotFoundError for a missing file and ValueError naming the file when its size is
    not a multiple of 16 bytes (4 float32 per point), i.e. a truncated or foreign file.
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{p}: no such scan file")
    size = p.stat().st_size
    if size % 16 != 0:
        raise ValueError(f"{p}: {size} bytes is not a multiple of 16 (4 float32 per point); "
                         f"the scan is truncated or not a KITTI velodyne file")
    scan = np.fromfile(p, dtype=np.float32).reshape(-1, 4)
    if not np.all(np.isfinite(scan)):
        bad = int(np.argmax(~np.all(np.isfinite(scan), axis=1)))
        raise ValueError(f"{p}: point {bad} (byte {bad * 16}) is not finite")
    return scan


def write_velodyne_bin(path: PathLike, scan) -> None:
    """Write (M,4) ``x, y, z, intensity`` (or (M,3) points, intensity 0) as float32."""
    a = np.asarray(scan, dtype=np.float32)
    if a.ndim != 2 or a.shape[1] not in (3, 4):
        raise ValueError(f"scan: expected an (M,4) or (M,3) array, got shape {a.shape}")
    if a.shape[1] == 3:
        a = np.column_stack([a, np.zeros(len(a), np.float32)])
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    np.ascontiguousarray(a).tofile(p)


def write_point_times(path: PathLike, offsets) -> None:
    """Write each point's firing time as float32 seconds after its scan's time (a (M,) array).

    KITTI's odometry scans carry no per-point times; the simulator's motion-distorted sequences
    keep them beside the scans, in ``velodyne_times/NNNNNN.bin``, one float32 per point of the
    scan of the same number.
    """
    a = np.asarray(offsets, dtype=np.float32)
    if a.ndim != 1 or not np.all(np.isfinite(a)):
        raise ValueError(f"offsets: expected a finite (M,) array of times [s], got shape {a.shape}")
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    np.ascontiguousarray(a).tofile(p)


def read_point_times(path: PathLike, count: int | None = None) -> np.ndarray:
    """The (M,) float64 per-point time offsets [s] of :func:`write_point_times`; ``count``: the
    number of points of the scan, checked (a ValueError names the file on a mismatch)."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{p}: no per-point times (only motion-distorted sequences have them)")
    a = np.fromfile(p, dtype=np.float32).astype(np.float64)
    if count is not None and len(a) != count:
        raise ValueError(f"{p}: has {len(a)} times but the scan has {count} points")
    return a


def read_kitti_calib(path: PathLike) -> dict[str, np.ndarray]:
    """A KITTI ``calib.txt``: ``{"P0": (3,4), ..., "Tr": (4,4)}`` (Tr completed to 4x4).

    Each line is ``KEY: 12 numbers``; a ValueError names the file and line of a bad entry.
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{p}: no calibration file")
    out: dict[str, np.ndarray] = {}
    for lineno, raw in enumerate(p.read_text().splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        key, sep, rest = line.partition(":")
        if not sep:
            raise ValueError(f"{p}, line {lineno}: expected 'KEY: 12 numbers', got {line[:60]!r}")
        try:
            vals = np.array([float(v) for v in rest.split()])
        except ValueError:
            raise ValueError(f"{p}, line {lineno}: {key.strip()} has a non-numeric entry") from None
        if vals.size != 12:
            raise ValueError(f"{p}, line {lineno}: {key.strip()} has {vals.size} numbers, expected 12")
        M = vals.reshape(3, 4)
        if key.strip() in ("Tr", "Tr_velo_to_cam", "Tr_imu_to_velo"):
            M = np.vstack([M, [0.0, 0.0, 0.0, 1.0]])
        out[key.strip()] = M
    if "Tr" not in out and "Tr_velo_to_cam" in out:
        out["Tr"] = out["Tr_velo_to_cam"]
    return out


def write_kitti_calib(path: PathLike, Tr, P=None) -> None:
    """Write a KITTI ``calib.txt``: projections ``P`` (list of four (3,4), default KITTI-like
    ones of a virtual 1241x376 camera) and ``Tr`` = ``T_cam0_velo`` (4,4)."""
    Tr = np.asarray(Tr, dtype=float)
    if Tr.shape != (4, 4):
        raise ValueError(f"Tr: expected a (4,4) pose, got shape {Tr.shape}")
    if P is None:
        K = np.array([[718.856, 0.0, 607.1928], [0.0, 718.856, 185.2157], [0.0, 0.0, 1.0]])
        P = [np.hstack([K, K @ np.array([[-b], [0.0], [0.0]])]) for b in (0.0, 0.537, 0.0, 0.537)]
    lines = [f"P{i}: " + " ".join(f"{v:.12e}" for v in np.asarray(M, float).ravel()) for i, M in enumerate(P)]
    lines.append("Tr: " + " ".join(f"{v:.12e}" for v in Tr[:3].ravel()))
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text("\n".join(lines) + "\n")


class KittiOdometrySequence:
    """A KITTI odometry sequence folder, read lazily.

    path: the sequence folder with ``velodyne/``, ``times.txt`` and ``calib.txt``.
    poses_path: the poses file; default ``path/poses.txt`` or ``path/../../poses/<name>.txt``
        when present (None if neither exists: test sequences have no ground truth).

    ``len(seq)`` scans; ``seq.scan(i)`` (M,4) float32 ``x, y, z, intensity``; ``seq.points(i)``
    (M,3) float64; iteration yields scans; ``seq.times`` (N,) [s]; ``seq.calib`` dict;
    ``seq.poses`` cam0 poses as in the file (Trajectory or None); ``seq.lidar_poses`` the LiDAR
    poses ``T_l0_li``; ``seq.point_times(i)`` (M,) per-point firing times [s] where the
    sequence has them (``seq.has_point_times``).
    """

    def __init__(self, path: PathLike, poses_path: PathLike | None = None) -> None:
        self.path = Path(path)
        if not self.path.is_dir():
            raise FileNotFoundError(f"{self.path}: no such KITTI sequence folder")
        vdir = self.path / "velodyne"
        if not vdir.is_dir():
            raise FileNotFoundError(f"{vdir}: missing; a KITTI odometry sequence keeps its scans "
                                    f"in velodyne/000000.bin, 000001.bin, ...")
        self._files = sorted(vdir.glob("*.bin"))
        if not self._files:
            raise ValueError(f"{vdir}: contains no .bin scans")
        names = [f.stem for f in self._files]
        expected = [f"{i:06d}" for i in range(len(names))]
        if names != expected:
            first = next(i for i, (a, b) in enumerate(zip(names, expected)) if a != b)
            raise ValueError(f"{vdir}: scans must be numbered 000000.bin, 000001.bin, ... without "
                             f"gaps; found {names[first]}.bin where {expected[first]}.bin belongs")
        times_file = self.path / "times.txt"
        if not times_file.is_file():
            raise FileNotFoundError(f"{times_file}: missing (one timestamp [s] per scan)")
        self.times = read_kitti_times(times_file)
        if len(self.times) != len(self._files):
            raise ValueError(f"{times_file}: has {len(self.times)} timestamps but {vdir} has "
                             f"{len(self._files)} scans; they must match one to one")
        self.calib = read_kitti_calib(self.path / "calib.txt")
        if "Tr" not in self.calib:
            raise ValueError(f"{self.path / 'calib.txt'}: has no 'Tr' (velodyne -> cam0) entry")
        if poses_path is None:
            for cand in (self.path / "poses.txt", self.path.parent.parent / "poses" / f"{self.path.name}.txt"):
                if cand.is_file():
                    poses_path = cand
                    break
        self.poses_path = Path(poses_path) if poses_path is not None else None
        self._poses: Trajectory | None = None

    def __len__(self) -> int:
        return len(self._files)

    def __repr__(self) -> str:
        return f"KittiOdometrySequence({str(self.path)!r}, {len(self)} scans)"

    def _index(self, i: int) -> int:
        n = len(self)
        if not -n <= i < n:
            raise IndexError(f"scan index {i} out of range for {n} scans")
        return i % n

    def scan_path(self, i: int) -> Path:
        return self._files[self._index(i)]

    def scan(self, i: int) -> np.ndarray:
        """Scan i: (M,4) float32 ``x, y, z, intensity`` in the LiDAR frame."""
        return read_velodyne_bin(self.scan_path(i))

    def points(self, i: int) -> np.ndarray:
        """Scan i: (M,3) float64 points in the LiDAR frame [m]."""
        return self.scan(i)[:, :3].astype(np.float64)

    @property
    def has_point_times(self) -> bool:
        """Whether per-point firing times exist (``velodyne_times/``, motion-distorted scans)."""
        return (self.path / "velodyne_times").is_dir()

    def point_times(self, i: int) -> np.ndarray:
        """Scan i: (M,) float64 firing time of each point [s] (``times[i]`` plus the offsets in
        ``velodyne_times/``); FileNotFoundError for a sequence without per-point times."""
        k = self._index(i)
        n = self.scan_path(k).stat().st_size // 16
        return self.times[k] + read_point_times(self.path / "velodyne_times" / f"{k:06d}.bin", n)

    def __getitem__(self, i: int) -> np.ndarray:
        return self.scan(i)

    def __iter__(self):
        for i in range(len(self)):
            yield self.scan(i)

    @property
    def T_cam0_velo(self) -> np.ndarray:
        """(4,4) ``Tr``: LiDAR coordinates into cam0 coordinates."""
        return self.calib["Tr"].copy()

    @property
    def poses(self) -> Trajectory | None:
        """cam0 poses ``T_c0_ci`` as stored in the poses file (None without ground truth)."""
        if self.poses_path is None:
            return None
        if self._poses is None:
            traj = read_kitti_poses(self.poses_path, self.path / "times.txt")
            self._poses = traj
        return self._poses

    @property
    def lidar_poses(self) -> Trajectory | None:
        """LiDAR poses ``T_l0_li = Tr^-1 P_i Tr`` in the first scan's LiDAR frame (None without
        ground truth)."""
        P = self.poses
        if P is None:
            return None
        Tr = self.calib["Tr"]
        Tr_inv = np.linalg.inv(Tr)
        return Trajectory(P.timestamps, Tr_inv @ P.poses @ Tr)


def write_kitti_sequence_metadata(path: PathLike, times, lidar_poses, T_cam0_velo) -> None:
    """Write ``times.txt``, ``calib.txt`` and ``poses.txt`` of a sequence folder from the
    LiDAR poses ``T_l0_li`` (N,4,4) (converted to KITTI's cam0 convention with ``Tr``)."""
    p = Path(path)
    Tr = np.asarray(T_cam0_velo, dtype=float)
    L = np.asarray(lidar_poses, dtype=float)
    write_kitti_times(p / "times.txt", times)
    write_kitti_calib(p / "calib.txt", Tr)
    write_kitti_poses(p / "poses.txt", Trajectory(np.asarray(times, float), Tr @ L @ np.linalg.inv(Tr)))
