"""Filter consistency: NIS, NEES, their chi-square bounds, and Mahalanobis gating.

A filter is *consistent* when its errors are as large as its covariance says (Bar-Shalom, Li &
Kirubarajan, *Estimation with Applications to Tracking and Navigation*, Wiley 2001, sec. 5.4):

* **NEES** (normalised estimation error squared) needs the true state ``x``:
  ``ε = (x̂ − x)ᵀ P⁻¹ (x̂ − x)``, χ²-distributed with n = dim(x) degrees of freedom.
  Over M Monte Carlo runs the average ``ε̄_k = (1/M) Σ_i ε_k,i`` satisfies
  ``M ε̄_k ~ χ²(M n)``: the two-sided probability-p band of ε̄_k is
  ``[χ²⁻¹((1−p)/2; M n) / M, χ²⁻¹((1+p)/2; M n) / M]`` (eq. 5.4.2-6).
* **NIS** (normalised innovation squared) needs no ground truth, so a running filter can
  check itself: ``ν = yᵀ S⁻¹ y`` with the innovation ``y = z − h(x̂⁻)`` and its covariance
  ``S = H P⁻ Hᵀ + R``, χ²(m) for an m-dimensional measurement. Its time average over K
  updates: ``K ν̄ ~ χ²(K m)`` (innovations of a consistent filter are white).

ε̄ (or ν̄) above the band: the filter is **over-confident** (P too small: Q or R too small,
unmodelled errors, linearisation); below the band: **under-confident** (Q or R too large).

**Gating**: a measurement whose NIS exceeds ``χ²⁻¹(p; m)`` (e.g. p = 0.999) is improbable
under the model - an outlier (multipath, a wrong association) - and is rejected before it can
pull the state. This is a test on the Mahalanobis distance ``√ν``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

from .validation import as_array

__all__ = ["nis", "nees", "nees_series", "chi2_bounds", "chi2_gate", "gate", "ConsistencyReport",
           "consistency_report"]


def _covariance(name: str, S, m: int) -> np.ndarray:
    S = as_array(name, S)
    if S.ndim == 0:
        S = S.reshape(1, 1)
    if S.shape != (m, m):
        raise ValueError(f"{name}: expected an ({m},{m}) covariance for a {m}-vector, got shape {S.shape}")
    scale = max(float(np.abs(S).max()), 1e-300)
    if np.abs(S - S.T).max() > 1e-9 * scale:
        raise ValueError(f"{name}: a covariance must be symmetric")
    try:
        np.linalg.cholesky(S)
    except np.linalg.LinAlgError:
        raise ValueError(f"{name}: must be positive definite (eigenvalues "
                         f"{np.round(np.linalg.eigvalsh(S), 6).tolist()})") from None
    return S


def _vector(name: str, v) -> np.ndarray:
    v = as_array(name, v)
    if v.ndim == 0:
        return v.reshape(1)
    if v.ndim == 2 and v.shape[1] == 1:
        v = v[:, 0]
    if v.ndim != 1:
        raise ValueError(f"{name}: expected a vector of shape (m,), got shape {v.shape}")
    return v


def nis(innovation, S) -> float:
    """Normalised innovation squared ``ν = yᵀ S⁻¹ y`` (χ²(m) for a consistent filter).

    innovation: (m,) y = z − h(x̂⁻) (a scalar for m = 1); S: (m,m) innovation covariance
    ``H P⁻ Hᵀ + R``, symmetric positive definite (a scalar for m = 1).
    """
    y = _vector("innovation", innovation)
    S = _covariance("S", S, y.size)
    return float(y @ np.linalg.solve(S, y))


def nees(error, P) -> float:
    """Normalised estimation error squared ``ε = eᵀ P⁻¹ e`` with ``e = x̂ − x_true``.

    error: (n,) estimation error (wrap angle components first); P: (n,n) the filter's covariance.
    """
    e = _vector("error", error)
    P = _covariance("P", P, e.size)
    return float(e @ np.linalg.solve(P, e))


def nees_series(errors, P) -> np.ndarray:
    """NEES of every epoch: errors (N,n), P (N,n,n) -> (N,) ``e_kᵀ P_k⁻¹ e_k``."""
    e = as_array("errors", errors, ndim=2)
    P = as_array("P", P, ndim=3)
    if P.shape != (len(e), e.shape[1], e.shape[1]):
        raise ValueError(f"P: expected shape ({len(e)},{e.shape[1]},{e.shape[1]}) to match errors, got {P.shape}")
    return np.einsum("ni,ni->n", e, np.linalg.solve(P, e[..., None])[..., 0])


def chi2_bounds(dof: int, probability: float = 0.95, runs: int = 1) -> tuple[float, float]:
    """Two-sided ``probability`` band of the average of ``runs`` independent χ²(dof) values.

    dof: degrees of freedom (state or measurement dimension); runs: M Monte Carlo runs (or K
    time samples of a NIS). Returns (lower, upper) of the average: ``χ²⁻¹((1∓p)/2; M dof) / M``.
    """
    if int(dof) != dof or dof < 1:
        raise ValueError(f"dof: expected a positive whole number, got {dof!r}")
    if int(runs) != runs or runs < 1:
        raise ValueError(f"runs: expected a positive whole number, got {runs!r}")
    if not 0 < probability < 1:
        raise ValueError(f"probability: must lie in (0, 1), got {probability!r}")
    k = int(dof) * int(runs)
    lo = stats.chi2.ppf((1.0 - probability) / 2.0, k) / runs
    hi = stats.chi2.ppf((1.0 + probability) / 2.0, k) / runs
    return float(lo), float(hi)


def chi2_gate(dof: int, probability: float = 0.999) -> float:
    """Gate threshold ``χ²⁻¹(probability; dof)`` on the NIS of a dof-dimensional measurement
    (2-D, p = 0.999: 13.8; 1-D: 10.8)."""
    if int(dof) != dof or dof < 1:
        raise ValueError(f"dof: expected a positive whole number, got {dof!r}")
    if not 0 < probability < 1:
        raise ValueError(f"probability: must lie in (0, 1), got {probability!r}")
    return float(stats.chi2.ppf(probability, int(dof)))


def gate(innovation, S, probability: float = 0.999) -> bool:
    """True if the measurement passes the Mahalanobis gate: ``nis(y, S) <= chi2_gate(m, p)``."""
    y = _vector("innovation", innovation)
    return nis(y, S) <= chi2_gate(y.size, probability)


@dataclass(frozen=True)
class ConsistencyReport:
    """Average of a NEES or NIS series and its band: ``mean``, ``lower``, ``upper``, the
    fraction of epochs inside the per-epoch band (``inside``) and a verdict
    ("consistent", "over-confident", "under-confident")."""

    mean: float
    lower: float
    upper: float
    inside: float
    verdict: str

    def __str__(self) -> str:
        return (f"mean {self.mean:.2f} (band {self.lower:.2f} .. {self.upper:.2f}), "
                f"{100 * self.inside:.0f} % of epochs inside: {self.verdict}")


def consistency_report(values, dof: int, runs: int = 1, probability: float = 0.95) -> ConsistencyReport:
    """Judge a series of NEES or NIS values.

    values: (K,) per-epoch values, each already averaged over ``runs`` Monte Carlo runs (runs = 1
    for a single run); dof: their degrees of freedom. The time average is compared with the band
    of K·runs independent values; ``inside`` is the fraction of epochs inside the per-epoch band.
    """
    v = as_array("values", values, ndim=1)
    if v.size == 0:
        raise ValueError("values: needs at least one value")
    lo_k, hi_k = chi2_bounds(dof, probability, runs)
    lo, hi = chi2_bounds(dof, probability, runs * v.size)
    mean = float(v.mean())
    verdict = "consistent" if lo <= mean <= hi else ("over-confident" if mean > hi else "under-confident")
    return ConsistencyReport(mean, lo, hi, float(np.mean((v >= lo_k) & (v <= hi_k))), verdict)
