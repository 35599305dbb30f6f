"""Motion models of a planar vehicle for the (extended) Kalman filter: the unicycle (velocity)
model with its exact arc, and its Jacobians.

State ``x = [x, y, θ]`` (position in the world [m], heading θ counter-clockwise from the world x
axis [rad], not wrapped); input ``u = [v, ω]`` (forward speed [m/s], yaw rate [rad/s]) held
constant over a step of ``dt`` seconds. With constant (v, ω) the vehicle drives a circular arc
(Thrun, Burgard & Fox, *Probabilistic Robotics*, 2005, eq. 5.9, the velocity motion model
without its extra final rotation)::

    θ⁺ = θ + ω dt
    x⁺ = x + (v/ω) (sin θ⁺ − sin θ)
    y⁺ = y − (v/ω) (cos θ⁺ − cos θ)

which for ω → 0 becomes the straight line ``x⁺ = x + v dt cos θ``, ``y⁺ = y + v dt sin θ``. The
same arc written through its chord has no division by ω at all: the chord has length
``c = v dt sinc(ω dt / 2)`` (sinc a = sin a / a, sinc 0 = 1) and points along the mid-step
heading ``φ = θ + ω dt / 2``::

    x⁺ = x + c cos φ,   y⁺ = y + c sin φ.

This is what :func:`unicycle_model` evaluates (m01's ``wheel_odometry`` integrates the same arc).
The Jacobians follow from the chord form with ``a = ω dt / 2``::

    F_x = ∂x⁺/∂x = [[1, 0, −c sin φ],
                    [0, 1,  c cos φ],
                    [0, 0,  1      ]]
    F_u = ∂x⁺/∂u = [[dt sinc(a) cos φ,  v dt (dt/2) sinc'(a) cos φ − c (dt/2) sin φ],
                    [dt sinc(a) sin φ,  v dt (dt/2) sinc'(a) sin φ + c (dt/2) cos φ],
                    [0,                 dt                                       ]]

with ``sinc'(a) = (a cos a − sin a) / a²``, evaluated by its Taylor series ``−a/3 + a³/30``
for small |a| (the closed form loses all digits there). At ω = 0:
``∂x⁺/∂ω = −v dt² sin θ / 2``, ``∂y⁺/∂ω = v dt² cos θ / 2``.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["unicycle_model", "unicycle_jacobian", "sinc", "sinc_derivative"]

_SMALL = 1e-3   # below this |a| the Taylor series of sinc and sinc' are used


def sinc(a) -> np.ndarray:
    """sin(a)/a with sinc(0) = 1 (numpy's ``np.sinc`` is sin(πx)/(πx))."""
    return np.sinc(np.asarray(a, dtype=float) / np.pi)


def sinc_derivative(a) -> np.ndarray:
    """d/da (sin a / a) = (a cos a − sin a) / a²; Taylor series −a/3 + a³/30 − a⁵/840 for |a| < 1e-3."""
    a = np.asarray(a, dtype=float)
    small = np.abs(a) < _SMALL
    safe = np.where(small, 1.0, a)
    exact = (safe * np.cos(safe) - np.sin(safe)) / safe**2
    series = -a / 3.0 + a**3 / 30.0 - a**5 / 840.0
    out = np.where(small, series, exact)
    return float(out) if out.ndim == 0 else out


def _inputs(x, u, dt) -> tuple[tuple[float, float, float], tuple[float, float], float]:
    """Validated plain floats (the models are called once per filter step: kept light)."""
    xa = np.asarray(x, dtype=float)
    ua = np.asarray(u, dtype=float)
    if xa.shape != (3,):
        raise ValueError(f"x: expected the state [x, y, theta] of shape (3,), got shape {xa.shape}")
    if ua.shape != (2,):
        raise ValueError(f"u: expected the input [v, omega] of shape (2,), got shape {ua.shape}")
    try:
        dt = float(dt)
    except (TypeError, ValueError):
        raise TypeError(f"dt: expected a number of seconds, got {type(dt).__name__}") from None
    px, py, th = (float(v) for v in xa)
    v, w = (float(v) for v in ua)
    if not all(math.isfinite(c) for c in (px, py, th, v, w)):
        raise ValueError("x, u: contain non-finite values (NaN or inf)")
    if not math.isfinite(dt) or dt < 0:
        raise ValueError(f"dt: expected a finite time step >= 0 s, got {dt!r}")
    return (px, py, th), (v, w), dt


def _sinc(a: float) -> float:
    return 1.0 - a * a / 6.0 + a**4 / 120.0 if abs(a) < _SMALL else math.sin(a) / a


def _sinc_derivative(a: float) -> float:
    if abs(a) < _SMALL:
        return -a / 3.0 + a**3 / 30.0 - a**5 / 840.0
    return (a * math.cos(a) - math.sin(a)) / (a * a)


def unicycle_model(x, u, dt: float) -> np.ndarray:
    """The state after driving ``dt`` seconds at constant speed and yaw rate (the exact arc).

    x: (3,) state [x [m], y [m], θ [rad]] in the world frame; u: (2,) input [v [m/s], ω [rad/s]];
    dt: step [s] >= 0. Returns (3,) [x⁺, y⁺, θ⁺]; θ⁺ = θ + ω dt is not wrapped. Straight line
    for ω = 0 (no division by ω: the chord form of the module docstring).
    """
    (px, py, th), (v, w), dt = _inputs(x, u, dt)
    dth = w * dt
    chord = v * dt * _sinc(dth / 2.0)
    phi = th + dth / 2.0
    return np.array([px + chord * math.cos(phi), py + chord * math.sin(phi), th + dth])


def unicycle_jacobian(x, u, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians ``F_x = ∂f/∂x`` (3,3) and ``F_u = ∂f/∂u`` (3,2) of :func:`unicycle_model`.

    x: (3,) state [x, y, θ]; u: (2,) input [v, ω]; dt: step [s]. Exact for every ω including
    ω = 0 (formulas in the module docstring). Returns (F_x, F_u).
    """
    (_, _, th), (v, w), dt = _inputs(x, u, dt)
    a = w * dt / 2.0
    s = _sinc(a)
    chord = v * dt * s
    phi = th + a
    c, sn = math.cos(phi), math.sin(phi)
    F_x = np.array([[1.0, 0.0, -chord * sn],
                    [0.0, 1.0, chord * c],
                    [0.0, 0.0, 1.0]])
    dchord_dw = v * dt * (dt / 2.0) * _sinc_derivative(a)
    F_u = np.array([[dt * s * c, dchord_dw * c - chord * (dt / 2.0) * sn],
                    [dt * s * sn, dchord_dw * sn + chord * (dt / 2.0) * c],
                    [0.0, dt]])
    return F_x, F_u
