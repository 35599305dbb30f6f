"""Hidden cases of module m05 (instructor side; see odolib.grading.hidden)."""

from __future__ import annotations

import numpy as np
from odolib import consistency
from odolib.grading.core import Case
from odolib.grading.hidden import GRADED_BASIC
from odolib.grading.exercises.m05 import (FUSION_DEFAULTS, NEES_MIN_INSIDE, NEES_PROBABILITY, PI, _compare_update_precise, _cv_model, _drive, ekf_case, _errors, _fd_verify, _format_problem, _q_from_rpy, _reference_stats, _spd)


def _kfp_hidden(rng):
    th = 0.3
    Frot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    F, Q = _cv_model(0.1)
    return [
        Case("a rotation as F (F ≠ Fᵀ): P must become F P Fᵀ, not Fᵀ P F",
             (np.array([1.0, 0.0]), np.diag([4.0, 0.25]), Frot, 0.01 * np.eye(2))),
        Case("no process noise (Q = 0): the prediction only moves P by F",
             (np.array([0.5, -1.0]), np.diag([0.3, 0.2]), F, np.zeros((2, 2)))),
        Case("correlated prior covariance, constant velocity, dt = 0.1 s",
             (np.array([3.0, 1.0]), np.array([[0.5, 0.2], [0.2, 0.3]]), F, Q)),
        Case("a random 6-state model", (rng.normal(size=6), _spd(rng, 6), rng.normal(size=(6, 6)), _spd(rng, 6, 0.05))),
        Case("the inputs as Python lists", ([1.0, 2.0], [[1.0, 0.1], [0.1, 2.0]], [[1.0, 1.0], [0.0, 1.0]],
                                            [[0.1, 0.0], [0.0, 0.1]])),
        Case("invalid: F is (3,3) for a 2-state x", (np.zeros(2), np.eye(2), np.eye(3), np.eye(2)), raises=ValueError),
    ]


def _kfu_hidden(rng):
    B = rng.normal(size=(3, 3))
    P3 = B @ B.T + 0.5 * np.eye(3)
    return [
        Case("a very uncertain state (variance 1e8) measured very precisely (R = 1e-6): the short form "
             "(I − KH)P loses digits here, the Joseph form does not",
             (np.zeros(2), np.array([[1e8, 5e3], [5e3, 1.0]]), np.array([3.0]), np.array([[1.0, 0.0]]),
              np.array([[1e-6]])), compare=_compare_update_precise),
        Case("a 3-D measurement of a 3-state filter with correlated noise R",
             (rng.normal(size=3), P3, rng.normal(size=3), np.eye(3) + 0.1 * rng.normal(size=(3, 3)),
              np.array([[0.5, 0.1, 0.0], [0.1, 0.4, 0.05], [0.0, 0.05, 0.3]]))),
        Case("GNSS-like: a planar pose [x, y, θ] measured in x and y only",
             (np.array([10.0, 5.0, 0.3]), np.diag([4.0, 4.0, 0.01]), np.array([11.0, 4.0]),
              np.array([[1.0, 0, 0], [0, 1.0, 0]]), 2.25 * np.eye(2))),
        Case("a measurement that agrees with the prediction (z = H x): x stays, P still shrinks",
             (np.array([1.0, 2.0]), np.diag([1.0, 1.0]), np.array([3.0]), np.array([[1.0, 1.0]]),
              np.array([[0.2]]))),
        Case("the inputs as Python lists", ([0.0, 1.0], [[1.0, 0.0], [0.0, 1.0]], [0.5], [[1.0, 0.0]], [[0.1]])),
        Case("invalid: H has 3 columns for a 2-state x",
             (np.zeros(2), np.eye(2), np.zeros(1), np.ones((1, 3)), np.eye(1)), raises=ValueError),
    ]


def _uni_hidden(rng):
    return [
        Case("nearly straight: ω = 1e-12 rad/s (v/ω · (sin θ⁺ − sin θ) divides rounding noise by ω)",
             (np.array([0.0, 0.0, 1.0]), np.array([10.0, 1e-12]), 1.0)),
        Case("ω = 1e-7 rad/s at 20 m/s for 2 s (the arc formula still loses digits)",
             (np.array([5.0, 5.0, -2.0]), np.array([20.0, 1e-7]), 2.0)),
        Case("a full circle in one step: ω dt = 2π brings the vehicle back to its start",
             (np.array([1.0, 1.0, 0.5]), np.array([3.0, 2 * PI]), 1.0)),
        Case("a heading of 10 rad (not wrapped) and a long step", (np.array([0.0, 0.0, 10.0]), np.array([1.0, 0.5]), 3.0)),
        Case("dt = 0: the state does not change", (np.array([1.0, 2.0, 3.0]), np.array([5.0, 1.0]), 0.0)),
        Case("straight backwards (v < 0, ω = 0)", (np.array([0.0, 1.0, -0.5]), np.array([-2.0, 0.0]), 0.7)),
        Case("a random state and input", (rng.normal(size=3) * [5, 5, 2], rng.normal(size=2) * [3, 1], 0.1)),
        Case("the inputs as Python lists", ([0.0, 0.0, 0.0], [1.0, 0.2], 0.5)),
        Case("invalid: x has two entries instead of [x, y, θ]", (np.zeros(2), np.array([1.0, 0.0]), 0.1), raises=ValueError),
    ]


def _jac_hidden(rng):
    cases = []
    for i in range(3):
        x = rng.normal(size=3) * [4, 4, 2]
        u = rng.normal(size=2) * [3, 1.5]
        dt = float(rng.uniform(0.05, 1.0))
        cases.append(Case(f"random state and input #{i + 1}, checked against central finite differences",
                          (x, u, dt), verify=_fd_verify(x, u, dt)))
    cases += [
        Case("ω = 0 at heading π/2, checked against central finite differences",
             (np.array([1.0, 1.0, PI / 2]), np.array([1.0, 0.0]), 1.0),
             verify=_fd_verify(np.array([1.0, 1.0, PI / 2]), np.array([1.0, 0.0]), 1.0)),
        Case("ω = 1e-9 rad/s at 15 m/s (terms like v/ω² lose all digits)",
             (np.array([0.0, 0.0, 0.3]), np.array([15.0, 1e-9]), 0.5)),
        Case("a fast turn backwards: v = -2 m/s, ω = -3 rad/s, dt = 0.25 s",
             (np.array([5.0, 1.0, 4.0]), np.array([-2.0, -3.0]), 0.25)),
        Case("dt = 0: F_x = I, F_u = 0", (np.array([1.0, 2.0, 3.0]), np.array([1.0, 1.0]), 0.0)),
        Case("the inputs as Python lists", ([0.5, 0.5, 0.5], [1.0, 0.5], 0.2)),
    ]
    return cases


def _mw_hidden(rng):
    return [
        Case("a quaternion that is not normalised (norm 2): normalise it first",
             (2 * _q_from_rpy(0.1, 0.2, 0.3), np.array([0.1, 0.0, -0.2]), np.array([0.5, -0.3, 9.7]), 0.01), {"beta": 0.05}),
        Case("the accelerometer in g instead of m/s² (only its direction matters)",
             (_q_from_rpy(-0.3, 0.1, 1.0), np.array([0.2, 0.1, 0.0]), np.array([0.02, 0.03, 1.0]), 0.01), {"beta": 0.1}),
        Case("free fall: accel = 0, no gravity direction to correct with (the gyro step only)",
             (_q_from_rpy(0.1, 0.0, 0.0), np.array([0.0, 0.3, 0.0]), np.zeros(3), 0.02), {"beta": 0.1}),
        Case("upside down (roll = π): the accelerometer reads −g along z",
             (_q_from_rpy(PI - 0.05, 0.0, 0.0), np.array([0.0, 0.0, 0.1]), np.array([0.0, 0.0, -9.81]), 0.01), {"beta": 0.2}),
        Case("a large gain (beta = 2.5) and a long step (0.1 s)",
             (_q_from_rpy(0.4, -0.3, 2.0), np.array([0.3, -0.5, 0.8]), np.array([1.0, 2.0, 9.0]), 0.1), {"beta": 2.5}),
        Case("a fast rotation about x (3 rad/s) from an arbitrary orientation",
             (_q_from_rpy(*rng.uniform(-2, 2, 3)), np.array([3.0, 0.0, 0.0]), rng.normal(size=3) * 2 + [0, 0, 9.81], 0.005),
             {"beta": 0.033}),
        Case("the inputs as Python lists", ([1.0, 0.0, 0.0, 0.0], [0.1, 0.2, 0.3], [0.1, 0.0, 9.8], 0.01), {"beta": 0.041}),
    ]


def _nis_hidden(rng):
    A = rng.normal(size=(3, 3))
    return [
        Case("a 3-D innovation with a random covariance", (rng.normal(size=3), A @ A.T + 0.3 * np.eye(3))),
        Case("scalars: innovation 0.5, S = 0.25", (0.5, 0.25)),
        Case("a GNSS outlier: 15 m off with σ = 1.5 m (ν ≫ the 99.9 % gate of 13.8)",
             (np.array([15.0, -3.0]), 2.25 * np.eye(2))),
        Case("the inputs as Python lists", ([0.3, 0.4], [[0.5, 0.1], [0.1, 0.5]])),
        Case("invalid: S is not positive definite", (np.array([1.0, 1.0]), np.array([[1.0, 2.0], [2.0, 1.0]])),
             raises=ValueError),
        Case("invalid: a 2-D innovation with a (3,3) S", (np.zeros(2), np.eye(3)), raises=ValueError),
    ]


def _ekf_hidden(rng):
    cases = []
    for i in range(4):  # drives of this student's own; fixes between wheel epochs in two of them
        seed = int(rng.integers(10**6, 10**9))
        offset = float(rng.uniform(0.004, 0.016)) if i % 2 else 0.0
        words = "fixes between the wheel epochs" if offset else "fixes at wheel epochs"
        cases.append(ekf_case(seed, f"held-back drive #{i + 3} ({words}): accuracy against the ground truth",
                              offset))
    return cases


def _ekf_graded_basic(rng):
    """The visible cell when graded: two drives of this student's own, the second with fixes
    between the wheel epochs, as in the public cases."""
    first, second = (int(s) for s in rng.integers(10**6, 10**9, size=2))
    return [ekf_case(first, "held-back drive #1 (60 s, GNSS 5 Hz with outliers and a 10 s outage): output "
                            "format, start at pose0, and the mean position and heading errors"),
            ekf_case(second, "held-back drive #2, GNSS fixes between the wheel epochs (asynchronous)",
                     float(rng.uniform(0.004, 0.016)))]


def _ekf_consistency(rng):
    seeds = [int(s) for s in rng.integers(10**6, 10**9, size=8)]
    collected: dict[int, np.ndarray] = {}

    def per_run(seed, last):
        def verify(got):
            run = _drive(seed)
            problem = _format_problem(got, run)
            if problem:
                return problem
            t, X, P = (np.asarray(v, dtype=float) for v in got)
            _, _, err = _errors(run, (t, X, P))
            ne = consistency.nees_series(err, 0.5 * (P + np.transpose(P, (0, 2, 1))))
            collected[seed] = ne
            ref = _reference_stats(seed)
            if ne.mean() > max(20.0, 5.0 * ref["nees"].mean()):
                return (f"the NEES of this run averages {ne.mean():.1f} (a consistent 3-state filter: about 3): "
                        f"your P is far too small for your errors. Is the process noise F_u Q_u F_uᵀ added at "
                        f"every prediction (also the partial ones before a fix)? Is R = σ² I?")
            if not last:
                return None
            missing = [s for s in seeds if s not in collected]
            if missing:
                return f"the Monte Carlo test needs all {len(seeds)} runs; {len(missing)} failed before"
            M = len(seeds)
            mean_ne = np.mean([collected[s] for s in seeds], axis=0)
            lo, hi = consistency.chi2_bounds(3, NEES_PROBABILITY, M)
            inside = float(np.mean((mean_ne >= lo) & (mean_ne <= hi)))
            if inside >= NEES_MIN_INSIDE:
                return None
            above = float(np.mean(mean_ne > hi))
            verdict = ("over-confident (P too small: process noise missing or too small, R too small)"
                       if above > 0.5 * (1 - inside) else
                       "under-confident (P too large: Q or R too large, P0 too large)")
            return (f"the average NEES over the {M} runs lies inside its {100 * NEES_PROBABILITY:.0f} % χ² band "
                    f"[{lo:.2f}, {hi:.2f}] for only {100 * inside:.0f} % of the epochs (required: "
                    f"{100 * NEES_MIN_INSIDE:.0f} %); its time average is {mean_ne.mean():.2f} (3 expected): "
                    f"the filter is {verdict}")
        return verify

    cases = []
    for i, s in enumerate(seeds):
        run = _drive(s)
        last = i == len(seeds) - 1
        desc = (f"Monte Carlo run {i + 1} of {len(seeds)}: NEES of the run"
                + ("; then the average NEES of all runs must lie in its 95 % χ² band" if last else ""))
        cases.append(Case(desc, (run.without_ground_truth(), run.pose0()), dict(FUSION_DEFAULTS),
                          verify=per_run(s, last)))
    return cases


HIDDEN = {
    'm05.kf_predict': {'hidden': _kfp_hidden},
    'm05.kf_update': {'hidden': _kfu_hidden},
    'm05.unicycle_model': {'hidden': _uni_hidden},
    'm05.unicycle_jacobian': {'hidden': _jac_hidden},
    'm05.madgwick_update': {'hidden': _mw_hidden},
    'm05.nis': {'hidden': _nis_hidden},
    'm05.ekf_fusion': {'hidden': _ekf_hidden, 'consistency': _ekf_consistency, GRADED_BASIC: _ekf_graded_basic},
}
