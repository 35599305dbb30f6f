"""Hidden cases of module m00 (instructor side; see odolib.grading.hidden)."""

from __future__ import annotations

import numpy as np
from odolib import geometry as g
from odolib.grading.core import Case
from odolib.grading.exercises.m00 import (PI, _gimbal_case, _perturb, _random_pose, _trajectory)


def _se2_hidden(rng):
    cases = [Case("a half turn, theta = pi", (0.5, 0.25, PI)),
             Case("theta just below -pi", (1.0, -1.0, -PI + 1e-6)),
             Case("theta = 0.5 rad (a reading in degrees would be a tiny turn)", (0.0, 0.0, 0.5)),
             Case("a heading beyond 2*pi (7 rad)", (4.0, 3.0, 7.0))]
    for _ in range(6):
        x, y = rng.uniform(-100, 100, 2)
        th = rng.uniform(-PI, PI)
        cases.append(Case(f"a random pose ({x:.2f}, {y:.2f}, {th:.3f})", (x, y, th)))
    return cases


def _inv_hidden(rng):
    cases = [Case("the (4,4) identity", (np.eye(4),)),
             Case("the (3,3) identity", (np.eye(3),)),
             Case("a (4,4) rotation of 180 deg about x with a translation",
                  (g.se3(g.rot_x(PI), [0.3, -4.0, 2.0]),))]
    for i in range(4):
        cases.append(Case(f"a random (4,4) pose #{i + 1}", (_random_pose(rng, 4, 50.0),)))
        cases.append(Case(f"a random (3,3) planar pose #{i + 1}", (_random_pose(rng, 3, 50.0),)))
    return cases


def _rpy_hidden(rng):
    cases = [Case("roll only: -40 deg", (np.radians(-40), 0.0, 0.0)),
             Case("pitch only: 60 deg", (0.0, np.radians(60), 0.0)),
             Case("pitch = pi/2 (gimbal lock) with roll and yaw", (0.4, PI / 2, -1.2)),
             Case("angles near pi", (PI - 1e-3, -0.5, -PI + 1e-3))]
    for _ in range(5):
        r, y = rng.uniform(-PI, PI, 2)
        p = rng.uniform(-PI / 2, PI / 2)
        cases.append(Case(f"random angles roll={r:.3f}, pitch={p:.3f}, yaw={y:.3f}", (r, p, y)))
    return cases


def _m2r_hidden(rng):
    cases = [
        Case("roll = -2.8 rad (close to -pi)", (g.rpy_to_matrix(-2.8, 0.3, 0.2),)),
        Case("yaw exactly pi (pi and -pi are the same angle)", (g.rpy_to_matrix(0.2, 0.1, PI),)),
        Case("pitch -1.2 rad, yaw -2.0", (g.rpy_to_matrix(0.5, -1.2, -2.0),)),
        _gimbal_case(-PI / 2, -0.7, 2.0),
        _gimbal_case(PI / 2, 1.5, -2.5),
        Case("pitch just away from the lock (pi/2 - 1e-4)", (g.rpy_to_matrix(0.4, PI / 2 - 1e-4, -0.3),)),
    ]
    for _ in range(5):
        r, y = rng.uniform(-PI, PI, 2)
        p = rng.uniform(-1.4, 1.4)
        cases.append(Case(f"random angles ({r:.3f}, {p:.3f}, {y:.3f})", (g.rpy_to_matrix(r, p, y),)))
    return cases


def _q2m_hidden(rng):
    cases = [Case("180 deg about x: [0, 1, 0, 0]", (np.array([0.0, 1.0, 0.0, 0.0]),)),
             Case("a quaternion with negative w (q and -q are the same rotation)",
                  (-g.matrix_to_quat(g.rpy_to_matrix(0.3, -0.4, 1.1)),)),
             Case("a non-unit quaternion of norm 3.7", (3.7 * g.matrix_to_quat(g.rpy_to_matrix(1.0, 0.2, -0.6)),)),
             Case("a quaternion given as a Python list", ([0.5, 0.5, 0.5, 0.5],))]
    for _ in range(5):
        q = rng.normal(size=4) * rng.uniform(0.2, 5.0)
        cases.append(Case(f"a random non-unit quaternion {np.round(q, 3).tolist()}", (q,)))
    cases.append(Case("the zero quaternion (no rotation: invalid input)", (np.zeros(4),), raises=ValueError))
    return cases


def _rpe_hidden(rng):
    gt = _trajectory(rng, 15)
    est = _perturb(rng, gt, 0.1, 0.05)
    gt2 = _trajectory(rng, 12, size=3)
    est2 = _perturb(rng, gt2, 0.1, 0.05)
    turning = _trajectory(rng, 10, step=2.0)
    rot_err = turning.copy()
    for i in range(len(rot_err)):
        rot_err[i] = rot_err[i] @ g.se3(g.rot_z(0.05 * i))
    return [
        Case("a noisy estimate of 15 poses, delta = 1", (gt, est)),
        Case("the same, delta = 5", (gt, est), {"delta": 5}),
        Case("planar (3,3) poses, delta = 1", (gt2, est2)),
        Case("planar (3,3) poses, delta = 3", (gt2, est2), {"delta": 3}),
        Case("an estimate whose heading drifts (the frame order of the deltas matters)", (turning, rot_err)),
        Case("delta as large as the trajectory allows (N - 1)", (gt, est), {"delta": len(gt) - 1}),
    ]


HIDDEN = {
    'm00.se2': {'hidden': _se2_hidden},
    'm00.invert_pose': {'hidden': _inv_hidden},
    'm00.rpy_to_matrix': {'hidden': _rpy_hidden},
    'm00.matrix_to_rpy': {'hidden': _m2r_hidden},
    'm00.quat_to_matrix': {'hidden': _q2m_hidden},
    'm00.relative_pose_error': {'hidden': _rpe_hidden},
}
