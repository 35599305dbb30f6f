"""Hidden cases of module m05 (instructor side; see odolib.grading.hidden)."""

from __future__ import annotations

import numpy as np
from odolib import consistency
from odolib.grading.core import Case
from odolib.grading.hidden import GRADED_BASIC
from odolib.grading.exercises.m05 import (FUSION_DEFAULTS, NEES_MIN_INSIDE, NEES_PROBABILITY, PI, _compare_state, _compare_update_precise, _cv_model, _drive, ekf_case, _errors, _fd_verify, _format_problem, _q_from_rpy, _reference_stats, _spd)


# The words of the stubs' docstrings that state what the cases check (tests/test_fair_specification.py).
KFP_RAISES = "raises: ValueError for shapes that do not fit"
KFU_RAISES = "raises: ValueError for shapes that do not fit"
INPUTS = "arrays or Python lists"
UNI_RAISES = "raises: ValueError if x is not (3,) or u not (2,)"
UNI_TINY = "no loss of digits for tiny omega"
UNI_UNWRAPPED = "theta = theta + omega dt, not wrapped"
JAC_ZERO = "exact also at omega = 0"
MW_NORM = "(any norm > 0)"
MW_UNIT = "(any unit; +g upwards at rest)"
MW_FREE_FALL = "accel = 0 (free fall): the gyro step only"
NIS_RAISES = "raises: ValueError if the shapes do not fit or S is not positive definite"
NIS_SCALAR = "or a number for m = 1"


def _r(values, digits: int = 2):
    """Drawn numbers rounded, so that a description states them exactly."""
    return np.round(np.asarray(values, dtype=float), digits)


def _rot2(th: float) -> np.ndarray:
    return np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])


# ================================================================================ kf_predict

def _kfp_hidden(rng):
    th = float(rng.choice([-1.0, 1.0]) * round(rng.uniform(0.25, 1.2), 2))
    P_aniso = np.diag([rng.uniform(2.0, 6.0), rng.uniform(0.1, 0.5)])      # F P Fᵀ ≠ Fᵀ P F
    dt0, dt1 = (float(round(v, 2)) for v in rng.uniform(0.05, 0.5, 2))
    F0, _ = _cv_model(dt0)
    F1, Q1 = _cv_model(dt1)
    a, b = rng.uniform(0.2, 1.0, 2)
    c = rng.choice([-1.0, 1.0]) * rng.uniform(0.3, 0.8) * np.sqrt(a * b)
    x_l = _r(rng.normal(size=2)).tolist()
    P_l = _r(_spd(rng, 2, 0.5), 3).tolist()
    F_l = _r(np.eye(2) + rng.normal(size=(2, 2)) * 0.5).tolist()
    Q_l = np.diag(_r(rng.uniform(0.01, 0.2, 2), 3)).tolist()
    return [
        Case(f"a rotation by {th:.2f} rad as F (F ≠ Fᵀ): P must become F P Fᵀ, not Fᵀ P F",
             (rng.normal(size=2) * 2, P_aniso, _rot2(th), rng.uniform(0.005, 0.05) * np.eye(2))),
        Case(f"no process noise (Q = 0): the prediction only moves P by F (constant velocity, dt = {dt0:.2f} s)",
             (rng.normal(size=2) * 2, _spd(rng, 2, 0.3), F0, np.zeros((2, 2)))),
        Case(f"correlated prior covariance, constant velocity, dt = {dt1:.2f} s",
             (rng.normal(size=2) * 3, np.array([[a, c], [c, b]]), F1, Q1)),
        Case("a random 6-state model", (rng.normal(size=6), _spd(rng, 6), rng.normal(size=(6, 6)), _spd(rng, 6, 0.05))),
        Case("the inputs as Python lists", (x_l, P_l, F_l, Q_l), rule=INPUTS),
        Case("invalid: F is (3,3) for a 2-state x", (np.zeros(2), np.eye(2), np.eye(3), np.eye(2)), raises=ValueError,
             rule=KFP_RAISES),
    ]


# ================================================================================= kf_update

def _joseph_trap(rng):
    """A state of variance 1e8 measured with R = 1e-6: drawn until the short form (I − KH)P,
    symmetrised, misses the Joseph form's P by more than the check's 0.1 %."""
    from odolib import filters
    from odolib.grading.exercises.m05 import _short_form
    for _ in range(100):
        p11 = rng.uniform(0.5, 2.0)
        c = rng.choice([-1.0, 1.0]) * rng.uniform(0.2, 0.7) * np.sqrt(1e8 * p11)
        args = (rng.normal(size=2) * 3, np.array([[1e8, c], [c, p11]]), np.array([rng.uniform(-20.0, 20.0)]),
                np.array([[1.0, 0.0]]), np.array([[1e-6]]))
        x_s, P_s = _short_form(*args)
        if _compare_update_precise((x_s, 0.5 * (P_s + P_s.T)), filters.kf_update(*args)) is not None:
            return args
    raise RuntimeError("no ill-conditioned update drawn")


def _kfu_hidden(rng):
    B = rng.normal(size=(3, 3))
    P3 = B @ B.T + 0.5 * np.eye(3)
    C = rng.normal(size=(3, 3)) * 0.3
    R3 = C @ C.T + 0.2 * np.eye(3)
    pose = np.array([*rng.uniform(-50.0, 50.0, 2), rng.uniform(-PI, PI)])
    sp, sth, sg = rng.uniform(1.0, 3.0), rng.uniform(0.05, 0.2), float(round(rng.uniform(1.0, 2.5), 2))
    x2, H2 = rng.normal(size=2) * 2, _r(rng.uniform(-2.0, 2.0, (1, 2)))
    return [
        Case("a very uncertain state (variance 1e8) measured very precisely (R = 1e-6): the short form "
             "(I − KH)P loses digits here, the Joseph form does not", _joseph_trap(rng), compare=_compare_update_precise),
        Case("a 3-D measurement of a 3-state filter with correlated noise R",
             (rng.normal(size=3), P3, rng.normal(size=3), np.eye(3) + 0.1 * rng.normal(size=(3, 3)), R3)),
        Case(f"GNSS-like: a planar pose [x, y, θ] measured in x and y only (σ = {sg:.2f} m)",
             (pose, np.diag([sp**2, sp**2, sth**2]), pose[:2] + sg * rng.normal(size=2),
              np.array([[1.0, 0, 0], [0, 1.0, 0]]), sg**2 * np.eye(2))),
        Case("a measurement that agrees with the prediction (z = H x): x stays, P still shrinks",
             (x2, np.diag(rng.uniform(0.5, 2.0, 2)), H2 @ x2, H2, np.array([[rng.uniform(0.05, 0.5)]]))),
        Case("the inputs as Python lists", (_r(rng.normal(size=2)).tolist(), np.diag(_r(rng.uniform(0.5, 2.0, 2))).tolist(),
                                            _r(rng.normal(size=1)).tolist(), [[1.0, 0.0]],
                                            [[float(round(rng.uniform(0.05, 0.5), 2))]]), rule=INPUTS),
        Case("invalid: H has 3 columns for a 2-state x",
             (np.zeros(2), np.eye(2), np.zeros(1), np.ones((1, 3)), np.eye(1)), raises=ValueError, rule=KFU_RAISES),
    ]


# ============================================================================ unicycle_model

def _thresholded(x, u, dt, limit: float = 1e-6):
    """The arc formula with the straight line below |ω| < 1e-6 rad/s (as the notebook suggests)."""
    from odolib.grading.exercises.m05 import _uni_arc, _uni_euler
    return _uni_euler(x, u, dt) if abs(u[1]) < limit else _uni_arc(x, u, dt)


def _tiny_omega(rng, omega: float, speed, step, spread: float):
    """x, u, dt with ω = omega, drawn until the plain arc formula misses the exact step and the
    straight line below |ω| < 1e-6 hits it (the case is about the loss of digits)."""
    from odolib import motion_models
    from odolib.grading.exercises.m05 import _uni_arc
    for _ in range(200):
        x = np.array([*rng.uniform(-spread, spread, 2), rng.choice([-1.0, 1.0]) * rng.uniform(0.3, 3.0)])
        u = np.array([float(rng.choice([-1.0, 1.0]) * round(rng.uniform(*speed), 1)), omega])
        dt = float(round(rng.uniform(*step), 3))
        exact = motion_models.unicycle_model(x, u, dt)
        if _compare_state(_uni_arc(x, u, dt), exact) is not None and _compare_state(_thresholded(x, u, dt), exact) is None:
            return x, u, dt
    raise RuntimeError("no tiny-ω case drawn")


def _uni_hidden(rng):
    x1, u1, dt1 = _tiny_omega(rng, 1e-12, (5.0, 20.0), (0.5, 2.0), 5.0)
    x2, u2, dt2 = _tiny_omega(rng, 1e-7, (20.0, 30.0), (0.01, 0.02), 2.0)
    v3, dt3 = float(round(rng.uniform(1.0, 5.0), 1)), float(round(rng.uniform(0.5, 2.0), 2))
    w3 = float(rng.choice([-1.0, 1.0])) * 2 * PI / dt3
    th4 = float(rng.choice([-1.0, 1.0]) * round(rng.uniform(7.0, 15.0), 2))
    dt4 = float(round(rng.uniform(2.0, 4.0), 1))
    v6, dt6 = float(round(-rng.uniform(0.5, 3.0), 1)), float(round(rng.uniform(0.2, 1.0), 2))
    return [
        Case(f"nearly straight: ω = 1e-12 rad/s at v = {u1[0]:.1f} m/s for {dt1:.3f} s (v/ω · (sin θ⁺ − sin θ) "
             f"divides rounding noise by ω)", (x1, u1, dt1), rule=UNI_TINY),
        Case(f"ω = 1e-7 rad/s at {u2[0]:.1f} m/s for {1000 * dt2:.0f} ms (the arc formula still loses digits)",
             (x2, u2, dt2), rule=UNI_TINY),
        Case(f"a full circle in one step: ω dt = {'' if w3 > 0 else '−'}2π (v = {v3:.1f} m/s, dt = {dt3:.2f} s) brings "
             f"the vehicle back to its start", (rng.uniform(-5.0, 5.0, 3), np.array([v3, w3]), dt3)),
        Case(f"a heading of {th4:.2f} rad (not wrapped) and a long step ({dt4:.1f} s)",
             (np.array([*rng.uniform(-5.0, 5.0, 2), th4]), np.array([rng.uniform(0.5, 3.0), rng.uniform(-1.0, 1.0)]), dt4),
             rule=UNI_UNWRAPPED),
        Case("dt = 0: the state does not change", (rng.uniform(-5.0, 5.0, 3), rng.normal(size=2) * [3, 1], 0.0)),
        Case(f"straight backwards (v = {v6:.1f} m/s, ω = 0) for {dt6:.2f} s",
             (rng.uniform(-5.0, 5.0, 3), np.array([v6, 0.0]), dt6)),
        Case("a random state and input", (rng.normal(size=3) * [5, 5, 2], rng.normal(size=2) * [3, 1], 0.1)),
        Case("the inputs as Python lists", (_r(rng.normal(size=3) * [5, 5, 2]).tolist(), _r(rng.normal(size=2) * [3, 1]).tolist(),
                                            float(round(rng.uniform(0.05, 1.0), 2))), rule=INPUTS),
        Case("invalid: x has two entries instead of [x, y, θ]", (np.zeros(2), np.array([1.0, 0.0]), 0.1), raises=ValueError,
             rule=UNI_RAISES),
    ]


# ========================================================================= unicycle_jacobian

def _jac_hidden(rng):
    cases = []
    for i in range(3):
        x = rng.normal(size=3) * [4, 4, 2]
        u = rng.normal(size=2) * [3, 1.5]
        dt = float(rng.uniform(0.05, 1.0))
        cases.append(Case(f"random state and input #{i + 1}, checked against central finite differences",
                          (x, u, dt), verify=_fd_verify(x, u, dt)))
    x0 = np.array([*rng.uniform(-5.0, 5.0, 2), PI / 2])
    u0 = np.array([float(round(rng.uniform(0.5, 5.0), 1)), 0.0])
    dt0 = float(round(rng.uniform(0.2, 1.5), 2))
    v1, dt1 = float(rng.choice([-1.0, 1.0]) * round(rng.uniform(10.0, 20.0), 1)), float(round(rng.uniform(0.3, 1.0), 2))
    v2, w2, dt2 = (float(round(-rng.uniform(1.0, 3.0), 1)), float(round(-rng.uniform(2.0, 4.0), 1)),
                   float(round(rng.uniform(0.15, 0.4), 2)))
    cases += [
        Case(f"ω = 0 at heading π/2 (v = {u0[0]:.1f} m/s, dt = {dt0:.2f} s), checked against central finite "
             f"differences", (x0, u0, dt0), verify=_fd_verify(x0, u0, dt0), rule=JAC_ZERO),
        Case(f"ω = 1e-9 rad/s at {v1:.1f} m/s for {dt1:.2f} s (terms like v/ω² lose all digits)",
             (rng.uniform(-5.0, 5.0, 3), np.array([v1, 1e-9]), dt1)),
        Case(f"a fast turn backwards: v = {v2:.1f} m/s, ω = {w2:.1f} rad/s, dt = {dt2:.2f} s",
             (rng.uniform(-5.0, 5.0, 3), np.array([v2, w2]), dt2)),
        Case("dt = 0: F_x = I, F_u = 0", (rng.uniform(-5.0, 5.0, 3), rng.normal(size=2) * [3, 1], 0.0)),
        Case("the inputs as Python lists", (_r(rng.normal(size=3)).tolist(), _r(rng.normal(size=2) * [3, 1]).tolist(),
                                            float(round(rng.uniform(0.05, 1.0), 2))), rule=INPUTS),
    ]
    return cases


# =========================================================================== madgwick_update

def _gravity_in_body(q) -> np.ndarray:
    """The direction of +g (up) in the body frame for the orientation q (R_w_b)."""
    from odolib.geometry import quat_to_matrix
    return quat_to_matrix(q).T @ np.array([0.0, 0.0, 1.0])


def _mw_hidden(rng):
    norm = float(round(rng.uniform(1.5, 3.0), 2))
    q_g = _q_from_rpy(*rng.uniform(-0.6, 0.6, 2), rng.uniform(-PI, PI))
    q_up = _q_from_rpy(PI - rng.choice([-1.0, 1.0]) * rng.uniform(0.02, 0.1), rng.uniform(-0.05, 0.05),
                       rng.uniform(-PI, PI))
    return [
        Case(f"a quaternion that is not normalised (norm {norm:.2f}): normalise it first",
             (norm * _q_from_rpy(*rng.uniform(-0.5, 0.5, 3)), rng.normal(size=3) * 0.2,
              rng.normal(size=3) * 0.5 + [0, 0, 9.7], 0.01), {"beta": 0.05}, rule=MW_NORM),
        Case("the accelerometer in g instead of m/s² (only its direction matters)",
             (q_g, rng.normal(size=3) * 0.2, _gravity_in_body(_q_from_rpy(*rng.uniform(-0.7, 0.7, 3))) * rng.uniform(0.9, 1.1),
              0.01), {"beta": 0.1}, rule=MW_UNIT),
        Case("free fall: accel = 0, no gravity direction to correct with (the gyro step only)",
             (_q_from_rpy(*rng.uniform(-1.0, 1.0, 3)), rng.normal(size=3) * 0.5, np.zeros(3),
              float(round(rng.uniform(0.005, 0.05), 3))), {"beta": 0.1}, rule=MW_FREE_FALL),
        Case("upside down (roll = π): the accelerometer reads −g along z",
             (q_up, rng.normal(size=3) * 0.1, np.array([*rng.normal(size=2) * 0.2, -9.81]), 0.01), {"beta": 0.2}),
        Case("a large gain (beta = 2.5) and a long step (0.1 s)",
             (_q_from_rpy(*rng.uniform(-0.8, 0.8, 2), rng.uniform(-PI, PI)), rng.normal(size=3) * 0.6,
              rng.normal(size=3) * 2.0 + [0, 0, 9.0], 0.1), {"beta": 2.5}),
        Case("a fast rotation about x (3 rad/s) from an arbitrary orientation",
             (_q_from_rpy(*rng.uniform(-2, 2, 3)), np.array([3.0, 0.0, 0.0]), rng.normal(size=3) * 2 + [0, 0, 9.81], 0.005),
             {"beta": 0.033}),
        Case("the inputs as Python lists", (_r(2 * _q_from_rpy(*rng.uniform(-1.0, 1.0, 3)), 3).tolist(),
                                            _r(rng.normal(size=3) * 0.3).tolist(), _r(rng.normal(size=3) * 0.3 + [0, 0, 9.8]).tolist(),
                                            0.01), {"beta": 0.041}, rule=INPUTS),
    ]


# ======================================================================================= nis

def _nis_hidden(rng):
    A = rng.normal(size=(3, 3))
    y, S = float(rng.choice([-1.0, 1.0]) * round(rng.uniform(0.2, 2.0), 2)), float(round(rng.uniform(0.1, 2.0), 2))
    off, sigma = float(round(rng.uniform(12.0, 25.0), 1)), float(round(rng.uniform(1.0, 2.0), 2))
    ang = rng.uniform(-PI, PI)
    outlier = off * np.array([np.cos(ang), np.sin(ang)])
    M = rng.normal(size=(2, 2)) * 0.3
    return [
        Case("a 3-D innovation with a random covariance", (rng.normal(size=3), A @ A.T + 0.3 * np.eye(3))),
        Case(f"scalars: innovation {y:g}, S = {S:g}", (y, S), rule=NIS_SCALAR),
        Case(f"a GNSS outlier: {off:.1f} m off with σ = {sigma:.2f} m (ν = {off**2 / sigma**2:.0f} ≫ the 99.9 % gate "
             f"of 13.8)", (outlier, sigma**2 * np.eye(2))),
        Case("the inputs as Python lists", (_r(rng.normal(size=2)).tolist(), _r(M @ M.T + 0.5 * np.eye(2), 3).tolist()),
             rule=INPUTS),
        Case("invalid: S is not positive definite", (np.array([1.0, 1.0]), np.array([[1.0, 2.0], [2.0, 1.0]])),
             raises=ValueError, rule=NIS_RAISES),
        Case("invalid: a 2-D innovation with a (3,3) S", (np.zeros(2), np.eye(3)), raises=ValueError, rule=NIS_RAISES),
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
