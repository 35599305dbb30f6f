"""Time and memory of the simulator: one LiDAR scan, and generating every named sequence.

    python benchmarks/bench_sim.py [--out DIR] [--only NAME ...] [--frames N] [--workers W]

Prints the median time of a LiDAR scan (64 x 1024 rays as in the sequences, and 64 x 1800,
the sensor's default; the worlds of campus-drive and campus-drive-flat),
the wall time of each named sequence (into a fresh folder: DIR or a temporary one), the total,
and the peak resident memory of this process and of its worker processes. Goal (issue 3): all
named sequences in at most 5 minutes on a 2-core machine, memory well below 4 GB, a LiDAR scan
well under 0.2 s.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _peak_mb(who: int) -> float:
    return resource.getrusage(who).ru_maxrss / 1024.0  # Linux: kilobytes


def bench_scan(repeats: int = 10) -> None:
    from odolib.sim.lidar import Lidar, LidarConfig
    from odolib.sim.motion import car_loop_motion
    from odolib.sim.sequences import CAR_LIDAR_AZIMUTH_STEPS, CAR_LIDAR_MOUNT
    from odolib.sim.world import urban_world

    for flat, steps in ((False, CAR_LIDAR_AZIMUTH_STEPS), (False, 1800), (True, CAR_LIDAR_AZIMUTH_STEPS)):
        world = urban_world(0, flat_ground=flat, parked_cars=not flat, street_furniture=not flat)
        motion = car_loop_motion(world)
        lidar = Lidar(LidarConfig(azimuth_steps=steps), T_b_l=CAR_LIDAR_MOUNT)
        rng = np.random.default_rng(0)
        lidar.scan(world, motion, 5.0, rng)  # warm-up
        times, cpu, npts = [], [], []
        for t in np.linspace(3.0, motion.t1 - 3.0, repeats):
            a, c = time.perf_counter(), time.process_time()
            s = lidar.scan(world, motion, float(t), rng)
            times.append(time.perf_counter() - a)
            cpu.append(time.process_time() - c)
            npts.append(len(s.points))
        print(f"LiDAR scan ({'campus-drive-flat' if flat else 'campus-drive'} world, {lidar.config.rings} x "
              f"{lidar.config.azimuth_steps} rays): median {np.median(times) * 1e3:.0f} ms wall, "
              f"{np.median(cpu) * 1e3:.0f} ms CPU, max {np.max(times) * 1e3:.0f} ms wall, "
              f"{np.mean(npts):.0f} points (load average {os.getloadavg()[0]:.1f})")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=None, help="cache folder to fill (default: a temporary one, removed)")
    ap.add_argument("--only", nargs="*", default=None, help="sequence names (default: all)")
    ap.add_argument("--frames", type=int, default=None, help="short versions with N frames")
    ap.add_argument("--workers", type=int, default=None, help="LiDAR worker processes (ODOLIB_SIM_WORKERS)")
    ap.add_argument("--no-scan", action="store_true", help="skip the single-scan timing")
    args = ap.parse_args(argv)
    if args.workers:
        os.environ["ODOLIB_SIM_WORKERS"] = str(args.workers)
    if not args.no_scan:
        bench_scan()
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="odolib-bench-"))
    os.environ["ODOLIB_DATA"] = str(out)
    from odolib.sim.sequences import list_sequences, sequence_path

    names = args.only or list_sequences()
    total = 0.0
    print(f"generating into {out} (cpu count {os.cpu_count()}, load {os.getloadavg()[0]:.1f})")
    for name in names:
        a = time.perf_counter()
        p = sequence_path(name, frames=args.frames)
        dt = time.perf_counter() - a
        total += dt
        size = sum(f.stat().st_size for f in p.rglob("*") if f.is_file()) / 1e6
        print(f"  {name:<18} {dt:7.1f} s  {size:8.1f} MB  -> {p}")
    a = time.perf_counter()
    for name in names:
        sequence_path(name, frames=args.frames)
    print(f"  second call (cache hit) for all: {time.perf_counter() - a:.3f} s")
    print(f"total generation: {total:.1f} s (goal <= 300 s for all named sequences)")
    print(f"peak RSS: this process {_peak_mb(resource.RUSAGE_SELF):.0f} MB, largest worker "
          f"{_peak_mb(resource.RUSAGE_CHILDREN):.0f} MB (goal well below 4096 MB)")
    if not args.out:
        shutil.rmtree(out, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
