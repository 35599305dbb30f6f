"""The Madgwick orientation filter for IMU (gyro + accelerometer) and MARG (+ magnetometer) data.

S. O. H. Madgwick, A. J. L. Harrison and R. Vaidyanathan, "Estimation of IMU and MARG
orientation using a gradient descent algorithm", IEEE ICORR 2011 (and Madgwick's 2010 report
*An efficient orientation filter for inertial and inertial/magnetic sensor arrays*); the MARG
variant is the inertial odometry of the thesis seed (001).

The quaternion ``q = [w, x, y, z]`` is the orientation of the sensor (body) frame in the earth
frame, ``R_w_b = quat_to_matrix(q)`` - the course convention. Each step (eq. numbers of the
2011 paper):

1. the gyro's rate of change of orientation ``q̇_ω = ½ q ⊗ [0, ω]``                 (eq. 12)
2. one gradient-descent step on the misfit between the measured and the predicted direction
   of gravity (IMU) and of the earth's magnetic field (MARG), both normalised. For gravity
   (the accelerometer at rest measures ``+g`` upwards, the reference direction is
   ``e_z = [0, 0, 1]``) the objective and its Jacobian are                          (eq. 25, 26)::

       f = [2(xz − wy) − a_x,  2(wx + yz) − a_y,  2(½ − x² − y²) − a_z]
       J = [[−2y, 2z, −2w, 2x], [2x, 2w, 2z, 2y], [0, −4x, −4y, 0]]

   (f's first three terms are ``R_w_bᵀ e_z``, gravity's direction seen in the body frame);
   the step direction is the normalised gradient ``∇ = Jᵀ f / |Jᵀ f|``                (eq. 34)
3. the fused rate ``q̇ = q̇_ω − β ∇``, integrated ``q ← q + q̇ dt`` and normalised        (eq. 33, 13)

β [rad/s] is the filter's only gain: the rate at which the accelerometer (and magnetometer)
pull the orientation, to be balanced against the gyro error: ``β = √(3/4) ω̄_β`` for a gyro
error ω̄_β [rad/s] per axis (eq. 50; Madgwick's 2010 report uses 0.041 for MARG; the ahrs
package's defaults are 0.033 for IMU, 0.041 for MARG). A larger β follows the accelerometer
faster - and its vibration and the accelerations of the motion; a smaller β trusts the gyro.

MARG: the measured field ``m`` (normalised) is rotated into the earth frame,
``h = q ⊗ [0, m] ⊗ q*``, and its reference is ``b = [√(h_x² + h_y²), 0, h_z]``: the earth frame
of the MARG filter has its x axis along the *horizontal field* (magnetic north), z up - so the
yaw of a MARG quaternion is measured from magnetic north, not from the world x axis (rotate by
:func:`field_heading_offset` for an ENU world). Objective and Jacobian: eq. 31, 32.
"""

from __future__ import annotations

import math

import numpy as np

from .geometry import matrix_to_quat, rpy_to_matrix
from .validation import as_array, as_timestamps

__all__ = ["madgwick_update", "madgwick_update_marg", "madgwick_filter", "beta_from_gyro_error",
           "initial_orientation", "field_heading_offset", "quaternion_to_rpy", "BETA_IMU", "BETA_MARG"]

#: Default gains [rad/s] (the ahrs package's defaults; Madgwick 2010 reports 0.041 for MARG).
BETA_IMU = 0.033
BETA_MARG = 0.041


def _q(q) -> np.ndarray:
    q = as_array("q", q, shape=(4,))
    n = np.linalg.norm(q)
    if n < 1e-12:
        raise ValueError("q: a quaternion of norm 0 does not represent an orientation")
    return q / n


def _vec3(name: str, v) -> np.ndarray:
    return as_array(name, v, shape=(3,))


def _dt_beta(dt, beta) -> tuple[float, float]:
    dt, beta = float(dt), float(beta)
    if not np.isfinite(dt) or dt <= 0:
        raise ValueError(f"dt: expected a time step > 0 s, got {dt!r}")
    if not np.isfinite(beta) or beta < 0:
        raise ValueError(f"beta: expected a gain >= 0 rad/s, got {beta!r}")
    return dt, beta


def _gravity_gradient(q: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Jᵀ f for the gravity term (eq. 25, 26, 34, unnormalised)."""
    w, x, y, z = q
    f = np.array([2.0 * (x * z - w * y) - a[0],
                  2.0 * (w * x + y * z) - a[1],
                  2.0 * (0.5 - x * x - y * y) - a[2]])
    J = np.array([[-2.0 * y, 2.0 * z, -2.0 * w, 2.0 * x],
                  [2.0 * x, 2.0 * w, 2.0 * z, 2.0 * y],
                  [0.0, -4.0 * x, -4.0 * y, 0.0]])
    return J.T @ f


def _integrate(q: np.ndarray, q_dot: np.ndarray, dt: float) -> np.ndarray:
    q_new = q + q_dot * dt                                             # (eq. 13)
    return q_new / math.sqrt(float(q_new @ q_new))


def _rate(q: np.ndarray, w: np.ndarray) -> np.ndarray:
    """½ q ⊗ [0, ω] (eq. 12), written out."""
    qw, qx, qy, qz = q
    wx, wy, wz = w
    return 0.5 * np.array([-qx * wx - qy * wy - qz * wz,
                           qw * wx + qy * wz - qz * wy,
                           qw * wy - qx * wz + qz * wx,
                           qw * wz + qx * wy - qy * wx])


def _imu_step(q: np.ndarray, w: np.ndarray, a: np.ndarray, dt: float, beta: float) -> np.ndarray:
    q_dot = _rate(q, w)                                                # (eq. 12)
    norm_a = math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
    if norm_a > 0:
        grad = _gravity_gradient(q, a / norm_a)
        norm_g = math.sqrt(float(grad @ grad))
        if norm_g > 0:
            q_dot = q_dot - beta * grad / norm_g                       # (eq. 33)
    return _integrate(q, q_dot, dt)


def madgwick_update(q, gyro, accel, dt: float, beta: float = BETA_IMU) -> np.ndarray:
    """One step of the IMU (gyro + accelerometer) Madgwick filter.

    q: (4,) prior orientation [w, x, y, z] of the body in the earth frame (normalised first);
    gyro: (3,) angular rate in the body frame [rad/s]; accel: (3,) specific force in the body
    frame [m/s²] (any unit: it is normalised; +g upwards at rest); dt: step [s];
    beta: gain [rad/s]. Returns the (4,) unit quaternion after the step.
    An all-zero accel skips the correction (free fall: no gravity direction to compare with).
    """
    q = _q(q)
    w = _vec3("gyro", gyro)
    a = _vec3("accel", accel)
    dt, beta = _dt_beta(dt, beta)
    return _imu_step(q, w, a, dt, beta)


def madgwick_update_marg(q, gyro, accel, mag, dt: float, beta: float = BETA_MARG) -> np.ndarray:
    """One step of the MARG (gyro + accelerometer + magnetometer) Madgwick filter.

    q: (4,) prior [w, x, y, z]; gyro: (3,) [rad/s]; accel: (3,) [m/s²]; mag: (3,) field in the
    body frame (any unit); dt: step [s]; beta: gain [rad/s]. The earth frame has x along the
    horizontal field (see the module docstring). An all-zero mag falls back to the IMU update.
    """
    q = _q(q)
    w_b = _vec3("gyro", gyro)
    a = _vec3("accel", accel)
    m = _vec3("mag", mag)
    dt, beta = _dt_beta(dt, beta)
    return _marg_step(q, w_b, a, m, dt, beta)


def _marg_step(q: np.ndarray, w_b: np.ndarray, a: np.ndarray, m: np.ndarray, dt: float,
               beta: float) -> np.ndarray:
    norm_m = math.sqrt(float(m @ m))
    if norm_m == 0:
        return _imu_step(q, w_b, a, dt, beta)
    q_dot = _rate(q, w_b)                                              # (eq. 12)
    norm_a = math.sqrt(float(a @ a))
    if norm_a > 0:
        a = a / norm_a
        m = m / norm_m
        w, x, y, z = q
        # h = q ⊗ [0, m] ⊗ q*  (eq. 45), i.e. R_w_b(q) m
        R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                      [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                      [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
        h = R @ m
        bx, bz = math.hypot(h[0], h[1]), h[2]                           # (eq. 46)
        f = np.array([
            2.0 * (x * z - w * y) - a[0],
            2.0 * (w * x + y * z) - a[1],
            2.0 * (0.5 - x * x - y * y) - a[2],
            2.0 * bx * (0.5 - y * y - z * z) + 2.0 * bz * (x * z - w * y) - m[0],
            2.0 * bx * (x * y - w * z) + 2.0 * bz * (w * x + y * z) - m[1],
            2.0 * bx * (w * y + x * z) + 2.0 * bz * (0.5 - x * x - y * y) - m[2],
        ])                                                              # (eq. 31)
        J = np.array([
            [-2.0 * y, 2.0 * z, -2.0 * w, 2.0 * x],
            [2.0 * x, 2.0 * w, 2.0 * z, 2.0 * y],
            [0.0, -4.0 * x, -4.0 * y, 0.0],
            [-2.0 * bz * y, 2.0 * bz * z, -4.0 * bx * y - 2.0 * bz * w, -4.0 * bx * z + 2.0 * bz * x],
            [-2.0 * bx * z + 2.0 * bz * x, 2.0 * bx * y + 2.0 * bz * w, 2.0 * bx * x + 2.0 * bz * z,
             -2.0 * bx * w + 2.0 * bz * y],
            [2.0 * bx * y, 2.0 * bx * z - 4.0 * bz * x, 2.0 * bx * w - 4.0 * bz * y, 2.0 * bx * x],
        ])                                                              # (eq. 32)
        grad = J.T @ f
        norm_g = math.sqrt(float(grad @ grad))
        if norm_g > 0:
            q_dot = q_dot - beta * grad / norm_g                       # (eq. 33)
    return _integrate(q, q_dot, dt)


def beta_from_gyro_error(gyro_error) -> float:
    """Madgwick's gain for a gyro measurement error ω̄_β [rad/s] per axis: ``β = √(3/4) ω̄_β`` (eq. 50)."""
    e = float(gyro_error)
    if not np.isfinite(e) or e < 0:
        raise ValueError(f"gyro_error: expected a rate >= 0 rad/s, got {gyro_error!r}")
    return float(np.sqrt(0.75) * e)


def initial_orientation(accel, mag=None) -> np.ndarray:
    """Orientation from one (averaged) accelerometer sample at rest (roll, pitch; yaw 0) or, with
    a magnetometer sample, the full orientation in the MARG earth frame (x along the horizontal
    field, z up). accel: (3,) [m/s²]; mag: (3,) or None. Returns (4,) [w, x, y, z]."""
    a = _vec3("accel", accel)
    if np.linalg.norm(a) == 0:
        raise ValueError("accel: all zero; the gravity direction is undefined")
    up = a / np.linalg.norm(a)                       # the earth's z axis in body coordinates
    if mag is None:
        roll = np.arctan2(up[1], up[2])
        pitch = np.arctan2(-up[0], np.hypot(up[1], up[2]))
        return matrix_to_quat(rpy_to_matrix(roll, pitch, 0.0))
    m = _vec3("mag", mag)
    east_like = np.cross(m, up)                      # horizontal, perpendicular to the field
    if np.linalg.norm(east_like) < 1e-9:
        raise ValueError("mag: parallel to gravity; the heading is undefined")
    y_axis = -east_like / np.linalg.norm(east_like)  # the earth's y axis (90° left of north)
    x_axis = np.cross(y_axis, up)                    # the earth's x axis: horizontal field
    R_b_w = np.column_stack([x_axis, y_axis, up])    # earth axes in body coordinates
    return matrix_to_quat(R_b_w.T)


def field_heading_offset(field_w) -> float:
    """Angle [rad] of the horizontal earth field in an ENU world, counter-clockwise from east:
    ``yaw_world = yaw_MARG + offset``, i.e. ``R_w_b = Rz(offset) R_marg_b``.
    field_w: (3,) the field in the world frame (e.g. ``odolib.sim.imu.EARTH_FIELD_MUNICH_UT``)."""
    f = _vec3("field_w", field_w)
    if np.hypot(f[0], f[1]) == 0:
        raise ValueError("field_w: has no horizontal component")
    return float(np.arctan2(f[1], f[0]))


def quaternion_to_rpy(q) -> np.ndarray:
    """(N,4) or (4,) quaternions [w, x, y, z] -> (N,3) or (3,) roll, pitch, yaw [rad]
    (``R = Rz(yaw) Ry(pitch) Rx(roll)``, vectorised)."""
    Q = np.asarray(q, dtype=float)
    single = Q.ndim == 1
    Q = np.atleast_2d(Q)
    if Q.shape[1] != 4:
        raise ValueError(f"q: expected (N,4) quaternions [w, x, y, z], got shape {np.shape(q)}")
    Q = Q / np.linalg.norm(Q, axis=1, keepdims=True)
    w, x, y, z = Q.T
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - x * z), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    out = np.column_stack([roll, pitch, yaw])
    return out[0] if single else out


def madgwick_filter(t, gyro, accel, mag=None, beta: float | None = None, q0=None) -> np.ndarray:
    """Run the Madgwick filter over a record.

    t: (N,) sample times [s]; gyro, accel: (N,3) body-frame samples; mag: (N,3) field samples at
    the same times (MARG) or None (IMU); beta: gain (default BETA_IMU / BETA_MARG); q0: (4,)
    initial orientation (default :func:`initial_orientation` of the first sample).
    Sample k is integrated over ``dt_k = t_k − t_{k−1}`` (row 0 is q0). Returns (N,4).
    """
    t = as_timestamps("t", t)
    G = as_array("gyro", gyro, shape=(len(t), 3))
    A = as_array("accel", accel, shape=(len(t), 3))
    M = None if mag is None else as_array("mag", mag, shape=(len(t), 3))
    if beta is None:
        beta = BETA_IMU if M is None else BETA_MARG
    q = _q(q0) if q0 is not None else initial_orientation(A[0], None if M is None else M[0])
    out = np.empty((len(t), 4))
    out[0] = q
    for k in range(1, len(t)):
        dt = t[k] - t[k - 1]
        if not dt > 0:
            raise ValueError(f"t: timestamps must increase strictly (t[{k}] = {t[k]!r})")
        if M is None:
            q = _imu_step(q, G[k], A[k], dt, beta)
        else:
            q = _marg_step(q, G[k], A[k], M[k], dt, beta)
        out[k] = q
    return out
