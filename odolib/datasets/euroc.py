"""EuRoC-style CSV sensor folders: IMU, ground truth, and the simulator's wheel encoders, GNSS
and magnetometer in the same style.

Where to get the real data: the EuRoC MAV data set (Burri et al., IJRR 2016), ETH Zurich
research collection (https://www.research-collection.ethz.ch, "The EuRoC MAV Dataset"),
"ASL data format" zip files, e.g. ``MH_01_easy.zip``. Unpacked::

    MH_01_easy/mav0/
      imu0/data.csv                        #timestamp [ns],w_RS_S_x..z [rad s^-1],a_RS_S_x..z [m s^-2]
      imu0/sensor.yaml                     T_BS, rate_hz, noise densities and random walks
      state_groundtruth_estimate0/data.csv timestamp, p_RS_R (m), q_RS (w,x,y,z), v, b_w, b_a
      cam0/, cam1/, leica0/, ...           (not read here)

Pass the ``mav0`` folder or the folder that contains it. The simulator writes the same
structure at the root of each sequence, and adds, in the same CSV style (``#`` header line,
integer nanosecond timestamps first):

* ``wheels0/data.csv``: ``#timestamp [ns],omega_left [rad s^-1],omega_right [rad s^-1],
  ticks_left [],ticks_right []`` (the speeds of a row hold from its time to the next row's);
* ``gnss0/data.csv``: ``#timestamp [ns],latitude [deg],longitude [deg],altitude [m],
  horizontal_std [m],vertical_std [m]`` (altitude above the WGS-84 ellipsoid);
* ``mag0/data.csv``: ``#timestamp [ns],m_x [uT],m_y [uT],m_z [uT]`` (body frame).

Readers report a bad file with its path and line number; the data come back as small
dataclasses (:class:`ImuSamples`, :class:`WheelSamples`, :class:`GnssFixes`,
:class:`MagnetometerSamples`) with times in seconds.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = [
    "ImuSamples", "WheelSamples", "GnssFixes", "MagnetometerSamples",
    "read_euroc_csv", "write_euroc_csv", "read_imu_csv", "write_imu_csv", "read_wheels_csv",
    "write_wheels_csv", "read_gnss_csv", "write_gnss_csv", "read_magnetometer_csv",
    "write_magnetometer_csv", "find_mav0", "IMU_HEADER", "WHEELS_HEADER", "GNSS_HEADER",
    "MAG_HEADER",
]

PathLike = str | os.PathLike

IMU_HEADER = ("#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],"
              "a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]")
WHEELS_HEADER = "#timestamp [ns],omega_left [rad s^-1],omega_right [rad s^-1],ticks_left [],ticks_right []"
GNSS_HEADER = ("#timestamp [ns],latitude [deg],longitude [deg],altitude [m],horizontal_std [m],"
               "vertical_std [m]")
MAG_HEADER = "#timestamp [ns],m_x [uT],m_y [uT],m_z [uT]"


@dataclass
class ImuSamples:
    """t (N,) [s]; gyro (N,3) [rad/s]; accel (N,3) specific force [m/s^2], body (IMU) frame."""

    t: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray

    def __len__(self) -> int:
        return len(self.t)


@dataclass
class WheelSamples:
    """t (N,) [s]; omega_left, omega_right (N,) [rad/s], the mean speed from t_k to t_{k+1};
    ticks_left, ticks_right (N,) cumulative encoder counts (int64)."""

    t: np.ndarray
    omega_left: np.ndarray
    omega_right: np.ndarray
    ticks_left: np.ndarray
    ticks_right: np.ndarray

    def __len__(self) -> int:
        return len(self.t)


@dataclass
class GnssFixes:
    """t (N,) [s]; lat, lon (N,) [deg]; alt (N,) [m above the WGS-84 ellipsoid];
    horizontal_std, vertical_std (N,) reported 1-sigma accuracies [m]."""

    t: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    alt: np.ndarray
    horizontal_std: np.ndarray
    vertical_std: np.ndarray

    def __len__(self) -> int:
        return len(self.t)


@dataclass
class MagnetometerSamples:
    """t (N,) [s]; field (N,3) magnetic field in the body frame [uT]."""

    t: np.ndarray
    field: np.ndarray

    def __len__(self) -> int:
        return len(self.t)


def read_euroc_csv(path: PathLike, columns: int, what: str) -> tuple[np.ndarray, np.ndarray]:
    """Rows of a EuRoC-style CSV: (timestamps [s] (N,), values (N, columns-1) float64).

    Lines starting with ``#`` are comments (the header). The first column is an integer
    nanosecond timestamp. ValueError with file and line for a wrong column count, a
    non-numeric entry, or timestamps that do not increase; FileNotFoundError when missing.
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{p}: no such {what} file")
    stamps: list[int] = []
    rows: list[list[float]] = []
    with p.open() as fh:
        for lineno, raw in enumerate(fh, start=1):
            line = raw.strip()
            if not line or line.startswith("#"):
                continue
            parts = line.split(",")
            if len(parts) != columns:
                raise ValueError(f"{p}, line {lineno}: expected {columns} comma-separated values "
                                 f"({what}), got {len(parts)}" +
                                 (" (the file may be truncated)" if len(parts) < columns else ""))
            try:
                stamps.append(int(parts[0]))
                rows.append([float(v) for v in parts[1:]])
            except ValueError:
                raise ValueError(f"{p}, line {lineno}: non-numeric entry in {line[:80]!r}") from None
            if len(stamps) > 1 and stamps[-1] <= stamps[-2]:
                raise ValueError(f"{p}, line {lineno}: timestamps must increase strictly, "
                                 f"{stamps[-1]} follows {stamps[-2]}")
    if not stamps:
        raise ValueError(f"{p}: contains no data rows ({what})")
    t = np.array(stamps, dtype=np.int64)
    vals = np.array(rows, dtype=float).reshape(len(t), columns - 1)
    if not np.all(np.isfinite(vals)):
        i = int(np.argmax(~np.all(np.isfinite(vals), axis=1)))
        raise ValueError(f"{p}: row {i + 1} contains non-finite values")
    return (t - t[0]).astype(float) * 1e-9 + t[0] * 1e-9, vals


def write_euroc_csv(path: PathLike, header: str, t, values, fmt: str = "%.10g") -> None:
    """Write rows ``int(round(t * 1e9)), values...`` under a ``#`` header line."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    t = np.asarray(t, dtype=float)
    vals = np.asarray(values)
    ns = np.round(t * 1e9).astype(np.int64)
    if np.any(np.diff(ns) <= 0):
        raise ValueError(f"t: timestamps must increase strictly (after rounding to ns) for {p}")
    cols = [ns.astype(str)]
    for j in range(vals.shape[1]):
        col = vals[:, j]
        if np.issubdtype(col.dtype, np.integer):
            cols.append(col.astype(str))
        else:
            cols.append(np.char.mod(fmt, col.astype(float)))
    body = np.char.add(cols[0], "")
    for c in cols[1:]:
        body = np.char.add(np.char.add(body, ","), c)
    p.write_text(header + "\n" + "\n".join(body.tolist()) + ("\n" if len(body) else ""))


def read_imu_csv(path: PathLike) -> ImuSamples:
    """A EuRoC ``imu0/data.csv``."""
    t, v = read_euroc_csv(path, 7, "IMU: timestamp, 3 gyro, 3 accel")
    return ImuSamples(t, v[:, :3], v[:, 3:])


def write_imu_csv(path: PathLike, t, gyro, accel) -> None:
    write_euroc_csv(path, IMU_HEADER, t, np.column_stack([gyro, accel]))


def read_wheels_csv(path: PathLike) -> WheelSamples:
    """A ``wheels0/data.csv`` of the simulator."""
    t, v = read_euroc_csv(path, 5, "wheels: timestamp, omega_left, omega_right, ticks_left, ticks_right")
    return WheelSamples(t, v[:, 0], v[:, 1], v[:, 2].astype(np.int64), v[:, 3].astype(np.int64))


def write_wheels_csv(path: PathLike, t, omega_left, omega_right, ticks_left, ticks_right) -> None:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    ns = np.round(np.asarray(t, float) * 1e9).astype(np.int64)
    rows = [f"{n},{a:.10g},{b:.10g},{int(c)},{int(d)}" for n, a, b, c, d in
            zip(ns, omega_left, omega_right, ticks_left, ticks_right)]
    p.write_text(WHEELS_HEADER + "\n" + "\n".join(rows) + ("\n" if rows else ""))


def read_gnss_csv(path: PathLike) -> GnssFixes:
    """A ``gnss0/data.csv`` of the simulator."""
    t, v = read_euroc_csv(path, 6, "GNSS: timestamp, lat, lon, alt, horizontal_std, vertical_std")
    if np.any(np.abs(v[:, 0]) > 90):
        raise ValueError(f"{path}: latitude outside [-90, 90] deg")
    return GnssFixes(t, v[:, 0], v[:, 1], v[:, 2], v[:, 3], v[:, 4])


def write_gnss_csv(path: PathLike, t, lat, lon, alt, horizontal_std, vertical_std) -> None:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    ns = np.round(np.asarray(t, float) * 1e9).astype(np.int64)
    rows = [f"{n},{a:.10f},{b:.10f},{c:.4f},{d:.3f},{e:.3f}" for n, a, b, c, d, e in
            zip(ns, lat, lon, alt, horizontal_std, vertical_std)]
    p.write_text(GNSS_HEADER + "\n" + "\n".join(rows) + ("\n" if rows else ""))


def read_magnetometer_csv(path: PathLike) -> MagnetometerSamples:
    """A ``mag0/data.csv`` of the simulator."""
    t, v = read_euroc_csv(path, 4, "magnetometer: timestamp, m_x, m_y, m_z")
    return MagnetometerSamples(t, v)


def write_magnetometer_csv(path: PathLike, t, field) -> None:
    write_euroc_csv(path, MAG_HEADER, t, np.asarray(field, dtype=float))


def find_mav0(path: PathLike) -> Path:
    """The folder holding the sensor sub-folders: ``path/mav0`` if it exists, else ``path``."""
    p = Path(path)
    if not p.is_dir():
        raise FileNotFoundError(f"{p}: no such sequence folder")
    return p / "mav0" if (p / "mav0").is_dir() else p
