"""Speed of the m05 references next to their peers, on the same inputs.

    .venv/bin/python benchmarks/bench_fusion.py

* one Kalman update (4 states, 2-D measurement): odolib.filters.kf_update vs filterpy.kalman.update;
* the Madgwick MARG filter over 24 000 samples (the lab robot's 120 s at 200 Hz): odolib's
  madgwick_filter vs a loop over ahrs' Madgwick.updateMARG (and the largest difference);
* the planar EKF (wheels + gyro + gated GNSS) over a 60 s simulated drive (3000 wheel epochs,
  250 fixes): odolib.fusion.ekf_fusion, in seconds and in real time factors.

Timings are the best of a few repetitions (the machine is shared: the ratios are what matter).
"""

from __future__ import annotations

import time

import numpy as np
from ahrs.filters import Madgwick
from filterpy import kalman as fk

from odolib import filters, madgwick
from odolib.fusion import FusionConfig, ekf_fusion
from odolib.fusion_runs import simulate_drive


def best(fn, repeat=5):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main() -> None:
    rng = np.random.default_rng(0)
    A = rng.normal(size=(4, 4))
    x, P = rng.normal(size=4), A @ A.T + np.eye(4)
    z, H, R = rng.normal(size=2), rng.normal(size=(2, 4)), 0.3 * np.eye(2)
    n = 2000
    t_ours, _ = best(lambda: [filters.kf_update(x, P, z, H, R) for _ in range(n)])
    t_peer, _ = best(lambda: [fk.update(x, P, z, R, H) for _ in range(n)])
    print(f"{'kf_update, 4 states, 2-D z':38s} odolib {1e6 * t_ours / n:7.1f} µs   filterpy {1e6 * t_peer / n:7.1f} µs   "
          f"ratio {t_ours / t_peer:5.2f}")

    N = 24000
    t = np.arange(N) / 200.0
    G = rng.normal(0, 0.05, (N, 3))
    Acc = rng.normal(0, 0.2, (N, 3)) + [0, 0, 9.81]
    M = rng.normal(0, 0.3, (N, 3)) + [1.4, 20.9, -43.5]
    t_ours, q_ours = best(lambda: madgwick.madgwick_filter(t, G, Acc, M, beta=0.041), repeat=2)

    def peer_run():
        f = Madgwick(gain=0.041)
        q = q_ours[0].copy()
        out = [q]
        for k in range(1, N):
            q = np.asarray(f.updateMARG(q, G[k], Acc[k], M[k], dt=t[k] - t[k - 1]))
            out.append(q)
        return np.array(out)

    t_peer, q_peer = best(peer_run, repeat=2)
    print(f"{'Madgwick MARG, 24000 samples':38s} odolib {t_ours:7.2f} s    ahrs     {t_peer:7.2f} s    ratio "
          f"{t_ours / t_peer:5.2f}   largest difference {np.abs(q_ours - q_peer).max():.1e}")

    run = simulate_drive(1)
    cfg = FusionConfig(sigma_v=0.2, sigma_omega=0.01)
    t_ekf, _ = best(lambda: ekf_fusion(run.without_ground_truth(), run.pose0(), cfg), repeat=3)
    print(f"{'EKF fusion, 60 s drive (3000 epochs)':38s} odolib {t_ekf:7.2f} s    "
          f"{60.0 / t_ekf:5.0f}x real time")


if __name__ == "__main__":
    main()
