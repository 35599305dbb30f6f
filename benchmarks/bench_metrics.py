"""Speed and agreement of odolib's trajectory metrics next to their peers.

Prints, for a drive of N poses (default 5000), the run time of odolib and of the peer
(evo 1.38 for APE/RPE, KISS-ICP for the KITTI drift, evo's file reader for TUM I/O), their
ratio, and the largest relative difference of the results.

    .venv/bin/python benchmarks/bench_metrics.py [N]
"""

from __future__ import annotations

import copy
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from evo.core import metrics as evo_metrics
from evo.core.trajectory import PoseTrajectory3D
from evo.main_ape import ape as evo_ape
from evo.main_rpe import rpe as evo_rpe
from evo.tools import file_interface as evo_fi
from kiss_icp.metrics import sequence_error

from odolib.geometry import se3_exp
from odolib.metrics import ate, kitti_drift, rpe
from odolib.trajectory import Trajectory, read_tum, write_tum


def drive(n: int, seed: int = 0) -> tuple[Trajectory, Trajectory]:
    rng = np.random.default_rng(seed)
    G, P = [np.eye(4)], [np.eye(4)]
    for i in range(n - 1):
        M = se3_exp(np.array([1.0, 0, 0, 0, 0, 0.02 * np.sin(i / 50)])
                    + rng.normal(scale=[0.05, 0.01, 0.01, 0.002, 0.002, 0.002]))
        G.append(G[-1] @ M)
        P.append(P[-1] @ M @ se3_exp(rng.normal(scale=[0.01, 0.01, 0.01, 0.001, 0.001, 0.001])))
    t = 0.1 * np.arange(n)
    return Trajectory(t, np.array(G)), Trajectory(t, np.array(P))


def timed(fn, repeat: int = 3):
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def evo_of(tr: Trajectory) -> PoseTrajectory3D:
    return PoseTrajectory3D(poses_se3=list(tr.poses), timestamps=tr.timestamps.copy())


def rel(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-300)))


def main(n: int) -> None:
    gt, est = drive(n)
    eg, ee = evo_of(gt), evo_of(est)
    rows = []
    rel_t = evo_metrics.PoseRelation.translation_part

    for align, kw in (("se3", dict(align=True)), ("sim3", dict(align=True, correct_scale=True))):
        t_o, r_o = timed(lambda: ate(gt, est, align))
        t_e, r_e = timed(lambda: evo_ape(copy.deepcopy(eg), copy.deepcopy(ee), rel_t, **kw))
        rows.append((f"ATE {align}", t_o, t_e, rel(r_o.errors, r_e.np_arrays["error_array"])))

    for delta, unit, du in ((1, "frames", evo_metrics.Unit.frames), (100.0, "m", evo_metrics.Unit.meters)):
        t_o, r_o = timed(lambda: rpe(gt, est, delta, unit))
        t_e, r_e = timed(lambda: evo_rpe(copy.deepcopy(eg), copy.deepcopy(ee), rel_t, delta=delta,
                                         delta_unit=du, pairs_from_reference=True))
        rows.append((f"RPE {delta:g} {unit}", t_o, t_e, rel(r_o.trans_errors, r_e.np_arrays["error_array"])))

    gl, el = list(gt.poses), list(est.poses)
    t_o, r_o = timed(lambda: kitti_drift(gt, est))
    t_k, r_k = timed(lambda: sequence_error(gl, el))
    rows.append(("KITTI drift (t %)", t_o, t_k, rel(r_o.trans_pct, r_k[0])))
    rows.append(("KITTI drift (r, 3.14)", t_o, t_k, rel(r_o.rot_deg_per_m * np.pi / 3.14, r_k[1])))

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "traj.txt"
        write_tum(path, gt)
        t_o, r_o = timed(lambda: read_tum(path))
        t_e, r_e = timed(lambda: evo_fi.read_tum_trajectory_file(str(path)))
        rows.append(("read TUM", t_o, t_e, float(np.abs(r_o.poses - np.array(r_e.poses_se3)).max())))

    print(f"{n} poses, path {gt.path_length:.0f} m (best of 3 runs)")
    print(f"{'task':<24}{'odolib [ms]':>13}{'peer [ms]':>12}{'peer/odolib':>13}{'max rel diff':>15}")
    for name, a, b, diff in rows:
        print(f"{name:<24}{1e3 * a:>13.2f}{1e3 * b:>12.2f}{b / a:>13.1f}{diff:>15.2e}")
    print("peers: evo 1.38 (APE, RPE, TUM reader; the last column of 'read TUM' is an absolute"
          " pose difference), KISS-ICP (KITTI drift, float32 result)")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 5000)
