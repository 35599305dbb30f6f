"""The Kalman filter and the extended Kalman filter: predict, update, and a Jacobian checker.

The linear Kalman filter (Kalman 1960) in its five steps, as the forward/backward fusion
paper of the course (Wang et al., Remote Sensing 11(18), 2139, 2019, seed 002) tabulates them
and as *Probabilistic Robotics* (Thrun, Burgard & Fox 2005, Table 3.1) writes them::

    1. predict the state        x⁻ = F x (+ B u)
    2. predict the covariance   P⁻ = F P Fᵀ + Q
    3. the gain                 S = H P⁻ Hᵀ + R,   K = P⁻ Hᵀ S⁻¹
    4. update the state         x⁺ = x⁻ + K (z − H x⁻)
    5. update the covariance    P⁺ = (I − K H) P⁻ (I − K H)ᵀ + K R Kᵀ     (Joseph form)

The Joseph form (Bucy & Joseph 1968; Bar-Shalom, Li & Kirubarajan, *Estimation with
Applications to Tracking and Navigation*, 2001, eq. 5.2.3-18) equals the short form
``(I − K H) P⁻`` for the optimal gain, but it is a sum of two positive semi-definite terms, so
rounding cannot make it indefinite; and it stays right for any gain. The result is symmetrised,
``½ (P + Pᵀ)``, because the products leave rounding asymmetry of the order of 1e-16 |P|.

The extended Kalman filter (EKF) linearises a non-linear motion model ``x⁺ = f(x, u, dt)`` and
measurement model ``z = h(x) + v`` at the current estimate: ``F_x = ∂f/∂x``, ``F_u = ∂f/∂u``,
``H = ∂h/∂x`` (Thrun et al. 2005, Table 3.3). Input noise ``Q_u`` enters as
``F_u Q_u F_uᵀ``. Angles in the innovation are wrapped (``residual=``).

:func:`numerical_jacobian` and :func:`check_jacobian` compare an analytic Jacobian with central
finite differences - the first thing to do after deriving one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .validation import as_array

__all__ = [
    "kf_predict", "kf_update", "innovation", "joseph_update", "symmetrize",
    "UpdateResult", "ekf_update", "update_core", "ekf_predict",
    "numerical_jacobian", "JacobianCheck", "check_jacobian",
]


# --------------------------------------------------------------------------------------------
# Input checks
# --------------------------------------------------------------------------------------------

def _state(x) -> np.ndarray:
    x = as_array("x", x)
    if x.ndim == 2 and x.shape[1] == 1:
        x = x[:, 0]
    if x.ndim != 1 or x.size == 0:
        raise ValueError(f"x: expected a state vector of shape (n,), got shape {x.shape}")
    return x


def _square(name: str, M, n: int) -> np.ndarray:
    M = as_array(name, M)
    if M.ndim == 0 and n == 1:
        M = M.reshape(1, 1)
    if M.shape != (n, n):
        raise ValueError(f"{name}: expected an ({n},{n}) matrix, got shape {M.shape}")
    return M


def _covariance(name: str, M, n: int) -> np.ndarray:
    M = _square(name, M, n)
    scale = max(float(np.abs(M).max()), 1e-300)
    if np.abs(M - M.T).max() > 1e-9 * scale:
        raise ValueError(f"{name}: a covariance must be symmetric (max |{name} - {name}ᵀ| = "
                         f"{np.abs(M - M.T).max():.2g})")
    return M


def _measurement(z, m: int | None = None) -> np.ndarray:
    z = as_array("z", z)
    z = z.reshape(1) if z.ndim == 0 else z
    if z.ndim == 2 and z.shape[1] == 1:
        z = z[:, 0]
    if z.ndim != 1 or (m is not None and z.size != m):
        want = f"({m},)" if m is not None else "(m,)"
        raise ValueError(f"z: expected a measurement vector of shape {want}, got shape {z.shape}")
    return z


def _matrix(name: str, M, rows: int | None, cols: int) -> np.ndarray:
    M = as_array(name, M)
    if M.ndim == 1 and rows == 1 and M.size == cols:
        M = M.reshape(1, cols)
    if M.ndim != 2 or M.shape[1] != cols or (rows is not None and M.shape[0] != rows):
        want = f"({'m' if rows is None else rows},{cols})"
        raise ValueError(f"{name}: expected a {want} matrix, got shape {M.shape}")
    return M


def symmetrize(P) -> np.ndarray:
    """``½ (P + Pᵀ)``: removes the rounding asymmetry of a covariance product."""
    P = np.asarray(P, dtype=float)
    return 0.5 * (P + P.T)


# --------------------------------------------------------------------------------------------
# The linear Kalman filter
# --------------------------------------------------------------------------------------------

def kf_predict(x, P, F, Q, B=None, u=None) -> tuple[np.ndarray, np.ndarray]:
    """Kalman prediction (steps 1 and 2): ``x⁻ = F x + B u``, ``P⁻ = F P Fᵀ + Q``.

    x: (n,) state; P: (n,n) its covariance; F: (n,n) state transition; Q: (n,n) process noise
    covariance of the step; B: (n,k) input matrix and u: (k,) input (optional, both or none).
    Returns (x⁻ (n,), P⁻ (n,n) symmetric).
    """
    x = _state(x)
    n = x.size
    P = _covariance("P", P, n)
    F = _square("F", F, n)
    Q = _covariance("Q", Q, n)
    x_new = F @ x
    if (B is None) != (u is None):
        raise ValueError("B, u: give both the input matrix and the input, or neither")
    if B is not None:
        u = as_array("u", u).reshape(-1)
        B = _matrix("B", B, n, u.size)
        x_new = x_new + B @ u
    return x_new, symmetrize(F @ P @ F.T + Q)


def innovation(x, P, z, H, R) -> tuple[np.ndarray, np.ndarray]:
    """Innovation ``y = z − H x`` and its covariance ``S = H P Hᵀ + R`` (Kalman step 3).

    x: (n,), P: (n,n), z: (m,), H: (m,n), R: (m,m). Returns (y (m,), S (m,m)).
    """
    x = _state(x)
    n = x.size
    P = _covariance("P", P, n)
    z = _measurement(z)
    H = _matrix("H", H, z.size, n)
    R = _covariance("R", R, z.size)
    return z - H @ x, symmetrize(H @ P @ H.T + R)


def joseph_update(P, K, H, R) -> np.ndarray:
    """Covariance update in Joseph form ``(I − K H) P (I − K H)ᵀ + K R Kᵀ``, symmetrised.

    P: (n,n) prior covariance; K: (n,m) gain (any gain, not only the optimal one);
    H: (m,n) measurement matrix; R: (m,m) measurement noise covariance.
    """
    n = P.shape[0]
    A = np.eye(n) - K @ H
    return symmetrize(A @ P @ A.T + K @ R @ K.T)


def kf_update(x, P, z, H, R) -> tuple[np.ndarray, np.ndarray]:
    """Kalman update (steps 3-5) with the Joseph-form covariance.

    x: (n,) predicted state; P: (n,n) its covariance; z: (m,) measurement; H: (m,n)
    measurement matrix (``z = H x + v``); R: (m,m) covariance of the noise v.
    Returns (x⁺ (n,), P⁺ (n,n) symmetric positive semi-definite)::

        S = H P Hᵀ + R,  K = P Hᵀ S⁻¹,  x⁺ = x + K (z − H x),
        P⁺ = (I − K H) P (I − K H)ᵀ + K R Kᵀ
    """
    x = _state(x)
    P = _covariance("P", P, x.size)
    z = _measurement(z)
    H = _matrix("H", H, z.size, x.size)
    R = _covariance("R", R, z.size)
    y = z - H @ x
    S = symmetrize(H @ P @ H.T + R)
    K = np.linalg.solve(S, H @ P).T          # P Hᵀ S⁻¹ without forming S⁻¹ (S and P symmetric)
    return x + K @ y, joseph_update(P, K, H, R)


# --------------------------------------------------------------------------------------------
# The extended Kalman filter
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class UpdateResult:
    """One (E)KF update: the posterior (``x``, ``P``), the innovation ``y`` (m,) and its
    covariance ``S`` (m,m), the gain ``K`` (n,m), the normalised innovation squared
    ``nis = yᵀ S⁻¹ y``, and whether the measurement passed the gate (``accepted``; when it did
    not, x and P are the prior)."""

    x: np.ndarray
    P: np.ndarray
    y: np.ndarray
    S: np.ndarray
    K: np.ndarray
    nis: float
    accepted: bool


def ekf_update(x, P, z, z_pred, H, R, residual: Callable | None = None,
               gate: float | None = None) -> UpdateResult:
    """EKF update with a linearised measurement model, optional gating.

    x: (n,) prior state; P: (n,n) prior covariance; z: (m,) measurement; z_pred: (m,) the
    predicted measurement h(x); H: (m,n) Jacobian ∂h/∂x at x; R: (m,m) noise covariance.
    residual: ``residual(z, z_pred) -> y`` (default ``z − z_pred``; wrap angle components here).
    gate: reject the measurement when its NIS exceeds this threshold (e.g.
    ``odolib.consistency.chi2_gate(m, 0.999)``); None accepts every measurement.
    """
    x = _state(x)
    n = x.size
    P = _covariance("P", P, n)
    z = _measurement(z)
    z_pred = as_array("z_pred", z_pred).reshape(-1)
    if z_pred.size != z.size:
        raise ValueError(f"z_pred: expected {z.size} values like z, got {z_pred.size}")
    H = _matrix("H", H, z.size, n)
    R = _covariance("R", R, z.size)
    y = np.asarray(residual(z, z_pred) if residual is not None else z - z_pred, dtype=float).reshape(-1)
    return update_core(x, P, y, H, R, gate)


def update_core(x: np.ndarray, P: np.ndarray, y: np.ndarray, H: np.ndarray, R: np.ndarray,
                gate: float | None = None) -> UpdateResult:
    """The arithmetic of :func:`ekf_update` on already validated float arrays (x (n,), P (n,n),
    innovation y (m,), H (m,n), R (m,m)); for filter loops that call it thousands of times."""
    PHt = P @ H.T
    S = H @ PHt + R
    S = 0.5 * (S + S.T)
    Sinv_y = np.linalg.solve(S, y)
    nis_value = float(y @ Sinv_y)
    K = np.linalg.solve(S, PHt.T).T
    if gate is not None and nis_value > gate:
        return UpdateResult(x, P, y, S, K, nis_value, False)
    return UpdateResult(x + K @ y, joseph_update(P, K, H, R), y, S, K, nis_value, True)


def ekf_predict(x, P, u, dt: float, model: Callable, jacobian: Callable, Q_u,
                Q_x=None) -> tuple[np.ndarray, np.ndarray]:
    """EKF prediction through a motion model with noisy inputs.

    x: (n,) state; P: (n,n); u: (k,) input held over the step; dt: step [s];
    model: ``f(x, u, dt) -> (n,)``; jacobian: ``(x, u, dt) -> (F_x (n,n), F_u (n,k))`` at the
    prior state; Q_u: (k,k) covariance of the input noise; Q_x: (n,n) extra additive process
    noise of the step (optional). Returns ``(f(x, u, dt), F_x P F_xᵀ + F_u Q_u F_uᵀ + Q_x)``.
    """
    x = _state(x)
    n = x.size
    P = _covariance("P", P, n)
    u = as_array("u", u).reshape(-1)
    Q_u = _covariance("Q_u", Q_u, u.size)
    F_x, F_u = jacobian(x, u, dt)
    P_new = F_x @ P @ F_x.T + F_u @ Q_u @ F_u.T
    if Q_x is not None:
        P_new = P_new + _covariance("Q_x", Q_x, n)
    return np.asarray(model(x, u, dt), dtype=float), symmetrize(P_new)


# --------------------------------------------------------------------------------------------
# Finite-difference Jacobians
# --------------------------------------------------------------------------------------------

def numerical_jacobian(f: Callable, x, eps: float | np.ndarray | None = None) -> np.ndarray:
    """Central-difference Jacobian ``J[i, j] = (f(x + h e_j)_i − f(x − h e_j)_i) / 2h``.

    f: function of an (n,) vector returning an (m,) vector (or a scalar); x: (n,) point;
    eps: step h per component (default ``1e-6 · max(1, |x_j|)``; the error of a central
    difference is O(h²) from the third derivative plus O(ε_machine / h) from rounding,
    balanced near h ≈ 1e-5..1e-6). Returns (m,n).
    """
    x = as_array("x", x).reshape(-1)
    if eps is None:
        h = 1e-6 * np.maximum(1.0, np.abs(x))
    else:
        h = np.broadcast_to(np.asarray(eps, dtype=float), x.shape).copy()
        if np.any(h <= 0):
            raise ValueError("eps: finite-difference steps must be > 0")
    f0 = np.atleast_1d(np.asarray(f(x.copy()), dtype=float))
    J = np.empty((f0.size, x.size))
    for j in range(x.size):
        xp, xm = x.copy(), x.copy()
        xp[j] += h[j]
        xm[j] -= h[j]
        J[:, j] = (np.atleast_1d(np.asarray(f(xp), dtype=float)) -
                   np.atleast_1d(np.asarray(f(xm), dtype=float))) / (2.0 * h[j])
    return J


@dataclass(frozen=True)
class JacobianCheck:
    """Result of :func:`check_jacobian`: the analytic and the numerical Jacobian, whether they
    agree within the tolerance (``ok``), and the worst entry: the largest difference if they
    agree, else the entry furthest outside the tolerance (``where``, ``max_error``)."""

    analytic: np.ndarray
    numerical: np.ndarray
    max_error: float
    where: tuple[int, int]
    ok: bool

    def __str__(self) -> str:
        verdict = "OK" if self.ok else "MISMATCH"
        i, j = self.where
        return (f"{verdict}: largest difference {self.max_error:.3g} at [{i}, {j}] (analytic "
                f"{self.analytic[i, j]:.6g}, finite differences {self.numerical[i, j]:.6g})")


def check_jacobian(f: Callable, jacobian, x, atol: float = 1e-6, rtol: float = 1e-5,
                   eps=None) -> JacobianCheck:
    """Compare an analytic Jacobian with central finite differences of ``f`` at ``x``.

    f: function of an (n,) vector; jacobian: the (m,n) analytic Jacobian at x, or a function
    of x returning it; x: (n,) point; atol, rtol: the test ``|A − N| <= atol + rtol |N|``.
    Returns a :class:`JacobianCheck` (print it for a one-line verdict).
    """
    x = as_array("x", x).reshape(-1)
    A = np.asarray(jacobian(x.copy()) if callable(jacobian) else jacobian, dtype=float)
    N = numerical_jacobian(f, x, eps)
    if A.ndim == 1 and N.shape[0] == 1:
        A = A.reshape(1, -1)
    if A.shape != N.shape:
        raise ValueError(f"jacobian: expected shape {N.shape} (outputs x inputs), got {A.shape}")
    diff = np.abs(A - N)
    excess = diff - (atol + rtol * np.abs(N))
    ok = bool(np.all(excess <= 0))
    i, j = np.unravel_index(int(np.argmax(diff if ok else excess)), diff.shape)
    return JacobianCheck(A, N, float(diff[i, j]), (int(i), int(j)), ok)
