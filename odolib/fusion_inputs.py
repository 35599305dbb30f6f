"""From a sequence's raw sensor records to what a fusion filter consumes: motion inputs and
time-stamped measurement streams.

* :func:`wheel_inputs` - the inputs ``u_k = (v_k, ω_k)`` of the unicycle model at the wheel
  epochs: the forward speed from the encoders, the yaw rate from the gyro (the mean of its
  samples over each interval) or from the wheels;
* :func:`gnss_positions` - GNSS fixes as east/north positions in the world (ENU) frame with
  their reported standard deviations (``odolib.geodesy``);
* :func:`compass_headings` - the heading from the magnetometer, tilt-compensated;
* :func:`madgwick_orientations` - the Madgwick MARG/IMU filter over the IMU record, with its
  yaw turned into the world frame;
* :func:`camera_odometry` - frame-to-frame RGB-D visual odometry (``odolib.visual_odometry``)
  as planar body-frame increments ``(Δx, Δy, Δθ)`` between camera frames, cached on disk
  because it is the slow part (a minute for the 120 s lab run);
* :func:`body_increments` - planar increments of the body from camera poses and the mount.

Times are seconds; frames as in the simulator (world ENU or the lab frame, body x forward,
y left, z up).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from .geometry import invert_pose, wrap_angle
from .validation import as_array, as_timestamps

__all__ = ["MotionInputs", "wheel_inputs", "interval_means", "GnssPositions", "gnss_positions",
           "compass_headings", "madgwick_orientations", "CameraOdometry", "camera_odometry",
           "body_increments", "motion_acceleration"]


@dataclass(frozen=True)
class MotionInputs:
    """Inputs of the unicycle model: ``t`` (N,) epochs [s]; ``v`` (N,) forward speed [m/s] and
    ``omega`` (N,) yaw rate [rad/s], each held over ``[t_k, t_{k+1})`` (the last is unused)."""

    t: np.ndarray
    v: np.ndarray
    omega: np.ndarray

    def __len__(self) -> int:
        return len(self.t)


def interval_means(t_edges, t_samples, values) -> np.ndarray:
    """Mean of the samples that fall into each interval ``[t_k, t_{k+1})``.

    t_edges: (N,) increasing interval starts [s] (interval N−1 ends at t_{N−1} + the last step);
    t_samples: (M,) sample times; values: (M,) or (M,d). Intervals without a sample get the
    value interpolated at their middle. Returns (N,) or (N,d).
    """
    te = as_timestamps("t_edges", t_edges)
    ts = as_timestamps("t_samples", t_samples)
    vals = as_array("values", values)
    if len(vals) != len(ts):
        raise ValueError(f"values: expected {len(ts)} rows (one per sample), got {len(vals)}")
    flat = vals.reshape(len(ts), -1)
    step = np.diff(te)
    ends = np.append(te[1:], te[-1] + (step[-1] if len(step) else 1.0))
    lo = np.searchsorted(ts, te, side="left")
    hi = np.searchsorted(ts, ends, side="left")
    csum = np.vstack([np.zeros((1, flat.shape[1])), np.cumsum(flat, axis=0)])
    count = (hi - lo)[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = (csum[hi] - csum[lo]) / count
    empty = count[:, 0] == 0
    if np.any(empty):
        mid = (te + ends) / 2.0
        for j in range(flat.shape[1]):
            mean[empty, j] = np.interp(mid[empty], ts, flat[:, j])
    return mean[:, 0] if vals.ndim == 1 else mean.reshape((len(te),) + vals.shape[1:])


def wheel_inputs(wheels, wheel_radius: float, track_width: float, imu=None) -> MotionInputs:
    """Unicycle inputs at the wheel epochs.

    wheels: samples with ``t``, ``omega_left``, ``omega_right`` [rad/s] (each the mean wheel
    speed over [t_k, t_{k+1}); e.g. ``sequence.wheels``); wheel_radius r, track_width b [m];
    imu: samples with ``t`` and ``gyro`` (N,3) [rad/s] (e.g. ``sequence.imu``): the yaw rate is
    then the mean gyro z over each wheel interval; None: ``ω = r (ω_R − ω_L) / b`` from the
    wheels. The forward speed is always ``v = r (ω_R + ω_L) / 2``.
    """
    from .proprioceptive import differential_drive_velocities

    t = as_timestamps("wheels.t", wheels.t)
    v, w = differential_drive_velocities(wheels.omega_left, wheels.omega_right, wheel_radius, track_width)
    if imu is not None:
        gyro = as_array("imu.gyro", imu.gyro, shape=(len(imu.t), 3))
        w = interval_means(t, imu.t, gyro[:, 2])
    return MotionInputs(t, np.asarray(v, float), np.asarray(w, float))


def motion_acceleration(inputs: MotionInputs, t) -> np.ndarray:
    """Body-frame acceleration of a planar vehicle from its unicycle inputs at times t:
    ``a_b = [dv/dt, v ω, 0]`` (tangential and centripetal) [m/s²], (M,3). ``dv/dt`` is the
    central difference of the held speeds; used to remove the motion from the accelerometer
    before it is read as a gravity direction."""
    tt = as_array("t", t, ndim=1)
    tm = inputs.t + np.append(np.diff(inputs.t), np.diff(inputs.t)[-1:]) / 2.0   # interval middles
    v = np.interp(tt, tm, inputs.v)
    w = np.interp(tt, tm, inputs.omega)
    dv = np.interp(tt, tm, np.gradient(inputs.v, tm))
    return np.column_stack([dv, v * w, np.zeros_like(tt)])


@dataclass(frozen=True)
class GnssPositions:
    """GNSS fixes in the world frame: ``t`` (N,) [s]; ``xy`` (N,2) east, north [m];
    ``z`` (N,) up [m]; ``std`` (N,) reported horizontal 1-sigma [m]."""

    t: np.ndarray
    xy: np.ndarray
    z: np.ndarray
    std: np.ndarray

    def __len__(self) -> int:
        return len(self.t)


def gnss_positions(gnss, origin) -> GnssPositions:
    """Convert GNSS fixes (``sequence.gnss``: t, lat, lon [deg], alt [m], horizontal_std [m])
    into east/north/up at ``origin`` = (lat0, lon0, alt0) (e.g. ``sequence.gnss_origin``)."""
    from .geodesy import geodetic_to_enu

    if origin is None:
        raise ValueError("origin: the sequence has no GNSS origin (lat0, lon0, alt0)")
    enu = geodetic_to_enu(gnss.lat, gnss.lon, gnss.alt, *origin)
    return GnssPositions(np.asarray(gnss.t, float), enu[:, :2], enu[:, 2],
                         np.asarray(gnss.horizontal_std, float))


def compass_headings(field_b, field_w, roll_pitch=None) -> np.ndarray:
    """Heading [rad] (yaw of ``R_w_b``, counter-clockwise from the world x axis) from
    magnetometer samples.

    field_b: (N,3) measured field in the body frame; field_w: (3,) the earth field in the world
    frame (e.g. ``sequence.calib["magnetometer"]["field_w_uT"]``); roll_pitch: (N,2) roll and
    pitch [rad] to level the measurement first (tilt compensation), None for a level body.
    Level body: the horizontal field points at α = atan2(f_y, f_x) in the world and at
    atan2(m_y, m_x) in the body, so ψ = α − atan2(m_y, m_x).
    """
    from .geometry import rot_x, rot_y

    m = as_array("field_b", field_b, shape=(None, 3))
    fw = as_array("field_w", field_w, shape=(3,))
    if roll_pitch is not None:
        rp = as_array("roll_pitch", roll_pitch, shape=(len(m), 2))
        lev = np.empty_like(m)
        for i, (r, p) in enumerate(rp):
            lev[i] = rot_y(p) @ rot_x(r) @ m[i]   # the field in a frame with the body's yaw only
        m = lev
    alpha = np.arctan2(fw[1], fw[0])
    return wrap_angle(alpha - np.arctan2(m[:, 1], m[:, 0]))


def madgwick_orientations(imu, magnetometer=None, field_w=None, beta: float | None = None,
                          accel_correction=None, q0=None) -> tuple[np.ndarray, np.ndarray]:
    """The Madgwick filter over an IMU record, as roll, pitch, yaw in the world frame.

    imu: ``sequence.imu`` (t, gyro, accel); magnetometer: ``sequence.magnetometer`` (t, field)
    for the MARG variant (its samples are held until the next one, so it can be slower than
    the IMU) or None (IMU variant: yaw is then the gyro's, relative to the start);
    field_w: (3,) earth field in the world frame (MARG: turns the yaw from magnetic north into
    the world frame); beta: gain (defaults of ``odolib.madgwick``); accel_correction: (N,3)
    body-frame motion acceleration subtracted from the accelerometer (see
    :func:`motion_acceleration`), or None; q0: initial orientation in the filter's earth frame.
    Returns (t (N,), rpy (N,3) [rad], yaw unwrapped).
    """
    from .madgwick import field_heading_offset, madgwick_filter, quaternion_to_rpy

    t = as_timestamps("imu.t", imu.t)
    accel = as_array("imu.accel", imu.accel, shape=(len(t), 3))
    if accel_correction is not None:
        accel = accel - as_array("accel_correction", accel_correction, shape=(len(t), 3))
    mag = None
    offset = 0.0
    if magnetometer is not None:
        idx = np.clip(np.searchsorted(magnetometer.t, t, side="right") - 1, 0, len(magnetometer.t) - 1)
        mag = np.asarray(magnetometer.field, float)[idx]
        if field_w is None:
            raise ValueError("field_w: the MARG variant needs the world field to turn its yaw into the world frame")
        offset = field_heading_offset(field_w)
    q = madgwick_filter(t, imu.gyro, accel, mag, beta=beta, q0=q0)
    rpy = quaternion_to_rpy(q)
    rpy[:, 2] = np.unwrap(rpy[:, 2] + offset)
    return t, rpy


def body_increments(T_w_c, T_b_c) -> np.ndarray:
    """Planar motion of the body between consecutive camera poses.

    T_w_c: (N,4,4) camera poses (e.g. chained visual odometry); T_b_c: (4,4) the camera mount
    (pose of the camera in the body frame). Returns (N−1,3) rows ``[Δx, Δy, Δθ]``: the pose of
    body k+1 in the frame of body k, ``T_bk_bk+1 = T_b_c T_ck_ck+1 T_c_b``, projected onto the
    plane (translation x, y; yaw of the rotation).
    """
    T = as_array("T_w_c", T_w_c, ndim=3)
    M = as_array("T_b_c", T_b_c, shape=(4, 4))
    M_inv = invert_pose(M)
    T_w_b = T @ M_inv
    rel = np.einsum("nij,njk->nik", np.linalg.inv(T_w_b[:-1]), T_w_b[1:])
    yaw = np.arctan2(rel[:, 1, 0], rel[:, 0, 0])
    return np.column_stack([rel[:, 0, 3], rel[:, 1, 3], yaw])


@dataclass(frozen=True)
class CameraOdometry:
    """Frame-to-frame visual odometry of a sequence's RGB-D camera: ``t`` (N,) frame times [s];
    ``T_w_c`` (N,4,4) chained camera poses (first frame = identity); ``increments`` (N−1,3)
    planar body motion between frames [Δx, Δy, Δθ] (:func:`body_increments`); ``failed``
    (N,) frames whose motion could not be estimated (constant-velocity fallback);
    ``inliers`` (N,) RANSAC inliers; ``seconds``: processing time of the run (0 if read from
    the cache)."""

    t: np.ndarray
    T_w_c: np.ndarray
    increments: np.ndarray
    failed: np.ndarray
    inliers: np.ndarray
    seconds: float = 0.0


def _vo_cache_file(sequence, config, half: bool, stride: int) -> Path:
    from .sim.sequences import data_root

    stamp_file = Path(sequence.path) / ".odolib-sequence.json"
    stamp = stamp_file.read_text() if stamp_file.is_file() else str(Path(sequence.path).resolve())
    key = json.dumps({"stamp": stamp, "config": asdict(config), "half": half, "stride": stride,
                      "version": 1}, sort_keys=True)
    digest = hashlib.sha1(key.encode()).hexdigest()[:16]
    return data_root() / "derived" / f"{sequence.name}-vo-{digest}.npz"


def camera_odometry(sequence, config=None, half: bool | None = None, stride: int = 1,
                    cache: bool = True) -> CameraOdometry:
    """Feature-based RGB-D visual odometry (``odolib.visual_odometry.FeatureVO``, module m04)
    over a sequence's camera, as body-frame increments for a fusion filter.

    sequence: a Sequence with ``rgbd`` and the extrinsic ``T_b_camera`` (e.g. ``lab-robot``);
    config: ``FeatureVOConfig`` (default: its defaults); half: run on half-resolution images
    (four times faster; None: only if the images are 640 px wide or more); stride: use every
    stride-th frame;
    cache: read/write the result under ``$ODOLIB_DATA/derived`` (keyed by the sequence's
    version stamp and the settings), since the run takes about a minute.
    """
    from .visual_odometry import FeatureVO, FeatureVOConfig, half_resolution

    if sequence.rgbd is None:
        raise ValueError(f"sequence: {sequence.name!r} has no RGB-D camera")
    if int(stride) != stride or stride < 1:
        raise ValueError(f"stride: expected a positive whole number, got {stride!r}")
    config = config or FeatureVOConfig()
    T_b_c = sequence.extrinsic("T_b_camera")
    rgbd = sequence.rgbd
    if half is None:
        half = rgbd.camera.width >= 640
    idx = np.arange(0, len(rgbd), int(stride))
    path = _vo_cache_file(sequence, config, half, int(stride)) if cache else None
    if path is not None and path.is_file():
        with np.load(path) as d:
            T_w_c, failed, inliers = d["T_w_c"], d["failed"], d["inliers"]
        return CameraOdometry(rgbd.timestamps[idx], T_w_c, body_increments(T_w_c, T_b_c), failed, inliers)
    import time

    cam = rgbd.camera.scaled(0.5) if half else rgbd.camera
    vo = FeatureVO(cam.K, config)
    start = time.perf_counter()
    for i in idx:
        gray, depth = rgbd.gray(int(i)), rgbd.depth(int(i))
        if half:
            gray, depth = half_resolution(gray, depth)
        vo.track(gray, depth)
    seconds = time.perf_counter() - start
    res = vo.result()
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp.npz")
        np.savez(tmp, T_w_c=res.poses, failed=res.failed, inliers=res.inliers)
        tmp.replace(path)
    return CameraOdometry(rgbd.timestamps[idx], res.poses, body_increments(res.poses, T_b_c), res.failed,
                          res.inliers, seconds)
