"""Sensor models: IMU, magnetometer, wheel encoders, GNSS, ray casting and the LiDAR."""

import numpy as np
import pytest

from odolib.geodesy import geodetic_to_enu
from odolib.sim.gnss import GNSS_ORIGIN_GARCHING, GnssConfig, simulate_gnss
from odolib.sim.imu import (EARTH_FIELD_MUNICH_UT, ImuConfig, MagnetometerConfig, simulate_imu,
                            simulate_magnetometer)
from odolib.sim.lidar import HDL64_ELEVATIONS_DEG, Lidar, LidarConfig
from odolib.sim.motion import CAR_GEOMETRY, SmoothTrajectory, car_loop_motion, lab_robot_motion
from odolib.sim.raycast import cast_rays
from odolib.sim.wheels import WheelEncoderConfig, simulate_wheels
from odolib.sim.world import Box, Cylinder, Terrain, World, lab_world, urban_world


@pytest.fixture(scope="module")
def urban():
    return urban_world(0)


@pytest.fixture(scope="module")
def car(urban):
    return car_loop_motion(urban)


@pytest.fixture(scope="module")
def robot():
    return lab_robot_motion(lab_world(0))


def _toy_world(flat=True):
    terrain = Terrain(extent=[-50, 50, -50, 50], flat=flat, material="concrete")
    boxes = (Box([10.0, 0.0, 1.0], [2.0, 4.0, 2.0], 0.0, "brick"),
             Box([0.0, 8.0, 1.5], [2.0, 2.0, 3.0], np.pi / 4, "wood"))
    cyl = (Cylinder([-6.0, 0.0], 0.5, 0.0, 3.0, "metal"),)
    return World("toy", boxes, cyl, terrain, np.array([[-50, -50, -1], [50, 50, 5]]))


# -- IMU -----------------------------------------------------------------------------------

def test_noise_free_imu_is_the_exact_kinematics(car):
    imu = simulate_imu(car, ImuConfig(noise=False), 0.0, 10.0)
    assert len(imu.t) == 2001 and imu.t[1] - imu.t[0] == pytest.approx(0.005)
    assert np.allclose(imu.gyro, car.angular_velocity(imu.t))
    assert np.allclose(imu.accel, car.specific_force(imu.t))
    assert np.linalg.norm(imu.accel[0]) == pytest.approx(9.81)  # standing (on a slight slope)
    assert np.allclose(imu.gyro[0], 0.0, atol=1e-9)


def test_imu_noise_statistics_and_prefix(car):
    cfg = ImuConfig()
    imu = simulate_imu(car, cfg, 0.0, 30.0, np.random.default_rng(5))
    ideal = simulate_imu(car, ImuConfig(noise=False), 0.0, 30.0)
    err = imu.gyro - ideal.gyro - imu.gyro_bias
    assert np.std(err) == pytest.approx(cfg.gyro_noise_density * np.sqrt(cfg.rate_hz), rel=0.05)
    err_a = imu.accel - ideal.accel - imu.accel_bias
    assert np.std(err_a) == pytest.approx(cfg.accel_noise_density * np.sqrt(cfg.rate_hz), rel=0.05)
    assert np.abs(imu.gyro_bias[0]).max() > 0  # a turn-on bias is drawn
    drift = imu.gyro_bias[-1] - imu.gyro_bias[0]
    assert np.abs(drift).max() < 10 * cfg.gyro_bias_random_walk * np.sqrt(30.0)
    short = simulate_imu(car, cfg, 0.0, 5.0, np.random.default_rng(5))
    assert np.array_equal(short.gyro, imu.gyro[:len(short.t)])  # short versions are prefixes
    with pytest.raises(ValueError, match="rng"):
        simulate_imu(car, cfg)


def test_magnetometer_measures_the_earth_field_in_the_body_frame(robot):
    mag = simulate_magnetometer(robot, MagnetometerConfig(noise=False))
    norm = np.linalg.norm(mag.field, axis=1)
    assert np.allclose(norm, np.linalg.norm(EARTH_FIELD_MUNICH_UT))
    assert 47 < norm[0] < 50
    # a level robot: the heading follows from the horizontal field components
    yaw = robot.rpy(mag.t)[:, 2]
    north_heading = np.arctan2(EARTH_FIELD_MUNICH_UT[1], EARTH_FIELD_MUNICH_UT[0])
    est = north_heading - np.arctan2(mag.field[:, 1], mag.field[:, 0])
    assert np.abs(np.angle(np.exp(1j * (est - yaw)))).max() < 1e-9
    noisy = simulate_magnetometer(robot, MagnetometerConfig(), rng=np.random.default_rng(0))
    assert np.std(noisy.field - mag.field) == pytest.approx(0.3, rel=0.1)


# -- wheels --------------------------------------------------------------------------------

def test_wheel_speeds_are_interval_means_and_quantised(car):
    ideal = simulate_wheels(car, CAR_GEOMETRY, WheelEncoderConfig(noise=False), 0.0, 30.0)
    v = car.body_velocity(ideal.t)[:, 0]
    r = CAR_GEOMETRY.wheel_radius
    # the mean over [t_k, t_k + dt] is close to the speed at mid-interval
    mid = car.body_velocity(ideal.t + 0.01)[:, 0]
    assert np.abs((ideal.omega_left + ideal.omega_right) / 2 * r - mid).max() < 5e-3
    noisy = simulate_wheels(car, CAR_GEOMETRY, WheelEncoderConfig(), 0.0, 30.0, np.random.default_rng(1))
    q = 2 * np.pi / 96 * 50  # one tick per sample interval [rad/s]
    assert np.allclose(noisy.omega_left / q, np.round(noisy.omega_left / q))
    assert np.array_equal(noisy.ticks_left, noisy.ticks_left.astype(np.int64))
    # distance error of the noisy encoders: radius error + slip, below 1 % here
    dist_ideal = np.sum(ideal.omega_left + ideal.omega_right) / 2 * r / 50
    dist_noisy = np.sum(noisy.omega_left + noisy.omega_right) / 2 * r / 50
    assert abs(dist_noisy / dist_ideal - 1) < 0.01
    assert np.all(v > -1e-9)


def test_wet_stretch_adds_slip(car):
    cfg = WheelEncoderConfig(ticks_per_revolution=0, wet_interval=(20.0, 30.0), wet_slip_mean=0.05,
                             slip_std=0.0, slip_per_accel=0.0, radius_error_left=0, radius_error_right=0,
                             track_width_error=0)
    w = simulate_wheels(car, CAR_GEOMETRY, cfg, 0.0, 40.0, np.random.default_rng(0))
    ideal = simulate_wheels(car, CAR_GEOMETRY, WheelEncoderConfig(noise=False), 0.0, 40.0)
    ratio = (w.omega_left + w.omega_right) / np.maximum(ideal.omega_left + ideal.omega_right, 1e-9)
    wet = (w.t > 21) & (w.t < 29)
    dry = (w.t > 10) & (w.t < 19)
    assert np.mean(ratio[wet]) == pytest.approx(1.05, abs=0.01)
    assert np.allclose(ratio[dry], 1.0)


# -- GNSS ----------------------------------------------------------------------------------

def test_noise_free_gnss_returns_the_antenna_position(car):
    cfg = GnssConfig(noise=False)
    g = simulate_gnss(car, cfg)
    enu = geodetic_to_enu(g.lat, g.lon, g.alt, *GNSS_ORIGIN_GARCHING)
    T = car.pose(g.t)
    antenna = T[:, :3, 3] + T[:, :3, :3] @ np.array(cfg.lever_arm)
    assert np.abs(enu - antenna).max() < 1e-6
    assert abs(g.lat[0] - 48.265) < 0.01 and abs(g.lon[0] - 11.671) < 0.01


def test_gnss_noise_outliers_and_outage(car):
    cfg = GnssConfig(outages=((30.0, 40.0),))
    g = simulate_gnss(car, cfg, rng=np.random.default_rng(2))
    enu = geodetic_to_enu(g.lat, g.lon, g.alt, *GNSS_ORIGIN_GARCHING)
    err = enu - g.enu_true
    good = ~g.outlier
    h = np.hypot(err[good, 0], err[good, 1])
    assert 0.7 < np.sqrt(np.mean(h ** 2)) < 4.0  # a few metres horizontally
    assert np.std(err[good, 2]) > np.std(err[good, 0])  # worse vertically
    assert not np.any((g.t >= 30.0) & (g.t <= 40.0))
    assert 0 < g.outlier.sum() < 0.06 * len(g.t)
    assert np.abs(err[g.outlier]).max() > 5.0


# -- ray casting and LiDAR -------------------------------------------------------------------

def test_cast_rays_exact_hits_on_primitives_and_ground():
    w = _toy_world()
    o = np.array([0.0, 0.0, 1.0])
    dirs = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, 0, -1], [0, 0, 1],
                     [np.cos(-np.pi / 4), 0, np.sin(-np.pi / 4)]], dtype=float)
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    h = cast_rays(w, o, dirs, 100.0)
    assert h.range[0] == pytest.approx(9.0)                 # box face at x = 9
    assert h.range[1] == pytest.approx(5.5)                 # cylinder side at x = -5.5
    assert h.range[2] == pytest.approx(8.0 - np.sqrt(2))    # rotated box: corner at y = 8 - sqrt 2
    assert h.range[3] == pytest.approx(1.0)                 # the ground
    assert np.isinf(h.range[4])                             # the sky
    assert h.range[5] == pytest.approx(np.sqrt(2))
    assert np.allclose(h.normal[0], [-1, 0, 0]) and np.allclose(h.normal[3], [0, 0, 1])
    assert [h.materials[m] for m in h.material[:4]] == ["brick", "metal", "wood", "concrete"]
    assert h.material[4] == -1


def test_cast_rays_terrain_agrees_with_brute_force_marching(urban, car):
    ground_only = World("ground", (), (), urban.terrain, urban.bounds)
    T = car.pose(40.0)
    o = T[:3, 3] + T[:3, :3] @ np.array([0.8, 0, 1.42])
    rng = np.random.default_rng(0)
    el = rng.uniform(np.radians(-25), np.radians(0), 300)
    az = rng.uniform(-np.pi, np.pi, 300)
    d = np.column_stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    h = cast_rays(ground_only, o, d, 60.0)
    s = np.linspace(0, 60, 6001)  # 1 cm steps
    P = o + s[None, :, None] * d[:, None, :]
    below = P[..., 2] < urban.terrain.height(P[..., 0], P[..., 1])
    first = np.where(below.any(axis=1), s[np.argmax(below, axis=1)], np.inf)
    both = np.isfinite(first) & np.isfinite(h.range)
    assert both.sum() > 250
    assert np.abs(first[both] - h.range[both]).max() < 0.011  # within the marching step
    assert np.sum(np.isfinite(first) != np.isfinite(h.range)) <= 3  # grazing rays may differ


def test_cast_rays_culling_finds_the_same_hits_as_testing_every_primitive():
    rng = np.random.default_rng(4)
    boxes = tuple(Box([*rng.uniform(-40, 40, 2), 2.0], rng.uniform(0.5, 8, 3), rng.uniform(-3, 3), "brick")
                  for _ in range(40))
    cyls = tuple(Cylinder(rng.uniform(-40, 40, 2), rng.uniform(0.1, 2), rng.uniform(-1, 2), rng.uniform(0.5, 6))
                 for _ in range(40))
    w = World("random", boxes, cyls, Terrain(extent=[-50, 50, -50, 50], flat=True), np.array([[-50, -50, -1], [50, 50, 10]]))
    o = np.array([0.5, -0.3, 1.7])
    el = rng.uniform(np.radians(-30), np.radians(30), 3000)
    az = rng.uniform(-np.pi, np.pi, 3000)
    d = np.column_stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    h = cast_rays(w, o, d, 80.0)
    ref = np.where(d[:, 2] < 0, -o[2] / d[:, 2], np.inf)
    for b in boxes:  # every box, no culling
        hit = cast_rays(World("one", (b,), (), w.terrain, w.bounds), o, d, 80.0).range
        ref = np.minimum(ref, np.where(np.isfinite(hit), hit, np.inf))
    for c in cyls:
        hit = cast_rays(World("one", (), (c,), w.terrain, w.bounds), o, d, 80.0).range
        ref = np.minimum(ref, hit)
    ref[ref > 80.0] = np.inf
    assert np.array_equal(np.isfinite(ref), h.hit)
    assert np.allclose(ref[h.hit], h.range[h.hit], atol=1e-4)


def test_lidar_scan_structure_noise_and_frame():
    w = _toy_world()
    t = np.linspace(0, 2, 10)
    still = SmoothTrajectory(t, np.tile([0.0, 0.0, 0.0], (10, 1)), np.zeros((10, 3)))
    T_b_l = np.eye(4)
    T_b_l[2, 3] = 1.73
    ideal = Lidar(LidarConfig(noise=False), T_b_l).scan(w, still, 1.0)
    assert ideal.points.dtype == np.float32 and ideal.points.shape[1] == 3
    assert set(np.unique(ideal.ring)) <= set(range(64)) and len(np.unique(ideal.ring)) >= 60
    floor = ideal.points[np.abs(ideal.points[:, 2] + 1.73) < 1e-3]
    assert len(floor) > 0.5 * len(ideal.points)  # the flat floor, 1.73 m below the sensor
    assert np.allclose(floor[:, 2], -1.73, atol=1e-5)
    r = np.linalg.norm(ideal.points, axis=1)
    assert r.min() >= 1.0 and r.max() <= 100.0
    assert np.all((ideal.intensity >= 0) & (ideal.intensity <= 1))
    noisy = Lidar(LidarConfig(), T_b_l).scan(w, still, 1.0, np.random.default_rng(0))
    both = np.isin(noisy.column * 64 + noisy.ring, ideal.column * 64 + ideal.ring)
    key_i = ideal.column * 64 + ideal.ring
    key_n = noisy.column[both] * 64 + noisy.ring[both]
    dr = np.linalg.norm(noisy.points[both], axis=1) - np.linalg.norm(ideal.points[np.searchsorted(key_i, key_n)], axis=1)
    assert np.std(dr) == pytest.approx(0.015, rel=0.1)  # the datasheet's 1.5 cm range noise
    el = np.degrees(np.arcsin(ideal.points[:, 2] / r))
    assert el.max() < HDL64_ELEVATIONS_DEG[0] + 0.01 and el.min() > HDL64_ELEVATIONS_DEG[-1] - 0.01


def test_motion_distortion_timestamps_and_skew():
    w = _toy_world()
    t = np.linspace(0, 2, 21)
    moving = SmoothTrajectory(t, np.column_stack([10.0 * t - 10.0, 0 * t, 0 * t + 1.73]), np.zeros((21, 3)))
    cfg = LidarConfig(noise=False, motion_distortion=True)
    s = Lidar(cfg).scan(w, moving, 1.0)
    assert s.timestamps.min() == pytest.approx(0.95) and s.timestamps.max() < 1.05
    unskewed = Lidar(LidarConfig(noise=False)).scan(w, moving, 1.0)
    assert np.all(unskewed.timestamps == 1.0)
    # with each point's own firing pose the points land on the surfaces; with the scan pose
    # for all of them (ignoring the motion) the pole behind the sensor, where the sweep starts
    # and ends, is smeared over the 1 m the sensor moves during the sweep
    T = moving.pose(s.timestamps)
    world_pts = np.einsum("nij,nj->ni", T[:, :3, :3], s.points.astype(float)) + T[:, :3, 3]
    naive = s.points.astype(float) + moving.position(1.0)
    pole = (np.hypot(world_pts[:, 0] + 6.0, world_pts[:, 1]) < 0.7) & (world_pts[:, 2] > 0.1)
    assert pole.sum() > 50
    assert np.allclose(np.hypot(world_pts[pole, 0] + 6.0, world_pts[pole, 1]), 0.5, atol=1e-4)
    assert np.ptp(naive[pole, 0]) > 1.0
    ground = np.abs(world_pts[:, 2]) < 1e-3
    assert ground.sum() > 0.5 * len(world_pts)
