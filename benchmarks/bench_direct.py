"""Speed and accuracy of odolib.direct.direct_align on desk-rgbd, next to OpenCV's RGB odometry.

    python benchmarks/bench_direct.py                 # first 60 frames (nominal segment)
    python benchmarks/bench_direct.py --full          # full desk-rgbd, table per segment

Frame-to-frame alignment of consecutive frames (T_cur_ref), errors against the ground truth
(translation [mm] and rotation [deg] of ``inv(T_gt) T``, median over pairs), time per pair at
640x480 and 320x240. Goal (brief H3): >= 5 pairs/s with three levels at 640x480. The peer is
``cv2.Odometry`` of type RGB (OpenCV 5: the dense photometric odometry of Steinbruecker et al.
2011, 4 levels, 7-10 iterations each). Wall times include waiting for the CPU when other
processes run; CPU time is this process's.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from odolib.camera import TUM_DEFAULT
from odolib.datasets.tum_rgbd import TumRgbdSequence
from odolib.direct import direct_align
from odolib.geometry import invert_pose, rotation_angle
from odolib.sim.rgbd_sequences import build_desk_rgbd


def _err(T, T_gt):
    E = invert_pose(T_gt) @ T
    return np.linalg.norm(E[:3, 3]) * 1e3, np.degrees(rotation_angle(E[:3, :3]))


def _run(seq, pairs, method):
    _, gt = seq.ground_truth_at_frames()
    K = seq.camera.K
    errs, wall, cpu = [], [], []
    cache = {}

    def load(i):
        if i not in cache:
            cache.clear() if len(cache) > 4 else None
            cache[i] = (seq.gray(i), seq.depth(i))
        return cache[i]

    for i in pairs:
        (I0, D0), (I1, D1) = load(i - 1), load(i)
        t0, p0 = time.perf_counter(), time.process_time()
        T = method(I0, D0, I1, D1, K)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - p0)
        errs.append(_err(T, invert_pose(gt.poses[i]) @ gt.poses[i - 1]) if T is not None else (np.nan, np.nan))
    e = np.array(errs)
    return np.nanmedian(e[:, 0]), np.nanmedian(e[:, 1]), np.mean(np.isnan(e[:, 0])), np.median(wall), np.median(cpu)


def _methods():
    def ours(**kw):
        return lambda I0, D0, I1, D1, K: direct_align(I0, D0, I1, K, **kw)

    def opencv(I0, D0, I1, D1, K):
        s = cv2.OdometrySettings()
        s.setCameraMatrix(K.astype(np.float32))
        odo = cv2.Odometry(cv2.OdometryType_RGB, s, cv2.OdometryAlgoType_COMMON)
        f0, f1 = cv2.OdometryFrame(D0, I0), cv2.OdometryFrame(D1, I1)
        odo.prepareFrames(f0, f1)
        ok, Rt = odo.compute(f0, f1)
        return Rt if ok else None

    return {
        "odolib dense, 3 levels": ours(levels=3),
        "odolib dense, 3 levels, stop at 1": ours(levels=3, finest_level=1),
        "odolib semi-dense, 3 levels": ours(levels=3, semi_dense=True),
        "odolib dense, 3 levels, huber": ours(levels=3, weights="huber"),
        "OpenCV Odometry RGB (peer)": opencv,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--full", action="store_true", help="use the full desk-rgbd, table per segment")
    ap.add_argument("--frames", type=int, default=61)
    ap.add_argument("--data", type=Path, default=None, help="an existing desk-rgbd folder")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench_direct_"))
    frames = None if args.full else args.frames
    for cam in (TUM_DEFAULT, TUM_DEFAULT.scaled(0.5)):
        if args.data is not None and cam is TUM_DEFAULT:
            seq = TumRgbdSequence(args.data)
        else:
            seq = TumRgbdSequence(build_desk_rgbd(tmp / f"desk{cam.width}", frames=frames, camera=cam))
        print(f"\n{cam.width}x{cam.height}, {len(seq)} frames")
        if args.full and seq.segments:
            groups = [(s["name"], range(max(1, s["first_frame"]), s["last_frame"] + 1, 3))
                      for s in seq.segments if s["name"] != "transition"]
        else:
            groups = [("all", range(1, len(seq), 2))]
        print(f"{'method':38s} {'segment':12s} {'t err mm':>9s} {'r err deg':>9s} {'fail':>5s} "
              f"{'wall ms':>8s} {'cpu ms':>7s} {'pairs/s':>8s}")
        res = {}
        for name, fn in _methods().items():
            for gname, pairs in groups:
                et, er, fail, w, c = _run(seq, list(pairs), fn)
                res[name, gname] = (et, w, c)
                print(f"{name:38s} {gname:12s} {et:9.2f} {er:9.3f} {fail:5.0%} {w * 1e3:8.0f} "
                      f"{c * 1e3:7.0f} {1 / w:8.1f}")
        peer = "OpenCV Odometry RGB (peer)"
        for name in _methods():
            if name == peer:
                continue
            for gname, _ in groups:
                et, w, c = res[name, gname]
                pe, pw, pc = res[peer, gname]
                print(f"ratio to peer  {name:38s} {gname:12s} error x{et / pe:5.2f}  wall time "
                      f"x{w / pw:5.2f}  cpu time x{c / pc:5.2f}")
        print("goal: >= 5 pairs/s for 'odolib dense, 3 levels' at 640x480")


if __name__ == "__main__":
    main()
