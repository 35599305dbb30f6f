"""Synthetic point clouds for registration experiments (exercises, tests, the m03 lecture).

Small, deterministic scenes whose geometry constrains all six degrees of freedom, sampled
randomly (``seed``) so that two samplings of the same surfaces have *no* point in common, as two
real scans of a scene do:

* :func:`room_scene` -- a floor with gentle relief, two walls, a box and a pillar;
* :func:`box_surface` -- points on the faces of a box;
* :func:`outline_2d` -- a closed planar outline (an irregular star-shaped "room") in z = 0,
  for the 2-D ICP figures.
"""

from __future__ import annotations

import numpy as np

__all__ = ["box_surface", "room_scene", "outline_2d", "random_pose"]


def _rng(seed) -> np.random.Generator:
    return seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)


def box_surface(n: int, center=(0.0, 0.0, 0.0), size=(1.0, 1.0, 1.0), seed=0) -> np.ndarray:
    """(n,3) points uniformly on the six faces of an axis-aligned box (by face area)."""
    rng = _rng(seed)
    s = np.asarray(size, dtype=float)
    areas = np.array([s[1] * s[2], s[0] * s[2], s[0] * s[1]]).repeat(2)
    face = rng.choice(6, size=n, p=areas / areas.sum())
    p = rng.uniform(-0.5, 0.5, (n, 3)) * s
    axis = face // 2
    p[np.arange(n), axis] = np.where(face % 2 == 0, -0.5, 0.5) * s[axis]
    return p + np.asarray(center, dtype=float)


def room_scene(n: int = 2000, seed=0, noise: float = 0.0) -> np.ndarray:
    """(about n, 3) points of a 10 m x 10 m corner scene [m]: floor (z = relief), walls at
    y = 4 and x = 4, a 1 m box, a pillar. ``noise``: Gaussian noise std [m] added to every point."""
    rng = _rng(seed)
    parts = []
    nf = n // 2
    xy = rng.uniform(-5, 4, (nf, 2))
    parts.append(np.c_[xy, 0.05 * np.sin(0.8 * xy[:, 0]) * np.cos(0.6 * xy[:, 1])])
    nw = n // 8
    a = rng.uniform(0, 1, (nw, 2))
    parts.append(np.c_[-5 + 9 * a[:, 0], np.full(nw, 4.0), 3 * a[:, 1]])
    b = rng.uniform(0, 1, (nw, 2))
    parts.append(np.c_[np.full(nw, 4.0), -5 + 9 * b[:, 0], 3 * b[:, 1]])
    parts.append(box_surface(n // 8, center=(1.0, 1.5, 0.5), size=(1.0, 1.4, 1.0), seed=rng))
    nc = n - nf - 2 * nw - n // 8
    ang = rng.uniform(0, 2 * np.pi, nc)
    parts.append(np.c_[-2 + 0.3 * np.cos(ang), -1.5 + 0.3 * np.sin(ang), rng.uniform(0, 2.5, nc)])
    pts = np.vstack(parts)
    if noise > 0:
        pts = pts + rng.normal(0, noise, pts.shape)
    return pts


def outline_2d(n: int = 300, seed=0, noise: float = 0.0) -> np.ndarray:
    """(n,3) points on a closed irregular outline in the plane z = 0 (radius 2-4 m)."""
    rng = _rng(seed)
    th = np.sort(rng.uniform(0, 2 * np.pi, n))
    r = 3.0 + 0.6 * np.sin(3 * th) + 0.3 * np.cos(5 * th + 0.4) + 0.25 * np.sin(7 * th)
    pts = np.c_[r * np.cos(th), r * np.sin(th), np.zeros(n)]
    if noise > 0:
        pts[:, :2] += rng.normal(0, noise, (n, 2))
    return pts


def random_pose(rotation: float, translation: float, seed=0, planar: bool = False) -> np.ndarray:
    """(4,4) pose with a rotation of exactly ``rotation`` [rad] about a random axis (about z if
    ``planar``) and a translation of length ``translation`` [m] in a random direction."""
    from .geometry import se3, so3_exp
    rng = _rng(seed)
    axis = np.array([0.0, 0.0, 1.0]) if planar else rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    d = rng.normal(size=3)
    if planar:
        d[2] = 0.0
    d /= np.linalg.norm(d)
    return se3(so3_exp(rotation * axis), translation * d)
