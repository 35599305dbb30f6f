"""Hidden cases of module m00 (instructor side; see odolib.grading.hidden).

Every case that is not an invalid input draws its inputs from ``rng`` (seeded per student by
the grader); the trap a case is about (theta exactly pi, pitch exactly ±pi/2, w = 0, ...) is
kept exactly, and its description is formatted from the drawn values.
"""

from __future__ import annotations

import numpy as np
from odolib import geometry as g
from odolib.grading.core import Case
from odolib.grading.exercises.m00 import (PI, _gimbal_case, _perturb, _random_pose, _trajectory)


def _unit(rng, n: int = 3) -> np.ndarray:
    v = rng.normal(size=n)
    return v / np.linalg.norm(v)


def _vec(v, digits: int = 2) -> str:
    return "(" + ", ".join(f"{x:.{digits}f}" for x in v) + ")"


def _se2_hidden(rng):
    x, y = rng.uniform(-20, 20, 2)
    cases = [Case(f"a half turn, theta = pi, at ({x:.2f}, {y:.2f})", (x, y, PI))]
    x, y = rng.uniform(-20, 20, 2)
    eps = rng.uniform(1e-7, 1e-5)
    cases.append(Case(f"theta just above -pi (-pi + {eps:.1e}) at ({x:.2f}, {y:.2f})", (x, y, -PI + eps)))
    x, y = rng.uniform(-5, 5, 2)
    th = rng.uniform(0.3, 1.5)
    cases.append(Case(f"theta = {th:.3f} rad (a reading in degrees would be a tiny turn) at ({x:.2f}, {y:.2f})",
                      (x, y, th)))
    x, y = rng.uniform(-10, 10, 2)
    th = rng.uniform(2 * PI + 0.3, 4 * PI - 0.3) * rng.choice([-1.0, 1.0])
    cases.append(Case(f"a heading beyond 2*pi in magnitude ({th:.3f} rad) at ({x:.2f}, {y:.2f})", (x, y, th),
                      rule="any real value (not only (-pi, pi])"))
    for _ in range(6):
        x, y = rng.uniform(-100, 100, 2)
        th = rng.uniform(-PI, PI)
        cases.append(Case(f"a random pose ({x:.2f}, {y:.2f}, {th:.3f})", (x, y, th)))
    return cases


def _inv_hidden(rng):
    axis = _unit(rng)
    cases = [Case(f"a (4,4) half turn (exactly pi) about the axis {_vec(axis, 3)} without translation: "
                  f"a symmetric R, the pose is its own inverse", (g.se3(g.so3_exp(PI * axis)),))]
    x, y = rng.uniform(-10, 10, 2)
    cases.append(Case(f"a (3,3) pose with the identity rotation (heading 0) at ({x:.2f}, {y:.2f})",
                      (g.se2(x, y, 0.0),)))
    t = rng.uniform(-5, 5, 3)
    cases.append(Case(f"a (4,4) rotation of 180 deg about x with the translation {_vec(t)}",
                      (g.se3(g.rot_x(PI), t),)))
    for i in range(4):
        cases.append(Case(f"a random (4,4) pose #{i + 1}", (_random_pose(rng, 4, 50.0),)))
        cases.append(Case(f"a random (3,3) planar pose #{i + 1}", (_random_pose(rng, 3, 50.0),)))
    return cases


def _rpy_hidden(rng):
    sign = rng.choice([-1.0, 1.0])
    roll = sign * rng.uniform(0.3, 3.0)
    pitch = rng.choice([-1.0, 1.0]) * rng.uniform(0.3, 1.4)
    cases = [Case(f"roll only: {np.degrees(roll):.1f} deg", (roll, 0.0, 0.0)),
             Case(f"pitch only: {np.degrees(pitch):.1f} deg", (0.0, pitch, 0.0))]
    r, y = rng.uniform(-PI, PI, 2)
    cases.append(Case(f"pitch = pi/2 (gimbal lock) with roll {r:.3f} and yaw {y:.3f}", (r, PI / 2, y)))
    e1, e2 = rng.uniform(1e-4, 1e-2, 2)
    p = rng.uniform(-1.2, 1.2)
    cases.append(Case(f"angles near pi: roll = pi - {e1:.1e}, pitch = {p:.3f}, yaw = -pi + {e2:.1e}",
                      (PI - e1, p, -PI + e2)))
    for _ in range(5):
        r, y = rng.uniform(-PI, PI, 2)
        p = rng.uniform(-PI / 2, PI / 2)
        cases.append(Case(f"random angles roll={r:.3f}, pitch={p:.3f}, yaw={y:.3f}", (r, p, y)))
    return cases


def _m2r_hidden(rng):
    cases = []
    r, p, y = rng.uniform(-3.05, -2.6), rng.uniform(-1.0, 1.0), rng.uniform(-PI, PI)
    cases.append(Case(f"roll = {r:.3f} rad (close to -pi), pitch {p:.3f}, yaw {y:.3f}", (g.rpy_to_matrix(r, p, y),)))
    r, p = rng.uniform(-PI, PI), rng.uniform(-1.2, 1.2)
    cases.append(Case(f"yaw exactly pi (pi and -pi are the same angle), roll {r:.3f}, pitch {p:.3f}",
                      (g.rpy_to_matrix(r, p, PI),)))
    r, p, y = rng.uniform(-PI, PI), rng.uniform(-1.4, -0.9), rng.uniform(-3.0, -1.8)
    cases.append(Case(f"pitch {p:.3f} rad, yaw {y:.3f} (past -pi/2: atan would fold it back), roll {r:.3f}",
                      (g.rpy_to_matrix(r, p, y),)))
    for pitch in (-PI / 2, PI / 2):     # the matrix as measured at the lock: cos(pitch) terms exactly 0
        r, y = rng.uniform(-PI, PI, 2)
        cases.append(_gimbal_case(pitch, r, y, snap=True))
        cases[-1].rule = "at gimbal lock (cos(pitch) = 0) roll = 0"
    sign = rng.choice([-1.0, 1.0])
    eps = rng.uniform(5e-5, 5e-4)
    r, y = rng.uniform(-PI, PI, 2)
    cases.append(Case(f"pitch just away from the lock ({'-pi/2 +' if sign < 0 else 'pi/2 -'} {eps:.1e}), "
                      f"roll {r:.3f}, yaw {y:.3f}", (g.rpy_to_matrix(r, sign * (PI / 2 - eps), y),)))
    for _ in range(5):
        r, y = rng.uniform(-PI, PI, 2)
        p = rng.uniform(-1.4, 1.4)
        cases.append(Case(f"random angles ({r:.3f}, {p:.3f}, {y:.3f})", (g.rpy_to_matrix(r, p, y),)))
    return cases


def _q2m_hidden(rng):
    axis = _unit(rng)
    half = np.concatenate([[0.0], axis])
    cases = [Case(f"180 deg about the axis {_vec(axis, 3)}: w = 0, q = {np.round(half, 3).tolist()}", (half,))]
    q = _unit(rng, 4)
    q[0] = -max(abs(q[0]), 0.2)
    q /= np.linalg.norm(q)
    cases.append(Case(f"a quaternion with negative w (q and -q are the same rotation): {np.round(q, 3).tolist()}",
                      (q,)))
    norm = rng.uniform(2.0, 6.0)
    q = norm * _unit(rng, 4)
    cases.append(Case(f"a non-unit quaternion of norm {norm:.2f}", (q,), rule="any norm > 0"))
    q = [round(float(v), 3) for v in rng.uniform(-1, 1, 4)]
    if max(abs(v) for v in q) < 0.1:
        q[0] = 0.5
    cases.append(Case(f"a quaternion given as a Python list {q}", (q,), rule="(4,) array-like"))
    for _ in range(5):
        q = rng.normal(size=4) * rng.uniform(0.2, 5.0)
        cases.append(Case(f"a random non-unit quaternion {np.round(q, 3).tolist()}", (q,)))
    cases.append(Case("the zero quaternion (no rotation: invalid input)", (np.zeros(4),), raises=ValueError,
                      rule="raises: ValueError if |q| = 0"))
    return cases


def _rpe_hidden(rng):
    n = int(rng.integers(12, 19))
    gt = _trajectory(rng, n)
    est = _perturb(rng, gt, 0.1, 0.05)
    n2 = int(rng.integers(10, 15))
    gt2 = _trajectory(rng, n2, size=3)
    est2 = _perturb(rng, gt2, 0.1, 0.05)
    turning = _trajectory(rng, 10, step=2.0)
    rot_err = turning.copy()
    drift = rng.uniform(0.02, 0.08) * rng.choice([-1.0, 1.0])
    for i in range(len(rot_err)):
        rot_err[i] = rot_err[i] @ g.se3(g.rot_z(drift * i))
    d = int(rng.integers(3, 7))
    d2 = int(rng.integers(2, 5))
    return [
        Case(f"a noisy estimate of {n} poses, delta = 1", (gt, est)),
        Case(f"the same, delta = {d}", (gt, est), {"delta": d}),
        Case(f"planar (3,3) poses ({n2} of them), delta = 1", (gt2, est2)),
        Case(f"planar (3,3) poses, delta = {d2}", (gt2, est2), {"delta": d2}),
        Case(f"an estimate whose heading drifts by {drift:.3f} rad per frame (the frame order of the deltas "
             f"matters)", (turning, rot_err)),
        Case(f"delta as large as the trajectory allows (N - 1 = {n - 1}): a single error",
             (gt, est), {"delta": n - 1}, rule="returns: (N-delta,) array"),
    ]


HIDDEN = {
    'm00.se2': {'hidden': _se2_hidden},
    'm00.invert_pose': {'hidden': _inv_hidden},
    'm00.rpy_to_matrix': {'hidden': _rpy_hidden},
    'm00.matrix_to_rpy': {'hidden': _m2r_hidden},
    'm00.quat_to_matrix': {'hidden': _q2m_hidden},
    'm00.relative_pose_error': {'hidden': _rpe_hidden},
}
