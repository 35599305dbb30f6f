"""LiDAR odometry from the course's own pieces: the KISS-ICP recipe (Vizzo et al. 2023).

Each scan goes through five steps (:meth:`LidarOdometry.register_frame`):

1. **deskew** (``deskew=True``, for scans with per-point times such as ``campus-drive-skewed``):
   every point into the sensor frame at the scan time, under the constant velocity of the last
   frame-to-frame motion (``odolib.deskew.deskew_scan``, Vizzo et al. sec. III-A), and **crop**
   the points to [min_range, max_range];
2. **voxelize** twice: a frame at ``v / 2`` for the map, a sparser source at ``1.5 v`` for the
   registration (``odolib.sampling.voxel_downsample``);
3. **predict** the pose with a constant velocity, ``T_pred = T_{k-1} (T_{k-2}^-1 T_{k-1})``, and take
   the **adaptive threshold** sigma (``odolib.adaptive_threshold``);
4. **register** the source against the local map by robust point-to-point ICP
   (``odolib.icp.icp_robust``: pairs within 3 sigma, Geman-McClure weights, Gauss-Newton on
   SE(3)), starting from the prediction;
5. **update** the threshold with the deviation ``T_pred^-1 T_k`` and the local voxel map
   (``odolib.voxel_map.VoxelHashMap``) with the frame placed at T_k.

Poses are ``T_0_k``: scan k's sensor frame in the first scan's sensor frame (KITTI convention).

Differences to KISS-ICP: deskewing refers each scan to its scan time (the simulator centres the
sweep on it), KISS-ICP to the end of the sweep (its poses belong to the last column's time);
correspondences come from a k-d tree over the map (rebuilt once per
scan) instead of the 27-voxel search; voxels keep centroids instead of the first point; the
Geman-McClure scale is a parameter (KISS-ICP's kernel ``kappa^2 / (kappa + r^2)^2`` with
``kappa = sigma`` is the course's Geman-McClure weight with ``k = sqrt(kappa)``, see
``odolib.kernels``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Iterable

import numpy as np

from .adaptive_threshold import AdaptiveThreshold
from .deskew import deskew_scan
from .geometry import invert_pose
from .icp import icp_robust
from .kernels import KERNELS
from .sampling import voxel_downsample
from .validation import as_points
from .voxel_map import VoxelHashMap

__all__ = ["LidarOdometryConfig", "LidarOdometry", "lidar_odometry", "crop_range", "kiss_icp_odometry",
           "run_sequence", "lidar_poses_at", "exact_deskewed", "METHODS"]


@dataclass(frozen=True)
class LidarOdometryConfig:
    """Parameters of :class:`LidarOdometry` (defaults: KISS-ICP's, for a 100 m LiDAR).

    max_range, min_range: points outside this range [m] are dropped (KISS-ICP: 100, 0).
    voxel_size: map voxel v [m]; None: max_range / 100 (KISS-ICP's rule).
    max_points_per_voxel: cap per map voxel (20).
    initial_threshold, min_motion: of the adaptive threshold [m] (2.0, 0.1).
    fixed_threshold: use this sigma [m] instead of the adaptive one (None: adaptive).
    kernel: robust kernel of the registration (``odolib.kernels``; "geman_mcclure").
    kernel_scale: "sqrt_sigma" (KISS-ICP's effective scale k = sqrt(sigma)), "sigma/3", or a
        number [m].
    max_iterations, tolerance: of the ICP (500, 1e-4 on the norm of the step's twist).
    reference: "map" (the local voxel map, KISS-ICP) or "previous_scan" (scan-to-scan: the map is
        reset to the previous frame every scan; shows what accumulation buys).
    deskew: motion-compensate each scan before registering it (needs per-point times and the
        scan time, see :meth:`LidarOdometry.register_frame`; KISS-ICP: on by default).
    deskew_to: the reference time of a deskewed scan and of its pose: "scan_time" (the time
        given with the scan; the simulator's sweep is centred on it) or "sweep_end" (each scan's
        latest point time, KISS-ICP's choice).
    """

    max_range: float = 100.0
    min_range: float = 0.0
    voxel_size: float | None = None
    max_points_per_voxel: int = 20
    initial_threshold: float = 2.0
    min_motion: float = 0.1
    fixed_threshold: float | None = None
    kernel: str = "geman_mcclure"
    kernel_scale: str | float = "sqrt_sigma"
    max_iterations: int = 500
    tolerance: float = 1e-4
    reference: str = "map"
    deskew: bool = False
    deskew_to: str = "scan_time"

    def __post_init__(self) -> None:
        if not self.max_range > self.min_range >= 0:
            raise ValueError(f"min_range, max_range: need 0 <= min_range < max_range, got "
                             f"{self.min_range}, {self.max_range}")
        if self.voxel_size is not None and not self.voxel_size > 0:
            raise ValueError(f"voxel_size: expected a positive size [m] or None, got {self.voxel_size!r}")
        if self.kernel not in KERNELS:
            raise ValueError(f"kernel: expected one of {KERNELS}, got {self.kernel!r}")
        if not (self.kernel_scale in ("sqrt_sigma", "sigma/3") or
                (isinstance(self.kernel_scale, (int, float)) and self.kernel_scale > 0)):
            raise ValueError(f"kernel_scale: expected 'sqrt_sigma', 'sigma/3' or a positive number, "
                             f"got {self.kernel_scale!r}")
        if self.deskew_to not in ("scan_time", "sweep_end"):
            raise ValueError(f"deskew_to: expected 'scan_time' or 'sweep_end', got {self.deskew_to!r}")
        if self.reference not in ("map", "previous_scan"):
            raise ValueError(f"reference: expected 'map' or 'previous_scan', got {self.reference!r}")
        if self.fixed_threshold is not None and not self.fixed_threshold > 0:
            raise ValueError(f"fixed_threshold: expected a positive sigma [m] or None, got {self.fixed_threshold!r}")

    @property
    def voxel(self) -> float:
        """The map voxel size v [m]."""
        return self.voxel_size if self.voxel_size is not None else self.max_range / 100.0


def crop_range(points: np.ndarray, min_range: float, max_range: float) -> np.ndarray:
    """The (N,3) points whose distance from the sensor is within [min_range, max_range] [m]."""
    r = np.linalg.norm(points, axis=1)
    return points[(r >= min_range) & (r <= max_range)]


@dataclass
class _State:
    poses: list = field(default_factory=list)
    last_delta: np.ndarray = field(default_factory=lambda: np.eye(4))
    times: list = field(default_factory=list)


class LidarOdometry:
    """Incremental LiDAR odometry: call :meth:`register_frame` with each scan in order.

    config: :class:`LidarOdometryConfig` (defaults if None).
    """

    def __init__(self, config: LidarOdometryConfig | None = None) -> None:
        self.config = config or LidarOdometryConfig()
        c = self.config
        self.threshold = AdaptiveThreshold(c.initial_threshold, c.min_motion, c.max_range)
        self.local_map = VoxelHashMap(c.voxel, c.max_points_per_voxel, max_distance=c.max_range)
        self._state = _State()

    @property
    def poses(self) -> np.ndarray:
        """(K,4,4) the poses T_0_k of the scans registered so far."""
        return np.array(self._state.poses).reshape(-1, 4, 4)

    @property
    def last_pose(self) -> np.ndarray:
        return self._state.poses[-1].copy() if self._state.poses else np.eye(4)

    def sigma(self) -> float:
        """The current correspondence threshold sigma [m] (adaptive or fixed)."""
        c = self.config
        return c.fixed_threshold if c.fixed_threshold is not None else self.threshold.value

    def _kernel_scale(self, sigma: float) -> float:
        ks = self.config.kernel_scale
        if ks == "sqrt_sigma":
            return float(np.sqrt(sigma))
        if ks == "sigma/3":
            return sigma / 3.0
        return float(ks)

    def voxelize(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(frame at v/2 for the map, source at 1.5 v for the registration)."""
        v = self.config.voxel
        frame = voxel_downsample(points, 0.5 * v)
        source = voxel_downsample(frame, 1.5 * v)
        return frame, source

    def register_frame(self, points, timestamps=None, time: float | None = None) -> np.ndarray:
        """Register one scan; returns its pose T_0_k (4,4).

        points: (N,3) in the sensor frame [m] (each at its own firing time for a skewed scan).
        timestamps, time: with ``config.deskew``, the (N,) firing times and the scan time [s]
        (the reference time of the deskewed scan and of its pose, or the latest point time with
        ``deskew_to="sweep_end"``); both required then. The first two scans are not deskewed
        (no motion is known yet).
        """
        c = self.config
        P = as_points("points", points)
        if c.deskew:                                                          # 1. deskew,
            if timestamps is None or time is None:
                raise ValueError("timestamps, time: deskew=True needs each point's time and the scan time")
            st = self._state
            if st.times and not time > st.times[-1]:
                raise ValueError(f"time: scan times must increase; got {time!r} after {st.times[-1]!r}")
            if len(st.times) >= 2:
                t_ref = time if c.deskew_to == "scan_time" else float(np.max(timestamps))
                P = deskew_scan(P, timestamps, st.last_delta, st.times[-1] - st.times[-2], t_ref)
            st.times.append(float(time))
        P = crop_range(P, c.min_range, c.max_range)                           #    crop
        frame, source = self.voxelize(P)                                      # 2. voxelize
        last = self.last_pose
        prediction = last @ self._state.last_delta                            # 3. predict,
        sigma = self.sigma()                                                  #    threshold
        if len(self.local_map) == 0:
            pose = prediction                                                 #    (first scan)
        else:
            pose, _ = icp_robust(source, self.local_map, T_init=prediction,   # 4. register
                                 kernel=c.kernel, kernel_scale=self._kernel_scale(sigma),
                                 max_iterations=c.max_iterations, tolerance=c.tolerance,
                                 max_distance=3.0 * sigma)
        self.threshold.update(invert_pose(prediction) @ pose)                 # 5. update
        if c.reference == "previous_scan":
            self.local_map.clear()
        self.local_map.update(frame, pose)
        self._state.last_delta = invert_pose(last) @ pose if self._state.poses else np.eye(4)
        self._state.poses.append(pose)
        return pose.copy()


def lidar_odometry(scans: Iterable, config: LidarOdometryConfig | None = None,
                   point_times: Iterable | None = None, times=None, **overrides) -> np.ndarray:
    """(N,4,4) poses ``T_0_k`` of every scan in the first scan's frame (the first is the identity).

    scans: an iterable of (M_k,3) point arrays in the sensor frame [m] (e.g. a KITTI loader's
        scans, or ``[s[:, :3] for s in ...]``); (M,4) rows with intensity are accepted (the 4th
        column is ignored).
    config: :class:`LidarOdometryConfig`; keyword ``overrides`` replace single fields, e.g.
        ``lidar_odometry(scans, voxel_size=0.5)``.
    point_times, times: per-point firing times (an iterable of (M_k,) arrays) and the (N,) scan
        times [s]; given both, the scans are deskewed (``deskew=True``), each to its scan time.
    """
    if (point_times is None) != (times is None):
        raise ValueError("point_times, times: give both (to deskew) or neither")
    if point_times is not None:
        overrides.setdefault("deskew", True)
    cfg = replace(config or LidarOdometryConfig(), **overrides)
    odom = LidarOdometry(cfg)
    stamps = iter(point_times) if point_times is not None else None
    scan_times = None if times is None else np.asarray(times, float)
    for i, scan in enumerate(scans):
        arr = np.asarray(scan)
        if arr.ndim == 2 and arr.shape[1] == 4:
            arr = arr[:, :3]
        if stamps is None:
            odom.register_frame(as_points(f"scans[{i}]", arr))
        else:
            odom.register_frame(as_points(f"scans[{i}]", arr), next(stamps), float(scan_times[i]))
    if not odom.poses.size:
        raise ValueError("scans: expected at least one scan")
    return odom.poses


def kiss_icp_odometry(scans: Iterable, voxel_size: float = 1.0, max_range: float = 100.0,
                      point_times: Iterable | None = None) -> np.ndarray:
    """KISS-ICP (the ``kiss-icp`` package) on the same kind of input: (N,4,4) poses T_0_k.

    Without ``point_times`` deskewing is off (the course's default scans are unskewed); with
    them (an iterable of (M_k,) per-point times) KISS-ICP deskews each scan to the *end* of its
    sweep, so its poses belong to each scan's latest point time. The voxel size is set
    explicitly (KISS-ICP's command line takes max_range / 100). The peer of :func:`lidar_odometry`.
    """
    from kiss_icp.config import KISSConfig
    from kiss_icp.kiss_icp import KissICP

    cfg = KISSConfig()
    cfg.mapping.voxel_size = float(voxel_size)
    cfg.data.max_range = float(max_range)
    cfg.data.deskew = point_times is not None
    odom = KissICP(cfg)
    poses = []
    stamps = iter(point_times) if point_times is not None else None
    for scan in scans:
        arr = np.array(scan, dtype=np.float64)[:, :3]      # a writable float64 copy for pybind
        odom.register_frame(arr, np.array([]) if stamps is None else np.array(next(stamps), np.float64))
        poses.append(odom.last_pose.copy())
    return np.array(poses)


METHODS = ("odolib", "odolib-deskew", "kiss-icp", "kiss-icp-deskew")


def run_sequence(name: str = "campus-drive", first: int = 0, end: int | None = None,
                 method: str = "odolib", cache: bool = True, refresh: bool = False,
                 compute: bool = True) -> tuple[np.ndarray, np.ndarray, float] | None:
    """Run a LiDAR odometry on scans ``first..end-1`` of a named simulator sequence.

    method: "odolib" (:func:`lidar_odometry`, default config) or "kiss-icp"
    (:func:`kiss_icp_odometry`), each with "-deskew" to motion-compensate the scans with their
    per-point times (sequences that have them, such as ``campus-drive-skewed``). cache: reuse /
    store the result in the data folder (``<data root>/.results/``, keyed by the sequence's
    version stamp, the range and the method), so that a lecture can show a long run without
    paying for it; a read-only data folder just means no caching. refresh: run anyway and
    overwrite the cached result (a benchmark). compute: if False, return None instead of running
    when there is no cached result.

    Returns ``(poses, ground_truth, seconds_per_scan)``: (N,4,4) estimated and true LiDAR poses in
    the first used scan's frame, and the mean time per scan of the run that made the result
    (measured when it ran, on that machine; reading the scans from disk included). The ground
    truth is taken at the time each method's poses refer to: the scan time, except for
    "kiss-icp-deskew", whose poses belong to the end of each sweep (each scan's latest point
    time; interpolated from the 200 Hz ground truth).
    """
    import hashlib
    import json
    import time

    from .sim.sequences import load_sequence, sequence_path

    if method not in METHODS:
        raise ValueError(f"method: expected one of {METHODS}, got {method!r}")
    seq = load_sequence(name)
    lidar = seq.lidar
    if lidar is None:
        raise ValueError(f"name: the sequence {name!r} has no LiDAR")
    deskew = method.endswith("-deskew")
    if deskew and not lidar.has_point_times:
        raise ValueError(f"method: {method!r} needs per-point times, which {name!r} has not "
                         f"(use a motion-distorted sequence such as 'campus-drive-skewed')")
    end = len(lidar) if end is None else int(end)
    if not 0 <= first < end <= len(lidar):
        raise ValueError(f"first, end: expected 0 <= first < end <= {len(lidar)}, got {first}, {end}")
    folder = sequence_path(name)
    stamp = (folder / ".odolib-sequence.json").read_text() if (folder / ".odolib-sequence.json").exists() else ""
    key = json.dumps([stamp, first, end, method, "lidar-odometry-1"])
    path = folder.parent / ".results" / f"{name}-{method}-{first}-{end}-{hashlib.sha1(key.encode()).hexdigest()[:12]}.npz"

    def ground_truth(pose_times=None):
        # the ground truth at the time the poses belong to (stored with a cached result)
        if method == "kiss-icp-deskew":
            if pose_times is None:
                pose_times = np.array([lidar.point_times(i).max() for i in range(first, end)])
            gt = lidar_poses_at(seq, pose_times)
        else:
            gt = lidar.lidar_poses.poses[first:end]
        return invert_pose(gt[0]) @ gt, pose_times

    if cache and not refresh and path.is_file():
        data = np.load(path)
        gt, _ = ground_truth(data["pose_times"] if "pose_times" in data.files else None)
        return data["poses"], gt, float(data["seconds_per_scan"])
    if not compute:
        return None
    gt, pose_times = ground_truth()
    scans = (lidar.points(i) for i in range(first, end))
    stamps = (lidar.point_times(i) for i in range(first, end)) if deskew else None
    start = time.perf_counter()
    if method.startswith("odolib"):
        poses = lidar_odometry(scans, point_times=stamps, times=lidar.times[first:end] if deskew else None)
    else:
        poses = kiss_icp_odometry(scans, point_times=stamps)
    seconds = (time.perf_counter() - start) / (end - first)
    if cache:
        try:
            path.parent.mkdir(exist_ok=True)
            tmp = path.with_name(path.stem + ".tmp.npz")
            extra = {} if pose_times is None else {"pose_times": pose_times}
            np.savez(tmp, poses=poses, seconds_per_scan=seconds, **extra)
            tmp.replace(path)
        except OSError:
            pass
    return poses, gt, seconds


def exact_deskewed(seq, k: int, t_ref: float) -> np.ndarray:
    """(M,3) scan k of a skewed simulator sequence exactly in the sensor frame at ``t_ref``:
    each point moved by ``T(t_ref)^-1 T(t_i)`` with the true pose of its own column's firing time
    (the answer deskewing approximates)."""
    L = seq.lidar
    P, ts = L.points(k), L.point_times(k)
    cols, col_of = np.unique(ts, return_inverse=True)
    M = (invert_pose(lidar_poses_at(seq, [t_ref])[0]) @ lidar_poses_at(seq, cols))[col_of]
    return np.einsum("nij,nj->ni", M[:, :3, :3], P) + M[:, :3, 3]


def lidar_poses_at(seq, times) -> np.ndarray:
    """(M,4,4) true world poses ``T_w_lidar`` of a simulator sequence (a
    :class:`~odolib.datasets.sequence.Sequence` with ground truth) at the given times [s],
    interpolated on SE(3) from its 200 Hz ground truth: e.g. the pose of every column of a sweep."""
    from .trajectory import interpolate_poses

    gt = seq.ground_truth
    return interpolate_poses(gt.timestamps, gt.poses, np.asarray(times, float)) @ seq.extrinsic("T_b_lidar")


def add_lidar_command(subparsers):
    """Register ``odolib lidar`` on an argparse subparsers object: a (cached) run of a LiDAR
    odometry on a named sequence, with its drift, end-point error and time per scan."""
    p = subparsers.add_parser(
        "lidar", help="run odolib's LiDAR odometry or KISS-ICP on a named sequence (cached)",
        description="Run a LiDAR odometry on scans FIRST..END-1 of a named simulator sequence, or "
                    "reuse the result cached in the data folder, and print its drift.")
    p.add_argument("name", nargs="?", default="campus-drive", help="sequence (default: campus-drive)")
    p.add_argument("--method", choices=METHODS, default="odolib",
                   help="odolib or kiss-icp, '-deskew' to motion-compensate (needs per-point times)")
    p.add_argument("--first", type=int, default=0, help="first scan (default: 0)")
    p.add_argument("--end", type=int, default=None, help="one past the last scan (default: all)")
    p.add_argument("--refresh", action="store_true", help="run even if a cached result exists")
    p.add_argument("--out", default=None, metavar="POSES.txt",
                   help="also write the estimated poses as a KITTI pose file")
    p.set_defaults(func=_run_lidar)
    return p


def _run_lidar(args) -> int:
    from .metrics import kitti_drift, path_length, segment_lengths
    from .trajectory import write_kitti_poses

    result = None if args.refresh else run_sequence(args.name, args.first, args.end, method=args.method,
                                                    compute=False)
    cached = result is not None
    poses, gt, seconds = result or run_sequence(args.name, args.first, args.end, method=args.method,
                                                refresh=args.refresh)
    path = path_length(gt)
    lengths = segment_lengths(path)
    drift = kitti_drift(gt, poses, lengths=lengths)
    end_error = float(np.linalg.norm(poses[-1, :3, 3] - gt[-1, :3, 3]))
    print(f"{args.name} {args.method}: {len(poses)} scans, {path:.0f} m, drift {drift.trans_pct:.3f} % "
          f"over {lengths[0]:g}..{lengths[-1]:g} m segments, end-point error {end_error:.2f} m, "
          f"{1e3 * seconds:.0f} ms per scan ({'cached' if cached else 'this'} run)")
    if args.out:
        write_kitti_poses(args.out, poses)
    return 0
