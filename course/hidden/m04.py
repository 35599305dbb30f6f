"""Hidden cases of module m04 (instructor side; see odolib.grading.hidden)."""

from __future__ import annotations

import numpy as np
from odolib.geometry import invert_pose, se3, so3_exp
from odolib.grading.core import Case
from odolib.grading.exercises.m04 import (KINECT, LARGE_HINT, NONSQUARE, SMALL_K, _ambiguous_binary, _binary_set, _bumpy_depth, _da_case, _da_verify, _exact_case, _float_set, _noisy_case, _points_in_view, _rendered_pair, _rgbd_case, _rgbd_problem, _shared_neighbour_float, _smooth_image, _squared_ratio_trap, _two_views)


def _pp_hidden(rng):
    return [
        Case("non-square pixels: fx = 480, fy = 540 (which focal length goes with u?)",
             (NONSQUARE, _points_in_view(rng, 8, NONSQUARE))),
        Case("far points (z = 20 ... 60 m)", (KINECT, _points_in_view(rng, 5, z=(20.0, 60.0)))),
        Case("points far off the axis (x, y as large as z): z, not the range, divides",
             (KINECT, np.array([[2.0, 1.5, 2.0], [-1.0, -1.0, 1.0], [3.0, -2.0, 2.5]]))),
        Case("a single point as a (1,3) array", (KINECT, np.array([[0.3, -0.2, 1.7]]))),
        Case("points given as a list of lists", (KINECT, [[0.1, 0.2, 1.0], [-0.4, 0.1, 3.0]])),
        Case("200 random points", (NONSQUARE, _points_in_view(rng, 200, NONSQUARE))),
        Case("a point behind the camera (z = -1): ValueError",
             (KINECT, np.array([[0.0, 0.0, 2.0], [0.1, 0.1, -1.0]])), raises=ValueError),
        Case("a point on the camera plane (z = 0): ValueError",
             (KINECT, np.array([[0.5, 0.5, 0.0]])), raises=ValueError),
    ]


def _bp_hidden(rng):
    return [
        Case("non-square pixels: fx = 480, fy = 540",
             (NONSQUARE, rng.uniform([0, 0], [640, 480], (8, 2)), rng.uniform(0.5, 5, 8))),
        Case("image corners at 3 m (far off the axis the range is much larger than z)",
             (KINECT, np.array([[0.0, 0.0], [639.0, 0.0], [0.0, 479.0], [639.0, 479.0]]),
              np.full(4, 3.0))),
        Case("pixels and depths given as lists", (KINECT, [[100.0, 50.0], [400.0, 300.0]], [1.5, 2.5])),
        Case("300 random pixels", (NONSQUARE, rng.uniform([0, 0], [640, 480], (300, 2)),
                                   rng.uniform(0.3, 8.0, 300))),
        Case("a missing depth (0): ValueError",
             (KINECT, np.array([[10.0, 20.0], [30.0, 40.0]]), np.array([1.0, 0.0])), raises=ValueError),
        Case("3 pixels but 2 depths: ValueError",
             (KINECT, np.array([[10.0, 20.0], [30.0, 40.0], [5.0, 5.0]]), np.array([1.0, 2.0])),
             raises=ValueError),
    ]


def _md_hidden(rng):
    a1, a2 = _binary_set(rng, 40, 10, 15)
    c1, c2 = _binary_set(rng, 30, 5, 20, ratio=0.7, cross_check=False)
    f1, f2 = _float_set(rng, 60, 20, 30, dim=128)
    b1, b2 = _ambiguous_binary(rng)
    s1, s2 = _shared_neighbour_float(rng)
    q1, q2 = _squared_ratio_trap()
    e1, e2 = _binary_set(rng, 5, 0, 0)
    return [
        Case("binary descriptors, 40 copies, 10 + 15 distractors", (a1, a2), {"ratio": 0.8, "cross_check": True}),
        Case("binary descriptors, ratio 0.7 and no cross-check", (c1, c2), {"ratio": 0.7, "cross_check": False}),
        Case("128-d float descriptors, 60 copies, 20 + 30 distractors", (f1, f2),
             {"ratio": 0.8, "cross_check": True}),
        Case("the ambiguous descriptor with ratio=None (no ratio test: it is kept)", (b1, b2),
             {"ratio": None, "cross_check": True}),
        Case("the shared nearest neighbour without the cross-check (both pairs are kept)", (s1, s2),
             {"ratio": 0.8, "cross_check": False}),
        Case("nearest at distance 0.85, second at 1.0 with ratio 0.8: the ratio is on distances, "
             "not squared distances", (q1, q2), {"ratio": 0.8, "cross_check": True}),
        Case("the default arguments (ratio=0.8, cross_check=True)", (a1, a2)),
        Case("five binary descriptors and their exact copies shuffled", (e1, e2),
             {"ratio": 0.8, "cross_check": True}),
        Case("no descriptors in the second image: no matches, an empty (0, 2) array",
             (a1, np.zeros((0, 32), np.uint8)), {"ratio": 0.8, "cross_check": True}),
    ]


def _rgbd_hidden(rng):
    cases = []
    P, Q, _, truth = _rgbd_problem(rng, 120, 0.6)
    cases.append(_rgbd_case("120 matches, 60 % wrong, 1000 iterations", P, Q, truth, 0.05,
                            iterations=1000, seed=11))
    P, Q, _, truth = _rgbd_problem(rng, 80, 0.25, planar=True)
    cases.append(_rgbd_case("all points on one wall (coplanar), 25 % wrong", P, Q, truth, 0.05, seed=12))
    P, Q, _, truth = _rgbd_problem(rng, 90, 0.35, rot_deg=25.0, trans=0.3)
    cases.append(_rgbd_case("a fast motion: 25 deg and 30 cm between the frames, 35 % wrong", P, Q,
                            truth, 0.05, seed=13))
    P, Q, _, truth = _rgbd_problem(rng, 400, 0.4)
    cases.append(_rgbd_case("400 matches, 40 % wrong", P, Q, truth, 0.05, seed=14))
    P, Q, _, truth = _rgbd_problem(rng, 70, 0.3, threshold=0.02, noise=0.3)
    cases.append(_rgbd_case("a tighter threshold (2 cm) with less noise, 30 % wrong", P, Q, truth,
                            0.02, seed=15))
    P, Q, _, truth = _rgbd_problem(rng, 60, 0.3, rot_deg=0.0, trans=0.0)
    cases.append(_rgbd_case("the camera did not move (T = identity up to noise), 30 % wrong", P, Q,
                            truth, 0.05, seed=16))
    P, Q, _, truth = _rgbd_problem(rng, 60, 0.3)
    cases.append(_rgbd_case("seed=None (any seed must work), 30 % wrong", P, Q, truth, 0.05, seed=None))
    cases += [
        Case("only 2 matches: ValueError", (P[:2], Q[:2]), {"threshold": 0.05}, raises=ValueError),
        Case("10 reference points but 9 current points: ValueError", (P[:10], Q[:9]),
             {"threshold": 0.05}, raises=ValueError),
    ]
    return cases


def _ee_hidden(rng):
    return [
        _exact_case(rng, "noise-free, forward motion (the epipole inside the image)", 25,
                    direction=[0.05, 0.02, 1.0]),
        _exact_case(rng, "noise-free, sideways motion", 25, direction=[1.0, 0.1, 0.0]),
        _exact_case(rng, "noise-free, a 25 deg rotation", 40, rot_deg=25.0),
        _noisy_case(rng, "150 noisy correspondences", 150, 1e-3),
        _noisy_case(rng, "40 correspondences with more noise (1 px)", 40, 2e-3, baseline=0.6),
        _noisy_case(rng, "noisy forward motion", 100, 1e-3, direction=[0.1, 0.0, 1.0], baseline=0.6),
        _noisy_case(rng, "noisy, a 20 deg rotation", 80, 1e-3, rot_deg=20.0),
        Case("only 7 correspondences: ValueError", _two_views(rng, 7)[:2], raises=ValueError),
        Case("10 points in the first image, 9 in the second: ValueError",
             (lambda a: (a[0], a[1][:9]))(_two_views(rng, 10)), raises=ValueError),
    ]


def _pr_hidden(rng):
    I = _smooth_image(rng)
    I2 = _smooth_image(rng)
    D = _bumpy_depth(rng)
    holes = D.copy()
    holes[5:9, 10:20] = 0.0
    holes[20, 3] = np.nan
    holes[0, :] = 0.0
    T = se3(so3_exp([0.01, -0.02, 0.015]), [0.02, -0.01, 0.03])
    big = se3(t=[0.4, 0.0, 0.0])                                  # many pixels leave the image
    behind = se3(t=[0.0, 0.0, -3.0])
    K2 = np.array([[36.0, 0.0, 20.0], [0.0, 48.0, 15.5], [0.0, 0.0, 1.0]])
    I0, D0, I1, Kr, Tr = _rendered_pair("medium")
    return [
        Case("a depth image with holes (0 = missing, and one NaN): those pixels have no residual",
             (I, holes, I2, SMALL_K, T)),
        Case("a large sideways motion: pixels whose point leaves the current image are dropped",
             (I, D, I2, SMALL_K, big)),
        Case("the camera moved 3 m forward past the scene: every point is behind it, no "
             "residuals (an empty array)", (I, D, I2, SMALL_K, behind)),
        Case("random smooth images and a random small motion", (I, D, I2, SMALL_K, T)),
        Case("non-square pixels fx = 36, fy = 48 and an off-centre principal point",
             (I, D, I2, K2, T)),
        Case("the inverse motion (T maps reference into current coordinates, not back)",
             (I, D, I2, SMALL_K, invert_pose(T))),
        Case("a rendered RGB-D pair (160x120) and its true motion", (I0, D0, I1, Kr, Tr)),
        Case("uint8 images", (np.round(I).astype(np.uint8), D, np.round(I2).astype(np.uint8), SMALL_K, T)),
    ]


def _da_hidden(rng):
    I0, D0, I1, K, T = _rendered_pair("large")
    from odolib.geometry import se3_exp, se3_log
    T_close = se3_exp(0.9 * se3_log(T))
    return [
        _da_case("a motion of 7.5 cm and 5.3 deg (about 12 px): too large for a single pyramid "
                 "level, levels=3", "large", hint=LARGE_HINT, levels=3),
        _da_case("another large motion (7 cm, 5 deg) with levels=4", "large2", hint=LARGE_HINT,
                 levels=4),
        Case("the large motion with a good initial guess T_init (90 % of the way) and levels=1",
             (I0, D0, I1, K), {"T_init": T_close, "levels": 1}, verify=_da_verify(T)),
        _da_case("the camera moves 6 cm along its optical axis", "forward", levels=3),
        _da_case("a pure pan of 1.7 deg", "pan", levels=3),
        _da_case("the small motion with levels=2", "small", levels=2),
    ]


HIDDEN = {
    'm04.project_points': {'hidden': _pp_hidden},
    'm04.backproject': {'hidden': _bp_hidden},
    'm04.match_descriptors': {'hidden': _md_hidden},
    'm04.rgbd_motion': {'hidden': _rgbd_hidden},
    'm04.essential_eight_point': {'hidden': _ee_hidden},
    'm04.photometric_residuals': {'hidden': _pr_hidden},
    'm04.direct_align': {'hidden': _da_hidden},
}
