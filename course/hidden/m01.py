"""Hidden cases of module m01 (instructor side; see odolib.grading.hidden)."""

from __future__ import annotations

import numpy as np
from odolib.grading.core import Case
from odolib.grading.exercises.m01 import (B_LAB, GARCHING, PI, R_LAB, _circle_inputs, _offset_points, _smooth_signal, _uneven_times)


def _wheel_hidden(rng):
    cases = []
    tu = _uneven_times(rng, 15, 0.02, 0.4)
    cases.append(Case("straight at equal speeds with uneven steps, heading 2.0 rad at pose0 = (0.5, 0.5, 2.0)",
                      (tu, np.full(15, 3.0), np.full(15, 3.0), 0.2, 0.6), {"pose0": (0.5, 0.5, 2.0)}))
    cases.append(Case("a turn on the spot: ω_L = -4, ω_R = 4 rad/s (no forward motion)",
                      (np.arange(8) * 0.3, np.full(8, -4.0), np.full(8, 4.0), R_LAB, B_LAB)))
    n = 40
    w_circle = 2 * PI / (n - 1)     # rad per step with dt = 1 s: one full revolution
    d = w_circle * B_LAB / R_LAB / 2
    cases.append(Case("one full circle in 39 steps of 1 s: the exact arc closes the circle",
                      (np.arange(n, dtype=float), np.full(n, 8.0 - d), np.full(n, 8.0 + d), R_LAB, B_LAB)))
    cases.append(Case("nearly straight at heading 1 rad: the wheel speeds differ by 1e-12 rad/s "
                      "(|ω| below 1e-9 rad/s: the arc formula would divide rounding noise by ω)",
                      (np.arange(21) * 0.1, np.full(21, 5.0), np.full(21, 5.0 + 1e-12), R_LAB, B_LAB),
                      {"pose0": (0.0, 0.0, 1.0)}))
    cases.append(Case("reversing in an arc: negative wheel speeds", (np.arange(12) * 0.2, np.full(12, -3.0),
                                                                  np.full(12, -5.0), R_LAB, B_LAB)))
    t = np.arange(0.0, 20.0, 0.05)
    v = 0.3 + _smooth_signal(rng, t, 0.2)
    w = _smooth_signal(rng, t, 1.0)
    r, b = 0.033, 0.16
    cases.append(Case("a small robot (r = 0.033 m, b = 0.16 m) driving 20 s at 20 Hz with smooth speed changes",
                      (t, (v - w * b / 2) / r, (v + w * b / 2) / r, r, b), {"pose0": (-3.0, 1.0, -2.5)}))
    tu = _uneven_times(rng, 30, 0.01, 0.5, t0=100.0)
    cases.append(Case("random wheel speeds, uneven steps, timestamps starting at t = 100 s",
                      (tu, rng.uniform(-10, 10, 30), rng.uniform(-10, 10, 30), 0.15, 0.45),
                      {"pose0": (10.0, 20.0, 3.0)}))
    cases.append(Case("a single time step (two samples)", (np.array([0.0, 0.7]), np.array([2.0, 0.0]),
                                                            np.array([7.0, 0.0]), R_LAB, B_LAB)))
    cases.append(Case("one sample only: the result is pose0 alone, shape (1, 3)",
                      (np.array([3.0]), np.array([1.0]), np.array([2.0]), R_LAB, B_LAB),
                      {"pose0": (1.0, 2.0, 0.3)}))
    cases.append(Case("the inputs given as Python lists", ([0.0, 0.5, 1.0, 1.5], [1.0, 2.0, 3.0, 4.0],
                                                           [4.0, 3.0, 2.0, 1.0], R_LAB, B_LAB)))
    cases.append(Case("invalid: omega_right has one sample fewer than t",
                      (np.arange(5) * 0.1, np.ones(5), np.ones(4), R_LAB, B_LAB), raises=ValueError))
    cases.append(Case("invalid: the timestamps do not increase (t = [0, 0.1, 0.1, 0.2])",
                      (np.array([0.0, 0.1, 0.1, 0.2]), np.ones(4), np.ones(4), R_LAB, B_LAB), raises=ValueError))
    return cases


def _yaw_hidden(rng):
    tu = _uneven_times(rng, 40, 0.005, 0.05)
    t = np.arange(0.0, 60.0, 0.01)
    t3 = np.linspace(0.0, 6.0, 61)
    return [
        Case("random rates at uneven times, yaw0 = -1.2 rad", (tu, rng.normal(0, 1, 40)), {"yaw0": -1.2}),
        Case("one sample: the result is [yaw0]", (np.array([5.0]), np.array([0.3])), {"yaw0": 0.7}),
        Case("two samples", (np.array([1.0, 1.5]), np.array([0.2, -0.6]))),
        Case("three full turns in 6 s (π rad/s): the heading ends near 6π, unwrapped", (t3, np.full(61, PI))),
        Case("turning clockwise past -π: negative rates", (np.arange(31) * 0.2, np.full(31, -0.8)), {"yaw0": -2.0}),
        Case("60 s of a 100 Hz gyro with a smooth rate", (t, _smooth_signal(rng, t, 0.5))),
        Case("timestamps starting at t = 1000 s, rate as a Python list", ([1000.0, 1000.25, 1000.75, 1001.0],
                                                                         [0.1, 0.4, -0.2, 0.3])),
        Case("invalid: yaw_rate has one sample more than t", (np.arange(4) * 0.1, np.ones(5)), raises=ValueError),
    ]


def _imu_hidden(rng):
    cases = []
    t = np.arange(21) * 0.1
    cases.append(Case("standing still at pose0 = (3, 4, 1): nothing changes", (t, np.zeros((21, 2)), np.zeros(21)),
                      {"pose0": (3.0, 4.0, 1.0)}))
    cases.append(Case("spinning at 1 rad/s while gliding at a constant world velocity v0 = (1, 0) from heading 1 rad "
                      "(the accelerometer reads zero)", (t, np.zeros((21, 2)), np.ones(21)),
                      {"pose0": (0.0, 0.0, 1.0), "v0": (1.0, 0.0)}))
    cases.append(Case("braking: -1 m/s² on the body x axis at heading -2.5 rad with v0 along the heading",
                      (t, np.tile([-1.0, 0.0], (21, 1)), np.zeros(21)),
                      {"pose0": (0.0, 0.0, -2.5), "v0": (2.0 * np.cos(-2.5), 2.0 * np.sin(-2.5))}))
    tc, ac, rc = _circle_inputs(201, 0.01, 2.0, -0.8)
    cases.append(Case("a clockwise circle at 2 m/s, yaw rate -0.8 rad/s, 100 Hz, starting at heading 0.7 rad",
                      (tc, ac, rc), {"pose0": (1.0, 1.0, 0.7), "v0": (2.0 * np.cos(0.7), 2.0 * np.sin(0.7))}))
    # a smooth planar motion: body accelerations consistent with a wandering path
    tt = np.arange(0.0, 20.0, 0.01)
    speed = 1.0 + _smooth_signal(rng, tt, 0.3)
    rate = _smooth_signal(rng, tt, 0.6)
    dspeed = np.gradient(speed, tt)
    cases.append(Case("20 s of a 100 Hz IMU on a vehicle with smooth speed and turn-rate changes",
                      (tt, np.column_stack([dspeed, speed * rate]), rate),
                      {"pose0": (-5.0, 2.0, 2.0), "v0": (speed[0] * np.cos(2.0), speed[0] * np.sin(2.0))}))
    tu = _uneven_times(rng, 25, 0.01, 0.2, t0=50.0)
    cases.append(Case("random inputs at uneven times starting at t = 50 s, pose0 = (0, 0, -1), v0 = (0, -0.5)",
                      (tu, rng.normal(0, 2, (25, 2)), rng.normal(0, 1, 25)),
                      {"pose0": (0.0, 0.0, -1.0), "v0": (0.0, -0.5)}))
    cases.append(Case("one sample: the result is pose0 alone, shape (1, 3)",
                      (np.array([2.0]), np.array([[1.0, 2.0]]), np.array([0.5])), {"pose0": (1.0, 2.0, 3.0)}))
    cases.append(Case("the inputs given as Python lists", ([0.0, 0.1, 0.2, 0.3], [[1.0, 0.0], [1.0, 0.5],
                                                                                  [0.0, 0.5], [-1.0, 0.0]],
                                                           [0.0, 0.5, 1.0, 0.5])))
    cases.append(Case("invalid: accel_body has one row fewer than t",
                      (np.arange(5) * 0.1, np.zeros((4, 2)), np.zeros(5)), raises=ValueError))
    return cases


def _geo_hidden(rng):
    cases = []
    sydney = (-33.8568, 151.2153, 20.0)
    pts = _offset_points(*sydney, rng.uniform(-5000, 5000, 6), rng.uniform(-5000, 5000, 6), rng.uniform(-50, 50, 6))
    cases.append(Case("southern and eastern hemisphere (Sydney), points within 5 km", (*pts, *sydney)))
    rio = (-22.9519, -43.2105, 700.0)
    pts = _offset_points(*rio, rng.uniform(-30000, 30000, 5), rng.uniform(-30000, 30000, 5), rng.uniform(-700, 0, 5))
    cases.append(Case("western longitudes (Rio de Janeiro), points up to 30 km away, lower altitudes", (*pts, *rio)))
    fiji = (-17.0, 179.98, 0.0)
    pts = _offset_points(*fiji, [3000.0, -1000.0, 5000.0], [1000.0, 2000.0, -4000.0], [10.0, 0.0, 3.0])
    cases.append(Case("across the 180° meridian: origin at 179.98°E, points at about -179.97°", (*pts, *fiji)))
    svalbard = (78.2232, 15.6267, 10.0)
    pts = _offset_points(*svalbard, rng.uniform(-20000, 20000, 4), rng.uniform(-20000, 20000, 4), [0.0, 100.0, 400.0, 50.0])
    cases.append(Case("high latitude (Longyearbyen, 78°N), points within 20 km", (*pts, *svalbard)))
    zero = (0.0, 0.0, 0.0)
    pts = _offset_points(*zero, [10000.0, 0.0, -50000.0], [0.0, 10000.0, 50000.0], [0.0, 0.0, 1000.0])
    cases.append(Case("the equator at the prime meridian, points up to 70 km away", (*pts, *zero)))
    dead_sea = (31.5, 35.5, -430.0)
    pts = _offset_points(*dead_sea, [2000.0, -3000.0], [1500.0, 500.0], [-5.0, 800.0])
    cases.append(Case("below sea level (Dead Sea, -430 m)", (*pts, *dead_sea)))
    lat0, lon0, alt0 = GARCHING
    pts = _offset_points(lat0, lon0, alt0, rng.uniform(-40000, 40000, 300), rng.uniform(-40000, 40000, 300),
                         rng.uniform(-100, 300, 300))
    cases.append(Case("300 points within 40 km of Garching (vectorised)", (*pts, lat0, lon0, alt0)))
    pts = _offset_points(lat0, lon0, alt0, [150.0, -80.0], [60.0, 210.0], [1.0, -2.0])
    cases.append(Case("the inputs given as Python lists", (pts[0].tolist(), pts[1].tolist(), pts[2].tolist(),
                                                           lat0, lon0, alt0)))
    cases.append(Case("invalid: lon has one entry fewer than lat and alt",
                      (np.array([48.1, 48.2, 48.3]), np.array([11.5, 11.6]), np.array([500.0, 500.0, 500.0]),
                       lat0, lon0, alt0), raises=ValueError))
    return cases


HIDDEN = {
    'm01.wheel_odometry': {'hidden': _wheel_hidden},
    'm01.integrate_yaw_rate': {'hidden': _yaw_hidden},
    'm01.imu_dead_reckoning_2d': {'hidden': _imu_hidden},
    'm01.geodetic_to_enu': {'hidden': _geo_hidden},
}
