"""Surface normals and local covariances of a point cloud, by PCA of the k nearest neighbours.

For a point p_i with the set N_i of its k nearest points (p_i itself included),

    mu_i = 1/k sum_{j in N_i} p_j,        C_i = 1/k sum_{j in N_i} (p_j - mu_i)(p_j - mu_i)^T,

and the normal is the eigenvector of C_i with the *smallest* eigenvalue: the direction in which
the neighbourhood is thinnest (Hoppe et al. 1992, "Surface reconstruction from unorganized
points", sec. 3.2). The sign of a normal is not determined by the data; ``viewpoint`` orients
every normal towards a point (e.g. the sensor at the origin). ``curvature`` =
lambda_min / (lambda_0 + lambda_1 + lambda_2) (Pauly et al. 2002) is 0 on a plane, 1/3 for an
isotropic blob.

Generalized ICP (Segal, Haehnel & Thrun 2009, sec. III-B) models each point as a sample of a
plane: ``plane_covariances`` replaces the eigenvalues of C_i by (eps, 1, 1) along
(normal, tangent, tangent), ``C_i = R_i diag(eps, 1, 1) R_i^T``.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .validation import as_points, as_vector

__all__ = ["neighborhood_covariances", "estimate_normals", "curvature", "plane_covariances"]


def _check_k(k, n: int) -> int:
    if isinstance(k, bool) or int(k) != k:
        raise TypeError(f"k: expected an integer number of neighbours, got {k!r}")
    k = int(k)
    if k < 3:
        raise ValueError(f"k: at least 3 neighbours are needed to fit a plane, got {k}")
    if k > n:
        raise ValueError(f"k: asked for {k} neighbours, but the cloud has only {n} points")
    return k


def neighborhood_covariances(points, k: int = 10) -> np.ndarray:
    """(N,3,3) covariance C_i of the k nearest points of each point (itself included).

    points: (N,3) [m]. k: neighbours per point, 3 <= k <= N. Uses a k-d tree (scipy cKDTree).
    """
    P = as_points("points", points)
    k = _check_k(k, len(P))
    _, nbr = cKDTree(P).query(P, k=k)
    Q = P[nbr]                                   # (N,k,3)
    Qc = Q - Q.mean(axis=1, keepdims=True)
    return np.einsum("nki,nkj->nij", Qc, Qc) / k


def _eig(points, k):
    C = neighborhood_covariances(points, k)
    w, V = np.linalg.eigh(C)                     # ascending eigenvalues, eigenvectors in columns
    return w, V


def estimate_normals(points, k: int = 10, viewpoint=None) -> np.ndarray:
    """(N,3) unit normals: eigenvector of the smallest eigenvalue of each neighbourhood covariance.

    points: (N,3) [m]. k: neighbours per point (the point itself included), 3 <= k <= N.
    viewpoint: optional (3,) point [m] in the same frame; each normal is flipped to face it
        (``n . (viewpoint - p) >= 0``). Without it the signs are whatever the eigensolver gives.
    """
    P = as_points("points", points)
    _, V = _eig(P, k)
    normals = V[:, :, 0]
    normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    if viewpoint is not None:
        vp = as_vector("viewpoint", viewpoint, 3)
        flip = np.einsum("ij,ij->i", normals, vp - P) < 0
        normals[flip] = -normals[flip]
    return normals


def curvature(points, k: int = 10) -> np.ndarray:
    """(N,) surface variation lambda_min / sum(lambda) in [0, 1/3] of each neighbourhood."""
    w, _ = _eig(points, k)
    total = w.sum(axis=1)
    return np.where(total > 0, w[:, 0] / np.where(total > 0, total, 1.0), 0.0)


def plane_covariances(points, k: int = 20, epsilon: float = 1e-3) -> np.ndarray:
    """(N,3,3) GICP covariances ``R diag(epsilon, 1, 1) R^T`` (Segal et al. 2009, eq. 6-7).

    The eigenvectors R of each k-neighbourhood covariance are kept, its eigenvalues replaced by
    epsilon along the normal and 1 in the tangent plane: every point is "a small piece of plane".
    """
    if not epsilon > 0:
        raise ValueError(f"epsilon: expected a small positive number, got {epsilon!r}")
    _, V = _eig(points, k)
    d = np.array([epsilon, 1.0, 1.0])
    return np.einsum("nij,j,nkj->nik", V, d, V)
