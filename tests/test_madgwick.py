"""The Madgwick filter (odolib.madgwick) against the ahrs package on the same samples, its
convergence on simulated sensors, the initial orientation and the MARG frame."""

from __future__ import annotations

import numpy as np
import pytest
from ahrs.filters import Madgwick

from odolib import madgwick
from odolib.geometry import matrix_to_quat, matrix_to_rpy, quat_to_matrix, rpy_to_matrix, wrap_angle
from odolib.sim.imu import EARTH_FIELD_MUNICH_UT, ImuConfig, MagnetometerConfig, simulate_imu, simulate_magnetometer
from odolib.sim.motion import handheld_motion


def _random_samples(rng, n):
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    gyro = rng.normal(size=(n, 3))
    accel = rng.normal(size=(n, 3)) * 3 + [0, 0, 9.81]
    mag = rng.normal(size=(n, 3)) * 20 + [20, 0, -40]
    return q, gyro, accel, mag


@pytest.mark.parametrize("beta", [0.001, 0.033, 0.5])
def test_single_steps_match_ahrs(beta):
    rng = np.random.default_rng(int(beta * 1000))
    peer = Madgwick(gain=beta)
    for q, g, a, m in zip(*_random_samples(rng, 50)):
        np.testing.assert_allclose(madgwick.madgwick_update(q, g, a, 0.01, beta),
                                   np.asarray(peer.updateIMU(q, g, a, dt=0.01)), atol=1e-12)
        np.testing.assert_allclose(madgwick.madgwick_update_marg(q, g, a, m, 0.01, beta),
                                   np.asarray(peer.updateMARG(q, g, a, m, dt=0.01)), atol=1e-12)


@pytest.fixture(scope="module")
def handheld():
    """A 6-DoF hand-held motion with a noisy IMU and magnetometer at 100 Hz (20 s)."""
    motion = handheld_motion(duration=20.0)
    imu = simulate_imu(motion, ImuConfig(rate_hz=100.0), rng=np.random.default_rng(1))
    mag = simulate_magnetometer(motion, MagnetometerConfig(rate_hz=100.0), rng=np.random.default_rng(2))
    return motion, imu, mag


def test_a_whole_record_matches_ahrs(handheld):
    """The filter over a record: the same quaternions as ahrs' Madgwick stepping through it."""
    motion, imu, mag = handheld
    R0 = motion.rotation(imu.t[:1])[0]
    # the MARG earth frame: x along the horizontal field
    off = madgwick.field_heading_offset(EARTH_FIELD_MUNICH_UT)
    q0 = matrix_to_quat(rpy_to_matrix(0, 0, -off) @ R0)
    ours = madgwick.madgwick_filter(imu.t, imu.gyro, imu.accel, mag.field, beta=0.041, q0=q0)
    peer = Madgwick(gain=0.041)
    q = q0.copy()
    for k in range(1, len(imu.t)):
        q = np.asarray(peer.updateMARG(q, imu.gyro[k], imu.accel[k], mag.field[k], dt=imu.t[k] - imu.t[k - 1]))
        if k % 200 == 0:
            np.testing.assert_allclose(ours[k], q, atol=1e-9)
    ours_imu = madgwick.madgwick_filter(imu.t, imu.gyro, imu.accel, beta=0.033, q0=matrix_to_quat(R0))
    peer = Madgwick(gain=0.033)
    q = matrix_to_quat(R0)
    for k in range(1, 400):
        q = np.asarray(peer.updateIMU(q, imu.gyro[k], imu.accel[k], dt=imu.t[k] - imu.t[k - 1]))
    np.testing.assert_allclose(ours_imu[399], q, atol=1e-9)


def test_marg_follows_the_true_orientation(handheld):
    motion, imu, mag = handheld
    off = madgwick.field_heading_offset(EARTH_FIELD_MUNICH_UT)
    q = madgwick.madgwick_filter(imu.t, imu.gyro, imu.accel, mag.field, beta=0.041)
    rpy = madgwick.quaternion_to_rpy(q)
    rpy[:, 2] += off
    true = motion.rpy(imu.t)
    late = imu.t > 5.0            # after the start-up transient
    err = np.degrees(np.abs(wrap_angle(rpy[late] - true[late])))
    assert err.mean(axis=0).max() < 3.0, err.mean(axis=0)


def test_imu_variant_converges_from_a_wrong_tilt_at_rest():
    """At rest with a level accelerometer, a 20° roll error decays at about 2β rad/s."""
    q = matrix_to_quat(rpy_to_matrix(np.radians(20), 0, 0.5))
    beta, dt = 0.1, 0.01
    for _ in range(300):                              # 3 s: 2β·3 s = 0.6 rad > 20°
        q = madgwick.madgwick_update(q, [0, 0, 0], [0, 0, 9.81], dt, beta)
    r, p, _ = matrix_to_rpy(quat_to_matrix(q))
    assert abs(r) < np.radians(0.5) and abs(p) < np.radians(0.5)


def test_initial_orientation_is_exact_for_ideal_samples():
    R = rpy_to_matrix(0.1, -0.2, 0.7)
    accel = R.T @ [0, 0, 9.81]
    field = np.asarray(EARTH_FIELD_MUNICH_UT)
    r, p, y = madgwick.quaternion_to_rpy(madgwick.initial_orientation(accel))
    assert (r, p, y) == pytest.approx((0.1, -0.2, 0.0), abs=1e-12)
    rpy = madgwick.quaternion_to_rpy(madgwick.initial_orientation(accel, R.T @ field))
    assert rpy[2] + madgwick.field_heading_offset(field) == pytest.approx(0.7, abs=1e-12)


def test_quaternion_to_rpy_matches_the_matrix_conversion():
    rng = np.random.default_rng(4)
    for _ in range(20):
        rpy = rng.uniform([-3, -1.4, -3], [3, 1.4, 3])
        q = matrix_to_quat(rpy_to_matrix(*rpy))
        np.testing.assert_allclose(madgwick.quaternion_to_rpy(q), matrix_to_rpy(rpy_to_matrix(*rpy)), atol=1e-10)


def test_beta_from_gyro_error():
    assert madgwick.beta_from_gyro_error(np.radians(5)) == pytest.approx(np.sqrt(3 / 4) * np.radians(5))


@pytest.mark.parametrize("call, name", [
    (lambda: madgwick.madgwick_update([0, 0, 0, 0], [0, 0, 0], [0, 0, 1], 0.01), "q"),
    (lambda: madgwick.madgwick_update([1, 0, 0, 0], [0, 0], [0, 0, 1], 0.01), "gyro"),
    (lambda: madgwick.madgwick_update([1, 0, 0, 0], [0, 0, 0], [0, 0, 1], 0.0), "dt"),
    (lambda: madgwick.madgwick_update([1, 0, 0, 0], [0, 0, 0], [0, 0, 1], 0.01, beta=-1), "beta"),
    (lambda: madgwick.madgwick_update_marg([1, 0, 0, 0], [0, 0, 0], [0, 0, 1], [1, 2], 0.01), "mag"),
    (lambda: madgwick.madgwick_filter([0.0, 0.1], np.zeros((3, 3)), np.zeros((2, 3))), "gyro"),
])
def test_bad_input_names_the_argument(call, name):
    with pytest.raises(ValueError, match=rf"\b{name}\b"):
        call()
