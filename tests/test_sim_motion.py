"""Smooth trajectories (exact derivatives) and the motions of the named sequences."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from odolib.sim.motion import (ROBOT_GEOMETRY, SmoothTrajectory, SpeedProfile, car_loop_motion,
                               handheld_motion, lab_robot_motion)
from odolib.sim.world import lab_free_space_clearance, lab_world, urban_world


@pytest.fixture(scope="module")
def urban():
    return urban_world(0)


@pytest.fixture(scope="module")
def car(urban):
    return car_loop_motion(urban)


@pytest.fixture(scope="module")
def robot():
    return lab_robot_motion(lab_world(0))


def _wiggly() -> SmoothTrajectory:
    t = np.linspace(0, 10, 101)
    pos = np.column_stack([np.sin(t), np.cos(0.5 * t), 0.1 * t ** 2])
    rpy = np.column_stack([0.2 * np.sin(t), 0.1 * np.cos(2 * t), 1.5 * t])
    return SmoothTrajectory(t, pos, rpy)


def test_derivatives_match_finite_differences():
    tr = _wiggly()
    t = np.linspace(1, 9, 50)
    h = 1e-5
    v_fd = (tr.position(t + h) - tr.position(t - h)) / (2 * h)
    assert np.abs(tr.velocity(t) - v_fd).max() < 1e-6
    a_fd = (tr.velocity(t + h) - tr.velocity(t - h)) / (2 * h)
    assert np.abs(tr.acceleration(t) - a_fd).max() < 1e-5
    # body angular velocity: R(t)^T R(t+h) = exp(h [w]x) (checked with scipy's rotations)
    R0, R1 = tr.rotation(t - h), tr.rotation(t + h)
    rel = Rotation.from_matrix(np.einsum("nji,njk->nik", R0, R1)).as_rotvec() / (2 * h)
    assert np.abs(tr.angular_velocity(t) - rel).max() < 1e-6
    w_world = tr.angular_velocity_world(t)
    assert np.allclose(w_world, np.einsum("nij,nj->ni", tr.rotation(t), tr.angular_velocity(t)))
    bv = tr.body_velocity(t)
    assert np.allclose(np.einsum("nij,nj->ni", tr.rotation(t), bv), tr.velocity(t))


def test_rotation_convention_matches_scipy_zyx():
    tr = _wiggly()
    t = np.array([0.3, 4.2, 7.7])
    rpy = tr.rpy(t)
    ref = Rotation.from_euler("ZYX", rpy[:, ::-1]).as_matrix()  # R = Rz(yaw) Ry(pitch) Rx(roll)
    assert np.allclose(tr.rotation(t), ref)


def test_shapes_range_and_round_trip():
    tr = _wiggly()
    assert tr.pose(1.0).shape == (4, 4)
    assert tr.pose([1.0, 2.0]).shape == (2, 4, 4)
    assert tr.velocity(np.zeros((2, 3)) + 1).shape == (2, 3, 3)
    with pytest.raises(ValueError, match="t:"):
        tr.pose(10.5)
    knots = tr.knots
    again = SmoothTrajectory.from_poses(knots, tr.pose(knots))
    t = np.linspace(0, 10, 37)
    assert np.allclose(again.pose(t), tr.pose(t), atol=1e-9)
    with pytest.raises(ValueError, match="6 knots"):
        SmoothTrajectory([0, 1, 2], np.zeros((3, 3)), np.zeros((3, 3)))


def test_specific_force_at_rest_is_plus_g_up():
    t = np.linspace(0, 5, 20)
    tr = SmoothTrajectory(t, np.zeros((20, 3)), np.zeros((20, 3)))
    assert np.allclose(tr.specific_force(t), [0.0, 0.0, 9.81])
    tilted = SmoothTrajectory(t, np.zeros((20, 3)), np.tile([0.0, 0.3, 0.0], (20, 1)))
    f = tilted.specific_force(t)[0]  # pitched nose down by 0.3 rad: gravity shows on -x
    assert np.allclose(f, [-9.81 * np.sin(0.3), 0.0, 9.81 * np.cos(0.3)])


def test_speed_profile_distance_is_the_integral_of_speed():
    p = SpeedProfile(0.0).stand(1.0).ramp(10.0, 5.0)
    p.go(200.0, 0.0, 12.0)
    t = np.linspace(0, p.duration, 20001)
    v = p.speed(t)
    s = p.distance(t)
    assert s[-1] == pytest.approx(200.0, abs=1e-9)
    assert np.abs(np.gradient(s, t) - v).max() < 1e-3
    assert v.max() <= 12.0 + 1e-9 and v.min() >= 0


def test_car_loop_is_an_urban_drive_with_turns_stops_and_a_hill(car, urban):
    t = np.arange(car.t0, car.t1, 0.01)
    speed = np.linalg.norm(car.velocity(t), axis=1)
    assert car.path_length() > 500
    assert 8.0 < speed.max() < 14.0  # 30 - 50 km/h
    standing = speed < 0.05
    assert np.sum(np.diff(standing.astype(int)) == 1) >= 1 and standing[0] and standing[-1]
    yaw = car.rpy(t)[:, 2]
    assert yaw[-1] - yaw[0] == pytest.approx(2 * np.pi, abs=0.05)  # four left turns
    z = car.position(t)[:, 2]
    assert np.ptp(z) > 3.0  # the hill
    ba = car.body_acceleration(t)
    assert np.abs(ba[:, 0]).max() < 3.5 and np.abs(ba[:, 1]).max() < 3.0  # comfortable driving
    p = car.position(t)
    d = urban.road.signed_distance(p[:, 0], p[:, 1])
    assert np.all(np.abs(d - 1.75) < 0.5)  # in the right-hand lane
    pitch = car.rpy(t)[:, 1]
    assert np.abs(pitch).max() > np.radians(2) and np.abs(pitch).max() < np.radians(10)


def test_lab_robot_is_planar_nonholonomic_and_collision_free(robot):
    t = np.arange(robot.t0, robot.t1, 0.01)
    assert robot.t1 == pytest.approx(120.0)
    bv = robot.body_velocity(t)
    assert np.abs(bv[:, 1]).max() < 1e-5 and np.abs(bv[:, 2]).max() < 1e-9  # no sideways motion
    w = robot.angular_velocity(t)
    assert np.abs(w[:, :2]).max() < 1e-12
    spinning = (np.abs(bv[:, 0]) < 1e-3) & (np.abs(w[:, 2]) > 0.3)
    assert spinning.sum() > 500  # turns on the spot
    xy = robot.position(t)[:, :2]
    clearance = lab_free_space_clearance(lab_world(0), xy) - ROBOT_GEOMETRY.track_width / 2
    assert clearance.min() > 0.3
    assert np.allclose(robot.position(t)[:, 2], ROBOT_GEOMETRY.wheel_radius)


def test_handheld_motion_speeds_like_tum_fr1_desk():
    h = handheld_motion(seed=0)
    t = np.arange(h.t0, h.t1, 0.01)
    v = np.linalg.norm(h.velocity(t), axis=1).mean()
    w = np.degrees(np.linalg.norm(h.angular_velocity(t), axis=1).mean())
    assert 0.15 < v < 0.6 and 10 < w < 45
    fast = handheld_motion(seed=0, speed_scale=2.0)
    assert np.linalg.norm(fast.velocity(t), axis=1).mean() > 1.5 * v
