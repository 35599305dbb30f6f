"""The Kalman filter references (odolib.filters) and the unicycle model (odolib.motion_models):
against filterpy on the same inputs, laws (least squares, arc composition, finite differences),
the Joseph form's robustness, and bad-input errors."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy import kalman as fk
from hypothesis import given, settings
from hypothesis import strategies as st

from odolib import filters, motion_models
from odolib.proprioceptive import wheel_odometry


def _spd(rng, n, scale=1.0):
    A = rng.normal(size=(n, n))
    return scale * (A @ A.T + 0.1 * np.eye(n))


# ----------------------------------------------------------------------------- against filterpy

@pytest.mark.parametrize("n", [1, 2, 4, 7])
def test_predict_matches_filterpy(n):
    rng = np.random.default_rng(n)
    x, P, F, Q = rng.normal(size=n), _spd(rng, n), rng.normal(size=(n, n)), _spd(rng, n, 0.1)
    xo, Po = filters.kf_predict(x, P, F, Q)
    xf, Pf = fk.predict(x, P, F, Q)
    np.testing.assert_allclose(xo, xf, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(Po, Pf, rtol=1e-12, atol=1e-12)


def test_predict_with_input_matches_filterpy():
    rng = np.random.default_rng(9)
    x, P, F, Q = rng.normal(size=3), _spd(rng, 3), rng.normal(size=(3, 3)), _spd(rng, 3, 0.1)
    B, u = rng.normal(size=(3, 2)), rng.normal(size=2)
    xo, Po = filters.kf_predict(x, P, F, Q, B=B, u=u)
    xf, Pf = fk.predict(x, P, F, Q, u=u, B=B)
    np.testing.assert_allclose(xo, xf, atol=1e-12)
    np.testing.assert_allclose(Po, Pf, atol=1e-12)


@pytest.mark.parametrize("n,m", [(1, 1), (2, 1), (4, 2), (6, 3)])
def test_update_matches_filterpy(n, m):
    rng = np.random.default_rng(10 * n + m)
    x, P = rng.normal(size=n), _spd(rng, n)
    z, H, R = rng.normal(size=m), rng.normal(size=(m, n)), _spd(rng, m, 0.2)
    xo, Po = filters.kf_update(x, P, z, H, R)
    xf, Pf = fk.update(x, P, z, R, H)
    np.testing.assert_allclose(xo, xf, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(Po, Pf, rtol=1e-9, atol=1e-12)
    assert np.array_equal(Po, Po.T), "P must be exactly symmetric"


def test_kalman_filter_class_run_matches_filterpy():
    """A whole constant-velocity track: predict/update loop vs filterpy's KalmanFilter."""
    rng = np.random.default_rng(3)
    dt = 0.1
    F = np.array([[1.0, dt], [0.0, 1.0]])
    Q = 0.2 * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
    H = np.array([[1.0, 0.0]])
    R = np.array([[0.25]])
    kf = fk.KalmanFilter(dim_x=2, dim_z=1)
    kf.x, kf.P, kf.F, kf.Q, kf.H, kf.R = np.zeros(2), np.eye(2), F, Q, H, R
    x, P = np.zeros(2), np.eye(2)
    for k in range(200):
        z = np.array([np.sin(0.05 * k) + rng.normal(0, 0.5)])
        x, P = filters.kf_predict(x, P, F, Q)
        kf.predict()
        x, P = filters.kf_update(x, P, z, H, R)
        kf.update(z)
    np.testing.assert_allclose(x, kf.x, atol=1e-10)
    np.testing.assert_allclose(P, kf.P, atol=1e-10)


def test_ekf_update_matches_filterpy_ekf():
    """A non-linear range measurement h(x) = |p| of a planar position: filterpy's EKF update."""
    rng = np.random.default_rng(5)
    x, P = np.array([3.0, 4.0, 0.2]), _spd(rng, 3, 0.5)
    z = np.array([5.3])
    R = np.array([[0.04]])

    def hx(s):
        return np.array([np.hypot(s[0], s[1])])

    def HJ(s):
        r = np.hypot(s[0], s[1])
        return np.array([[s[0] / r, s[1] / r, 0.0]])

    ekf = fk.ExtendedKalmanFilter(dim_x=3, dim_z=1)
    ekf.x, ekf.P, ekf.R = x.copy(), P.copy(), R
    ekf.update(z, HJ, hx)
    res = filters.ekf_update(x, P, z, hx(x), HJ(x), R)
    np.testing.assert_allclose(res.x, ekf.x, atol=1e-10)
    np.testing.assert_allclose(res.P, ekf.P, atol=1e-10)
    assert res.accepted and res.nis == pytest.approx(float(res.y @ np.linalg.solve(res.S, res.y)))


# ------------------------------------------------------------------------------------------ laws

def test_sequential_updates_of_a_constant_equal_weighted_least_squares():
    """A static state measured repeatedly: the KF posterior is the weighted least-squares solution
    with the prior as one more observation (information form)."""
    rng = np.random.default_rng(8)
    n = 3
    x0, P0 = np.zeros(n), 10.0 * np.eye(n)
    Hs = [rng.normal(size=(2, n)) for _ in range(12)]
    Rs = [np.diag(rng.uniform(0.1, 1.0, 2)) for _ in range(12)]
    zs = [rng.normal(size=2) for _ in range(12)]
    x, P = x0, P0
    for H, R, z in zip(Hs, Rs, zs):
        x, P = filters.kf_update(x, P, z, H, R)
    info = np.linalg.inv(P0) + sum(H.T @ np.linalg.inv(R) @ H for H, R in zip(Hs, Rs))
    vec = np.linalg.inv(P0) @ x0 + sum(H.T @ np.linalg.inv(R) @ z for H, R, z in zip(Hs, Rs, zs))
    np.testing.assert_allclose(P, np.linalg.inv(info), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(x, np.linalg.solve(info, vec), rtol=1e-9, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 5), st.integers(1, 3), st.integers(0, 10_000))
def test_update_never_increases_uncertainty(n, m, seed):
    rng = np.random.default_rng(seed)
    P = _spd(rng, n)
    H, R = rng.normal(size=(m, n)), _spd(rng, m, 0.3)
    _, P_new = filters.kf_update(rng.normal(size=n), P, rng.normal(size=m), H, R)
    assert np.linalg.eigvalsh(P - P_new).min() > -1e-9 * np.abs(P).max()
    assert np.linalg.eigvalsh(P_new).min() > 0


def test_joseph_form_keeps_precision_where_the_short_form_loses_it():
    P = np.array([[1e8, 5e3], [5e3, 1.0]])
    H, R = np.array([[1.0, 0.0]]), np.array([[1e-6]])
    _, Pj = filters.kf_update(np.zeros(2), P, np.array([3.0]), H, R)
    K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
    P_short = (np.eye(2) - K @ H) @ P
    exact = P[0, 0] * R[0, 0] / (P[0, 0] + R[0, 0])
    assert Pj[0, 0] == pytest.approx(exact, rel=1e-6)
    assert abs(P_short[0, 0] - exact) / exact > 1e-3   # the short form is visibly off here


def test_joseph_update_is_right_for_any_gain():
    """With a suboptimal gain the Joseph form is still the covariance of the error; the short form is not."""
    rng = np.random.default_rng(2)
    P, H, R = _spd(rng, 3), rng.normal(size=(1, 3)), np.array([[0.5]])
    K = rng.normal(size=(3, 1))
    samples = rng.multivariate_normal(np.zeros(3), P, 200_000)
    noise = rng.normal(0, np.sqrt(0.5), (200_000, 1))
    err = samples - (samples @ H.T + noise) @ K.T            # e⁺ = e − K (H e + v)
    np.testing.assert_allclose(np.cov(err.T), filters.joseph_update(P, K, H, R), rtol=0.03, atol=0.01)


def test_gate_rejects_an_outlier_and_keeps_the_prior():
    x, P = np.zeros(2), np.eye(2)
    res = filters.ekf_update(x, P, np.array([20.0, 0.0]), x, np.eye(2), np.eye(2), gate=13.8)
    assert not res.accepted and res.nis == pytest.approx(200.0)
    assert np.array_equal(res.x, x) and np.array_equal(res.P, P)


def test_ekf_predict_with_the_unicycle():
    x, P = np.array([1.0, 2.0, 0.3]), np.diag([0.1, 0.2, 0.01])
    u, dt, Qu = np.array([2.0, 0.4]), 0.5, np.diag([0.01, 0.001])
    xn, Pn = filters.ekf_predict(x, P, u, dt, motion_models.unicycle_model, motion_models.unicycle_jacobian, Qu)
    Fx, Fu = motion_models.unicycle_jacobian(x, u, dt)
    np.testing.assert_allclose(xn, motion_models.unicycle_model(x, u, dt))
    np.testing.assert_allclose(Pn, Fx @ P @ Fx.T + Fu @ Qu @ Fu.T, atol=1e-15)


# ------------------------------------------------------------------------------- motion model

STATES = [((1.0, 2.0, 0.5), (2.0, 0.8), 0.5), ((0.0, 0.0, 1.2), (3.0, 0.0), 0.4), ((0.0, 0.0, -2.0), (15.0, 1e-9), 0.5),
          ((5.0, 1.0, 4.0), (-2.0, -3.0), 0.25), ((2.0, -1.0, -0.7), (0.0, 1.5), 0.3), ((0.0, 0.0, 0.0), (1.0, 2e-3), 1.0)]


@pytest.mark.parametrize("x,u,dt", STATES)
def test_unicycle_jacobians_match_finite_differences(x, u, dt):
    x, u = np.array(x), np.array(u)
    Fx, Fu = motion_models.unicycle_jacobian(x, u, dt)
    cx = filters.check_jacobian(lambda z: motion_models.unicycle_model(z, u, dt), Fx, x, atol=1e-7)
    cu = filters.check_jacobian(lambda z: motion_models.unicycle_model(x, z, dt), Fu, u, atol=1e-7)
    assert cx.ok, str(cx)
    assert cu.ok, str(cu)


def test_unicycle_is_the_arc_of_wheel_odometry():
    """The same exact arc as m01's wheel odometry (which integrates wheel speeds)."""
    rng = np.random.default_rng(1)
    t = np.cumsum(rng.uniform(0.01, 0.2, 60))
    wl, wr = rng.uniform(-5, 10, 60), rng.uniform(-5, 10, 60)
    r, b = 0.1, 0.4
    ref = wheel_odometry(t, wl, wr, r, b, (1.0, -2.0, 0.3))
    x = np.array([1.0, -2.0, 0.3])
    for k in range(59):
        x = motion_models.unicycle_model(x, [r * (wr[k] + wl[k]) / 2, r * (wr[k] - wl[k]) / b], t[k + 1] - t[k])
    np.testing.assert_allclose(x, ref[-1], atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.floats(-20, 20), st.floats(-5, 5), st.floats(0.0, 2.0), st.floats(0.05, 0.95), st.floats(-np.pi, np.pi))
def test_two_partial_arcs_compose_to_one(v, w, dt, frac, th):
    """Driving τ and then dt − τ with the same input is the same arc as driving dt (exact model)."""
    x = np.array([0.3, -0.2, th])
    one = motion_models.unicycle_model(x, [v, w], dt)
    two = motion_models.unicycle_model(motion_models.unicycle_model(x, [v, w], frac * dt), [v, w], (1 - frac) * dt)
    np.testing.assert_allclose(two, one, atol=1e-9)


def test_tiny_and_zero_yaw_rate_are_straight_and_finite():
    x = np.array([0.0, 0.0, 1.0])
    straight = np.array([10 * np.cos(1.0), 10 * np.sin(1.0), 1.0])
    np.testing.assert_allclose(motion_models.unicycle_model(x, [10.0, 0.0], 1.0), straight, atol=1e-12)
    np.testing.assert_allclose(motion_models.unicycle_model(x, [10.0, 1e-12], 1.0), straight, atol=1e-10)
    Fx, Fu = motion_models.unicycle_jacobian(x, [10.0, 0.0], 1.0)
    assert np.all(np.isfinite(Fx)) and np.all(np.isfinite(Fu))
    assert Fu[0, 1] == pytest.approx(-10 * np.sin(1.0) / 2) and Fu[1, 1] == pytest.approx(10 * np.cos(1.0) / 2)


def test_sinc_derivative_series_meets_closed_form():
    a = np.array([-0.5, -2e-3, -1e-3 + 1e-12, 1e-3 - 1e-12, 1e-3, 0.3, 2.0])
    closed = (a * np.cos(a) - np.sin(a)) / a**2
    np.testing.assert_allclose(motion_models.sinc_derivative(a), closed, rtol=1e-7, atol=1e-12)
    assert motion_models.sinc_derivative(0.0) == 0.0


def test_numerical_jacobian_of_a_linear_map_is_exact():
    A = np.arange(12.0).reshape(3, 4)
    J = filters.numerical_jacobian(lambda v: A @ v, np.ones(4))
    np.testing.assert_allclose(J, A, atol=1e-8)
    bad = filters.check_jacobian(lambda v: A @ v, A + 1e-3, np.ones(4))
    assert not bad.ok and "MISMATCH" in str(bad)


# -------------------------------------------------------------------------------- bad input

@pytest.mark.parametrize("call, name", [
    (lambda: filters.kf_predict(np.zeros(2), np.eye(2), np.eye(3), np.eye(2)), "F"),
    (lambda: filters.kf_predict(np.zeros(2), np.array([[1.0, 2.0], [0.0, 1.0]]), np.eye(2), np.eye(2)), "P"),
    (lambda: filters.kf_update(np.zeros(2), np.eye(2), np.zeros(1), np.ones((1, 3)), np.eye(1)), "H"),
    (lambda: filters.kf_update(np.zeros(2), np.eye(2), np.zeros(2), np.eye(2), np.eye(3)), "R"),
    (lambda: filters.kf_update(np.zeros((2, 2)), np.eye(2), np.zeros(1), np.ones((1, 2)), np.eye(1)), "x"),
    (lambda: motion_models.unicycle_model(np.zeros(2), [1.0, 0.0], 0.1), "x"),
    (lambda: motion_models.unicycle_model(np.zeros(3), [1.0], 0.1), "u"),
    (lambda: motion_models.unicycle_jacobian(np.zeros(3), [1.0, 0.0], -0.1), "dt"),
    (lambda: motion_models.unicycle_model(np.array([np.nan, 0, 0]), [1.0, 0.0], 0.1), "x"),
])
def test_bad_input_names_the_argument(call, name):
    with pytest.raises(ValueError, match=rf"\b{name}\b"):
        call()
