"""Motion compensation ("deskewing") of a LiDAR sweep under constant velocity.

A spinning LiDAR fires its columns one after the other over a sweep (0.1 s at 10 Hz) while the
vehicle moves, and reports each point in the sensor frame *at its own firing time* t_i. Seen
from one frame, the sweep is distorted: at 10 m/s the sensor moves 1 m during a sweep, and at a
yaw rate of 0.3 rad/s a wall 50 m away shifts by 1.5 m between the first and the last column.

Deskewing expresses every point in the sensor frame at one **reference time** ``t_ref``. With a
constant body twist ``xi = log(delta_T) / dt`` (``delta_T``: the sensor's motion over the
interval ``dt``, the pose at the end of it expressed in the frame at its start), the sensor pose
at time t is ``T(t) = T(t_ref) exp((t - t_ref) xi)``, so the point seen at t_i from T(t_i) is at

    p_i* = T(t_ref)^-1 T(t_i) p_i = exp((t_i - t_ref) xi) p_i                        (1)

in the frame at t_ref (Vizzo et al., KISS-ICP, RA-L 2023, sec. III-A; Zhang and Singh, LOAM,
RSS 2014, sec. V-B, with linear interpolation instead of the exponential). A car driving at a
constant speed and yaw rate has exactly a constant body twist, so (1) is exact for it.

Reference times in use: the course's simulator centres each sweep on the scan time (column j
fires at ``t + (j / steps - 1/2) / rate``), so ``t_ref = t`` puts the deskewed scan at the pose
the ground truth gives for t; KISS-ICP normalises the timestamps of a sweep to [0, 1] and
deskews to the *end* of the sweep (``exp((s_i - 1) xi)`` with ``xi`` the last frame-to-frame
motion), so its poses belong to the last column's time.
"""

from __future__ import annotations

import numpy as np

from .geometry import invert_pose, rotation_angle, se3_log
from .validation import as_array, as_points, as_pose

__all__ = ["deskew_scan", "sweep_twist", "constant_velocity_delta"]


def sweep_twist(delta_T, dt: float) -> np.ndarray:
    """The body twist ``xi = log(delta_T) / dt`` (6,) ``[v, omega]`` [m/s, rad/s] of a constant
    velocity that moves the sensor by ``delta_T`` (4,4) in ``dt`` seconds."""
    D = as_pose("delta_T", delta_T, sizes=(4,))
    R = D[:3, :3]
    err = np.abs(R.T @ R - np.eye(3)).max()
    if err > 1e-6 or np.linalg.det(R) < 0:
        raise ValueError(f"delta_T: its rotation block is not a rotation (max |R^T R - I| = {err:.1e}, "
                         f"det = {np.linalg.det(R):.3f})")
    if rotation_angle(R) > np.pi - 1e-6:
        raise ValueError(f"delta_T: rotates by {rotation_angle(R):.3f} rad; a constant-velocity "
                         f"interpolation needs a rotation of less than pi over dt")
    if not (isinstance(dt, (int, float, np.floating, np.integer)) and np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt: expected a positive, finite interval [s], got {dt!r}")
    return se3_log(D) / float(dt)


def deskew_scan(points, times, delta_T, dt: float, t_ref: float) -> np.ndarray:
    """Points of one sweep, each seen at its own time, expressed in the sensor frame at ``t_ref``.

    points: (N,3) each point in the sensor frame at its firing time [m].
    times: (N,) firing times [s] (any order; any origin, the same as ``t_ref``'s).
    delta_T: (4,4) the sensor's motion over ``dt`` under constant velocity (pose at the end of
        the interval in the frame at its start, e.g. the last frame-to-frame motion
        ``T_{k-2}^-1 T_{k-1}``).
    dt: the interval [s] that delta_T spans (> 0; e.g. the time between those two scans).
    t_ref: the reference time [s]: the output is in the sensor frame at t_ref.

    Returns (N,3) ``p_i* = exp((t_i - t_ref) log(delta_T) / dt) p_i`` (eq. 1 of the module), in
    closed form per point (Rodrigues for the rotation, the left Jacobian of SO(3) for the
    translation). ValueError names the argument for a wrong shape, non-finite values, a
    non-positive dt, a delta_T that is not a rigid motion or turns by pi or more.
    """
    P = as_points("points", points)
    t = as_array("times", times, ndim=1)
    if len(t) != len(P):
        raise ValueError(f"times: expected one time per point ({len(P)}), got {len(t)}")
    if not (isinstance(t_ref, (int, float, np.floating, np.integer)) and np.isfinite(t_ref)):
        raise ValueError(f"t_ref: expected a finite time [s], got {t_ref!r}")
    xi = sweep_twist(delta_T, dt)
    s = (t - float(t_ref))[:, None]                                     # (N,1) [s]
    v, w = xi[:3], xi[3:]
    theta = float(np.linalg.norm(w))
    if theta < 1e-12:                                                   # pure translation
        return P + s * v
    k = w / theta
    a = s * theta                                                       # rotation angle per point
    sin_a, one_minus_cos = np.sin(a), 2.0 * np.sin(0.5 * a) ** 2        # no cancellation near 0
    kxp = np.cross(k, P)
    rotated = P + sin_a * kxp + one_minus_cos * np.cross(k, kxp)        # Rodrigues: exp(s w^) p
    kxv = np.cross(k, v)
    kxkxv = np.cross(k, kxv)
    # t(s) = J(s w) s v = s v + (1 - cos a)/theta (k x v) + (s theta - sin a)/theta k x (k x v)
    trans = s * v + one_minus_cos / theta * kxv + (a - sin_a) / theta * kxkxv
    return rotated + trans


def constant_velocity_delta(T_prev, T_last) -> np.ndarray:
    """The last frame-to-frame motion ``T_prev^-1 T_last`` (4,4): the constant-velocity guess of
    the motion over the next interval (KISS-ICP's ``last_delta``)."""
    return invert_pose(as_pose("T_prev", T_prev, sizes=(4,))) @ as_pose("T_last", T_last, sizes=(4,))
