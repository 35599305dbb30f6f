"""Time per frame and accuracy of odolib's feature-based and direct visual odometry on desk-rgbd,
at 640x480 and 320x240, next to OpenCV peers.

    python benchmarks/bench_vo.py                  # the first 150 frames (nominal segment)
    python benchmarks/bench_vo.py --frames 300

Each odometry runs frame to frame over the frames and chains its motions; errors are against
the ground truth: RPE over one frame (translation [mm], rotation [deg], median and RMSE) and the
ATE after an SE(3) alignment [cm]. Time per frame: wall-clock median [ms] (includes waiting for
the CPU when other processes run) and the process's CPU time [ms], frames/s from the wall
median. Goals (issue 7): feature VO >= 20 frames/s at 320x240, direct VO >= 5 frames/s with
three pyramid levels.

Peers, built from OpenCV 5 calls on the same frames:

* feature VO: ``cv2.ORB_create`` + ``cv2.BFMatcher(NORM_HAMMING, crossCheck=True)`` +
  back-projection of the reference keypoints + ``cv2.solvePnPRansac`` (the usual OpenCV RGB-D
  feature odometry);
* direct VO: ``cv2.Odometry`` of type RGB (the dense photometric odometry of Steinbruecker et
  al. 2011), chained the same way.
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np

from odolib import metrics
from odolib.camera import backproject
from odolib.geometry import invert_pose, se3
from odolib.sim.sequences import load_sequence
from odolib.visual_odometry import (DirectVO, DirectVOConfig, FeatureVO, FeatureVOConfig, depth_at,
                                    load_rgbd_frames)


class _OpenCVFeatureVO:
    """The peer: ORB, brute-force Hamming matching with cross-check, PnP RANSAC."""

    def __init__(self, K, n=600):
        self.K = K.astype(np.float64)
        self.orb = cv2.ORB_create(n)
        self.bf = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True)
        self.prev = None
        self.poses = [np.eye(4)]
        self.vel = np.eye(4)

    def track(self, gray, depth):
        kp, des = self.orb.detectAndCompute(gray, None)
        if self.prev is not None:
            kp0, des0, d0 = self.prev
            T = None
            if des is not None and des0 is not None:
                m = self.bf.match(des0, des)
                uv0 = np.array([kp0[x.queryIdx].pt for x in m]).reshape(-1, 2)
                uv1 = np.array([kp[x.trainIdx].pt for x in m]).reshape(-1, 2)
                z = depth_at(d0, uv0)
                ok = z > 0
                if ok.sum() >= 6:
                    P = backproject(self.K, uv0[ok], z[ok])
                    good, rvec, tvec, inl = cv2.solvePnPRansac(P, uv1[ok], self.K, None,
                                                               reprojectionError=2.0)
                    if good and inl is not None and len(inl) >= 12:
                        T = se3(cv2.Rodrigues(rvec)[0], tvec.ravel())
            T = self.vel if T is None else T
            self.vel = T
            self.poses.append(self.poses[-1] @ invert_pose(T))
        self.prev = (kp, des, depth)


class _OpenCVDirectVO:
    """The peer: cv2.Odometry (RGB, photometric), chained frame to frame."""

    def __init__(self, K):
        s = cv2.OdometrySettings()
        s.setCameraMatrix(K.astype(np.float32))
        self.odo = cv2.Odometry(cv2.OdometryType_RGB, s, cv2.OdometryAlgoType_COMMON)
        self.prev = None
        self.poses = [np.eye(4)]
        self.vel = np.eye(4)

    def track(self, gray, depth):
        f1 = cv2.OdometryFrame(depth, gray)
        if self.prev is not None:
            f0 = self.prev
            self.odo.prepareFrames(f0, f1)
            ok, Rt = self.odo.compute(f0, f1)
            T = np.asarray(Rt, float) if ok else self.vel
            self.vel = T
            self.poses.append(self.poses[-1] @ invert_pose(T))
            self.prev = f1
        else:
            self.odo.prepareFrame(f1)
            self.prev = f1


def _run(make, frames, gt):
    vo = make()
    wall, cpu = [], []
    for g, d in frames:
        t0, p0 = time.perf_counter(), time.process_time()
        vo.track(g, d)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - p0)
    poses = np.asarray(vo.poses)
    r = metrics.rpe(gt, poses)
    a = metrics.ate(gt, poses)
    return dict(t_med=1e3 * np.median(r.trans_errors), t_rmse=1e3 * r.trans.rmse,
                r_med=np.degrees(np.median(r.rot_errors)), ate=100 * a.rmse,
                wall=1e3 * np.median(wall[1:]), cpu=1e3 * np.median(cpu[1:]))


def _methods(K):
    return {
        "odolib feature VO (ORB, 3D-3D)": lambda: FeatureVO(K),
        "odolib feature VO (ORB, 3D-2D)": lambda: FeatureVO(K, FeatureVOConfig(motion="3d-2d")),
        "odolib feature VO (KLT, 3D-3D)": lambda: FeatureVO(K, FeatureVOConfig(front_end="klt")),
        "OpenCV ORB + BF + PnP (peer)": lambda: _OpenCVFeatureVO(K),
        "odolib direct VO (dense, 3 lv)": lambda: DirectVO(K),
        "odolib direct VO (semi-dense, 3 lv)": lambda: DirectVO(K, DirectVOConfig(semi_dense=True)),
        "OpenCV Odometry RGB (peer)": lambda: _OpenCVDirectVO(K),
    }


PEERS = {"feature": "OpenCV ORB + BF + PnP (peer)", "direct": "OpenCV Odometry RGB (peer)"}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=150, help="frames from the start of desk-rgbd")
    args = ap.parse_args()
    rgbd = load_sequence("desk-rgbd").rgbd
    idx = range(min(args.frames, len(rgbd)))
    head = (f"{'method':38s} {'res':>7s} {'RPE mm':>7s} {'(rmse)':>7s} {'RPE deg':>8s} "
            f"{'ATE cm':>7s} {'wall ms':>8s} {'cpu ms':>7s} {'fps':>6s}")
    results = {}
    for half in (False, True):
        frames, T_w_c, cam = load_rgbd_frames(rgbd, idx, half=half)
        gt = invert_pose(T_w_c[0]) @ T_w_c
        res = f"{cam.width}x{cam.height}"
        print(f"\n{res}, {len(frames)} frames of desk-rgbd (nominal segment)\n{head}")
        for name, make in _methods(cam.K).items():
            r = _run(make, frames, gt)
            results[name, res] = r
            print(f"{name:38s} {res:>7s} {r['t_med']:7.2f} {r['t_rmse']:7.2f} {r['r_med']:8.3f} "
                  f"{r['ate']:7.2f} {r['wall']:8.1f} {r['cpu']:7.1f} {1e3 / r['wall']:6.1f}")
    print("\nratios to the peer of the same kind and resolution (odolib / OpenCV)")
    for (name, res), r in results.items():
        if name in PEERS.values():
            continue
        p = results[PEERS["feature" if "feature" in name else "direct"], res]
        print(f"{name:38s} {res:>7s}  RPE x{r['t_med'] / p['t_med']:5.2f}  ATE x{r['ate'] / p['ate']:5.2f}"
              f"  wall time x{r['wall'] / p['wall']:5.2f}  cpu time x{r['cpu'] / p['cpu']:5.2f}")
    f = results["odolib feature VO (ORB, 3D-3D)", "320x240"]
    d = results["odolib direct VO (dense, 3 lv)", "320x240"]
    d640 = results["odolib direct VO (dense, 3 lv)", "640x480"]
    print(f"\ngoals: feature VO at 320x240 {1e3 / f['wall']:.1f} frames/s (goal >= 20); direct VO "
          f"with 3 levels {1e3 / d['wall']:.1f} frames/s at 320x240, {1e3 / d640['wall']:.1f} at "
          f"640x480 (goal >= 5)")


if __name__ == "__main__":
    main()
