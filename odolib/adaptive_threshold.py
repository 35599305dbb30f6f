"""KISS-ICP's adaptive correspondence threshold (Vizzo et al. 2023, sec. III-B, eq. 3-4).

A fixed max_distance for ICP is either too small (the prediction was off by more, ICP finds no
pairs) or too large (wrong pairs pull the estimate). KISS-ICP sets it from how wrong the
constant-velocity *prediction* has been so far. For the deviation ``dT = T_pred^-1 T_icp`` between
the prediction and the registered pose of a scan,

    delta_rot   = 2 r_max sin(theta / 2)    (how far a point at the max range r_max moves when
                                             turned by the deviation's angle theta),
    delta_trans = |t(dT)|,
    delta       = delta_rot + delta_trans                                   (eq. 3)

bounds how far any point of the scan moved unexpectedly. The threshold is the RMS of these
bounds over the scans so far, counting only scans whose deviation exceeds ``min_motion`` (so
that a vehicle at rest does not shrink it to zero),

    sigma = sqrt(1/|M| sum_{j in M} delta_j^2)                              (eq. 4)

where, as in KISS-ICP's implementation (v1.x), ``initial_threshold`` enters the sum as one
sample: a prior that keeps the threshold generous for the first scans and fades as 1/|M|
(without it, the few-millimetre jitter of a vehicle standing still at the start would set a
threshold far too tight for the first acceleration). The ICP uses ``3 sigma`` as max_distance;
KISS-ICP passes ``sigma`` as its Geman-McClure parameter.
"""

from __future__ import annotations

import numpy as np

from .geometry import rotation_angle
from .validation import as_pose

__all__ = ["AdaptiveThreshold", "model_deviation_bound"]


def model_deviation_bound(model_deviation, max_range: float) -> float:
    """``2 r_max sin(theta / 2) + |t|`` [m] of a (4,4) deviation pose (Vizzo et al. 2023, eq. 3)."""
    T = as_pose("model_deviation", model_deviation, sizes=(4,))
    theta = rotation_angle(T[:3, :3])
    return float(2.0 * max_range * np.sin(theta / 2.0) + np.linalg.norm(T[:3, 3]))


class AdaptiveThreshold:
    """The running threshold sigma [m].

    initial_threshold: sigma before any informative scan, and the prior sample [m] (KISS-ICP: 2 m).
    min_motion: deviations with a bound below this [m] are not counted (KISS-ICP: 0.1 m).
    max_range: r_max of the LiDAR [m] (KISS-ICP: 100 m).
    """

    def __init__(self, initial_threshold: float = 2.0, min_motion: float = 0.1, max_range: float = 100.0) -> None:
        for name, value in (("initial_threshold", initial_threshold), ("max_range", max_range)):
            if not float(value) > 0:
                raise ValueError(f"{name}: expected a positive number [m], got {value!r}")
        if not float(min_motion) >= 0:
            raise ValueError(f"min_motion: expected a number >= 0 [m], got {min_motion!r}")
        self.initial_threshold = float(initial_threshold)
        self.min_motion = float(min_motion)
        self.max_range = float(max_range)
        self._sse = self.initial_threshold**2      # the prior sample
        self._count = 1

    @property
    def value(self) -> float:
        """The current threshold sigma [m] (eq. 4, with the prior sample)."""
        return float(np.sqrt(self._sse / self._count))

    @property
    def samples(self) -> int:
        """How many deviations have been counted (without the prior)."""
        return self._count - 1

    def update(self, model_deviation) -> None:
        """Count the deviation ``T_pred^-1 T_icp`` (4,4) of the latest scan (if above min_motion)."""
        delta = model_deviation_bound(model_deviation, self.max_range)
        if delta > self.min_motion:
            self._sse += delta * delta
            self._count += 1
