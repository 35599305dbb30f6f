"""Hidden cases of module m03 (instructor side; see odolib.grading.hidden)."""

from __future__ import annotations

import numpy as np
from odolib import geometry as g
from odolib.grading.core import Case
from odolib.grading.hidden import GRADED_BASIC, context
from odolib.sim.sequences import data_root
from odolib.kernels import KERNELS
from odolib.normals import estimate_normals
from odolib.shapes import box_surface, outline_2d, random_pose, room_scene
from odolib.grading.exercises.m03 import (_KERNEL_NAMES, _icp_case, _independent, held_back_drive, lidar_case, _moved, _nn_case, _outlier_points, _p2l_case, _plane, _sphere)


def _nn_hidden(rng):
    a = rng.uniform(-10, 10, (400, 3))
    b = rng.uniform(-10, 10, (700, 3))
    far = np.array([4e5, -1e6, 3e5])
    c = far + rng.uniform(0, 1, (50, 3))
    d = far + rng.uniform(0, 1, (80, 3))
    dup = rng.uniform(0, 1, (30, 3))
    dup_dst = np.vstack([dup, dup])                  # every dst point twice: either index is right
    s, t = rng.uniform(-3, 3, (25, 3)), rng.uniform(-3, 3, (25, 3))
    return [
        _nn_case("400 src and 700 dst points in a 20 m cube", a, b),
        _nn_case("as many src as dst points (25 each: which way round is the search?)", s, t),
        _nn_case("a single dst point: every src point pairs with it", a[:10].copy(), b[:1].copy()),
        _nn_case("clouds 1000 km from the origin (precision of the distance)", c, d),
        _nn_case("dst contains every point twice (ties: either copy is right)", dup + 0.01, dup_dst),
        _nn_case("points given as Python lists", a[:5].tolist(), b[:7].tolist()),
        _nn_case("src and dst identical (distance 0, index i for point i)", b[:50].copy(), b[:50].copy()),
    ]


def _vd_hidden(rng):
    scene = room_scene(1500, seed=rng)
    far = rng.uniform(-1, 1, (200, 3)) + [-37.3, 12.1, -5.5]
    boundary = np.array([[1.0, 0.5, 0.0], [0.99, 0.49, 0.01], [1.01, 0.51, -0.01], [-1.0, -0.5, 0.0]])
    return [
        Case("a room scene of 1500 points, voxel size 0.3 m", (scene, 0.3)),
        Case("the same scene, voxel size 2 m (many points per voxel)", (scene, 2.0)),
        Case("a tiny voxel of 1 mm: every point is its own voxel", (scene[:200], 0.001)),
        Case("all points in one 50 m voxel: a single centroid", (scene[:100] + 10.0, 50.0)),
        Case("a cluster around (-37, 12, -5.5): voxels are anchored at the origin, not at the cloud",
             (far, 0.7)),
        Case("points on and next to voxel boundaries (0.5 m voxels)", (boundary, 0.5)),
        Case("points given as a Python list", (scene[:50].tolist(), 0.4)),
    ]


def _p2p_hidden(rng):
    cases = []
    for i in range(2):
        dst = room_scene(800, seed=rng)
        T = random_pose(rng.uniform(0.05, 0.2), rng.uniform(0.1, 0.4), seed=rng)
        cases.append(_icp_case(f"a random room scene and motion #{i + 1}", _moved(dst[rng.permutation(800)[:350]], T),
                               dst))
    dst = room_scene(900, seed=rng)
    T = random_pose(0.1, 0.3, seed=rng)
    crop = dst[dst[:, 0] > 0.0]
    cases.append(_icp_case("src covers only part of the scene (x > 0)", _moved(crop, T), dst))
    # clutter 0.4-0.5 m above open floor and far outliers; max_distance 0.3 m rejects both
    floor = dst[(np.abs(dst[:, 2]) < 0.1) & (dst[:, 0] < -2.5) & (dst[:, 1] < 0.0)]
    clutter = floor[rng.choice(len(floor), 60)] + [0.0, 0.0, 0.0]
    clutter[:, 2] = rng.uniform(0.42, 0.5, len(clutter))
    T = random_pose(0.04, 0.08, seed=rng)
    src = np.vstack([_moved(dst[::2], T), _moved(clutter, T), _moved(_outlier_points(rng, 40), T)])
    cases.append(_icp_case("points hanging 0.42-0.5 m above the floor and 5 m above the scene, "
                           "max_distance = 0.3 m (compare distances, not squared distances)",
                           src, dst, max_distance=0.3))
    ring = outline_2d(300, seed=rng)
    T = g.se3(g.rot_z(-0.25), [-0.4, 0.3, 0.0])
    cases.append(_icp_case("a planar outline turned by -14° (coplanar points: mind the reflection)",
                           _moved(ring[1::2], T), ring))
    box = box_surface(700, size=(2.0, 1.0, 0.6), seed=rng)
    T = random_pose(0.5, 0.5, seed=rng)
    cases.append(_icp_case("a box 2 x 1 x 0.6 m turned by 29°, initial guess 5° away", _moved(box[::2], T),
                           box, T_init=T @ random_pose(0.08, 0.05, seed=rng)))
    a = room_scene(1200, seed=rng, noise=0.003)
    T = random_pose(0.06, 0.15, seed=rng)
    b = _moved(room_scene(1200, seed=rng, noise=0.003), T)
    cases.append(_icp_case("two independent noisy samplings of the scene (the result is where the "
                           "iteration settles, not the true motion)", b, a, max_distance=1.0,
                           max_iterations=40, tolerance=1e-7, t_tol=2e-3, r_tol=1e-3))
    cases.append(_icp_case("max_iterations = 3: stop after three iterations even if not converged",
                           _moved(dst[::2], random_pose(0.2, 0.5, seed=rng)), dst, max_iterations=3))
    return cases


def _en_hidden(rng):
    return [
        Case("a noisy room scene (3 mm), k = 15", (room_scene(900, seed=rng, noise=0.003),), {"k": 15}),
        Case("a box surface (edges and corners), k = 10", (box_surface(500, size=(1.0, 2.0, 0.5), seed=rng),),
             {"k": 10}),
        Case("the smallest neighbourhood, k = 3 (the point and its two nearest neighbours)",
             (_plane(rng, 200, [0.0, 0.0, 1.0], 0.01),), {"k": 3}),
        Case("a sphere, k = 25 (wide neighbourhoods: the mean must be subtracted)", (_sphere(rng, 600, 1.0),),
             {"k": 25}),
        Case("a plane 100 m from the origin, k = 10", (_plane(rng, 300, [0.2, -1.0, 0.4], 0.002) + 100.0,),
             {"k": 10}),
        Case("k larger than the number of points (invalid)", (rng.normal(size=(5, 3)),), {"k": 10},
             raises=ValueError),
    ]


def _p2l_hidden(rng):
    src, dst, n = _independent(rng, 1500, 0.08, 0.25, noise=0.002)
    src2, dst2, n2 = _independent(rng, 1000, 0.15, 0.4)
    src3 = np.vstack([src2, _outlier_points(rng, 150)])
    box = box_surface(900, size=(2.0, 1.5, 1.0), seed=rng)
    T = random_pose(0.2, 0.3, seed=rng)
    box_src = _moved(box_surface(900, size=(2.0, 1.5, 1.0), seed=rng), T)
    return [
        _p2l_case("independent noisy samplings (2 mm) of the room, 4.6° and 0.25 m apart", src, dst, n,
                  max_distance=1.0),
        _p2l_case("15 % of src are points 5 m above the scene, max_distance = 0.8 m", src3, dst2, n2,
                  max_distance=0.8),
        _p2l_case("two samplings of a box surface, 11° and 0.3 m apart", box_src, box,
                  estimate_normals(box, k=10), max_distance=1.0),
        _p2l_case("src and dst identical: T stays the identity, rms 0", dst2[:400].copy(), dst2, n2),
    ]


def _kw_hidden(rng):
    cases = []
    for name in KERNELS:
        k = float(np.round(rng.uniform(0.05, 3.0), 3))
        r = rng.normal(0, 2 * k, 12)
        r[:2] = [1.01 * k, -0.99 * k]
        cases.append(Case(f"{_KERNEL_NAMES[name]}, k = {k}: random residuals (just above and below k too)",
                          (r, name, k)))
    cases += [
        Case("Tukey, k = 2: residuals 2.5 and -10 lie beyond k (weight exactly 0)",
             (np.array([0.5, 1.9, 2.5, -10.0]), "tukey", 2.0)),
        Case("Huber, k = 1: a (2,3) array of residuals (keep the shape)",
             (np.array([[0.2, -3.0, 1.5], [-0.7, 8.0, 0.0]]), "huber", 1.0)),
        Case("Geman-McClure, k = 0.1: huge residuals (1e6) get weight ~ 0, no overflow",
             (np.array([1e6, -1e6, 0.05]), "geman_mcclure", 0.1)),
        Case("Cauchy, k = 2: residuals as a Python list", ([0.0, 1.0, -2.0, 6.0], "cauchy", 2.0)),
        Case("Welsch, k = 0.3: residuals of 1 m (u = 3.3) are almost ignored",
             (np.array([1.0, -1.0, 0.1]), "welsch", 0.3)),
        Case("an unknown kernel name 'bisquare' (invalid)", (np.ones(3), "bisquare", 1.0), raises=ValueError),
    ]
    return cases


#: The seed of the hidden drive without a course secret (a self-study reader running the
#: solution notebook); the grader draws from ``variants`` drives seeded by the secret.
PUBLIC_DRIVE_SEED = 3707


def _drive_case(offset: int, what: str):
    """One of the course's ``variants`` drives seeded by the secret, chosen per student (the
    visible and the hidden cell get different ones); without a secret, a public drive."""
    ctx = context()
    if ctx.secret is not None:
        variants = max(1, ctx.variants)
        k = (ctx.student_seed("m03.lidar_odometry", "variant") + offset) % variants
        seed, cache = ctx.seed("m03.lidar_odometry", "drive", k), ctx.cache_dir
    else:
        seed, cache = PUBLIC_DRIVE_SEED + offset, data_root() / ".grading-cache"
    scans, gt, kiss, words = held_back_drive(seed, cache)
    return lidar_case(f"{what}: {words}", scans, gt, kiss)


def _lo_hidden(rng):
    return [_drive_case(1, "held back")]


def _lo_graded_basic(rng):
    """The visible cell when graded: a held-back drive too (the public stretch's ground truth is
    in every student's data folder)."""
    return [_drive_case(0, "the visible test, graded on a held-back drive")]


HIDDEN = {
    'm03.nearest_neighbors': {'hidden': _nn_hidden},
    'm03.voxel_downsample': {'hidden': _vd_hidden},
    'm03.icp_point_to_point': {'hidden': _p2p_hidden},
    'm03.estimate_normals': {'hidden': _en_hidden},
    'm03.icp_point_to_plane': {'hidden': _p2l_hidden},
    'm03.kernel_weight': {'hidden': _kw_hidden},
    'm03.lidar_odometry': {'hidden': _lo_hidden, GRADED_BASIC: _lo_graded_basic},
}
