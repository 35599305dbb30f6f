"""Loaders of the real data-set formats the simulator also writes: KITTI odometry (LiDAR),
EuRoC-style CSV (IMU, ground truth; the simulator's wheels, GNSS and magnetometer), TUM RGB-D
(camera), and :class:`~odolib.datasets.sequence.Sequence`, which gathers whatever a folder holds.

Each loader reads lazily (one scan or frame at a time) and reports a bad file with its path
and the problem (line number, byte count, mismatched counts). Module docstrings say where the
real data sets come from and which folder layout is expected.
"""

from .euroc import GnssFixes, ImuSamples, MagnetometerSamples, WheelSamples
from .kitti import KittiOdometrySequence, read_velodyne_bin
from .sequence import Sequence

__all__ = ["Sequence", "KittiOdometrySequence", "read_velodyne_bin", "ImuSamples", "WheelSamples",
           "GnssFixes", "MagnetometerSamples"]
