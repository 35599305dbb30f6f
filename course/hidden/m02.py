"""Hidden cases of module m02 (instructor side; see odolib.grading.hidden)."""

from __future__ import annotations

import numpy as np
from odolib import geometry as g
from odolib.grading.core import Case
from odolib.grading.exercises.m02 import (MIRROR, _align_case, _cloud, _drive, _moved, _noisy_floor, _odometry_estimate, _planar_mirror_pair, _ransac_case, _ransac_problem)


def _umeyama_hidden(rng):
    three = _cloud(rng, 3)
    floor_src, floor_dst = _noisy_floor(rng)
    far = _cloud(rng, 20, center=(1000.0, -2000.0, 50.0))
    mono = _cloud(rng, 30)
    big = _cloud(rng, 30, spread=(10.0, 8.0, 3.0))
    scaled = _cloud(rng, 25)
    half = _cloud(rng, 15)
    axis = rng.normal(size=3)
    R_half = g.so3_exp(np.pi * axis / np.linalg.norm(axis))
    many = _cloud(rng, 500, spread=(20.0, 20.0, 5.0))
    lst = _cloud(rng, 6)
    mirror = _cloud(rng, 40, spread=(5.0, 1.5, 0.3))
    line = np.outer(np.arange(8.0), [1.0, 2.0, 2.0]) + [3.0, -1.0, 0.5]
    thin = np.outer(np.linspace(-5, 5, 12), [0.6, 0.8, 0.0]) + rng.normal(scale=0.01, size=(12, 3))
    nan = _cloud(rng, 8)
    nan_dst = _moved(rng, nan)
    nan_dst[3, 1] = np.nan
    same = np.tile([1.0, 2.0, 3.0], (6, 1))
    return [
        Case("exactly 3 points (the minimum)", (three, _moved(rng, three))),
        Case("12 markers on a floor (coplanar) with 2 cm noise: here the naive formula returns a "
             "reflection", (floor_src, floor_dst)),
        Case("a mirrored, flat point set with noise", (mirror, _moved(rng, mirror @ MIRROR.T, noise=0.05))),
        Case("20 points far from the origin (around x = 1000, y = -2000 m), 1 cm noise",
             (far, _moved(rng, far, noise=0.01, shift=50.0))),
        Case("a half turn (rotation by 180 degrees about a random axis)",
             (half, half @ R_half.T + [0.5, -0.2, 1.0])),
        Case("with_scale=True: a monocular map at scale 0.02 (arbitrary units), noisy",
             (mono, _moved(rng, mono, scale=0.02, noise=0.001)), {"with_scale": True}),
        Case("with_scale=True: scale 40, noisy", (big, _moved(rng, big, scale=40.0, noise=0.5)),
             {"with_scale": True}),
        Case("with_scale=False on data scaled by 1.5: the best rigid fit, s = 1",
             (scaled, _moved(rng, scaled, scale=1.5, noise=0.01)), {"with_scale": False}),
        Case("500 points with 10 cm noise", (many, _moved(rng, many, noise=0.1))),
        Case("a thin but valid set: points close to a line (1 cm off it)", (thin, _moved(rng, thin))),
        Case("inputs given as Python lists", (lst.tolist(), _moved(rng, lst).tolist())),
        Case("mismatched shapes (10 src points, 9 dst points): ValueError",
             (_cloud(rng, 10), _cloud(rng, 9)), raises=ValueError),
        Case("a NaN coordinate in dst: ValueError", (nan, nan_dst), raises=ValueError),
        Case("points on one straight line: the cross-covariance has rank 1 and a rotation about the "
             "line changes nothing, so the rotation is not determined: ValueError",
             (line, _moved(rng, line)), raises=ValueError),
        Case("all source points at the same place (rank 0): ValueError",
             (same, _cloud(rng, 6)), raises=ValueError),
    ]


def _ransac_hidden(rng):
    cases = []
    for n, ratio, kwargs in [(100, 0.6, {"iterations": 400, "seed": 11}), (40, 0.45, {"seed": 12}),
                             (300, 0.4, {"seed": 13})]:
        src, dst, truth = _ransac_problem(rng, n, ratio)
        cases.append(_ransac_case(f"{n} pairs, {ratio:.0%} wrong correspondences", src, dst, truth,
                                  0.1, **kwargs))
    src, dst, truth = _ransac_problem(rng, 60, 0.35, near=True)
    cases.append(_ransac_case("60 pairs, 35 % wrong ones close to their true match (2.5 to 4 "
                              "thresholds away), threshold 0.1 m", src, dst, truth, 0.1, seed=14))
    src, dst, truth = _ransac_problem(rng, 50, 0.4, noise=3.0, threshold=100.0, spread=10000.0)
    cases.append(_ransac_case("points in millimetres (spread 10 m = 10000 mm), 40 % wrong, "
                              "threshold 100 mm", src, dst, truth, 100.0, seed=15))
    src, dst, truth = _ransac_problem(rng, 50, 0.3)
    cases.append(_ransac_case("50 pairs, 30 % wrong, seed=None (any seed must work)", src, dst,
                              truth, 0.1, seed=None))
    src, dst, truth = _ransac_problem(rng, 45, 0.5)
    cases.append(_ransac_case("45 pairs, 50 % wrong, the default number of iterations", src, dst,
                              truth, 0.1))
    a, b, _ = _ransac_problem(rng, 10, 0.0)
    cases += [
        Case("only 2 pairs: ValueError", (a[:2], b[:2], 0.1), {"seed": 0}, raises=ValueError),
        Case("mismatched shapes (10 src points, 9 dst points): ValueError", (a, b[:9], 0.1),
             {"seed": 0}, raises=ValueError),
        Case("threshold = 0 (no pair can be an inlier): ValueError", (a, b, 0.0), {"seed": 0},
             raises=ValueError),
    ]
    return cases


def _align_hidden(rng):
    gt1 = _drive(rng, 180)
    gt2 = _drive(rng, 250, planar=True)
    gt3 = _drive(rng, 300, hill=8.0)
    gt4 = _drive(rng, 120) + [4.0e5, 5.4e6, 500.0]
    gt5 = _drive(rng, 150)
    line = np.outer(np.arange(50.0), [0.8, 0.6, 0.0])
    planar_gt, planar_est = _planar_mirror_pair(rng, gt2)
    return [
        _align_case("a monocular estimate at scale 0.3 with with_scale=False: an SE(3) alignment "
                    "only, the scale stays", gt1, _odometry_estimate(rng, gt1, scale=0.3), with_scale=False),
        _align_case("a flat drive, ground truth and a planar estimate each with 1 cm height noise: "
                    "here the naive formula R = U Vᵀ mirrors the estimate", planar_gt, planar_est),
        _align_case("a 300 m drive over a hill, drifting estimate at scale 2.2, Sim(3)", gt3,
                    _odometry_estimate(rng, gt3, scale=2.2), with_scale=True),
        _align_case("ground truth in UTM-like coordinates (x = 400 km, y = 5400 km), SE(3)", gt4,
                    _odometry_estimate(rng, gt4 - gt4[0])),
        _align_case("a monocular estimate at scale 25, Sim(3)", gt5,
                    _odometry_estimate(rng, gt5, scale=25.0, noise=0.5), with_scale=True),
        Case("a drive along a straight line: the rotation about the line is not determined "
             "(rank 1): ValueError", (line, line @ g.rot_z(0.3).T + 1.0), raises=ValueError),
        Case("mismatched lengths (100 ground-truth positions, 99 estimated): ValueError",
             (gt1[:100], gt1[:99]), raises=ValueError),
    ]


HIDDEN = {
    'm02.umeyama': {'hidden': _umeyama_hidden},
    'm02.ransac_rigid': {'hidden': _ransac_hidden},
    'm02.align_trajectory': {'hidden': _align_hidden},
}
