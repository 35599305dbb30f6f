"""Wheel encoders of a differential-drive vehicle (or the rear axle of a car).

The ideal wheel angular speeds follow from the body's forward speed ``v`` (body x velocity)
and yaw rate ``omega`` (body z angular velocity)::

    w_l = (v - omega b / 2) / r,    w_r = (v + omega b / 2) / r

Errors (each switchable, all off with ``noise=False``):

* **radius error**: the true radii are ``r (1 + radius_error_left/right)`` while the nominal
  ``r`` is what the sensor file documents; a scale error of the odometry;
* **track-width error**: the wheels behave as if ``b (1 + track_width_error)`` apart (tyre
  scrub and the contact patches of a real vehicle); a heading-rate error in turns;
* **slip**: the wheel turns ``(1 + s)`` times faster than it rolls, with
  ``s = slip_per_accel * a_x`` (longitudinal slip under acceleration and braking),
  a slowly varying random part (a first-order Gauss-Markov process of std ``slip_std``), and a
  wet stretch (time interval ``wet_interval``) with extra mean slip and noise;
* **quantisation**: the encoder counts ``ticks_per_revolution`` edges per turn; the reported
  speed of sample k is ``(count_{k+1} - count_k) 2 pi / ticks / dt`` (the counts since the
  previous sample, as a real odometry message reports them).

Sample k at ``t_k`` reports the mean wheel speed over ``[t_k, t_{k+1}]`` (the increment of the
wheel angle over the next interval divided by dt), which is exactly the zero-order hold that
:func:`odolib.proprioceptive.wheel_odometry` assumes; the mean over the interval is computed
by 5-point Gauss-Legendre quadrature of the ideal speed (exact to ~1e-12 for the smooth motion).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .motion import SmoothTrajectory, VehicleGeometry

__all__ = ["WheelEncoderConfig", "WheelData", "simulate_wheels"]


@dataclass(frozen=True)
class WheelEncoderConfig:
    """Wheel encoder rate and error model (see the module docstring).

    rate_hz [Hz]; ticks_per_revolution: edges counted per wheel turn (0 = no quantisation);
    radius_error_left/right, track_width_error: relative errors (0.002 = +0.2 %; UMBmark,
        Borenstein & Feng 1996, reports wheel-diameter ratios of 1.002-1.004 and track errors of
        a few per cent on uncalibrated robots);
    slip_per_accel [s^2/m]: longitudinal slip per m/s^2 of forward acceleration;
    slip_std: std of the random slip; slip_time_constant [s];
    wet_interval: (t_start, t_end) [s] of a wet stretch or None; wet_slip_mean, wet_slip_std.
    noise: False makes the encoders ideal (true geometry = nominal, no slip, no quantisation).
    """

    rate_hz: float = 50.0
    ticks_per_revolution: int = 96
    radius_error_left: float = 0.002
    radius_error_right: float = -0.001
    track_width_error: float = 0.02
    slip_per_accel: float = 0.002
    slip_std: float = 0.002
    slip_time_constant: float = 2.0
    wet_interval: tuple[float, float] | None = None
    wet_slip_mean: float = 0.02
    wet_slip_std: float = 0.02
    noise: bool = True

    def __post_init__(self) -> None:
        if not self.rate_hz > 0:
            raise ValueError(f"rate_hz: must be > 0, got {self.rate_hz!r}")
        if self.ticks_per_revolution < 0:
            raise ValueError("ticks_per_revolution: must be >= 0")


@dataclass
class WheelData:
    """Wheel encoder samples.

    t: (N,) [s]; omega_left, omega_right: (N,) mean wheel angular speed over [t_k, t_{k+1}]
    [rad/s]; ticks_left, ticks_right: (N,) cumulative encoder counts at t_k (int64).
    """

    t: np.ndarray
    omega_left: np.ndarray
    omega_right: np.ndarray
    ticks_left: np.ndarray
    ticks_right: np.ndarray


_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(5)


def _gauss_markov(n: int, dt: float, std: float, tau: float, rng: np.random.Generator) -> np.ndarray:
    a = np.exp(-dt / tau)
    e = rng.normal(0.0, std * np.sqrt(1 - a * a), n)
    x = np.empty(n)
    x[0] = rng.normal(0.0, std)
    for k in range(1, n):
        x[k] = a * x[k - 1] + e[k]
    return x


def simulate_wheels(trajectory: SmoothTrajectory, geometry: VehicleGeometry,
                    config: WheelEncoderConfig | None = None, t_start: float | None = None,
                    t_end: float | None = None, rng: np.random.Generator | None = None) -> WheelData:
    """Wheel encoder samples at ``config.rate_hz`` between t_start and t_end (defaults: the
    trajectory's span, minus one interval so that every sample has its full interval).

    geometry: nominal wheel radius and track width (:class:`~odolib.sim.motion.VehicleGeometry`).
    rng: the noise generator (required when ``config.noise``); the random processes are drawn for
    the whole trajectory, so a shorter t_end gives a prefix of the same samples.
    """
    c = config or WheelEncoderConfig()
    dt = 1.0 / c.rate_hz
    t_start = trajectory.t0 if t_start is None else float(t_start)
    last = trajectory.t1 - dt
    t_end = last if t_end is None else min(float(t_end), last)
    n_full = int(np.floor((last - t_start) / dt + 1e-9)) + 1
    n = int(np.floor((t_end - t_start) / dt + 1e-9)) + 1
    t = t_start + np.arange(n) * dt
    # Gauss-Legendre nodes of every interval [t_k, t_k + dt]
    tn = t[:, None] + (_GL_NODES[None, :] + 1.0) * dt / 2.0
    v = trajectory.body_velocity(tn)[..., 0]
    w = trajectory.angular_velocity(tn)[..., 2]
    r, b = geometry.wheel_radius, geometry.track_width
    if c.noise:
        if rng is None:
            raise ValueError("rng: a numpy Generator is needed when noise is on")
        b_true = b * (1.0 + c.track_width_error)
        rl, rr = r * (1.0 + c.radius_error_left), r * (1.0 + c.radius_error_right)
        ax = trajectory.body_acceleration(tn)[..., 0]
        slip_l = _gauss_markov(n_full, dt, c.slip_std, c.slip_time_constant, rng)[:n, None]
        slip_r = _gauss_markov(n_full, dt, c.slip_std, c.slip_time_constant, rng)[:n, None]
        wet_l = rng.normal(0.0, c.wet_slip_std, n_full)[:n, None]
        wet_r = rng.normal(0.0, c.wet_slip_std, n_full)[:n, None]
        phase = rng.uniform(0.0, 1.0, 2)
        slip = c.slip_per_accel * ax
        if c.wet_interval is not None:
            wet = ((tn >= c.wet_interval[0]) & (tn <= c.wet_interval[1])).astype(float)
        else:
            wet = np.zeros_like(tn)
        sl = slip + slip_l + wet * (c.wet_slip_mean + wet_l)
        sr = slip + slip_r + wet * (c.wet_slip_mean + wet_r)
    else:
        b_true, rl, rr = b, r, r
        sl = sr = np.zeros_like(tn)
        phase = np.zeros(2)
    wl = (v - w * b_true / 2.0) / rl * (1.0 + sl)
    wr = (v + w * b_true / 2.0) / rr * (1.0 + sr)
    # wheel-angle increments over each interval (Gauss-Legendre quadrature)
    dphi_l = dt / 2.0 * wl @ _GL_WEIGHTS
    dphi_r = dt / 2.0 * wr @ _GL_WEIGHTS
    phi_l = np.concatenate([[0.0], np.cumsum(dphi_l)])
    phi_r = np.concatenate([[0.0], np.cumsum(dphi_r)])
    if c.noise and c.ticks_per_revolution > 0:
        q = 2.0 * np.pi / c.ticks_per_revolution
        cl = np.floor(phi_l / q + phase[0]).astype(np.int64)
        cr = np.floor(phi_r / q + phase[1]).astype(np.int64)
        cl -= cl[0]
        cr -= cr[0]
        om_l = np.diff(cl) * q / dt
        om_r = np.diff(cr) * q / dt
        return WheelData(t, om_l, om_r, cl[:-1], cr[:-1])
    q = 2.0 * np.pi / max(c.ticks_per_revolution, 1)
    return WheelData(t, dphi_l / dt, dphi_r / dt, np.floor(phi_l[:-1] / q).astype(np.int64),
                     np.floor(phi_r[:-1] / q).astype(np.int64))
