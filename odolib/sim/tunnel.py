"""A straight road through a long tunnel: the geometry in which LiDAR registration is degenerate.

``tunnel_world``: a straight road along +x on ground with a little relief; for x < 0 and beyond the tunnel,
buildings, trees and poles stand on both sides; the tunnel itself, from x = 0 to x = ``length``,
has smooth parallel walls and a flat ceiling (a rectangular bore ``width`` x ``height``) and
nothing else. Inside it, the walls and the ceiling are invariant to a translation along x and only
the road's gentle relief is not: the registration can hardly observe the motion along the tunnel
(its Hessian has an eigenvalue near zero there), wherever the openings and the outside are out of
range (the LiDAR's 100 m).

``tunnel_motion``: the car starts from rest at x = -60 m, drives through the tunnel and out at
12.5 m/s, slowing to 6 m/s in the middle of the tunnel and speeding up again -- so that the
constant-velocity prediction of an odometry is wrong where little corrects it.

``build_tunnel_drive``: the ``tunnel-drive`` sequence: the campus car's LiDAR (64 x 1024, 10 Hz,
KITTI layout) and ground truth (200 Hz, EuRoC-style CSV), nothing else.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .motion import CAR_GEOMETRY, SmoothTrajectory, SpeedProfile, _terrain_attitude
from .world import Box, Cylinder, Terrain, World

__all__ = ["tunnel_world", "tunnel_motion", "build_tunnel_drive", "TUNNEL_LENGTH"]

#: Length of the tunnel of ``tunnel-drive`` [m] (it starts at x = 0).
TUNNEL_LENGTH = 200.0


def tunnel_world(seed: int = 0, length: float = TUNNEL_LENGTH, width: float = 10.0,
                 height: float = 6.0) -> World:
    """The tunnel scene (see the module docstring); deterministic in ``seed``.

    length, width, height: of the tunnel's bore [m] (walls 1 m thick outside it).
    """
    if not (length > 0 and width > 2 and height > 2):
        raise ValueError(f"length, width, height: expected a positive length and a bore wider and "
                         f"higher than 2 m, got {length}, {width}, {height}")
    rng = np.random.default_rng(np.random.SeedSequence([seed, 4242]))
    hw = width / 2.0
    boxes = [
        Box([length / 2, hw + 0.5, height / 2], [length, 1.0, height], 0.0, "concrete"),
        Box([length / 2, -hw - 0.5, height / 2], [length, 1.0, height], 0.0, "concrete"),
        Box([length / 2, 0.0, height + 0.5], [length, width + 2.0, 1.0], 0.0, "concrete"),
    ]
    cylinders = []
    # the outside: buildings, trees and poles along both sides before and after the tunnel
    for x0, x1 in ((-120.0, -8.0), (length + 8.0, length + 120.0)):
        for side in (-1.0, 1.0):
            x = x0
            while x < x1:
                size = rng.uniform([8.0, 6.0, 5.0], [20.0, 14.0, 14.0])
                yaw = rng.uniform(-0.3, 0.3)
                y = side * (hw + 6.0 + size[1] / 2 + rng.uniform(0.0, 6.0))
                boxes.append(Box([x + size[0] / 2, y, size[2] / 2], size, yaw, "brick"))
                x += size[0] + rng.uniform(3.0, 10.0)
            poles = np.arange(x0 + 3.0, x1, 15.0)
            for xp in poles + rng.uniform(-3.0, 3.0, len(poles)):
                cylinders.append(Cylinder([xp, side * (hw + 2.5)], 0.12, 0.0, 6.0, "metal"))
                if rng.random() < 0.5:
                    cylinders.append(Cylinder([xp + 6.0, side * (hw + 4.0)], 0.3, 0.0, 4.0, "bark"))
    ext = np.array([-130.0, length + 130.0, -60.0, 60.0])
    # the road's relief (6 cm std, 4-40 m waves; no hill): perfectly flat ground would add the
    # ring-pattern trap of m03 section 7 on top of the tunnel's own degeneracy
    terrain = Terrain(extent=ext, flat=False, material="asphalt", hill_height=0.0, seed=seed)
    bounds = np.array([[ext[0], ext[2], -1.0], [ext[1], ext[3], height + 15.0]])
    return World("tunnel", tuple(boxes), tuple(cylinders), terrain, bounds)


def tunnel_motion(world: World, length: float = TUNNEL_LENGTH, cruise_speed: float = 12.5,
                  slow_speed: float = 6.0, knot_dt: float = 0.02) -> SmoothTrajectory:
    """The car along y = 0 from rest at x = -60 m to 50 m past the tunnel's end: up to
    ``cruise_speed`` [m/s], down to ``slow_speed`` between 35 % and 60 % of the tunnel, and back
    up (about 33 s)."""
    start = -60.0
    prof = SpeedProfile(0.0).stand(1.0).ramp(cruise_speed, 4.0)
    prof.cruise_to(0.35 * length - start - 25.0).ramp(slow_speed, 3.0)
    prof.cruise_to(0.6 * length - start).ramp(cruise_speed, 3.0)
    prof.cruise_to(length + 50.0 - start)
    t = np.arange(0.0, prof.duration + knot_dt / 2, knot_dt)
    s = prof.distance(t)
    xy = np.column_stack([start + s, np.zeros_like(s)])
    heading = np.zeros_like(s)
    z, roll, pitch = _terrain_attitude(world, xy, heading, CAR_GEOMETRY)
    return SmoothTrajectory(t, np.column_stack([xy, z]), np.column_stack([roll, pitch, heading]))


def build_tunnel_drive(out_dir, frames: int | None = None, seed: int = 0) -> Path:
    """Generate ``tunnel-drive`` into out_dir: LiDAR scans (KITTI layout), their poses and the
    200 Hz ground truth. frames: keep the first N scans."""
    from ..datasets.kitti import write_kitti_sequence_metadata, write_velodyne_bin
    from ..geometry import invert_pose
    from .lidar import Lidar, LidarConfig
    from .sequences import (CAR_LIDAR_AZIMUTH_STEPS, CAR_LIDAR_MOUNT, T_CAM0_LIDAR, _config_dict, _rng,
                            _write_ground_truth, _write_yaml)

    out = Path(out_dir)
    world = tunnel_world(seed)
    motion = tunnel_motion(world)
    cfg = LidarConfig(azimuth_steps=CAR_LIDAR_AZIMUTH_STEPS)
    times = np.arange(0.0, motion.t1 + 1e-9, 1.0 / cfg.rate_hz)
    if frames is not None:
        times = times[:frames]
    lidar = Lidar(cfg, T_b_l=CAR_LIDAR_MOUNT)
    for k, t in enumerate(times):
        scan = lidar.scan(world, motion, float(t), _rng(seed, 301, k))
        write_velodyne_bin(out / "velodyne" / f"{k:06d}.bin", scan.as_kitti())
    T_w_l = motion.pose(times) @ CAR_LIDAR_MOUNT
    write_kitti_sequence_metadata(out, times, invert_pose(T_w_l[0]) @ T_w_l, T_CAM0_LIDAR)
    _write_ground_truth(out, motion, float(times[-1]))
    _write_yaml(out / "sensors.yaml", {
        "sequence": "tunnel-drive", "seed": seed, "frames": frames, "duration_s": float(times[-1]),
        "world": {"name": world.name, "tunnel_length": TUNNEL_LENGTH, "tunnel_start_x": 0.0},
        "frames_doc": {"world": "x along the road and the tunnel, z up [m]",
                       "body": "x forward, y left, z up; origin at the rear-axle centre"},
        "vehicle": _config_dict(CAR_GEOMETRY),
        "extrinsics": {"T_b_lidar": CAR_LIDAR_MOUNT.tolist(), "T_cam0_lidar": T_CAM0_LIDAR.tolist()},
        "lidar": _config_dict(cfg),
    })
    return out


build_tunnel_drive.version = "1"
