"""Realism of the simulated RGB-D camera on the full desk-rgbd, per named segment.

    python benchmarks/bench_rgbd_realism.py [--data FOLDER] [--step 1]

For consecutive frame pairs of each segment of desk-rgbd (nominal, exposure, low_texture,
motion_blur, fast_motion):

* ORB (cv2.ORB_create(1000)) + cross-checked Hamming matching + back-projection with depth +
  RANSAC rigid fit (odolib.alignment.ransac_rigid, 2 cm): median RPE per frame [mm, deg] and
  the median inlier count; the issue's target on the nominal part is <= 10 mm and 0.5 deg
  (real TUM fr1/desk with the same kind of pipeline: a few mm to 1-2 cm);
* direct alignment (odolib.direct.direct_align, 3 levels): median RPE;
* brightness constancy: median |r| of the photometric residual at the true pose [grey levels].

The sequence comes from the cache (odolib.sim.sequences.sequence_path("desk-rgbd"),
generated on first use) unless --data names a folder.
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np

from odolib.alignment import ransac_rigid
from odolib.camera import backproject
from odolib.datasets.tum_rgbd import TumRgbdSequence
from odolib.direct import direct_align, photometric_residuals
from odolib.geometry import invert_pose, rotation_angle


def _err(T, T_gt):
    E = invert_pose(T_gt) @ T
    return np.linalg.norm(E[:3, 3]) * 1e3, np.degrees(rotation_angle(E[:3, :3]))


def orb_motion(orb, matcher, K, g0, d0, g1, d1, seed):
    kp0, des0 = orb.detectAndCompute(g0, None)
    kp1, des1 = orb.detectAndCompute(g1, None)
    if des0 is None or des1 is None or len(kp0) < 3 or len(kp1) < 3:
        return None, 0
    m = matcher.match(des0, des1)
    if len(m) < 3:
        return None, 0
    uv0 = np.array([kp0[x.queryIdx].pt for x in m])
    uv1 = np.array([kp1[x.trainIdx].pt for x in m])
    z0 = d0[np.round(uv0[:, 1]).astype(int), np.round(uv0[:, 0]).astype(int)]
    z1 = d1[np.round(uv1[:, 1]).astype(int), np.round(uv1[:, 0]).astype(int)]
    ok = (z0 > 0) & (z1 > 0)
    if ok.sum() < 3:
        return None, 0
    try:
        R, t, inl = ransac_rigid(backproject(K, uv0[ok], z0[ok]), backproject(K, uv1[ok], z1[ok]),
                                 threshold=0.02, iterations=300, seed=seed)
    except ValueError:
        return None, 0
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T, int(inl.sum())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=None, help="a desk-rgbd folder (default: the cache)")
    ap.add_argument("--step", type=int, default=2, help="use every step-th pair of a segment")
    args = ap.parse_args()
    if args.data is None:
        from odolib.sim.sequences import sequence_path
        t0 = time.perf_counter()
        path = sequence_path("desk-rgbd")
        print(f"desk-rgbd at {path} ({time.perf_counter() - t0:.1f} s to get it)")
    else:
        path = args.data
    seq = TumRgbdSequence(path)
    _, gt = seq.ground_truth_at_frames()
    K = seq.camera.K
    orb = cv2.ORB_create(1000)
    matcher = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True)
    print(f"{len(seq)} frames, {seq.camera.width}x{seq.camera.height}")
    print("median RPE per pair; 'bad' = share of pairs with an error above 10 mm or 1 deg "
          "(ORB: or no estimate at all)")
    print(f"{'segment':12s} {'pairs':>5s} | {'ORB mm':>7s} {'deg':>6s} {'inliers':>7s} {'bad':>5s} | "
          f"{'direct mm':>9s} {'deg':>6s} {'bad':>5s} | {'|r| at truth':>12s} {'|r| no motion':>13s}")
    for s in seq.segments:
        if s["name"] == "transition":
            continue
        pairs = range(max(1, s["first_frame"] + 1), s["last_frame"] + 1, args.step)
        orb_e, dir_e, inl, fails, r_gt, r_id = [], [], [], 0, [], []
        for i in pairs:
            g0, d0, g1, d1 = seq.gray(i - 1), seq.depth(i - 1), seq.gray(i), seq.depth(i)
            T_gt = invert_pose(gt.poses[i]) @ gt.poses[i - 1]
            T, n = orb_motion(orb, matcher, K, g0, d0, g1, d1, seed=i)
            if T is None:
                fails += 1
            else:
                orb_e.append(_err(T, T_gt))
                inl.append(n)
            dir_e.append(_err(direct_align(g0, d0, g1, K, levels=3), T_gt))
            r_gt.append(np.median(np.abs(photometric_residuals(g0, d0, g1, K, T_gt))))
            r_id.append(np.median(np.abs(photometric_residuals(g0, d0, g1, K, np.eye(4)))))
        oe = np.array(orb_e) if orb_e else np.full((1, 2), np.nan)
        de = np.array(dir_e)
        bad = lambda e: np.sum((e[:, 0] > 10.0) | (e[:, 1] > 1.0))      # noqa: E731
        orb_bad = (fails + (bad(oe) if orb_e else 0)) / len(pairs)
        print(f"{s['name']:12s} {len(pairs):5d} | {np.median(oe[:, 0]):7.2f} {np.median(oe[:, 1]):6.3f} "
              f"{np.median(inl) if inl else 0:7.0f} {orb_bad:5.0%} | "
              f"{np.median(de[:, 0]):9.2f} {np.median(de[:, 1]):6.3f} {bad(de) / len(pairs):5.0%} | "
              f"{np.median(r_gt):12.2f} {np.median(r_id):13.2f}")
    print("target (issue 3): ORB median RPE <= 10 mm and 0.5 deg per frame on the nominal part")


if __name__ == "__main__":
    main()
