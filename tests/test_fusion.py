"""The fusion pipeline (odolib.fusion, odolib.fusion_inputs, odolib.fusion_runs) and the
consistency tools (odolib.consistency): χ² bounds against scipy, the relative-pose Jacobian
against finite differences, prediction-only = dead reckoning, fusion beating each sensor, gating,
outage growth, Monte Carlo consistency, and an independent implementation of the graded filter."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from odolib import consistency, filters
from odolib.fusion import FusionConfig, HeadingStream, PlanarEKF, RelativeStream, ekf_fusion, measurement_events
from odolib.fusion_inputs import (body_increments, compass_headings, gnss_positions, interval_means,
                                  motion_acceleration, wheel_inputs)
from odolib.fusion_runs import DRIVE_GNSS, simulate_drive
from odolib.geometry import invert_pose, rot_z, se3, wrap_angle
from odolib.motion_models import unicycle_jacobian, unicycle_model


@pytest.fixture(scope="module")
def drives():
    return [simulate_drive(seed) for seed in (11, 12, 13, 14, 15, 16)]


def _errors(run, res):
    truth = run.true_states(res.t)
    return np.column_stack([res.x[:, :2] - truth[:, :2], wrap_angle(res.x[:, 2] - truth[:, 2])])


# ------------------------------------------------------------------------------ consistency

def test_chi2_bounds_and_gate_match_scipy():
    lo, hi = consistency.chi2_bounds(3, 0.95, 10)
    assert lo == pytest.approx(stats.chi2.ppf(0.025, 30) / 10) and hi == pytest.approx(stats.chi2.ppf(0.975, 30) / 10)
    assert consistency.chi2_gate(2, 0.999) == pytest.approx(13.8155, abs=1e-4)
    assert consistency.chi2_gate(1, 0.999) == pytest.approx(10.8276, abs=1e-4)


def test_nis_and_nees_of_gaussian_samples_are_chi2():
    rng = np.random.default_rng(0)
    S = np.array([[2.0, 0.6], [0.6, 1.0]])
    y = rng.multivariate_normal(np.zeros(2), S, 4000)
    v = np.array([consistency.nis(yi, S) for yi in y])
    assert stats.kstest(v, stats.chi2(2).cdf).pvalue > 0.01
    P = np.broadcast_to(S, (4000, 2, 2))
    np.testing.assert_allclose(consistency.nees_series(y, P), v, rtol=1e-12)
    rep = consistency.consistency_report(v, 2)
    assert rep.verdict == "consistent" and 0.9 < rep.inside < 0.99
    assert consistency.consistency_report(4 * v, 2).verdict == "over-confident"
    assert consistency.consistency_report(v / 4, 2).verdict == "under-confident"


def test_nis_against_the_mahalanobis_distance_of_scipy():
    from scipy.spatial.distance import mahalanobis
    S = np.array([[2.0, 0.3, 0.1], [0.3, 1.0, 0.2], [0.1, 0.2, 0.5]])
    y = np.array([0.4, -1.2, 0.7])
    assert consistency.nis(y, S) == pytest.approx(mahalanobis(y, np.zeros(3), np.linalg.inv(S)) ** 2)
    assert consistency.gate([1.0, 1.0], np.eye(2)) and not consistency.gate([5.0, 0.0], 0.25 * np.eye(2))


@pytest.mark.parametrize("call, name", [
    (lambda: consistency.nis([1.0, 1.0], np.array([[1.0, 2.0], [2.0, 1.0]])), "S"),
    (lambda: consistency.nis([1.0, 1.0], np.eye(3)), "S"),
    (lambda: consistency.nees([1.0], [[-1.0]]), "P"),
    (lambda: consistency.chi2_bounds(0), "dof"),
    (lambda: consistency.chi2_gate(2, 1.5), "probability"),
])
def test_bad_input_names_the_argument(call, name):
    with pytest.raises(ValueError, match=rf"\b{name}\b"):
        call()


# ------------------------------------------------------------------------------------ inputs

def test_interval_means_against_brute_force():
    rng = np.random.default_rng(3)
    edges = np.cumsum(rng.uniform(0.01, 0.05, 40))
    ts = np.sort(rng.uniform(edges[0] - 0.1, edges[-1] + 0.1, 300))
    vals = rng.normal(size=300)
    got = interval_means(edges, ts, vals)
    ends = np.append(edges[1:], edges[-1] + (edges[-1] - edges[-2]))
    for k, (a, b) in enumerate(zip(edges, ends)):
        sel = (ts >= a) & (ts < b)
        if sel.any():
            assert got[k] == pytest.approx(vals[sel].mean())


def test_gnss_positions_of_exact_fixes_are_the_antenna_track():
    from dataclasses import replace
    run = simulate_drive(3, gnss=replace(DRIVE_GNSS, noise=False))
    g = gnss_positions(run.gnss, run.gnss_origin)
    truth = run.true_states(g.t)
    np.testing.assert_allclose(g.xy, truth[:, :2], atol=1e-3)     # antenna straight above the axle


def test_compass_heading_of_an_ideal_magnetometer_is_the_yaw():
    field = np.array([1.43, 20.90, -43.52])
    yaw = np.linspace(-3, 3, 13)
    m = np.array([rot_z(a).T @ field for a in yaw])
    np.testing.assert_allclose(compass_headings(m, field), wrap_angle(yaw), atol=1e-12)


def test_body_increments_recover_planar_motion_through_a_tilted_mount():
    mount = se3(rot_z(0.2) @ np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0.0]]), [0.15, 0.0, 0.35])
    poses_b = [se3(rot_z(th), [x, y, 0.0]) for x, y, th in [(0, 0, 0), (0.3, 0.1, 0.2), (0.5, 0.4, 0.7)]]
    T_w_c = np.array([T @ mount for T in poses_b])
    inc = body_increments(T_w_c, mount)
    rel = invert_pose(poses_b[0]) @ poses_b[1]
    np.testing.assert_allclose(inc[0], [rel[0, 3], rel[1, 3], 0.2], atol=1e-12)


def test_motion_acceleration_of_a_circle_is_centripetal():
    from odolib.fusion_inputs import MotionInputs
    t = np.arange(0, 5, 0.01)
    inp = MotionInputs(t, np.full(len(t), 2.0), np.full(len(t), 0.5))
    a = motion_acceleration(inp, t[10:-10])
    np.testing.assert_allclose(a, np.tile([0.0, 1.0, 0.0], (len(a), 1)), atol=1e-9)


# ------------------------------------------------------------------------------------ filter

def test_relative_measurement_jacobian_matches_finite_differences():
    ekf = PlanarEKF(np.array([1.0, 2.0, 0.4]), np.diag([0.1, 0.1, 0.01]))
    ekf.clone()
    ekf.predict([1.0, 0.5], 0.7, np.diag([0.01, 0.001]))
    xa = ekf._x.copy()

    def h(s):
        c, sn = np.cos(s[5]), np.sin(s[5])
        d = s[:2] - s[3:5]
        return np.array([c * d[0] + sn * d[1], -sn * d[0] + c * d[1], s[2] - s[5]])

    N = filters.numerical_jacobian(h, xa)
    n = 3
    p, th, pc, thc = xa[:2], xa[2], xa[n:n + 2], xa[n + 2]
    c, s = np.cos(thc), np.sin(thc)
    Rt = np.array([[c, s], [-s, c]])
    d = p - pc
    H = np.zeros((3, 6))
    H[:2, :2], H[:2, 3:5] = Rt, -Rt
    H[:2, 5] = [-s * d[0] + c * d[1], -c * d[0] - s * d[1]]
    H[2, 2], H[2, 5] = 1.0, -1.0
    np.testing.assert_allclose(H, N, atol=1e-8)
    # and the update uses exactly this model: a measurement equal to h leaves the state unchanged
    res = ekf.update_relative(h(xa), np.eye(3) * 1e-4)
    np.testing.assert_allclose(res.y, 0.0, atol=1e-12)


def test_prediction_only_is_dead_reckoning(drives):
    run = drives[0]
    cfg = FusionConfig(gnss=False)
    res = ekf_fusion(run, run.pose0(), cfg)
    inp = wheel_inputs(run.wheels, run.calib["vehicle"]["wheel_radius"], run.calib["vehicle"]["track_width"], run.imu)
    x = run.pose0()
    for k in range(len(inp.t) - 1):
        x = unicycle_model(x, [inp.v[k], inp.omega[k]], inp.t[k + 1] - inp.t[k])
    np.testing.assert_allclose(res.x[-1], x, atol=1e-9)
    det = np.linalg.det(res.P)           # det F_x = 1 and Q adds: the volume of P only grows
    assert np.all(np.diff(det) >= -1e-9 * det[1:])


def test_fusion_beats_each_sensor_alone_and_gates_the_outliers(drives):
    for run in drives[:3]:
        res = ekf_fusion(run.without_ground_truth(), run.pose0(), FusionConfig(sigma_v=0.2, sigma_omega=0.01))
        err = np.linalg.norm(_errors(run, res)[:, :2], axis=1)
        dead = ekf_fusion(run, run.pose0(), FusionConfig(gnss=False, use_gyro=False))   # wheels alone
        err_dead = np.linalg.norm(_errors(run, dead)[:, :2], axis=1)
        g = gnss_positions(run.gnss, run.gnss_origin)
        err_gnss = np.linalg.norm(g.xy - run.true_states(g.t)[:, :2], axis=1)
        assert err.mean() < 0.5 * err_gnss.mean() and err.mean() < err_dead.mean()
        acc = res.updates["gnss"]["accepted"]
        t_fix = res.updates["gnss"]["t"]
        outlier = run.outliers[np.isin(run.gnss.t, t_fix)]
        big = outlier & (np.linalg.norm(g.xy - run.true_states(g.t)[:, :2], axis=1)[np.isin(run.gnss.t, t_fix)] > 8.0)
        assert not acc[big].any(), "every large outlier is rejected"
        assert acc[~outlier].mean() > 0.98, "good fixes pass the gate"


def test_covariance_grows_during_the_outage_and_collapses_after(drives):
    run = drives[1]
    res = ekf_fusion(run.without_ground_truth(), run.pose0(), FusionConfig(sigma_v=0.2, sigma_omega=0.01))
    a, b = DRIVE_GNSS.outages[0]
    inside = (res.t > a + 0.3) & (res.t < b)
    tr = res.P[:, 0, 0] + res.P[:, 1, 1]
    assert np.all(np.diff(tr[inside]) > 0)
    assert tr[inside][-1] > 2 * tr[inside][0]
    after = np.searchsorted(res.t, b + 3.0)
    assert tr[after] < 0.6 * tr[inside][-1]


def test_monte_carlo_nees_is_consistent(drives):
    cfg = FusionConfig(sigma_v=0.2, sigma_omega=0.01, P0=(0.5, 0.5, np.radians(2)))
    ne = [consistency.nees_series(_errors(r, ekf_fusion(r.without_ground_truth(), r.pose0(), cfg)),
                                  ekf_fusion(r.without_ground_truth(), r.pose0(), cfg).P) for r in drives]
    mean = np.mean(ne, axis=0)
    lo, hi = consistency.chi2_bounds(3, 0.95, len(drives))
    assert np.mean((mean >= lo) & (mean <= hi)) > 0.7
    over = np.mean([consistency.nees_series(_errors(r, ekf_fusion(r, r.pose0(), FusionConfig(sigma_v=0.02, sigma_omega=0.001))),
                                            ekf_fusion(r, r.pose0(), FusionConfig(sigma_v=0.02, sigma_omega=0.001)).P)
                    for r in drives[:3]], axis=0)
    assert over.mean() > 2 * mean.mean(), "a filter with a tenth of the process noise is over-confident"


def _independent_ekf(seq, pose0, sigma_v=0.2, sigma_omega=0.01, gate_probability=0.999):
    """The graded exercise's recipe written independently of odolib.fusion (arc and Jacobian from
    the arc formula with an explicit ω ≈ 0 branch, a plain loop over events)."""
    from odolib.geodesy import geodetic_to_enu

    r = seq.calib["vehicle"]["wheel_radius"]
    t = seq.wheels.t
    v = r * (seq.wheels.omega_left + seq.wheels.omega_right) / 2
    w = np.array([seq.imu.gyro[(seq.imu.t >= a) & (seq.imu.t < b), 2].mean() for a, b in
                  zip(t, np.append(t[1:], 2 * t[-1] - t[-2]))])
    fix = geodetic_to_enu(seq.gnss.lat, seq.gnss.lon, seq.gnss.alt, *seq.gnss_origin)[:, :2]
    gate = stats.chi2.ppf(gate_probability, 2)
    x, P = np.array(pose0, float), np.diag([0.25, 0.25, np.radians(2) ** 2])
    X = [x]

    def step(x, P, vk, wk, tau, interval):
        th = x[2]
        if abs(wk) < 1e-6:
            xn = x + [vk * tau * np.cos(th), vk * tau * np.sin(th), wk * tau]
            Fx = np.array([[1, 0, -vk * tau * np.sin(th)], [0, 1, vk * tau * np.cos(th)], [0, 0, 1]])
            Fu = np.array([[tau * np.cos(th), -vk * tau**2 * np.sin(th) / 2],
                           [tau * np.sin(th), vk * tau**2 * np.cos(th) / 2], [0, tau]])
        else:
            t2 = th + wk * tau
            xn = x + [vk / wk * (np.sin(t2) - np.sin(th)), -vk / wk * (np.cos(t2) - np.cos(th)), wk * tau]
            Fx = np.array([[1, 0, vk / wk * (np.cos(t2) - np.cos(th))], [0, 1, vk / wk * (np.sin(t2) - np.sin(th))],
                           [0, 0, 1]])
            Fu = np.array([[(np.sin(t2) - np.sin(th)) / wk,
                            -vk / wk**2 * (np.sin(t2) - np.sin(th)) + vk / wk * tau * np.cos(t2)],
                           [-(np.cos(t2) - np.cos(th)) / wk,
                            vk / wk**2 * (np.cos(t2) - np.cos(th)) + vk / wk * tau * np.sin(t2)], [0, tau]])
        Q = np.diag([sigma_v**2, sigma_omega**2]) * interval / tau
        return xn, Fx @ P @ Fx.T + Fu @ Q @ Fu.T

    j = np.searchsorted(seq.gnss.t, t[0], side="right")
    H = np.eye(3)[:2]
    for k in range(len(t) - 1):
        now = t[k]
        while j < len(seq.gnss.t) and seq.gnss.t[j] <= t[k + 1]:
            if seq.gnss.t[j] > now:
                x, P = step(x, P, v[k], w[k], seq.gnss.t[j] - now, t[k + 1] - t[k])
                now = seq.gnss.t[j]
            R = seq.gnss.horizontal_std[j] ** 2 * np.eye(2)
            y = fix[j] - x[:2]
            S = P[:2, :2] + R
            if y @ np.linalg.solve(S, y) <= gate:
                K = P @ H.T @ np.linalg.inv(S)
                x = x + K @ y
                A = np.eye(3) - K @ H
                P = A @ P @ A.T + K @ R @ K.T
            j += 1
        if t[k + 1] > now:
            x, P = step(x, P, v[k], w[k], t[k + 1] - now, t[k + 1] - t[k])
        X.append(x)
    return np.array(X)


def test_the_graded_reference_equals_an_independent_implementation():
    from odolib.grading.exercises.m05 import _reference_fusion

    run = simulate_drive(21, gnss_offset=0.009)
    t, X, P = _reference_fusion(run.without_ground_truth(), run.pose0())
    np.testing.assert_allclose(t, run.wheels.t)
    np.testing.assert_allclose(X, _independent_ekf(run.without_ground_truth(), run.pose0()), atol=1e-6)


def _true_increments(run, t_c) -> np.ndarray:
    """(N-1,3) true body increments [dx, dy, dtheta] between the times t_c of a simulated drive."""
    truth = run.true_states(t_c)
    inc = []
    for a, b in zip(truth[:-1], truth[1:]):
        c, s = np.cos(a[2]), np.sin(a[2])
        d = b[:2] - a[:2]
        inc.append([c * d[0] + s * d[1], -s * d[0] + c * d[1], b[2] - a[2]])
    return np.array(inc)


def test_heading_and_vo_updates_reduce_the_error():
    """Headings and relative increments from the ground truth (plus noise) pull a drifting
    dead reckoning back: with both, the heading error stays near the heading noise."""
    run = simulate_drive(31)
    rng = np.random.default_rng(0)
    th = run.true_states(run.wheels.t)
    t_h = run.wheels.t[::10]
    heads = HeadingStream(t_h, th[::10, 2] + rng.normal(0, np.radians(1.0), len(t_h)))
    t_c = run.wheels.t[::5]
    inc = _true_increments(run, t_c)
    vo = RelativeStream(t_c, inc + rng.normal(0, [0.01, 0.01, 0.002], (len(inc), 3)))
    cfg = FusionConfig(gnss=False, heading_sigma=np.radians(1.0), vo_sigma=(0.01, 0.01, 0.002), gyro_bias=True)
    res = ekf_fusion(run, run.pose0(), cfg, headings=heads, vo=vo)
    dead = ekf_fusion(run, run.pose0(), FusionConfig(gnss=False))
    e, e0 = np.abs(_errors(run, res)[:, 2]), np.abs(_errors(run, dead)[:, 2])
    assert np.degrees(e.mean()) < 0.5 and e.mean() < e0.mean()
    assert res.updates["vo"]["accepted"].mean() > 0.95
    nis = res.updates["heading"]["nis"]
    assert 0.5 < nis.mean() < 2.0                                   # χ²(1): mean 1


def test_events_are_time_ordered_and_typed():
    g = gnss_positions(simulate_drive(4).gnss, simulate_drive(4).gnss_origin)
    ev = measurement_events(g, headings=HeadingStream(np.array([0.05, 1.0]), np.array([0.0, 0.1])))
    times = [e.t for e in ev]
    assert times == sorted(times) and {e.kind for e in ev} == {"gnss", "heading"}


def test_drives_are_deterministic():
    a, b = simulate_drive(7), simulate_drive(7)
    assert np.array_equal(a.imu.gyro, b.imu.gyro) and np.array_equal(a.gnss.lat, b.gnss.lat)
    assert a.without_ground_truth().ground_truth is None
    with pytest.raises(ValueError, match="duration"):
        simulate_drive(1, duration=5.0)


def test_absolute_errors_recover_known_offsets():
    from odolib.fusion import absolute_errors
    from odolib.geometry import rpy_to_matrix
    from odolib.trajectory import Trajectory

    t = np.linspace(0.0, 10.0, 1001)
    poses = np.tile(np.eye(4), (len(t), 1, 1))
    yaw = 0.7 * t                                    # several turns: the yaw must be unwrapped
    for k in range(len(t)):
        poses[k, :3, :3] = rpy_to_matrix(0.01, -0.02, yaw[k])
        poses[k, :3, 3] = [np.cos(t[k]), np.sin(t[k]), 0.0]
    gt = Trajectory(t, poses)
    te = np.linspace(0.05, 9.95, 77)
    xy = np.column_stack([np.cos(te) + 0.1, np.sin(te) - 0.2])
    rpy = np.column_stack([np.full(len(te), 0.01 + 0.003), np.full(len(te), np.nan), 0.7 * te - 0.05])
    e = absolute_errors(gt, te, xy, rpy)
    assert set(e) == {"x", "y", "roll", "yaw"}                # a NaN column is "not estimated"
    np.testing.assert_allclose(e["x"], 0.1, atol=1e-4)
    np.testing.assert_allclose(e["y"], -0.2, atol=1e-4)
    np.testing.assert_allclose(e["roll"], 0.003, atol=1e-9)
    np.testing.assert_allclose(e["yaw"], -0.05, atol=1e-9)
    with pytest.raises(ValueError, match="t"):
        absolute_errors(gt, [11.0], [[0.0, 0.0]])


def test_relative_increments_with_their_own_covariances():
    """Per-increment covariances: equal to the fixed vo_sigma they change nothing; an increment
    that is wrong along x but says so (a large variance along x, as a registration in a tunnel
    should) is followed sideways and ignored along x."""
    run = simulate_drive(31)
    t_c = run.wheels.t[::5]
    inc = _true_increments(run, t_c)
    sig = (0.01, 0.01, 0.002)
    cfg = FusionConfig(gnss=False, vo_sigma=sig, vo_gate=None)      # no gate: the covariance alone decides
    fixed = ekf_fusion(run, run.pose0(), cfg, vo=RelativeStream(t_c, inc))
    same = ekf_fusion(run, run.pose0(), cfg,
                      vo=RelativeStream(t_c, inc, covariances=np.tile(np.diag(np.square(sig)), (len(inc), 1, 1))))
    np.testing.assert_allclose(same.x, fixed.x, atol=1e-12)
    stalled = inc.copy()
    stalled[:, 0] = 0.0                                              # "no motion" along x, as in a tunnel
    trusted = ekf_fusion(run, run.pose0(), cfg, vo=RelativeStream(t_c, stalled))
    C = np.tile(np.diag(np.square(sig)), (len(inc), 1, 1))
    C[:, 0, 0] = 100.0
    told = ekf_fusion(run, run.pose0(), cfg, vo=RelativeStream(t_c, stalled, covariances=C))
    dead = ekf_fusion(run, run.pose0(), FusionConfig(gnss=False))
    err = lambda r: np.abs(_errors(run, r)[:, :2]).mean()
    print(f"mean position error: trusted {err(trusted):.2f} m, told {err(told):.2f} m, wheels alone {err(dead):.2f} m")
    assert err(told) < 0.5 * err(trusted) and err(told) <= 1.05 * err(dead)
    with pytest.raises(ValueError, match="vo.covariances"):
        bad = C.copy(); bad[3] = -np.eye(3)
        measurement_events(vo=RelativeStream(t_c, stalled, covariances=bad))
