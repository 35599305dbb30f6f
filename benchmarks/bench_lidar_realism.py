"""Does the simulated LiDAR behave like real data? KISS-ICP on ``campus-drive`` and on
``campus-drive-flat``.

    python benchmarks/bench_lidar_realism.py [--frames N] [--voxel 1.0]

Runs KISS-ICP's Python pipeline (``KissICP(KISSConfig())`` with ``mapping.voxel_size`` set,
``data.deskew = False`` since the scans are unskewed, timestamps ``np.array([])``) over the
LiDAR of both sequences (read from the cache, generated on first use), and prints the
KITTI-style drift next to the ground truth:

* campus-drive: relative translation error [%] over 100..500 m segments (odolib's
  ``kitti_drift``, the devkit's definition) must be at most 1.0 % (real KITTI: ~0.5 %);
  checked against ``kiss_icp.metrics.sequence_error`` on the same poses;
* campus-drive-flat: the ring pattern of the scans on perfectly flat ground pulls
  point-to-point ICP towards zero motion, so KISS-ICP undershoots the path length (the
  first 10 s, the car driving off, are printed separately: the effect starts there).
  Measured (64 x 1024 scans): campus-drive 0.116 % drift, path within 0.3 %; campus-drive-flat
  4 % of the path (KISS-ICP stalls).
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np


def run_kiss(seq, voxel: float) -> np.ndarray:
    from kiss_icp.config import KISSConfig
    from kiss_icp.kiss_icp import KissICP

    cfg = KISSConfig()
    cfg.mapping.voxel_size = voxel
    cfg.data.deskew = False
    cfg.data.max_range = 100.0
    odom = KissICP(cfg)
    poses = []
    for scan in seq.lidar:
        odom.register_frame(scan[:, :3].astype(np.float64), np.array([]))
        poses.append(odom.last_pose.copy())
    return np.array(poses)


def report(name: str, seq, est: np.ndarray, lengths) -> dict:
    from kiss_icp.metrics import sequence_error

    from odolib.metrics import kitti_drift

    gt = seq.lidar.lidar_poses.poses
    drift = kitti_drift(gt, est, lengths=lengths)
    kiss_t, kiss_r = sequence_error(list(gt), list(est))
    path_gt = np.linalg.norm(np.diff(gt[:, :3, 3], axis=0), axis=1).sum()
    path_est = np.linalg.norm(np.diff(est[:, :3, 3], axis=0), axis=1).sum()
    end = np.linalg.norm(gt[-1, :3, 3] - est[-1, :3, 3])
    print(f"{name}: {len(gt)} scans, ground-truth path {path_gt:.1f} m")
    print(f"  KITTI drift (odolib.kitti_drift, {lengths[0]:g}..{lengths[-1]:g} m): "
          f"{drift.trans_pct:.3f} %  {drift.rot_deg_per_m:.5f} deg/m")
    print(f"  kiss_icp.metrics.sequence_error (its 100..800 m):  {kiss_t:.3f} %  {kiss_r:.5f} deg/m")
    print(f"  estimated path {path_est:.1f} m = {100 * path_est / path_gt:.1f} % of the truth "
          f"(undershoot {100 * (1 - path_est / path_gt):+.1f} %), end-point error {end:.2f} m")
    k = min(len(gt), 101)  # driving off: the first 10 s
    off_gt = np.linalg.norm(np.diff(gt[:k, :3, 3], axis=0), axis=1).sum()
    off_est = np.linalg.norm(np.diff(est[:k, :3, 3], axis=0), axis=1).sum()
    print(f"  driving off (first {k - 1} scans, {off_gt:.1f} m): estimated {100 * off_est / off_gt:.1f} % "
          f"of the truth (undershoot {100 * (1 - off_est / off_gt):+.1f} %)")
    return {"drift": drift.trans_pct, "ratio": path_est / path_gt, "off": off_est / off_gt}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=None, help="only the first N scans")
    ap.add_argument("--voxel", type=float, default=1.0, help="KISS-ICP voxel size [m] (max_range / 100)")
    args = ap.parse_args(argv)
    from odolib.sim.sequences import load_sequence

    lengths = (100, 200, 300, 400, 500) if args.frames is None else (10, 20, 40, 80)
    results = {}
    for name in ("campus-drive", "campus-drive-flat"):
        a = time.perf_counter()
        seq = load_sequence(name, frames=args.frames)
        b = time.perf_counter()
        est = run_kiss(seq, args.voxel)
        c = time.perf_counter()
        print(f"[{name}: load/generate {b - a:.1f} s, KISS-ICP {c - b:.1f} s "
              f"({(c - b) / len(est) * 1e3:.0f} ms/scan)]")
        results[name] = report(name, seq, est, lengths)
    ok = results["campus-drive"]["drift"] <= 1.0
    print(f"goal campus-drive drift <= 1.0 %: {'met' if ok else 'NOT met'}; flat-ground undershoot "
          f"{100 * (1 - results['campus-drive-flat']['ratio']):.1f} % (driving off "
          f"{100 * (1 - results['campus-drive-flat']['off']):.1f} %) vs "
          f"{100 * (1 - results['campus-drive']['ratio']):.1f} % (driving off "
          f"{100 * (1 - results['campus-drive']['off']):.1f} %) with relief")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
