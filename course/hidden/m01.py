"""Hidden cases of module m01 (instructor side; see odolib.grading.hidden).

Every case that is not an invalid input draws its inputs from ``rng`` (seeded per student by
the grader); the trap a case is about (a turn on the spot, a circle that closes, |ω| below
1e-9 rad/s, the 180° meridian, the equator at the prime meridian, ...) is kept exactly, and its
description is formatted from the drawn values.
"""

from __future__ import annotations

import numpy as np
from odolib.grading.core import Case
from odolib.grading.exercises.m01 import (B_LAB, GARCHING, PI, R_LAB, _circle_inputs, _offset_points, _smooth_signal, _uneven_times)

#: The words of the stubs' docstrings that state the behaviours the cases below check.
WHEEL_RAISES = "raises: ValueError if t, omega_left and omega_right differ in length or t does not increase strictly"
WHEEL_INPUTS = "arrays or Python lists"
WHEEL_ONE = "N = 1 gives pose0 alone"
YAW_RAISES = "raises: ValueError if t and yaw_rate differ in length"
YAW_INPUTS = "arrays or Python lists"
YAW_ONE = "N = 1 gives [yaw0]"
YAW_UNWRAPPED = "continuous, not wrapped"
IMU_RAISES = "raises: ValueError if t, accel_body and yaw_rate differ in length"
IMU_INPUTS = "arrays or Python lists"
IMU_ONE = "N = 1 gives pose0 alone"
GEO_RAISES = "raises: ValueError if lat, lon and alt differ in length"
GEO_INPUTS = "arrays or Python lists"


def _pose(rng, scale: float = 5.0) -> tuple:
    x, y = rng.uniform(-scale, scale, 2)
    return (round(float(x), 3), round(float(y), 3), round(float(rng.uniform(-PI, PI)), 3))


def _fmt(values, digits: int = 2) -> str:
    return "(" + ", ".join(f"{v:.{digits}f}" for v in values) + ")"


def _wheel_hidden(rng):
    cases = []
    n = 15
    tu = _uneven_times(rng, n, 0.02, 0.4)
    speed = rng.uniform(1.0, 6.0)
    pose0 = _pose(rng, 1.0)
    cases.append(Case(f"straight at equal speeds ({speed:.2f} rad/s) with uneven steps, heading {pose0[2]:.3f} rad "
                      f"at pose0 = {_fmt(pose0, 3)}",
                      (tu, np.full(n, speed), np.full(n, speed), 0.2, 0.6), {"pose0": pose0}))
    n, dt, s = int(rng.integers(6, 11)), rng.uniform(0.1, 0.5), rng.uniform(1.0, 8.0)
    cases.append(Case(f"a turn on the spot: ω_L = {-s:.2f}, ω_R = {s:.2f} rad/s, {n - 1} steps of {dt:.3f} s "
                      f"(no forward motion)",
                      (np.arange(n) * dt, np.full(n, -s), np.full(n, s), R_LAB, B_LAB)))
    n, dt, base = int(rng.integers(25, 61)), rng.uniform(0.5, 1.5), rng.uniform(4.0, 10.0)
    w_circle = 2 * PI / ((n - 1) * dt)     # rad/s: one full revolution over the record
    d = w_circle * B_LAB / R_LAB / 2
    pose0 = _pose(rng)
    cases.append(Case(f"one full circle in {n - 1} steps of {dt:.3f} s from pose0 = {_fmt(pose0, 3)}: "
                      f"the exact arc closes the circle",
                      (np.arange(n) * dt, np.full(n, base - d), np.full(n, base + d), R_LAB, B_LAB),
                      {"pose0": pose0}))
    n, dt, base = int(rng.integers(15, 31)), rng.uniform(0.05, 0.2), rng.uniform(2.0, 8.0)
    diff = rng.uniform(5e-13, 5e-12) * rng.choice([-1.0, 1.0])
    heading = rng.uniform(-PI, PI)
    cases.append(Case(f"nearly straight at heading {heading:.3f} rad: the wheel speeds differ by {diff:.1e} rad/s "
                      "(|ω| below 1e-9 rad/s: the arc formula would divide rounding noise by ω)",
                      (np.arange(n) * dt, np.full(n, base), np.full(n, base + diff), R_LAB, B_LAB),
                      {"pose0": (0.0, 0.0, heading)}, rule="where |omega_k| < 1e-9 rad/s the step is a straight line"))
    n, dt = int(rng.integers(8, 16)), rng.uniform(0.1, 0.3)
    wl, wr = -rng.uniform(1.0, 8.0), -rng.uniform(1.0, 8.0)
    if abs(wl - wr) < 0.5:
        wr -= 1.0
    cases.append(Case(f"reversing in an arc: negative wheel speeds ω_L = {wl:.2f}, ω_R = {wr:.2f} rad/s",
                      (np.arange(n) * dt, np.full(n, wl), np.full(n, wr), R_LAB, B_LAB)))
    t = np.arange(0.0, 20.0, 0.05)
    v = 0.3 + _smooth_signal(rng, t, 0.2)
    w = _smooth_signal(rng, t, 1.0)
    r, b = 0.033, 0.16
    pose0 = _pose(rng)
    cases.append(Case("a small robot (r = 0.033 m, b = 0.16 m) driving 20 s at 20 Hz with smooth speed changes",
                      (t, (v - w * b / 2) / r, (v + w * b / 2) / r, r, b), {"pose0": pose0}))
    t0 = float(rng.uniform(50.0, 1000.0))
    tu = _uneven_times(rng, 30, 0.01, 0.5, t0=t0)
    cases.append(Case(f"random wheel speeds, uneven steps, timestamps starting at t = {t0:.2f} s",
                      (tu, rng.uniform(-10, 10, 30), rng.uniform(-10, 10, 30), 0.15, 0.45),
                      {"pose0": _pose(rng, 20.0)}))
    t0, dt = rng.uniform(0.0, 10.0), rng.uniform(0.2, 1.0)
    cases.append(Case(f"a single time step (two samples, Δt = {dt:.3f} s)",
                      (np.array([t0, t0 + dt]), rng.uniform(-5, 5, 2), rng.uniform(-5, 5, 2), R_LAB, B_LAB)))
    pose0 = _pose(rng)
    cases.append(Case(f"one sample only: the result is pose0 = {_fmt(pose0, 3)} alone, shape (1, 3)",
                      (np.array([rng.uniform(0.0, 10.0)]), rng.uniform(-5, 5, 1), rng.uniform(-5, 5, 1), R_LAB, B_LAB),
                      {"pose0": pose0}, rule=WHEEL_ONE))
    tl = [round(float(v), 3) for v in _uneven_times(rng, 4, 0.2, 0.8)]
    cases.append(Case("the inputs given as Python lists",
                      (tl, [round(float(v), 2) for v in rng.uniform(-5, 5, 4)],
                       [round(float(v), 2) for v in rng.uniform(-5, 5, 4)], R_LAB, B_LAB), rule=WHEEL_INPUTS))
    cases.append(Case("invalid: omega_right has one sample fewer than t",
                      (np.arange(5) * 0.1, np.ones(5), np.ones(4), R_LAB, B_LAB), raises=ValueError, rule=WHEEL_RAISES))
    cases.append(Case("invalid: the timestamps do not increase (t = [0, 0.1, 0.1, 0.2])",
                      (np.array([0.0, 0.1, 0.1, 0.2]), np.ones(4), np.ones(4), R_LAB, B_LAB), raises=ValueError,
                      rule=WHEEL_RAISES))
    return cases


def _yaw_hidden(rng):
    tu = _uneven_times(rng, 40, 0.005, 0.05)
    t = np.arange(0.0, 60.0, 0.01)
    yaw0 = rng.uniform(-PI, PI)
    cases = [Case(f"random rates at uneven times, yaw0 = {yaw0:.3f} rad", (tu, rng.normal(0, 1, 40)), {"yaw0": yaw0})]
    yaw1 = rng.uniform(-PI, PI)
    cases.append(Case(f"one sample: the result is [yaw0] = [{yaw1:.3f}]",
                      (np.array([rng.uniform(0.0, 10.0)]), rng.normal(0, 1, 1)), {"yaw0": yaw1}, rule=YAW_ONE))
    t0, dt = rng.uniform(0.0, 10.0), rng.uniform(0.1, 1.0)
    cases.append(Case(f"two samples (Δt = {dt:.3f} s)", (np.array([t0, t0 + dt]), rng.normal(0, 1, 2))))
    turns = int(rng.integers(2, 5))
    rate = rng.uniform(PI / 2, 2 * PI)
    duration = 2 * PI * turns / rate
    t3 = np.linspace(0.0, duration, 61)
    cases.append(Case(f"{turns} full turns in {duration:.3f} s ({rate:.3f} rad/s): the heading ends near "
                      f"{2 * turns}π, unwrapped", (t3, np.full(61, rate)), rule=YAW_UNWRAPPED))
    rate, yaw0 = -rng.uniform(0.6, 1.5), rng.uniform(-2.5, -1.5)
    cases.append(Case(f"turning clockwise past -π: a negative rate of {rate:.3f} rad/s for 6 s from yaw0 = {yaw0:.3f}",
                      (np.arange(31) * 0.2, np.full(31, rate)), {"yaw0": yaw0}, rule=YAW_UNWRAPPED))
    cases.append(Case("60 s of a 100 Hz gyro with a smooth rate", (t, _smooth_signal(rng, t, 0.5)),
                      {"yaw0": rng.uniform(-PI, PI)}))
    t0 = float(rng.uniform(500.0, 5000.0))
    tl = [round(float(v), 3) for v in _uneven_times(rng, 4, 0.1, 0.5, t0=t0)]
    cases.append(Case(f"timestamps starting at t = {tl[0]:.3f} s, t and the rate as Python lists",
                      (tl, [round(float(v), 3) for v in rng.normal(0, 0.5, 4)]), rule=YAW_INPUTS))
    cases.append(Case("invalid: yaw_rate has one sample more than t", (np.arange(4) * 0.1, np.ones(5)), raises=ValueError,
                      rule=YAW_RAISES))
    return cases


def _imu_hidden(rng):
    cases = []
    n, dt = int(rng.integers(15, 31)), rng.uniform(0.05, 0.2)
    t = np.arange(n) * dt
    pose0 = _pose(rng)
    cases.append(Case(f"standing still at pose0 = {_fmt(pose0, 3)}: nothing changes",
                      (t, np.zeros((n, 2)), np.zeros(n)), {"pose0": pose0}))
    t = np.arange(21) * 0.1
    rate, heading = rng.uniform(0.5, 2.0) * rng.choice([-1.0, 1.0]), rng.uniform(-PI, PI)
    v0 = tuple(round(float(v), 3) for v in rng.uniform(-2, 2, 2))
    cases.append(Case(f"spinning at {rate:.3f} rad/s while gliding at a constant world velocity v0 = {_fmt(v0, 3)} "
                      f"from heading {heading:.3f} rad (the accelerometer reads zero)",
                      (t, np.zeros((21, 2)), np.full(21, rate)), {"pose0": (0.0, 0.0, heading), "v0": v0}))
    heading, speed = rng.uniform(-PI, PI), rng.uniform(1.5, 4.0)
    decel = rng.uniform(0.3, speed / 2.0)             # 2 s of braking: the robot does not reverse
    cases.append(Case(f"braking: {-decel:.3f} m/s² on the body x axis at heading {heading:.3f} rad with "
                      f"v0 = {speed:.3f} m/s along the heading",
                      (t, np.tile([-decel, 0.0], (21, 1)), np.zeros(21)),
                      {"pose0": (0.0, 0.0, heading), "v0": (speed * np.cos(heading), speed * np.sin(heading))}))
    speed, rate, heading = rng.uniform(1.0, 3.0), -rng.uniform(0.4, 1.2), rng.uniform(-PI, PI)
    tc, ac, rc = _circle_inputs(201, 0.01, speed, rate)
    p = tuple(round(float(v), 3) for v in rng.uniform(-5, 5, 2))
    cases.append(Case(f"a clockwise circle at {speed:.3f} m/s, yaw rate {rate:.3f} rad/s, 100 Hz, starting at "
                      f"heading {heading:.3f} rad",
                      (tc, ac, rc), {"pose0": (*p, heading), "v0": (speed * np.cos(heading), speed * np.sin(heading))}))
    # a smooth planar motion: body accelerations consistent with a wandering path
    tt = np.arange(0.0, 20.0, 0.01)
    speed = 1.0 + _smooth_signal(rng, tt, 0.3)
    rate = _smooth_signal(rng, tt, 0.6)
    dspeed = np.gradient(speed, tt)
    pose0 = _pose(rng)
    cases.append(Case("20 s of a 100 Hz IMU on a vehicle with smooth speed and turn-rate changes",
                      (tt, np.column_stack([dspeed, speed * rate]), rate),
                      {"pose0": pose0, "v0": (speed[0] * np.cos(pose0[2]), speed[0] * np.sin(pose0[2]))}))
    t0 = float(rng.uniform(10.0, 500.0))
    tu = _uneven_times(rng, 25, 0.01, 0.2, t0=t0)
    pose0 = _pose(rng)
    v0 = tuple(round(float(v), 3) for v in rng.uniform(-1, 1, 2))
    cases.append(Case(f"random inputs at uneven times starting at t = {t0:.2f} s, pose0 = {_fmt(pose0, 3)}, "
                      f"v0 = {_fmt(v0, 3)}",
                      (tu, rng.normal(0, 2, (25, 2)), rng.normal(0, 1, 25)), {"pose0": pose0, "v0": v0}))
    pose0 = _pose(rng)
    cases.append(Case(f"one sample: the result is pose0 = {_fmt(pose0, 3)} alone, shape (1, 3)",
                      (np.array([rng.uniform(0.0, 10.0)]), rng.normal(0, 1, (1, 2)), rng.normal(0, 1, 1)),
                      {"pose0": pose0}, rule=IMU_ONE))
    tl = [round(float(v), 3) for v in _uneven_times(rng, 4, 0.05, 0.2)]
    cases.append(Case("the inputs given as Python lists",
                      (tl, [[round(float(a), 2), round(float(b), 2)] for a, b in rng.normal(0, 1, (4, 2))],
                       [round(float(v), 2) for v in rng.normal(0, 0.5, 4)]), rule=IMU_INPUTS))
    cases.append(Case("invalid: accel_body has one row fewer than t",
                      (np.arange(5) * 0.1, np.zeros((4, 2)), np.zeros(5)), raises=ValueError, rule=IMU_RAISES))
    return cases


def _near(rng, lat, lon, alt, dlat=0.2, dlon=0.2, dalt=20.0):
    """An origin drawn near a named place."""
    return (float(lat + rng.uniform(-dlat, dlat)), float(lon + rng.uniform(-dlon, dlon)),
            float(alt + rng.uniform(-dalt, dalt)))


def _deg(lat, lon) -> str:
    return f"{abs(lat):.4f}°{'N' if lat >= 0 else 'S'} {abs(lon):.4f}°{'E' if lon >= 0 else 'W'}"


def _geo_hidden(rng):
    cases = []
    sydney = _near(rng, -33.8568, 151.2153, 20.0)
    pts = _offset_points(*sydney, rng.uniform(-5000, 5000, 6), rng.uniform(-5000, 5000, 6), rng.uniform(-50, 50, 6))
    cases.append(Case(f"southern and eastern hemisphere (near Sydney, origin {_deg(*sydney[:2])}), points within 5 km",
                      (*pts, *sydney)))
    rio = _near(rng, -22.9519, -43.2105, 700.0, dalt=50.0)
    pts = _offset_points(*rio, rng.uniform(-30000, 30000, 5), rng.uniform(-30000, 30000, 5), rng.uniform(-700, 0, 5))
    cases.append(Case(f"western longitudes (near Rio de Janeiro, origin {_deg(*rio[:2])}), points up to 30 km away, "
                      "lower altitudes", (*pts, *rio)))
    lat0 = float(rng.uniform(-20.0, -15.0))
    lon0 = float(180.0 - rng.uniform(0.01, 0.03))
    gap = (180.0 - lon0) * np.radians(1.0) * 6371000.0 * np.cos(np.radians(lat0))   # metres to the meridian
    east = np.concatenate([rng.uniform(gap + 500.0, gap + 8000.0, 3), rng.uniform(-5000.0, gap - 300.0, 1)])
    pts = _offset_points(lat0, lon0, 0.0, east, rng.uniform(-5000, 5000, 4), rng.uniform(0, 20, 4))
    beyond = pts[1][pts[1] < 0]
    cases.append(Case(f"across the 180° meridian: origin {_deg(lat0, lon0)}, {len(beyond)} of 4 points "
                      f"beyond it (longitudes {', '.join(f'{v:.3f}°' for v in beyond)})", (*pts, lat0, lon0, 0.0)))
    svalbard = _near(rng, 78.2232, 15.6267, 10.0, dlat=0.1, dlon=0.5, dalt=5.0)
    pts = _offset_points(*svalbard, rng.uniform(-20000, 20000, 4), rng.uniform(-20000, 20000, 4),
                         rng.uniform(0.0, 400.0, 4))
    cases.append(Case(f"high latitude (near Longyearbyen, origin {_deg(*svalbard[:2])}), points within 20 km",
                      (*pts, *svalbard)))
    zero = (0.0, 0.0, 0.0)
    east, north = rng.uniform(-50000, 50000, 3), rng.uniform(-50000, 50000, 3)
    far = np.hypot(east, north).max()
    pts = _offset_points(*zero, east, north, rng.uniform(0.0, 1000.0, 3))
    cases.append(Case(f"the equator at the prime meridian, points up to {far / 1000:.0f} km away", (*pts, *zero)))
    dead_sea = _near(rng, 31.5, 35.5, -415.0, dlat=0.1, dlon=0.05, dalt=15.0)
    pts = _offset_points(*dead_sea, rng.uniform(-3000, 3000, 2), rng.uniform(-2000, 2000, 2),
                         [rng.uniform(-10.0, 0.0), rng.uniform(400.0, 900.0)])
    cases.append(Case(f"below sea level (Dead Sea, {dead_sea[2]:.0f} m)", (*pts, *dead_sea)))
    lat0, lon0, alt0 = GARCHING
    pts = _offset_points(lat0, lon0, alt0, rng.uniform(-40000, 40000, 300), rng.uniform(-40000, 40000, 300),
                         rng.uniform(-100, 300, 300))
    cases.append(Case("300 points within 40 km of Garching (vectorised)", (*pts, lat0, lon0, alt0)))
    pts = _offset_points(lat0, lon0, alt0, rng.uniform(-300, 300, 2), rng.uniform(-300, 300, 2), rng.uniform(-5, 5, 2))
    cases.append(Case("the inputs given as Python lists", (pts[0].tolist(), pts[1].tolist(), pts[2].tolist(),
                                                           lat0, lon0, alt0), rule=GEO_INPUTS))
    cases.append(Case("invalid: lon has one entry fewer than lat and alt",
                      (np.array([48.1, 48.2, 48.3]), np.array([11.5, 11.6]), np.array([500.0, 500.0, 500.0]),
                       lat0, lon0, alt0), raises=ValueError, rule=GEO_RAISES))
    return cases


HIDDEN = {
    'm01.wheel_odometry': {'hidden': _wheel_hidden},
    'm01.integrate_yaw_rate': {'hidden': _yaw_hidden},
    'm01.imu_dead_reckoning_2d': {'hidden': _imu_hidden},
    'm01.geodetic_to_enu': {'hidden': _geo_hidden},
}
