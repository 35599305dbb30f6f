"""odolib's LiDAR odometry next to KISS-ICP on the same campus-drive scans.

Prints drift (KITTI-style relative translation error [%] over 100..800 m, or shorter segments
for short runs) and time per scan of both, with the ratios; goal (issue 6): drift at most
1.5x KISS-ICP's and time per scan at most 5x. Run from the repository root:

    .venv/bin/python benchmarks/bench_lidar_odometry.py [--sequence campus-drive] [--frames N]
        [--first K] [--save DIR]

``--frames`` limits the run to N scans (default: all), ``--first`` skips the first K scans. The
results are also stored in the data folder's cache (``odolib.lidar_odometry.run_sequence``),
from which the m03 lecture shows the full loop. ``--save DIR`` writes both trajectories and the
ground truth as KITTI pose files (LiDAR poses in the first scan's frame) for ``odolib eval`` or
evo. KISS-ICP runs its C++ core with its own threads (TBB), odolib is numpy/scipy; the figures
depend on the machine and on its load (reading the scans from disk is included in both).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    from odolib.lidar_odometry import run_sequence
    from odolib.metrics import kitti_drift, path_length, segment_lengths
    from odolib.sim.sequences import load_sequence

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sequence", default="campus-drive")
    ap.add_argument("--frames", type=int, default=None)
    ap.add_argument("--first", type=int, default=0)
    ap.add_argument("--save", type=Path, default=None)
    args = ap.parse_args(argv)

    n = len(load_sequence(args.sequence).lidar)
    last = n if args.frames is None else min(n, args.first + args.frames)
    # each run reads the scans from disk one by one (945 scans are 2.6 GB as float64) and
    # refreshes the cached result that lectures/m03_icp.ipynb shows for the full loop
    kiss, gt, t_kiss = run_sequence(args.sequence, args.first, last, method="kiss-icp", refresh=True)
    ours, _, t_ours = run_sequence(args.sequence, args.first, last, method="odolib", refresh=True)
    path = path_length(gt)
    lengths = segment_lengths(path)
    d_kiss = kitti_drift(gt, kiss, lengths=lengths)
    d_ours = kitti_drift(gt, ours, lengths=lengths)
    end_kiss = float(np.linalg.norm(kiss[-1, :3, 3] - gt[-1, :3, 3]))
    end_ours = float(np.linalg.norm(ours[-1, :3, 3] - gt[-1, :3, 3]))

    print(f"{args.sequence}: scans {args.first}..{last - 1} ({last - args.first} scans, {path:.0f} m); drift over "
          f"segments of {lengths[0]:g}..{lengths[-1]:g} m")
    print(f"{'':24s}{'odolib':>12s}{'KISS-ICP':>12s}{'ratio':>10s}")
    rows = [("drift [%]", d_ours.trans_pct, d_kiss.trans_pct),
            ("rotation [deg/100 m]", 100 * d_ours.rot_deg_per_m, 100 * d_kiss.rot_deg_per_m),
            ("end-point error [m]", end_ours, end_kiss),
            ("time per scan [ms]", 1e3 * t_ours, 1e3 * t_kiss)]
    for name, a, b in rows:
        print(f"{name:24s}{a:12.3f}{b:12.3f}{a / b if b else float('nan'):10.2f}")
    ok_drift = d_ours.trans_pct <= 1.5 * d_kiss.trans_pct
    ok_time = t_ours <= 5.0 * t_kiss
    print(f"goals: drift <= 1.5x KISS-ICP: {'yes' if ok_drift else 'NO'}; "
          f"time per scan <= 5x KISS-ICP: {'yes' if ok_time else 'NO'}")
    if args.save is not None:
        from odolib.trajectory import Trajectory, write_kitti_poses
        args.save.mkdir(parents=True, exist_ok=True)
        t = load_sequence(args.sequence).lidar.times[args.first:last]
        for name, P in (("odolib", ours), ("kiss_icp", kiss), ("ground_truth", gt)):
            write_kitti_poses(args.save / f"{name}.txt", Trajectory(t, P))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
