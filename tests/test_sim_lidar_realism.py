"""KISS-ICP on simulated LiDAR behaves as on real data (short sub-sequences; the full-length
figures are in benchmarks/bench_lidar_realism.py): with terrain relief it tracks the motion;
on perfectly flat ground through the open campus the ring pattern of the scans pulls it
towards zero motion (the test looks at the car driving off, where the effect is strongest)."""

import numpy as np
import pytest

kiss = pytest.importorskip("kiss_icp.kiss_icp")
from kiss_icp.config import KISSConfig  # noqa: E402

from odolib.sim.lidar import Lidar, LidarConfig  # noqa: E402
from odolib.sim.motion import car_loop_motion  # noqa: E402
from odolib.sim.sequences import CAR_LIDAR_AZIMUTH_STEPS, CAR_LIDAR_MOUNT  # noqa: E402
from odolib.sim.world import urban_world  # noqa: E402


def _path_ratio(world, t0=12.0, n=80):
    motion = car_loop_motion(world)
    lidar = Lidar(LidarConfig(azimuth_steps=CAR_LIDAR_AZIMUTH_STEPS), T_b_l=CAR_LIDAR_MOUNT)
    cfg = KISSConfig()
    cfg.mapping.voxel_size = 1.0
    cfg.data.deskew = False
    cfg.data.max_range = 100.0
    odom = kiss.KissICP(cfg)
    rng = np.random.default_rng(0)
    t = t0 + 0.1 * np.arange(n)
    est = []
    for ti in t:
        odom.register_frame(lidar.scan(world, motion, ti, rng).points.astype(np.float64), np.array([]))
        est.append(odom.last_pose.copy())
    est = np.array(est)
    gt = motion.pose(t) @ CAR_LIDAR_MOUNT
    gt = np.linalg.inv(gt[0]) @ gt
    d_gt = np.linalg.norm(np.diff(gt[:, :3, 3], axis=0), axis=1).sum()
    d_est = np.linalg.norm(np.diff(est[:, :3, 3], axis=0), axis=1).sum()
    end = np.linalg.norm(gt[-1, :3, 3] - est[-1, :3, 3])
    return d_est / d_gt, end / d_gt, d_gt


@pytest.mark.slow
def test_kiss_icp_tracks_the_campus_drive_with_relief():
    ratio, end_rel, length = _path_ratio(urban_world(0))
    assert length > 50
    assert abs(ratio - 1.0) < 0.02 and end_rel < 0.02


@pytest.mark.slow
def test_kiss_icp_undershoots_on_flat_ground_when_driving_off():
    ratio, _, length = _path_ratio(urban_world(0, flat_ground=True, parked_cars=False, street_furniture=False),
                                   t0=0.0, n=100)
    assert length > 25
    assert ratio < 0.85  # tens of per cent short
