"""A spinning multi-beam LiDAR (Velodyne HDL-64E class) observing a :class:`World`.

Sensor frame ``l``: x forward, y left, z up, origin at the optical centre of the spinning head.
A scan is a full 360 deg sweep at ``rate_hz``; ring ``i`` fires at elevation
``elevations_deg[i]`` and each of the ``azimuth_steps`` columns at azimuth ``a_j``, starting at
the back (+180 deg) and turning clockwise seen from above (as a Velodyne spins), so
``a_j = pi - 2 pi j / azimuth_steps``. The ray of (i, j) is
``d = (cos e_i cos a_j, cos e_i sin a_j, sin e_i)``.

* **Unskewed** (default): every ray leaves from the pose at the scan time ``t``; the points are
  in the sensor frame at ``t``.
* **Motion distortion** (``motion_distortion=True``): column j fires at
  ``t + (j / azimuth_steps - 1/2) / rate_hz`` (the sweep is centred on t) from the pose at that
  instant; each point is in the sensor frame *at its own firing time* (what a real LiDAR
  reports) and comes with that timestamp.

Range noise is Gaussian along the ray, ``sigma = range_noise_std`` (HDL-64E S2 datasheet:
accuracy < 2 cm, 1 sigma; default 1.5 cm); returns beyond ``max_range`` (HDL-64E: 120 m;
default 100 m) or closer than ``min_range`` are dropped, and each return is dropped with
probability ``dropout``. Intensity in [0, 1]: the material's reflectivity times
``0.3 + 0.7 |cos(incidence)|`` (a Lambertian-like fall-off), with a little noise.

The default elevation table approximates the HDL-64E of KITTI (vertical field of view
+2.0 deg to -24.9 deg, Geiger et al., IJRR 2013): 32 upper-block lasers evenly from +2.0 to
-8.33 deg and 32 lower-block lasers from -8.87 to -24.9 deg.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from .motion import SmoothTrajectory
from .raycast import cast_rays
from .world import World

__all__ = ["LidarConfig", "LidarScan", "Lidar", "HDL64_ELEVATIONS_DEG", "REFLECTIVITY"]

HDL64_ELEVATIONS_DEG: tuple[float, ...] = tuple(
    np.round(np.concatenate([np.linspace(2.0, -8.33, 32), np.linspace(-8.87, -24.9, 32)]), 4).tolist())

#: Diffuse reflectivity of each material at the LiDAR's 905 nm (rough, plausible values).
REFLECTIVITY = MappingProxyType({
    "asphalt": 0.12, "paving": 0.3, "grass": 0.45, "concrete": 0.35, "brick": 0.3,
    "plaster": 0.55, "glass": 0.08, "metal": 0.6, "car_paint": 0.45, "bark": 0.25,
    "foliage": 0.5, "wood": 0.4, "carpet": 0.3, "poster": 0.65, "painted_wall": 0.7,
    "cardboard": 0.5, "low_texture_sand": 0.45,
})


@dataclass(frozen=True)
class LidarConfig:
    """Parameters of the simulated LiDAR (defaults: a KITTI-like HDL-64E at 10 Hz).

    elevations_deg: elevation of each ring [deg], any order (ring index = position here).
    azimuth_steps: columns per sweep (1800 = 0.2 deg).
    rate_hz: sweeps per second.
    max_range, min_range: [m].
    range_noise_std: 1-sigma range noise [m]; dropout: probability that a return is lost.
    intensity_noise_std: additive noise of the intensity in [0, 1].
    motion_distortion: fire each column at its own time (see the module docstring).
    noise: False switches off range noise, dropout and intensity noise at once.
    """

    elevations_deg: tuple[float, ...] = HDL64_ELEVATIONS_DEG
    azimuth_steps: int = 1800
    rate_hz: float = 10.0
    max_range: float = 100.0
    min_range: float = 1.0
    range_noise_std: float = 0.015
    dropout: float = 0.0
    intensity_noise_std: float = 0.02
    motion_distortion: bool = False
    noise: bool = True

    def __post_init__(self) -> None:
        if len(self.elevations_deg) < 1 or any(abs(e) >= 90 for e in self.elevations_deg):
            raise ValueError("elevations_deg: needs at least one ring, each within (-90, 90) deg")
        if self.azimuth_steps < 4:
            raise ValueError(f"azimuth_steps: needs at least 4, got {self.azimuth_steps}")
        if not 0 <= self.min_range < self.max_range:
            raise ValueError(f"min_range, max_range: need 0 <= min < max, got {self.min_range}, {self.max_range}")
        if self.range_noise_std < 0 or not 0 <= self.dropout < 1:
            raise ValueError("range_noise_std must be >= 0 and dropout in [0, 1)")

    @property
    def rings(self) -> int:
        return len(self.elevations_deg)


@dataclass
class LidarScan:
    """One sweep.

    points: (M,3) float32 points in the sensor frame [m] (at the scan time, or at each point's
        firing time with motion distortion).
    intensity: (M,) float32 in [0, 1].
    ring: (M,) int16 ring index; column: (M,) int32 azimuth column.
    timestamps: (M,) float64 firing times [s] (all equal to ``time`` for unskewed scans).
    time: the scan time [s].
    """

    points: np.ndarray
    intensity: np.ndarray
    ring: np.ndarray
    column: np.ndarray
    timestamps: np.ndarray
    time: float

    def as_kitti(self) -> np.ndarray:
        """(M,4) float32 rows ``x, y, z, intensity`` (the layout of KITTI's velodyne/*.bin)."""
        return np.column_stack([self.points, self.intensity]).astype(np.float32)


class Lidar:
    """A LiDAR mounted on a vehicle at ``T_b_l`` (sensor frame in the body frame).

    config: :class:`LidarConfig`; T_b_l: (4,4) mounting pose.
    """

    def __init__(self, config: LidarConfig | None = None, T_b_l=None) -> None:
        self.config = config or LidarConfig()
        self.T_b_l = np.eye(4) if T_b_l is None else np.asarray(T_b_l, dtype=float)
        c = self.config
        el = np.radians(np.asarray(c.elevations_deg, dtype=float))
        az = np.pi - 2.0 * np.pi * np.arange(c.azimuth_steps) / c.azimuth_steps
        A, E = np.meshgrid(az, el, indexing="ij")  # (columns, rings): column-major firing order
        self._dirs = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], axis=-1).reshape(-1, 3)
        self._ring = np.tile(np.arange(c.rings, dtype=np.int16), c.azimuth_steps)
        self._col = np.repeat(np.arange(c.azimuth_steps, dtype=np.int32), c.rings)

    @property
    def directions(self) -> np.ndarray:
        """(columns * rings, 3) unit ray directions in the sensor frame, column-major."""
        return self._dirs.copy()

    def column_times(self, t: float) -> np.ndarray:
        """Firing time of each column [s] (all t without motion distortion)."""
        c = self.config
        if not c.motion_distortion:
            return np.full(c.azimuth_steps, float(t))
        return t + (np.arange(c.azimuth_steps) / c.azimuth_steps - 0.5) / c.rate_hz

    def scan(self, world: World, trajectory: SmoothTrajectory, t: float,
             rng: np.random.Generator | None = None) -> LidarScan:
        """Simulate the sweep at time t [s] of the body moving along ``trajectory``.

        rng: the noise generator (required when the config has noise on).
        """
        c = self.config
        noisy = c.noise and (c.range_noise_std > 0 or c.dropout > 0 or c.intensity_noise_std > 0)
        if noisy and rng is None:
            raise ValueError("rng: a numpy Generator is needed when noise is on")
        if c.motion_distortion:
            tc = self.column_times(t)
            tc = np.clip(tc, trajectory.t0, trajectory.t1)
            T = trajectory.pose(tc) @ self.T_b_l  # (columns, 4, 4)
            R = np.repeat(T[:, :3, :3], c.rings, axis=0)
            origins = np.repeat(T[:, :3, 3], c.rings, axis=0)
            dirs_w = np.einsum("nij,nj->ni", R, self._dirs)
            times = np.repeat(tc, c.rings)
        else:
            T = trajectory.pose(float(t)) @ self.T_b_l
            origins = T[:3, 3]
            dirs_w = np.einsum("ij,nj->ni", T[:3, :3], self._dirs)  # no BLAS: threads stall under load
            times = np.full(len(self._dirs), float(t))
        hits = cast_rays(world, origins, dirs_w, c.max_range)
        rng_ = hits.range
        keep = np.isfinite(rng_)
        if noisy and c.range_noise_std > 0:
            rng_ = rng_ + rng.normal(0.0, c.range_noise_std, len(rng_))
        keep &= (rng_ >= c.min_range) & (rng_ <= c.max_range)
        if noisy and c.dropout > 0:
            keep &= rng.random(len(rng_)) >= c.dropout
        refl = np.array([REFLECTIVITY.get(m, 0.4) for m in hits.materials] + [0.0])
        cos_inc = np.abs(np.einsum("ij,ij->i", hits.normal, dirs_w))
        inten = refl[hits.material] * (0.3 + 0.7 * cos_inc)
        if noisy and c.intensity_noise_std > 0:
            inten = inten + rng.normal(0.0, c.intensity_noise_std, len(inten))
        inten = np.clip(inten, 0.0, 1.0)
        pts = (rng_[keep, None] * self._dirs[keep]).astype(np.float32)
        return LidarScan(pts, inten[keep].astype(np.float32), self._ring[keep], self._col[keep],
                         times[keep], float(t))
