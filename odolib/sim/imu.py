"""Inertial sensors: a 6-axis MEMS IMU (gyroscope + accelerometer) and a 3-axis magnetometer.

Both sit at the body origin with the body axes (x forward, y left, z up), so the ideal readings
are the body angular velocity ``w_b`` and the specific force ``f_b = R_w_b^T (a_w - g_w)`` with
``g_w = (0, 0, -9.81) m/s^2`` (flat, non-rotating Earth: the Earth rate of 7.3e-5 rad/s is
below the gyro noise of a consumer MEMS and left out), and the Earth's field ``R_w_b^T m_w``.

Error model per axis (IEEE Std 952 / Kalibr's IMU noise model, Furgale et al.)::

    gyro_k  = w_k + b_g + b_g,rw(t_k) + n_k,   n_k ~ N(0, sigma_g^2 * rate),
    b_g,rw(t_{k+1}) = b_g,rw(t_k) + N(0, sigma_bg^2 / rate)

(the same for the accelerometer): a white noise of density sigma [unit/sqrt(Hz)], a constant
turn-on bias drawn once from N(0, bias_std^2), and a bias random walk of density sigma_b
[unit/s/sqrt(Hz)].

Defaults, a consumer MEMS IMU: the noise densities of the Bosch BMI088 datasheet (gyro
0.014 deg/s/sqrt(Hz) = 2.4e-4 rad/s/sqrt(Hz); accelerometer 175 ug/sqrt(Hz) =
1.7e-3 m/s^2/sqrt(Hz)); the turn-on biases of a factory-calibrated part (0.2 deg/s, 5 mg,
within the datasheet's offset limits of +-1 deg/s and +-20 mg); the bias random walks Kalibr
uses for the EuRoC MAV's ADIS16448 (1.9e-5 rad/s^2/sqrt(Hz), 3.0e-3 m/s^3/sqrt(Hz)).

Magnetometer: the Earth's field near Munich (World Magnetic Model 2025, rounded): total
48.3 uT, inclination 64.3 deg, declination +3.9 deg, i.e. ``m_w = (1.43, 20.90, -43.52) uT``
in East-North-Up; white noise 0.3 uT (typical of consumer magnetometers such as the BMM150 /
LIS3MDL), an optional hard-iron offset. Values in microtesla (uT), the datasheet unit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .motion import SmoothTrajectory

__all__ = ["ImuConfig", "ImuData", "simulate_imu", "MagnetometerConfig", "MagnetometerData",
           "simulate_magnetometer", "EARTH_FIELD_MUNICH_UT", "GRAVITY_W"]

GRAVITY_W: tuple[float, float, float] = (0.0, 0.0, -9.81)
EARTH_FIELD_MUNICH_UT: tuple[float, float, float] = (1.43, 20.90, -43.52)


@dataclass(frozen=True)
class ImuConfig:
    """IMU rate and error model (see the module docstring; units SI).

    rate_hz: sample rate [Hz] (100-200 Hz typical).
    gyro_noise_density [rad/s/sqrt(Hz)], accel_noise_density [m/s^2/sqrt(Hz)].
    gyro_bias_std [rad/s], accel_bias_std [m/s^2]: spread of the constant turn-on bias.
    gyro_bias_random_walk [rad/s^2/sqrt(Hz)], accel_bias_random_walk [m/s^3/sqrt(Hz)].
    noise: False gives the ideal readings (all error terms off).
    """

    rate_hz: float = 200.0
    gyro_noise_density: float = 2.4e-4
    accel_noise_density: float = 1.7e-3
    gyro_bias_std: float = np.radians(0.2)
    accel_bias_std: float = 0.005 * 9.81
    gyro_bias_random_walk: float = 1.9393e-5
    accel_bias_random_walk: float = 3.0e-3
    noise: bool = True

    def __post_init__(self) -> None:
        if not self.rate_hz > 0:
            raise ValueError(f"rate_hz: must be > 0, got {self.rate_hz!r}")
        for k in ("gyro_noise_density", "accel_noise_density", "gyro_bias_std", "accel_bias_std",
                  "gyro_bias_random_walk", "accel_bias_random_walk"):
            if getattr(self, k) < 0:
                raise ValueError(f"{k}: must be >= 0, got {getattr(self, k)!r}")


@dataclass
class ImuData:
    """IMU samples: t (N,) [s]; gyro (N,3) [rad/s]; accel (N,3) [m/s^2] in the body frame;
    gyro_bias, accel_bias (N,3): the true total biases (constant + random walk) at each sample,
    for evaluation (a real IMU does not report them)."""

    t: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray
    gyro_bias: np.ndarray
    accel_bias: np.ndarray


def _bias_and_noise(n: int, rate: float, density: float, bias_std: float, rw: float,
                    rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    b0 = rng.normal(0.0, bias_std, 3)
    steps = rng.normal(0.0, rw / np.sqrt(rate), (n, 3))
    steps[0] = 0.0
    bias = b0 + np.cumsum(steps, axis=0)
    white = rng.normal(0.0, density * np.sqrt(rate), (n, 3))
    return bias, white


def simulate_imu(trajectory: SmoothTrajectory, config: ImuConfig | None = None,
                 t_start: float | None = None, t_end: float | None = None,
                 rng: np.random.Generator | None = None) -> ImuData:
    """IMU samples at ``config.rate_hz`` from ``t_start`` (default: the trajectory start) to
    ``t_end`` (default: its end), sample k at ``t_start + k / rate``.

    rng: the noise generator (required when ``config.noise``). The noise is drawn for the whole
    trajectory, so a shorter ``t_end`` gives a prefix of the same samples.
    """
    c = config or ImuConfig()
    t_start = trajectory.t0 if t_start is None else float(t_start)
    t_end = trajectory.t1 if t_end is None else float(t_end)
    n_full = int(np.floor((trajectory.t1 - t_start) * c.rate_hz + 1e-9)) + 1
    n = int(np.floor((t_end - t_start) * c.rate_hz + 1e-9)) + 1
    t = t_start + np.arange(n) / c.rate_hz
    gyro = trajectory.angular_velocity(t)
    accel = trajectory.specific_force(t, GRAVITY_W)
    if not c.noise:
        z = np.zeros((n, 3))
        return ImuData(t, gyro, accel, z, z.copy())
    if rng is None:
        raise ValueError("rng: a numpy Generator is needed when noise is on")
    bg, ng = _bias_and_noise(n_full, c.rate_hz, c.gyro_noise_density, c.gyro_bias_std,
                             c.gyro_bias_random_walk, rng)
    ba, na = _bias_and_noise(n_full, c.rate_hz, c.accel_noise_density, c.accel_bias_std,
                             c.accel_bias_random_walk, rng)
    return ImuData(t, gyro + bg[:n] + ng[:n], accel + ba[:n] + na[:n], bg[:n], ba[:n])


@dataclass(frozen=True)
class MagnetometerConfig:
    """Magnetometer rate and error model.

    rate_hz [Hz]; field_w_uT: (3,) Earth field in the world (ENU) frame [uT];
    noise_std_uT: white noise per axis [uT]; hard_iron_uT: (3,) constant offset in the body
    frame [uT]; noise: False gives the ideal readings (no noise, no offset).
    """

    rate_hz: float = 50.0
    field_w_uT: tuple[float, float, float] = EARTH_FIELD_MUNICH_UT
    noise_std_uT: float = 0.3
    hard_iron_uT: tuple[float, float, float] = (0.0, 0.0, 0.0)
    noise: bool = True


@dataclass
class MagnetometerData:
    """Magnetometer samples: t (N,) [s]; field (N,3) in the body frame [uT]."""

    t: np.ndarray
    field: np.ndarray


def simulate_magnetometer(trajectory: SmoothTrajectory, config: MagnetometerConfig | None = None,
                          t_start: float | None = None, t_end: float | None = None,
                          rng: np.random.Generator | None = None) -> MagnetometerData:
    """Magnetometer samples ``m_b = R_w_b^T m_w + hard_iron + noise`` at ``config.rate_hz``."""
    c = config or MagnetometerConfig()
    t_start = trajectory.t0 if t_start is None else float(t_start)
    t_end = trajectory.t1 if t_end is None else float(t_end)
    n_full = int(np.floor((trajectory.t1 - t_start) * c.rate_hz + 1e-9)) + 1
    n = int(np.floor((t_end - t_start) * c.rate_hz + 1e-9)) + 1
    t = t_start + np.arange(n) / c.rate_hz
    R = trajectory.rotation(t)
    m = np.einsum("nji,j->ni", R, np.asarray(c.field_w_uT, dtype=float))
    if c.noise:
        if rng is None:
            raise ValueError("rng: a numpy Generator is needed when noise is on")
        m = m + np.asarray(c.hard_iron_uT, dtype=float) + rng.normal(0.0, c.noise_std_uT, (n_full, 3))[:n]
    return MagnetometerData(t, m)
