"""Hidden cases of module m02 (instructor side; see odolib.grading.hidden).

Every case that is not an invalid input draws its inputs from the generator ``rng`` (seeded by
the grader from the course secret and the student id): the points, and the numbers the case is
about (scales, offsets, outlier ratios, thresholds), which the descriptions format.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from odolib import geometry as g
from odolib.grading.core import Case
from odolib.grading.exercises.m02 import (MIRROR, _align_case, _cloud, _drive, _moved, _noisy_floor, _odometry_estimate, _planar_mirror_pair, _ransac_case, _ransac_problem)

#: The words of the stubs' docstrings that state the invalid inputs (Case.rule).
SHAPES_DIFFER = "the shapes differ"
TOO_FEW = "N < 3"
NOT_FINITE = "a value is not finite"
DEGENERATE = "the points are degenerate"
LISTS = "a list of lists is fine"
SEED_NONE = "seed=None draws a fresh one"


def _unit(rng) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def _integer_direction(rng) -> np.ndarray:
    """A direction with small integer components: a line along it is exactly collinear in floats."""
    while True:
        d = rng.integers(-3, 4, size=3).astype(float)
        if np.any(d):
            return d


def _signed(rng, lo: float, hi: float) -> float:
    """A number of magnitude in [lo, hi) with a random sign."""
    return float(rng.choice([-1.0, 1.0]) * rng.uniform(lo, hi))


def _umeyama_hidden(rng):
    three = _cloud(rng, 3)
    floor_src, floor_dst = _noisy_floor(rng)
    center = np.array([_signed(rng, 500.0, 2000.0), _signed(rng, 500.0, 2000.0), rng.uniform(-100.0, 100.0)])
    far = _cloud(rng, 20, center=center)
    mono = _cloud(rng, 30)
    s_small = float(np.round(10 ** rng.uniform(-2.0, -1.4), 4))       # 0.01 .. 0.04
    big = _cloud(rng, 30, spread=(10.0, 8.0, 3.0))
    s_big = float(np.round(rng.uniform(25.0, 60.0), 1))
    scaled = _cloud(rng, 25)
    s_rigid = float(np.round(rng.uniform(1.3, 2.0), 2))
    half = _cloud(rng, 15)
    R_half = g.so3_exp(np.pi * _unit(rng))
    many = _cloud(rng, 500, spread=(20.0, 20.0, 5.0))
    lst = _cloud(rng, 6)
    mirror = _cloud(rng, 40, spread=(5.0, 1.5, 0.3))
    line = np.outer(np.arange(8.0), _integer_direction(rng)) + rng.integers(-5, 6, size=3)
    thin = np.outer(np.linspace(-5, 5, 12), _unit(rng)) + rng.normal(scale=0.01, size=(12, 3))
    nan = _cloud(rng, 8)
    nan_dst = _moved(rng, nan)
    nan_dst[rng.integers(8), rng.integers(3)] = np.nan
    same = np.tile(rng.integers(-5, 6, size=3).astype(float), (6, 1))   # integers: the mean is exact
    return [
        Case("exactly 3 points (the minimum)", (three, _moved(rng, three))),
        Case("12 markers on a floor (coplanar) with 2 cm noise: here the naive formula returns a "
             "reflection", (floor_src, floor_dst)),
        Case("a mirrored, flat point set with noise", (mirror, _moved(rng, mirror @ MIRROR.T, noise=0.05))),
        Case(f"20 points far from the origin (around x = {center[0]:.0f}, y = {center[1]:.0f} m), 1 cm noise",
             (far, _moved(rng, far, noise=0.01, shift=50.0))),
        Case("a half turn (rotation by 180 degrees about a random axis)",
             (half, half @ R_half.T + rng.normal(scale=1.0, size=3))),
        Case(f"with_scale=True: a monocular map at scale {s_small:g} (arbitrary units), noisy",
             (mono, _moved(rng, mono, scale=s_small, noise=0.05 * s_small)), {"with_scale": True}),
        Case(f"with_scale=True: scale {s_big:g}, noisy", (big, _moved(rng, big, scale=s_big, noise=0.5)),
             {"with_scale": True}),
        Case(f"with_scale=False on data scaled by {s_rigid:g}: the best rigid fit, s = 1",
             (scaled, _moved(rng, scaled, scale=s_rigid, noise=0.01)), {"with_scale": False}),
        Case("500 points with 10 cm noise", (many, _moved(rng, many, noise=0.1))),
        Case("a thin but valid set: points close to a line (1 cm off it)", (thin, _moved(rng, thin))),
        Case("inputs given as Python lists", (lst.tolist(), _moved(rng, lst).tolist()), rule=LISTS),
        Case("mismatched shapes (10 src points, 9 dst points): ValueError",
             (_cloud(rng, 10), _cloud(rng, 9)), raises=ValueError, rule=SHAPES_DIFFER),
        Case("a NaN coordinate in dst: ValueError", (nan, nan_dst), raises=ValueError, rule=NOT_FINITE),
        Case("points on one straight line: the cross-covariance has rank 1 and a rotation about the "
             "line changes nothing, so the rotation is not determined: ValueError",
             (line, _moved(rng, line)), raises=ValueError, rule=DEGENERATE),
        Case("all source points at the same place (rank 0): ValueError",
             (same, _cloud(rng, 6)), raises=ValueError, rule=DEGENERATE),
    ]


def _ransac_hidden(rng):
    cases = []
    # (pairs, wrong pairs: at least the original ratio, iterations); with the fewest samples of
    # these (200 at 55 % wrong) all of them miss an all-inlier sample with probability < 1e-7
    for (lo, hi), (r_lo, r_hi), kwargs in [((90, 121), (0.60, 0.65), {"iterations": 400}),
                                           ((36, 46), (0.45, 0.50), {}), ((260, 341), (0.40, 0.45), {})]:
        n = int(rng.integers(lo, hi))
        bad = int(rng.integers(int(np.ceil(r_lo * n)), int(r_hi * n) + 1))
        src, dst, truth = _ransac_problem(rng, n, bad / n)
        kwargs = {**kwargs, "seed": int(rng.integers(1 << 31))}
        cases.append(_ransac_case(f"{n} pairs, {bad} ({bad / n:.0%}) wrong correspondences", src, dst, truth,
                                  0.1, **kwargs))
    threshold = float(np.round(rng.uniform(0.08, 0.2), 3))
    src, dst, truth = _ransac_problem(rng, 60, 0.35, threshold=threshold, near=True)
    cases.append(_ransac_case(f"60 pairs, 35 % wrong ones close to their true match (2.5 to 4 "
                              f"thresholds away), threshold {threshold:g} m", src, dst, truth, threshold,
                              seed=int(rng.integers(1 << 31))))
    mm = float(np.round(rng.uniform(60.0, 150.0)))
    src, dst, truth = _ransac_problem(rng, 50, 0.4, noise=3.0, threshold=mm, spread=10000.0)
    cases.append(_ransac_case(f"points in millimetres (spread 10 m = 10000 mm), 40 % wrong, "
                              f"threshold {mm:.0f} mm", src, dst, truth, mm, seed=int(rng.integers(1 << 31))))
    src, dst, truth = _ransac_problem(rng, 50, 0.3)
    cases.append(dataclasses.replace(_ransac_case("50 pairs, 30 % wrong, seed=None (any seed must work)", src,
                                                  dst, truth, 0.1, seed=None), rule=SEED_NONE))
    src, dst, truth = _ransac_problem(rng, 45, 0.5)
    cases.append(_ransac_case("45 pairs, 50 % wrong, the default number of iterations", src, dst,
                              truth, 0.1))
    a, b, _ = _ransac_problem(rng, 10, 0.0)
    cases += [
        Case("only 2 pairs: ValueError", (a[:2], b[:2], 0.1), {"seed": 0}, raises=ValueError, rule=TOO_FEW),
        Case("mismatched shapes (10 src points, 9 dst points): ValueError", (a, b[:9], 0.1),
             {"seed": 0}, raises=ValueError, rule=SHAPES_DIFFER),
        Case("threshold = 0 (no pair can be an inlier): ValueError", (a, b, 0.0), {"seed": 0},
             raises=ValueError, rule="threshold <= 0"),
    ]
    return cases


def _align_hidden(rng):
    gt1 = _drive(rng, 180)
    s1 = float(np.round(rng.uniform(0.2, 0.5), 2))
    gt2 = _drive(rng, 250, planar=True)
    gt3 = _drive(rng, 300, hill=8.0)
    s3 = float(np.round(rng.uniform(1.6, 3.0), 2))
    utm = np.array([rng.uniform(2.5e5, 7.5e5), rng.uniform(4.0e6, 6.5e6), rng.uniform(100.0, 1500.0)])
    gt4 = _drive(rng, 120) + utm
    gt5 = _drive(rng, 150)
    s5 = float(np.round(rng.uniform(15.0, 40.0), 1))
    line = np.outer(np.arange(50.0), _integer_direction(rng)) + rng.integers(-20, 21, size=3)
    planar_gt, planar_est = _planar_mirror_pair(rng, gt2)
    return [
        _align_case(f"a monocular estimate at scale {s1:g} with with_scale=False: an SE(3) alignment "
                    "only, the scale stays", gt1, _odometry_estimate(rng, gt1, scale=s1), with_scale=False),
        _align_case("a flat drive, ground truth and a planar estimate each with 1 cm height noise: "
                    "here the naive formula R = U Vᵀ mirrors the estimate", planar_gt, planar_est),
        _align_case(f"a 300 m drive over a hill, drifting estimate at scale {s3:g}, Sim(3)", gt3,
                    _odometry_estimate(rng, gt3, scale=s3), with_scale=True),
        _align_case(f"ground truth in UTM-like coordinates (x = {utm[0] / 1e3:.0f} km, y = {utm[1] / 1e3:.0f} km), "
                    "SE(3)", gt4, _odometry_estimate(rng, gt4 - gt4[0])),
        _align_case(f"a monocular estimate at scale {s5:g}, Sim(3)", gt5,
                    _odometry_estimate(rng, gt5, scale=s5, noise=0.02 * s5), with_scale=True),
        Case("a drive along a straight line: the rotation about the line is not determined "
             "(rank 1): ValueError", (line, line @ g.rot_z(rng.uniform(-3, 3)).T + rng.normal(size=3)),
             raises=ValueError, rule="the positions are degenerate"),
        Case("mismatched lengths (100 ground-truth positions, 99 estimated): ValueError",
             (gt1[:100], gt1[:99]), raises=ValueError, rule="the lengths differ"),
    ]


HIDDEN = {
    'm02.umeyama': {'hidden': _umeyama_hidden},
    'm02.ransac_rigid': {'hidden': _ransac_hidden},
    'm02.align_trajectory': {'hidden': _align_hidden},
}
