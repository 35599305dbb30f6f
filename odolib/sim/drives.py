"""Short LiDAR drives from a seed: data for grading a LiDAR odometry that its author never had.

:func:`lidar_drive` simulates a car driving a few seconds through a town generated from the
seed -- its own layout of buildings, trees, parked cars and street furniture
(:func:`~odolib.sim.world.urban_world`), a cruise speed, corner speed and lane of its own -- and
returns the 64-beam scans (the same sensor, mounting and format as ``campus-drive``) over a
stretch with a corner, with the LiDAR's true poses. The grader draws the hidden case of
``lidar_odometry`` from drives seeded by the course secret (course/hidden/m03.py), so that
neither the scans nor their ground truth exist anywhere a student could read them.
"""

from __future__ import annotations

import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np

__all__ = ["LidarDrive", "lidar_drive", "DRIVE_VERSION"]

#: Bump when the drives of a seed change (caches of generated drives are keyed by it).
DRIVE_VERSION = "1"


@dataclass
class LidarDrive:
    """scans: N (M,3) float64 point clouds in the LiDAR frame [m] (float32 precision, as read
    from KITTI files); poses: (N,4,4) true LiDAR poses ``T_0_k`` in the first scan's frame;
    times: (N,) [s]; description: the drive in words."""

    scans: list
    poses: np.ndarray
    times: np.ndarray
    description: str


def _window(motion, rng, n_scans: int, rate: float, min_length: float) -> float | None:
    """The start of a window of n_scans that turns through a corner (35 to 110 deg) while
    moving, at least ``min_length`` [m] long (None if the drive has none)."""
    span = (n_scans - 1) / rate
    starts = np.arange(motion.t0 + 3.0, motion.t1 - span - 3.0, 0.5)
    good = []
    for t0 in starts:
        t = np.linspace(t0, t0 + span, 12)
        T = motion.pose(t)
        heading = np.unwrap(np.arctan2(T[:, 1, 0], T[:, 0, 0]))
        speed = np.linalg.norm(motion.velocity(t)[:, :2], axis=1)
        length = np.linalg.norm(np.diff(T[:, :3, 3], axis=0), axis=1).sum()
        if 0.6 < abs(heading[-1] - heading[0]) < 1.9 and speed.min() > 3.0 and length >= min_length:
            good.append(t0)
    return float(rng.choice(good)) if good else None


def _setting(seed: int, n_scans: int, rate: float, min_length: float):
    """The town, the drive and the window's start of ``seed`` (deterministic): speeds and lane
    are drawn until the loop has a window that fits."""
    from .motion import car_loop_motion
    from .world import urban_world

    world = urban_world(seed % (2**31))
    for attempt in range(50):
        rng = np.random.default_rng(np.random.SeedSequence([seed, 7301, attempt]))
        cruise, corner, lane = rng.uniform(9.0, 11.5), rng.uniform(6.0, 7.5), rng.uniform(1.5, 2.0)
        motion = car_loop_motion(world, cruise_speed=cruise, corner_speed=corner, lane_offset=lane)
        t0 = _window(motion, rng, n_scans, rate, min_length)
        if t0 is not None:
            return world, motion, t0, cruise
    raise RuntimeError(f"seed: no window of {n_scans} scans and {min_length} m with a corner")  # pragma: no cover


def _scans(args) -> list[np.ndarray]:
    seed, setting, times = args
    from .lidar import Lidar, LidarConfig
    from .sequences import CAR_LIDAR_AZIMUTH_STEPS, CAR_LIDAR_MOUNT, _rng

    world, motion, _, _ = _setting(seed, *setting)
    lidar = Lidar(LidarConfig(azimuth_steps=CAR_LIDAR_AZIMUTH_STEPS), T_b_l=CAR_LIDAR_MOUNT)
    out = []
    for k, t in times:
        scan = lidar.scan(world, motion, t, _rng(seed, 101, k))
        out.append(scan.as_kitti()[:, :3].copy())
    return out


def lidar_drive(seed: int, n_scans: int = 60, min_length: float = 40.5, workers: int = 1) -> LidarDrive:
    """The drive of ``seed`` (see the module docstring): ``n_scans`` scans at 10 Hz through a
    corner, at least ``min_length`` [m] of driving. workers: processes for the scans (fresh
    interpreters, so it is safe in any process)."""
    from ..geometry import invert_pose
    from .lidar import LidarConfig
    from .sequences import CAR_LIDAR_MOUNT

    if n_scans < 2:
        raise ValueError(f"n_scans: expected at least 2, got {n_scans!r}")
    rate = LidarConfig().rate_hz
    setting = (n_scans, rate, min_length)
    world, motion, t0, cruise = _setting(int(seed), *setting)
    times = t0 + np.arange(n_scans) / rate
    jobs = [(k, float(t)) for k, t in enumerate(times)]
    if workers <= 1 or n_scans < 8:
        clouds = _scans((int(seed), setting, jobs))
    else:
        chunks = [jobs[i::workers] for i in range(workers)]
        with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn")) as pool:
            parts = list(pool.map(_scans, [(int(seed), setting, c) for c in chunks]))
        by_index = {}
        for chunk, part in zip(chunks, parts):
            by_index.update({k: cloud for (k, _), cloud in zip(chunk, part)})
        clouds = [by_index[k] for k in range(n_scans)]
    T_w_l = motion.pose(times) @ CAR_LIDAR_MOUNT
    poses = invert_pose(T_w_l[0]) @ T_w_l
    length = float(np.linalg.norm(np.diff(T_w_l[:, :3, 3], axis=0), axis=1).sum())
    turn = np.degrees(abs(np.unwrap(np.arctan2(T_w_l[:, 1, 0], T_w_l[:, 0, 0]))[[0, -1]] @ [-1, 1]))
    description = (f"{n_scans} scans ({length:.0f} m, a {turn:.0f} deg corner) of a drive through a town "
                   f"nobody has seen before, cruising at {cruise * 3.6:.0f} km/h")
    return LidarDrive([c.astype(np.float64) for c in clouds], poses, times, description)
