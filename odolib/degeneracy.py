"""Degeneracy of a registration: which motions a scan's geometry cannot observe.

Point-to-plane ICP minimises ``sum_i (n_i . (R p_i + t - q_i))^2``; linearised about the solution
with the twist ``xi = [rho, phi]`` (translation first, as ``odolib.geometry.se3_exp``), each pair
contributes the row ``J_i = [n_i^T, (p_i x n_i)^T]`` and the Gauss-Newton Hessian is

    H = sum_i J_i^T J_i                                                    (6 x 6)

(Zhang, Kaess and Singh, "On degeneracy of optimization-based state estimation problems", ICRA
2016). A direction ``v`` with ``v^T H v = 0`` changes no residual to first order: the data cannot
see that motion, and the solver's step along it is set by noise, the initial guess or a prior. In
a tunnel or a corridor every normal is perpendicular to the axis, so the translation along it is
unobservable; on an open plane, the two horizontal translations and the yaw.

Translations [m] and rotations [rad] have different units, so the eigenvalues of the full H mix
scales; :func:`degeneracy` reports the translation block ``H_tt = sum n n^T`` (per point:
dimensionless, between 0 and 1 for unit normals) and the rotation block separately, each with its
eigenvectors, and the smallest eigenvalue of each as the detector. With range noise sigma on the
residuals, ``sigma^2 H^-1`` is the covariance of the estimate (Censi, ICRA 2007, for the
data-independent part): it is what a filter should be told, and it is unbounded along an
unobservable direction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .validation import as_points

__all__ = ["point_to_plane_hessian", "Degeneracy", "degeneracy", "registration_covariance"]


def point_to_plane_hessian(points, normals) -> np.ndarray:
    """(6,6) ``H = sum J_i^T J_i``, ``J_i = [n_i^T, (p_i x n_i)^T]`` of point-to-plane residuals at
    the solution, for the twist ``[rho, phi]``.

    points: (N,3) the registered points (source points transformed by the estimate, or the
        reference points they pair with) [m]; normals: (N,3) the unit normals of their planes.
    """
    P = as_points("points", points)
    n = as_points("normals", normals)
    if len(n) != len(P):
        raise ValueError(f"normals: expected one normal per point ({len(P)}), got {len(n)}")
    J = np.hstack([n, np.cross(P, n)])
    return J.T @ J


@dataclass(frozen=True)
class Degeneracy:
    """Eigen-analysis of a registration Hessian (see :func:`degeneracy`).

    translation_eigenvalues: (3,) ascending eigenvalues of ``H_tt / N``.
    translation_directions: (3,3) their unit eigenvectors as columns (column 0: the weakest).
    rotation_eigenvalues: (3,) ascending eigenvalues of ``H_rr / N`` [m^2].
    rotation_directions: (3,3) their unit eigenvectors (rotation axes) as columns.
    count: N, the number of residuals.
    """

    translation_eigenvalues: np.ndarray
    translation_directions: np.ndarray
    rotation_eigenvalues: np.ndarray
    rotation_directions: np.ndarray
    count: int

    @property
    def weakest_translation(self) -> np.ndarray:
        """(3,) the unit direction of translation the scan constrains least."""
        return self.translation_directions[:, 0]

    def is_degenerate(self, threshold: float = 0.01) -> bool:
        """Whether a translation direction is (almost) unobservable: its eigenvalue per point,
        the mean squared component of the normals along it, is below ``threshold``."""
        return bool(self.translation_eigenvalues[0] < threshold)


def degeneracy(H, count: int) -> Degeneracy:
    """Eigen-analysis of a (6,6) point-to-plane Hessian ``H`` of ``count`` residuals: the
    translation block ``H[:3,:3]`` and the rotation block ``H[3:,3:]``, each divided by count,
    with ascending eigenvalues and their eigenvectors (``numpy.linalg.eigh``)."""
    H = np.asarray(H, dtype=float)
    if H.shape != (6, 6) or not np.all(np.isfinite(H)):
        raise ValueError(f"H: expected a finite (6,6) Hessian, got shape {H.shape}")
    if np.abs(H - H.T).max() > 1e-9 * max(1.0, np.abs(H).max()):
        raise ValueError("H: not symmetric")
    if not (isinstance(count, (int, np.integer)) and count > 0):
        raise ValueError(f"count: expected a positive number of residuals, got {count!r}")
    wt, Vt = np.linalg.eigh(H[:3, :3] / count)
    wr, Vr = np.linalg.eigh(H[3:, 3:] / count)
    return Degeneracy(wt, Vt, wr, Vr, int(count))


def registration_covariance(H, count: int, sigma: float, threshold: float = 0.01,
                            blind_std: float = 1.0) -> np.ndarray:
    """(6,6) covariance of a registration's twist ``[rho, phi]`` to hand to a filter:
    ``sigma^2 H^-1`` on the well-constrained translations, and a standard deviation of
    ``blind_std`` [m] along every translation direction whose eigenvalue of ``H_tt / count`` is
    below ``threshold`` (see :meth:`Degeneracy.is_degenerate`).

    ``sigma^2 H^-1`` counts only the range noise ``sigma`` [m]: along a blind direction the error
    comes from the initial guess and the sampling instead, and is far larger (measured in
    ``lectures/m03_icp_motion.ipynb``), so the variance there is replaced rather than trusted.
    The rotation block and the cross terms of the constrained directions are kept; the blind
    directions are decoupled from everything else.
    """
    d = degeneracy(H, count)
    if not (np.isfinite(sigma) and sigma > 0):
        raise ValueError(f"sigma: expected a positive range noise [m], got {sigma!r}")
    if not (np.isfinite(blind_std) and blind_std > 0):
        raise ValueError(f"blind_std: expected a positive standard deviation [m], got {blind_std!r}")
    H = np.asarray(H, dtype=float)
    weak = d.translation_directions[:, d.translation_eigenvalues < threshold]      # (3,k)
    B = np.zeros((6, weak.shape[1]))
    B[:3] = weak
    Q = np.eye(6) - B @ B.T                          # projector onto the observable subspace
    # the pseudo-inverse of H restricted to that subspace, plus the blind variance along B
    Hq = Q @ H @ Q + B @ B.T                         # invertible: B B^T fills the blind block
    C = sigma**2 * (np.linalg.inv(Hq) - B @ B.T)     # = sigma^2 (Q H Q)^+ on the subspace
    return Q @ C @ Q + blind_std**2 * (B @ B.T)
