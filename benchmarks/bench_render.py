"""Speed of the simulated RGB-D camera (odolib.sim.render) and of writing TUM RGB-D streams.

    python benchmarks/bench_render.py            # render times, PNG encoding, a 60-frame stream
    python benchmarks/bench_render.py --full     # also generate the full desk-rgbd (750 frames)

Goal (issue 3 / brief H3): 640x480 well under 0.1 s per frame, 320x240 faster. Printed: wall
time (what a user waits; other processes on the machine inflate it) and CPU time of this
process, median and 90th percentile over frames along the desk-rgbd motion, and the ratio to
the 0.1 s goal.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from odolib.camera import T_BODY_OPTICAL, TUM_DEFAULT
from odolib.sim.desk import desk_world
from odolib.sim.render import RenderOptions, RgbdRenderer
from odolib.sim.rgbd_sequences import build_desk_rgbd, desk_camera_motion
from odolib.sim.world import lab_world

GOAL = 0.1   # s per 640x480 frame


def _time_frames(renderer, poses, repeats=2):
    wall, cpu = [], []
    for T in poses:
        w, c = [], []
        for _ in range(repeats):
            t0, p0 = time.perf_counter(), time.process_time()
            renderer.render(T)
            w.append(time.perf_counter() - t0)
            c.append(time.process_time() - p0)
        wall.append(min(w))
        cpu.append(min(c))
    return np.array(wall), np.array(cpu)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--full", action="store_true", help="generate the full desk-rgbd too")
    ap.add_argument("--frames", type=int, default=40, help="poses per timing row")
    args = ap.parse_args()

    motion = desk_camera_motion(0)
    t = np.linspace(0.0, 24.9, args.frames)
    desk_poses = motion.pose(t) @ T_BODY_OPTICAL
    rng = np.random.default_rng(0)
    lab_poses = []
    for _ in range(args.frames):
        yaw = rng.uniform(0, 2 * np.pi)
        xy = rng.uniform(-2.5, 2.5, 2)
        c, s = np.cos(yaw), np.sin(yaw)
        T = np.eye(4)
        T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
        T[:3, 3] = [xy[0], xy[1], 0.4]
        lab_poses.append(T @ T_BODY_OPTICAL)

    print(f"{'scene':8s} {'size':8s} {'mode':14s} {'facets':>6s} {'build s':>7s} "
          f"{'wall med ms':>11s} {'p90':>6s} {'cpu med ms':>10s} {'goal 100 ms / med':>17s}")
    for scene, world, poses in (("desk", desk_world(0), desk_poses), ("lab", lab_world(0), lab_poses)):
        for cam in (TUM_DEFAULT, TUM_DEFAULT.scaled(0.5)):
            for mode, opts, blur in (("noise", RenderOptions(), 1), ("exact", RenderOptions(noise=False), 1),
                                     ("blur 7 sub", RenderOptions(), 7)):
                if blur > 1 and scene == "lab":
                    continue
                t0 = time.perf_counter()
                r = RgbdRenderer(world, cam, opts)
                build = time.perf_counter() - t0
                ps = poses if blur == 1 else [np.repeat(P[None], blur, axis=0) for P in poses[::4]]
                wall, cpu = _time_frames(r, ps)
                print(f"{scene:8s} {cam.width}x{cam.height:<4d} {mode:14s} {len(r.scene.facets):6d} "
                      f"{build:7.2f} {np.median(wall) * 1e3:11.1f} {np.percentile(wall, 90) * 1e3:6.1f} "
                      f"{np.median(cpu) * 1e3:10.1f} {GOAL / np.median(wall):17.2f}x")

    # PNG encoding of one frame (the TUM format) at the stream's compression level 1
    r = RgbdRenderer(desk_world(0), TUM_DEFAULT, RenderOptions())
    rgb, depth = r.render(desk_poses[3])
    d16 = np.round(depth * 5000).astype(np.uint16)
    for lvl in (1, 3):
        t0 = time.perf_counter()
        for _ in range(5):
            cv2.imencode(".png", rgb, [cv2.IMWRITE_PNG_COMPRESSION, lvl])
            cv2.imencode(".png", d16, [cv2.IMWRITE_PNG_COMPRESSION, lvl])
        print(f"PNG encode rgb+depth 640x480, level {lvl}: {(time.perf_counter() - t0) / 5 * 1e3:.1f} ms")

    tmp = Path(tempfile.mkdtemp(prefix="bench_render_"))
    try:
        n = 60
        t0 = time.perf_counter()
        build_desk_rgbd(tmp / "short", frames=n)
        dt = time.perf_counter() - t0
        print(f"desk-rgbd, first {n} frames written: {dt:.1f} s ({dt / n * 1e3:.0f} ms/frame incl. "
              f"renderer build); 750 frames extrapolate to ~{dt / n * 750:.0f} s")
        if args.full:
            t0 = time.perf_counter()
            out = build_desk_rgbd(tmp / "full")
            dt = time.perf_counter() - t0
            size = sum(f.stat().st_size for f in out.rglob("*") if f.is_file()) / 2 ** 20
            print(f"desk-rgbd full (750 frames, 640x480): {dt:.1f} s, {size:.0f} MB on disk")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
