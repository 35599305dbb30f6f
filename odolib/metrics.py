"""Trajectory error metrics.

Definitions follow Sturm et al., "A Benchmark for the Evaluation of RGB-D SLAM Systems"
(IROS 2012) and evo's ``metrics.py``; the KITTI drift follows Geiger et al. (CVPR 2012).
"""

from __future__ import annotations

import numpy as np

from .geometry import invert_pose
from .validation import as_poses, same_length

__all__ = ["relative_pose_error"]


def relative_pose_error(T_gt, T_est, delta: int = 1) -> np.ndarray:
    """Translation part [m] of the relative pose error over ``delta`` frames.

    T_gt, T_est: (N,4,4) or (N,3,3) poses ``T_w_i`` of the same N instants (ground truth, estimate).
    delta: frame offset d >= 1.

    ``E_i = (G_i^-1 G_{i+d})^-1 (P_i^-1 P_{i+d})`` for i = 0 .. N-d-1, returns ``|trans(E_i)|``
    with shape (N-d,). The motion *between* two instants is compared, so a constant offset or
    an error made once and carried along contributes only where it is made.
    """
    T_gt = np.asarray(T_gt, dtype=float)
    size = T_gt.shape[-1] if T_gt.ndim == 3 else 4
    G = as_poses("T_gt", T_gt, size=size)
    P = as_poses("T_est", T_est, size=size)
    same_length(T_gt=G, T_est=P)
    if int(delta) != delta or delta < 1:
        raise ValueError(f"delta: expected an integer >= 1, got {delta!r}")
    delta = int(delta)
    if delta >= len(G):
        raise ValueError(f"delta: {delta} must be smaller than the number of poses ({len(G)})")
    rel_gt = invert_pose(G[:-delta]) @ G[delta:]
    rel_est = invert_pose(P[:-delta]) @ P[delta:]
    E = invert_pose(rel_gt) @ rel_est
    return np.linalg.norm(E[:, : size - 1, size - 1], axis=1)
