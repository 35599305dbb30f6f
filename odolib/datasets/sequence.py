"""One object for whatever a sequence folder holds, simulated or real.

:class:`Sequence` looks into a folder and exposes, lazily (nothing is read until asked for):

========================  =========================================================  ==========
attribute                 source in the folder                                       type
========================  =========================================================  ==========
``ground_truth``          ``state_groundtruth_estimate0/data.csv`` (EuRoC) else the   Trajectory
                          LiDAR poses (KITTI) else the RGB-D ``groundtruth.txt``
``imu``                   ``imu0/data.csv``                                          ImuSamples
``wheels``                ``wheels0/data.csv``                                       WheelSamples
``gnss``                  ``gnss0/data.csv``                                         GnssFixes
``magnetometer``          ``mag0/data.csv``                                          MagnetometerSamples
``lidar``                 ``velodyne/`` + ``times.txt`` + ``calib.txt`` (KITTI)       KittiOdometrySequence
``rgbd``                  ``rgbd/`` or the folder itself with ``rgb.txt`` (TUM)       TumRgbdSequence
``calib``                 ``sensors.yaml`` (simulator: extrinsics, intrinsics,        dict
                          noise, GNSS origin) or the EuRoC ``*/sensor.yaml`` files
========================  =========================================================  ==========

An attribute is ``None`` when the folder has no such data (e.g. ``gnss`` indoors). The same
classes read a real KITTI sequence folder (``sequences/00``), a real EuRoC ``mav0`` folder, a
real TUM RGB-D folder, or a simulated sequence (``odolib.sim.sequences.load_sequence``).
"""

from __future__ import annotations

import os
from functools import cached_property
from pathlib import Path

import numpy as np

from ..trajectory import Trajectory, read_euroc_groundtruth
from .euroc import (find_mav0, read_gnss_csv, read_imu_csv, read_magnetometer_csv,
                    read_wheels_csv)
from .kitti import KittiOdometrySequence

__all__ = ["Sequence"]

PathLike = str | os.PathLike


def _read_yaml(path: Path) -> dict:
    import yaml

    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: not valid YAML ({exc})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping at the top level")
    return data


class Sequence:
    """A sequence folder (see the module docstring).

    path: the folder; name: a label (default: the folder name).
    """

    def __init__(self, path: PathLike, name: str | None = None) -> None:
        self.path = Path(path)
        if not self.path.is_dir():
            raise FileNotFoundError(f"{self.path}: no such sequence folder")
        self.name = name or self.path.name
        self._root = find_mav0(self.path)

    def __repr__(self) -> str:
        parts = [k for k in ("ground_truth", "imu", "wheels", "gnss", "magnetometer", "lidar", "rgbd")
                 if self.has(k)]
        return f"Sequence({self.name!r}, {str(self.path)!r}, has: {', '.join(parts) or 'nothing'})"

    def has(self, kind: str) -> bool:
        """Whether the folder has ``kind`` ("imu", "wheels", "gnss", "magnetometer", "lidar",
        "rgbd", "ground_truth") without reading it."""
        r = self._root
        files = {
            "imu": r / "imu0" / "data.csv",
            "wheels": r / "wheels0" / "data.csv",
            "gnss": r / "gnss0" / "data.csv",
            "magnetometer": r / "mag0" / "data.csv",
        }
        if kind in files:
            return files[kind].is_file()
        if kind == "lidar":
            return (self.path / "velodyne").is_dir()
        if kind == "rgbd":
            return self._rgbd_dir() is not None
        if kind == "ground_truth":
            return ((r / "state_groundtruth_estimate0" / "data.csv").is_file() or
                    (self.path / "poses.txt").is_file() or
                    (self._rgbd_dir() is not None and (self._rgbd_dir() / "groundtruth.txt").is_file()))
        raise ValueError(f"kind: unknown {kind!r}; expected one of imu, wheels, gnss, "
                         f"magnetometer, lidar, rgbd, ground_truth")

    def _rgbd_dir(self) -> Path | None:
        for cand in (self.path / "rgbd", self.path):
            if (cand / "rgb.txt").is_file():
                return cand
        return None

    @cached_property
    def calib(self) -> dict:
        """Sensor description: ``sensors.yaml`` of a simulated sequence, else a dict of the
        EuRoC ``<sensor>/sensor.yaml`` files keyed by sensor folder ({} when there are none)."""
        top = self.path / "sensors.yaml"
        if top.is_file():
            return _read_yaml(top)
        out = {}
        for f in sorted(self._root.glob("*/sensor.yaml")):
            out[f.parent.name] = _read_yaml(f)
        return out

    @cached_property
    def ground_truth(self) -> Trajectory | None:
        """Ground-truth body poses ``T_w_b`` (EuRoC CSV; else the LiDAR poses of a KITTI folder,
        else the TUM RGB-D camera ground truth), or None."""
        gt = self._root / "state_groundtruth_estimate0" / "data.csv"
        if gt.is_file():
            return read_euroc_groundtruth(gt)
        if self.has("lidar") and self.lidar.lidar_poses is not None:
            return self.lidar.lidar_poses
        if self.rgbd is not None:
            from ..trajectory import read_tum

            g = self._rgbd_dir() / "groundtruth.txt"
            return read_tum(g) if g.is_file() else None
        return None

    @cached_property
    def imu(self):
        f = self._root / "imu0" / "data.csv"
        return read_imu_csv(f) if f.is_file() else None

    @cached_property
    def wheels(self):
        f = self._root / "wheels0" / "data.csv"
        return read_wheels_csv(f) if f.is_file() else None

    @cached_property
    def gnss(self):
        f = self._root / "gnss0" / "data.csv"
        return read_gnss_csv(f) if f.is_file() else None

    @cached_property
    def magnetometer(self):
        f = self._root / "mag0" / "data.csv"
        return read_magnetometer_csv(f) if f.is_file() else None

    @cached_property
    def lidar(self) -> KittiOdometrySequence | None:
        return KittiOdometrySequence(self.path) if self.has("lidar") else None

    @cached_property
    def rgbd(self):
        d = self._rgbd_dir()
        if d is None:
            return None
        from .tum_rgbd import TumRgbdSequence

        return TumRgbdSequence(d)

    # -- convenience --------------------------------------------------------------------------
    def extrinsic(self, name: str) -> np.ndarray:
        """A (4,4) mounting pose ``T_b_<sensor>`` from ``sensors.yaml`` (e.g. "T_b_lidar")."""
        ext = self.calib.get("extrinsics", {})
        if name not in ext:
            raise KeyError(f"{name}: not in {self.path / 'sensors.yaml'} (has {sorted(ext)})")
        return np.asarray(ext[name], dtype=float).reshape(4, 4)

    @property
    def gnss_origin(self) -> tuple[float, float, float] | None:
        """(lat0 [deg], lon0 [deg], alt0 [m]) of the world ENU frame, if the sequence has one."""
        o = self.calib.get("gnss_origin")
        return None if o is None else (float(o["lat"]), float(o["lon"]), float(o["alt"]))
