"""Short simulated drives for testing a fusion filter: Monte Carlo runs and held-back runs.

A filter's consistency (NEES) can only be judged over many runs with known ground truth, and a
graded fusion filter must be tried on data its author has not seen. :func:`simulate_drive`
makes such a run in well under a second from a seed: a car on flat ground drives a random
smooth path (starting and ending at rest) while the course's sensor models
(:mod:`odolib.sim.wheels`, :mod:`odolib.sim.imu`, :mod:`odolib.sim.gnss`) record it.
The result looks like a :class:`~odolib.datasets.sequence.Sequence` (``wheels``, ``imu``,
``gnss``, ``gnss_origin``, ``calib``) so that code written for ``load_sequence("campus-drive")``
runs on it unchanged; :meth:`DriveRun.without_ground_truth` strips what a filter must not see.

The defaults model a well-calibrated car whose errors are what an EKF with a 3-state
[x, y, θ] model assumes: white GNSS noise of 1.5 m (no slowly varying part), outliers, an
outage, a gyro with a small residual bias, fine encoders with slip. Switch the realistic
errors back on with the config arguments (e.g. ``GnssConfig(correlated_horizontal_std=1.0)``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .datasets.euroc import GnssFixes, ImuSamples, WheelSamples
from .sim.gnss import GNSS_ORIGIN_GARCHING, GnssConfig, simulate_gnss
from .sim.imu import ImuConfig, simulate_imu
from .sim.motion import CAR_GEOMETRY, CurvaturePath, SmoothTrajectory, SpeedProfile, smootherstep
from .sim.wheels import WheelEncoderConfig, simulate_wheels
from .trajectory import Trajectory

__all__ = ["DriveRun", "simulate_drive", "DRIVE_GNSS", "DRIVE_IMU", "DRIVE_WHEELS", "drive_path"]

#: GNSS of the drives: 5 Hz, white 1.5 m noise, 5 % outliers of 15 m, one 10 s outage.
DRIVE_GNSS = GnssConfig(rate_hz=5.0, lever_arm=(0.0, 0.0, 1.2), horizontal_std=1.5, vertical_std=2.5,
                        correlated_horizontal_std=0.0, correlated_vertical_std=0.0,
                        outlier_probability=0.05, outlier_std=15.0, outages=((30.0, 40.0),))
#: IMU of the drives: BMI088 noise, a calibrated gyro (residual bias 0.02 °/s).
DRIVE_IMU = ImuConfig(gyro_bias_std=np.radians(0.02))
#: Wheel encoders of the drives: 2048 ticks per turn at 50 Hz, the course's slip model.
DRIVE_WHEELS = WheelEncoderConfig(rate_hz=50.0, ticks_per_revolution=2048)


@dataclass
class DriveRun:
    """A simulated drive with the attributes of a Sequence that a planar fusion filter uses.

    wheels, imu, gnss: the sensor records (as read from a sequence folder); gnss_origin:
    (lat0, lon0, alt0); calib: {"vehicle": {...}, "gnss": {...}, "imu": {...}, "wheels": {...}};
    ground_truth: Trajectory of T_w_b at 100 Hz (None in a copy for a filter); name; seed.
    """

    wheels: WheelSamples
    imu: ImuSamples
    gnss: GnssFixes
    gnss_origin: tuple[float, float, float]
    calib: dict
    ground_truth: Trajectory | None
    name: str = "drive"
    seed: int = 0
    outliers: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))

    @property
    def magnetometer(self):
        return None

    @property
    def rgbd(self):
        return None

    def without_ground_truth(self) -> "DriveRun":
        """A copy without ground truth, outlier flags, name and seed (what a filter under test
        receives: nothing in it regenerates the drive)."""
        return replace(self, ground_truth=None, outliers=np.zeros(0, bool), name="drive", seed=0)

    def pose0(self) -> np.ndarray:
        """(3,) the true [x, y, θ] at the first wheel epoch (the known start of the drive)."""
        T = self.ground_truth.poses[0] if self.ground_truth is not None else None
        if T is None:
            raise ValueError("pose0: this copy has no ground truth")
        return np.array([T[0, 3], T[1, 3], np.arctan2(T[1, 0], T[0, 0])])

    def true_states(self, t) -> np.ndarray:
        """(N,3) true [x, y, θ] (θ unwrapped) at times t (within the drive)."""
        if self.ground_truth is None:
            raise ValueError("true_states: this copy has no ground truth")
        gt = self.ground_truth
        x = np.interp(t, gt.timestamps, gt.poses[:, 0, 3])
        y = np.interp(t, gt.timestamps, gt.poses[:, 1, 3])
        yaw = np.unwrap(np.arctan2(gt.poses[:, 1, 0], gt.poses[:, 0, 0]))
        return np.column_stack([x, y, np.interp(t, gt.timestamps, yaw)])

    def __repr__(self) -> str:
        seed = f", seed {self.seed}" if self.ground_truth is not None else ""
        return (f"DriveRun({self.name!r}{seed}, {self.wheels.t[-1]:.0f} s: {len(self.wheels)} wheel, "
                f"{len(self.imu)} IMU samples, {len(self.gnss)} GNSS fixes"
                f"{'' if self.ground_truth is not None else ', no ground truth'})")


def drive_path(rng: np.random.Generator, length: float) -> CurvaturePath:
    """A random smooth path of ``length`` [m]: curvature a sum of smooth bumps (turns of
    radius 15..60 m, left and right) along the arc length."""
    n_turns = max(2, int(length / 80.0))
    centres = np.sort(rng.uniform(0.1, 0.9, n_turns)) * length
    widths = rng.uniform(15.0, 40.0, n_turns)
    kappas = rng.choice([-1.0, 1.0], n_turns) / rng.uniform(15.0, 60.0, n_turns)

    def kappa(s):
        k = np.zeros_like(s)
        for c, w, k0 in zip(centres, widths, kappas):
            k += k0 * (smootherstep((s - c + w) / w) - smootherstep((s - c) / w))
        return k

    return CurvaturePath.from_curvature(kappa, length, (0.0, 0.0), rng.uniform(-np.pi, np.pi), ds=0.05)


def simulate_drive(seed: int, duration: float = 60.0, cruise_speed: float = 9.0,
                   gnss: GnssConfig = DRIVE_GNSS, imu: ImuConfig = DRIVE_IMU,
                   wheels: WheelEncoderConfig = DRIVE_WHEELS, gnss_offset: float = 0.0) -> DriveRun:
    """A car's drive of ``duration`` seconds on flat ground with wheels, IMU and GNSS.

    seed: path and noise; duration [s] (>= 20); cruise_speed [m/s]; gnss, imu, wheels: sensor
    models; gnss_offset [s]: the GNSS clock's offset against the wheels' (fixes at
    ``gnss_offset + k / rate``; a non-zero offset makes fixes fall between wheel epochs).
    Deterministic: the same seed gives the same run.
    """
    if duration < 20:
        raise ValueError(f"duration: expected at least 20 s, got {duration!r}")
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 5005]))
    ramp = 4.0
    prof = SpeedProfile(0.0).stand(1.0).ramp(cruise_speed, ramp)
    length = cruise_speed * (duration - 2.0 - 2 * ramp) + cruise_speed * ramp
    prof.arrive(length, 0.0, ramp).stand(duration - 1.0 - prof.duration)
    path = drive_path(rng, length + 1.0)
    knot_dt = 0.05
    t = np.arange(0.0, duration + knot_dt / 2, knot_dt)
    s = prof.distance(t)
    xy = path.point(s)
    heading = path.heading_at(s)
    z = np.full(len(t), CAR_GEOMETRY.wheel_radius)
    motion = SmoothTrajectory(t, np.column_stack([xy, z]), np.column_stack([np.zeros_like(t), np.zeros_like(t), heading]))
    sub = [np.random.default_rng(np.random.SeedSequence([int(seed), 5005, k])) for k in (1, 2, 3)]
    w = simulate_wheels(motion, CAR_GEOMETRY, wheels, rng=sub[0])
    im = simulate_imu(motion, imu, rng=sub[1])
    g = simulate_gnss(motion, gnss, GNSS_ORIGIN_GARCHING, t_start=gnss_offset, rng=sub[2])
    t_gt = np.arange(0.0, duration + 0.005, 0.01)
    t_gt = t_gt[t_gt <= motion.t1]
    calib = {"vehicle": {"wheel_radius": CAR_GEOMETRY.wheel_radius, "track_width": CAR_GEOMETRY.track_width,
                         "wheelbase": CAR_GEOMETRY.wheelbase},
             "gnss": {"rate_hz": gnss.rate_hz, "lever_arm": list(gnss.lever_arm), "horizontal_std": gnss.horizontal_std},
             "imu": {"rate_hz": imu.rate_hz, "gyro_noise_density": imu.gyro_noise_density,
                     "gyro_bias_std": float(imu.gyro_bias_std)},
             "wheels": {"rate_hz": wheels.rate_hz, "ticks_per_revolution": wheels.ticks_per_revolution},
             "gnss_origin": {"lat": GNSS_ORIGIN_GARCHING[0], "lon": GNSS_ORIGIN_GARCHING[1],
                             "alt": GNSS_ORIGIN_GARCHING[2]}}
    return DriveRun(
        wheels=WheelSamples(w.t, w.omega_left, w.omega_right, w.ticks_left, w.ticks_right),
        imu=ImuSamples(im.t, im.gyro, im.accel),
        gnss=GnssFixes(g.t, g.lat, g.lon, g.alt, g.horizontal_std, g.vertical_std),
        gnss_origin=tuple(GNSS_ORIGIN_GARCHING), calib=calib, ground_truth=motion.sample(t_gt),
        name=f"drive-{seed}", seed=int(seed), outliers=g.outlier)
