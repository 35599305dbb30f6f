"""odolib.geometry against scipy's rotations, with property tests for the laws of SE(3)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from odolib import geometry as g

angles = st.floats(-np.pi, np.pi, allow_nan=False)
pitches = st.floats(-np.pi / 2 + 1e-3, np.pi / 2 - 1e-3, allow_nan=False)
vec3 = st.lists(st.floats(-10, 10, allow_nan=False), min_size=3, max_size=3).map(np.array)
quats = st.lists(st.floats(-1, 1, allow_nan=False), min_size=4, max_size=4).map(np.array).filter(
    lambda q: np.linalg.norm(q) > 1e-3)


@given(angles, pitches, angles)
def test_rpy_to_matrix_matches_scipy_zyx(roll, pitch, yaw):
    expected = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()
    assert np.allclose(g.rpy_to_matrix(roll, pitch, yaw), expected, atol=1e-12)


@given(angles, pitches, angles)
def test_matrix_to_rpy_round_trip_and_scipy(roll, pitch, yaw):
    R = g.rpy_to_matrix(roll, pitch, yaw)
    r, p, y = g.matrix_to_rpy(R)
    assert np.allclose(g.rpy_to_matrix(r, p, y), R, atol=1e-9)
    ys, ps, rs = Rotation.from_matrix(R).as_euler("ZYX")
    d = np.abs(g.wrap_angle(np.array([r - rs, p - ps, y - ys])))
    assert np.all(d < 1e-7)


@pytest.mark.parametrize("pitch", [np.pi / 2, -np.pi / 2])
@pytest.mark.parametrize("roll,yaw", [(0.3, 1.0), (-2.0, 0.5), (0.0, -3.0)])
def test_matrix_to_rpy_gimbal_lock_convention(pitch, roll, yaw):
    R = g.rpy_to_matrix(roll, pitch, yaw)
    r, p, y = g.matrix_to_rpy(R)
    assert r == 0.0 and np.isclose(p, pitch)
    assert np.allclose(g.rpy_to_matrix(r, p, y), R, atol=1e-9)


@given(quats)
def test_quat_to_matrix_matches_scipy_for_any_norm(q):
    w, x, y, z = q
    expected = Rotation.from_quat([x, y, z, w]).as_matrix()
    assert np.allclose(g.quat_to_matrix(q), expected, atol=1e-9)
    assert np.allclose(g.quat_to_matrix(-q), expected, atol=1e-9)


@given(quats)
def test_matrix_to_quat_round_trip(q):
    R = g.quat_to_matrix(q)
    q2 = g.matrix_to_quat(R)
    assert q2[0] >= 0 and np.isclose(np.linalg.norm(q2), 1)
    assert np.allclose(g.quat_to_matrix(q2), R, atol=1e-9)


@given(quats, quats)
def test_quaternion_product_composes_rotations(p, q):
    Rp, Rq = g.quat_to_matrix(p), g.quat_to_matrix(q)
    assert np.allclose(g.quat_to_matrix(g.quat_multiply(p, q)), Rp @ Rq, atol=1e-9)


def test_zero_quaternion_is_an_error():
    with pytest.raises(ValueError, match="norm 0"):
        g.quat_to_matrix([0, 0, 0, 0])


@given(vec3.map(lambda v: v / 10 * 3.1))
def test_so3_exp_log_round_trip_and_scipy(phi):
    R = g.so3_exp(phi)
    assert np.allclose(R, Rotation.from_rotvec(phi).as_matrix(), atol=1e-9)
    phi2 = g.so3_log(R)
    assert np.allclose(g.so3_exp(phi2), R, atol=1e-9)
    if np.linalg.norm(phi) < np.pi - 1e-3:
        assert np.allclose(phi2, phi, atol=1e-7)


@pytest.mark.parametrize("theta", [np.pi, np.pi - 1e-9, np.pi - 1e-5, 1e-10, 0.0])
def test_so3_log_near_singularities(theta):
    axis = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])
    R = g.so3_exp(theta * axis)
    phi = g.so3_log(R)
    assert np.allclose(g.so3_exp(phi), R, atol=1e-8)
    assert np.isclose(np.linalg.norm(phi), theta, atol=1e-6)


@settings(max_examples=50)
@given(vec3, vec3.map(lambda v: v / 10 * 3.0))
def test_se3_exp_log_round_trip(rho, phi):
    xi = np.concatenate([rho, phi])
    T = g.se3_exp(xi)
    assert np.allclose(g.se3_exp(g.se3_log(T)), T, atol=1e-8)


@given(angles, pitches, angles, vec3)
def test_invert_pose_closed_form(roll, pitch, yaw, t):
    T = g.se3(g.rpy_to_matrix(roll, pitch, yaw), t)
    assert np.allclose(g.invert_pose(T) @ T, np.eye(4), atol=1e-9)
    T2 = g.se2(t[0], t[1], yaw)
    assert np.allclose(g.invert_pose(T2), np.linalg.inv(T2), atol=1e-9)
    stack = np.array([T, T @ T])
    assert np.allclose(g.invert_pose(stack), np.linalg.inv(stack), atol=1e-9)


def test_frame_convention_T_a_b_maps_b_into_a():
    # body at (1, 2) facing +y: a point 1 m ahead of the body is at (1, 3) in the world
    T_w_b = g.se2(1.0, 2.0, np.pi / 2)
    assert np.allclose(T_w_b @ [1.0, 0.0, 1.0], [1.0, 3.0, 1.0])
    T3 = g.se3(g.rot_z(np.pi / 2), [1.0, 2.0, 0.0])
    assert np.allclose(g.transform_points(T3, np.array([[1.0, 0.0, 0.0]])), [[1.0, 3.0, 0.0]])


def test_wrap_angle_range():
    a = np.array([-3 * np.pi, -np.pi, 0.0, np.pi, 3 * np.pi + 0.1])
    w = g.wrap_angle(a)
    assert np.all(w > -np.pi) and np.all(w <= np.pi)
    assert np.allclose(np.cos(w), np.cos(a)) and np.allclose(np.sin(w), np.sin(a))


def test_bad_input_names_the_argument():
    with pytest.raises(ValueError, match="T: expected a homogeneous pose"):
        g.invert_pose(np.eye(5))
    with pytest.raises(ValueError, match="R: det"):
        g.matrix_to_rpy(np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match="q: expected shape"):
        g.quat_to_matrix([1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="non-finite"):
        g.se3_exp([0, 0, np.nan, 0, 0, 0])
