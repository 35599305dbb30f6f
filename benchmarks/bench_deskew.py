"""Deskewing next to KISS-ICP's: accuracy on the simulator's skewed sweeps, and time per scan.

    python benchmarks/bench_deskew.py [--scans 20] [--repeat 5]

On ``campus-drive-skewed`` (each LiDAR column fired from the pose of its own instant), for
``--scans`` scans spread over the 40 s (straights and corners):

* **accuracy**: the mean and the largest distance of each point from where it belongs (from the
  simulator's exact pose at every column's time), raw, after ``odolib.deskew.deskew_scan`` to the
  scan time, and after KISS-ICP's ``Preprocessor`` (deskewing to the end of the sweep; compared
  with the exact points in the end-of-sweep frame); both given the same motion, the previous
  frame's ``T(t-0.2)^-1 T(t-0.1)`` of the ground truth, as an odometry would have it;
* **time** per 64 x 1024 scan (~65 000 points), best of ``--repeat``, side by side (KISS-ICP is
  C++ with threads; its time includes its range crop).

The two implement the same equation with different reference times. What remains after either is
the model error of the constant velocity (the motion of this sweep is not exactly the last frame's),
and it grows with the time over which the motion is extrapolated: at most half a sweep (0.05 s)
from the scan time, a whole sweep (0.1 s) from the end. Measured here (the default 20 scans):
raw 16.8 cm mean (largest 1.41 m), odolib 1.33 cm, KISS-ICP 3.09 cm -- 2.3 times ours; 14.4 vs
15.4 ms per scan (ratio 0.93; KISS-ICP's time includes its range crop).
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scans", type=int, default=20)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)

    from kiss_icp.preprocess import Preprocessor

    from odolib.deskew import deskew_scan
    from odolib.geometry import invert_pose
    from odolib.lidar_odometry import exact_deskewed, lidar_poses_at
    from odolib.sim.sequences import load_sequence

    seq = load_sequence("campus-drive-skewed")
    L = seq.lidar
    kiss = Preprocessor(1e9, 0.0, True, 1)
    rows, t_ours, t_kiss = [], [], []
    for k in np.linspace(2, len(L) - 1, args.scans).astype(int):
        t = L.times[k]
        P, ts = L.points(k), L.point_times(k)
        T_prev, T_last = lidar_poses_at(seq, [t - 0.2, t - 0.1])
        delta = invert_pose(T_prev) @ T_last
        ref_mid, ref_end = exact_deskewed(seq, k, t), exact_deskewed(seq, k, ts.max())
        ours = deskew_scan(P, ts, delta, 0.1, t)
        theirs = kiss.preprocess(P, ts, delta)       # its twist spans the sweep's own time span
        err = lambda A, B: np.linalg.norm(A - B, axis=1)
        rows.append((k, err(P, ref_mid), err(ours, ref_mid), err(theirs, ref_end)))
        best = []
        for fn in (lambda: deskew_scan(P, ts, delta, 0.1, t), lambda: kiss.preprocess(P, ts, delta)):
            times = []
            for _ in range(args.repeat):
                s = time.perf_counter()
                fn()
                times.append(time.perf_counter() - s)
            best.append(min(times))
        t_ours.append(best[0])
        t_kiss.append(best[1])
    print(f"campus-drive-skewed, {len(rows)} scans; distance from the exact point [cm], mean / max")
    print(f"{'scan':>5s}{'raw':>16s}{'odolib (scan time)':>22s}{'KISS-ICP (sweep end)':>24s}")
    for k, raw, o, q in rows:
        print(f"{k:5d}{100 * raw.mean():9.2f} /{100 * raw.max():6.1f}{100 * o.mean():14.2f} /{100 * o.max():6.1f}"
              f"{100 * q.mean():16.2f} /{100 * q.max():6.1f}")
    cat = lambda i: np.concatenate([r[i] for r in rows])
    print(f"{'all':>5s}{100 * cat(1).mean():9.2f} /{100 * cat(1).max():6.1f}{100 * cat(2).mean():14.2f} /"
          f"{100 * cat(2).max():6.1f}{100 * cat(3).mean():16.2f} /{100 * cat(3).max():6.1f}")
    print(f"time per scan (median over scans of the best of {args.repeat}): odolib "
          f"{1e3 * np.median(t_ours):.1f} ms, KISS-ICP {1e3 * np.median(t_kiss):.1f} ms "
          f"(ratio {np.median(t_ours) / np.median(t_kiss):.2f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
