"""Hidden cases of module m03 (instructor side; see odolib.grading.hidden).

Every case that is not an invalid input draws its inputs from the generator ``rng`` (seeded by
the grader from the course secret and the student id): the points, and the numbers the case is
about (voxel sizes and offsets, kernel scales and residuals, turns), which the descriptions
format. lidar_odometry's cases draw a held-back drive of the course's pool instead; deskew_scan's
draw the sweeps, the motions and the reference times.
"""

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
from odolib.grading.exercises.m03 import (DS_ANY_ORDER, DS_AT_REF, DS_DELTA, DS_DT, DS_POINTS, DS_PURE, DS_SPAN, DS_T_REF,
                                          DS_TIMES, ds_case, ds_drive, ds_sweep)

#: The words of the stubs' docstrings that state what a case checks (Case.rule).
LISTS = "a list of lists is fine"
TIES = "if several dst points are equally close, any of their indices is right"
BOUNDARY = "voxel i spans [i v, (i + 1) v)"


def _unit(rng) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def _nn_hidden(rng):
    a = rng.uniform(-10, 10, (400, 3))
    b = rng.uniform(-10, 10, (700, 3))
    far = _unit(rng) * rng.uniform(1.0e6, 1.4e6)     # the expanded |a|² - 2 a·b + |b|² cancels here
    c = far + rng.uniform(0, 1, (50, 3))
    d = far + rng.uniform(0, 1, (80, 3))
    dup = rng.uniform(0, 1, (30, 3))
    dup_dst = np.vstack([dup, dup])[rng.permutation(60)]   # every dst point twice: either index is right
    s, t = rng.uniform(-3, 3, (25, 3)), rng.uniform(-3, 3, (25, 3))
    return [
        _nn_case("400 src and 700 dst points in a 20 m cube", a, b),
        _nn_case("as many src as dst points (25 each: which way round is the search?)", s, t),
        _nn_case("a single dst point: every src point pairs with it", a[:10].copy(), b[:1].copy()),
        _nn_case(f"clouds {np.linalg.norm(far) / 1e3:.0f} km from the origin (precision of the distance)", c, d),
        _nn_case("dst contains every point twice (ties: either copy is right)", dup + rng.normal(0, 0.01, (30, 3)),
                 dup_dst, rule=TIES),
        _nn_case("points given as Python lists", a[:5].tolist(), b[:7].tolist(), rule=LISTS),
        _nn_case("src and dst identical (distance 0, index i for point i)", b[:50].copy(), b[:50].copy()),
    ]


def _boundary_points(rng, v: float) -> np.ndarray:
    """Points exactly on voxel boundaries (integer multiples of v, some negative) and just below
    and above them; v is a power of two, so that i v and (i v) / v are exact in floating point."""
    corner = rng.integers(-6, 7, size=3) * v                 # on three boundaries
    eps = 0.02 * v
    signs = rng.choice([-1.0, 1.0], size=3)
    neg = -np.abs(rng.integers(1, 7, size=3)) * v            # on boundaries at negative coordinates
    return np.array([
        corner,
        corner - eps * signs,                                  # next to it: across some boundaries
        corner + eps * signs,
        corner + eps * rng.uniform(0.2, 1.0, size=3),          # just above: the same voxel as the corner
        neg,
        neg - eps * rng.uniform(0.2, 1.0, size=3),             # just below: the voxel below
    ])


def _one_voxel(rng, cloud, v: float):
    """``cloud`` moved into one voxel of size v (larger than the cloud), of random index."""
    lo, hi = cloud.min(axis=0), cloud.max(axis=0)
    index = rng.integers(-3, 4, size=3)
    return cloud - lo + index * v + rng.uniform(0.05, 0.95, size=3) * (v - (hi - lo))


def _vd_hidden(rng):
    scene = room_scene(1500, seed=rng)
    v_fine = float(np.round(rng.uniform(0.2, 0.4), 2))
    v_coarse = float(np.round(rng.uniform(1.5, 3.0), 1))
    v_tiny = float(np.round(rng.uniform(0.0005, 0.002), 5))
    v_one = float(np.round(rng.uniform(30.0, 80.0)))
    center = rng.uniform(-60.0, 60.0, size=3)
    far = rng.uniform(-1, 1, (200, 3)) + center
    v_far = float(np.round(rng.uniform(0.5, 0.9), 2))
    v_edge = float(2.0 ** rng.integers(-3, 2))                # 0.125 .. 2 m
    v_list = float(np.round(rng.uniform(0.3, 0.6), 2))
    return [
        Case(f"a room scene of {len(scene)} points, voxel size {v_fine:g} m", (scene, v_fine)),
        Case(f"the same scene, voxel size {v_coarse:g} m (many points per voxel)", (scene, v_coarse)),
        Case(f"a tiny voxel of {v_tiny * 1e3:g} mm: every point is its own voxel", (scene[:200], v_tiny)),
        Case(f"all points in one {v_one:g} m voxel: a single centroid", (_one_voxel(rng, scene[:100], v_one), v_one)),
        Case(f"a cluster around ({center[0]:.0f}, {center[1]:.0f}, {center[2]:.1f}): voxels are anchored at the "
             f"origin, not at the cloud", (far, v_far)),
        Case(f"points on and next to voxel boundaries ({v_edge:g} m voxels)", (_boundary_points(rng, v_edge), v_edge),
             rule=BOUNDARY),
        Case("points given as a Python list", (scene[:50].tolist(), v_list), rule=LISTS),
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
    yaw = float(rng.choice([-1.0, 1.0]) * rng.uniform(np.radians(11), np.radians(16)))
    phi, shift = rng.uniform(0.0, 2.0 * np.pi), rng.uniform(0.4, 0.6)
    T = g.se3(g.rot_z(yaw), [shift * np.cos(phi), shift * np.sin(phi), 0.0])
    cases.append(_icp_case(f"a planar outline turned by {np.degrees(yaw):.0f}° (coplanar points: mind the "
                           f"reflection)", _moved(ring[1::2], T), ring))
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
             raises=ValueError, rule="ValueError if k > N"),
    ]


def _p2l_hidden(rng):
    src, dst, n = _independent(rng, 1500, 0.08, 0.25, noise=0.002)
    src2, dst2, n2 = _independent(rng, 1000, 0.15, 0.4)
    src3 = np.vstack([src2, _outlier_points(rng, 150)])
    box = box_surface(900, size=(2.0, 1.5, 1.0), seed=rng)
    T = random_pose(0.2, 0.3, seed=rng)
    box_src = _moved(box_surface(900, size=(2.0, 1.5, 1.0), seed=rng), T)
    return [
        # independent samplings: the result is where the iteration settles, which another correct
        # method reaches within about a millimetre (point-to-point steps end 3 mm or 0.08° off and more)
        _p2l_case("independent noisy samplings (2 mm) of the room, 4.6° and 0.25 m apart", src, dst, n,
                  max_distance=1.0, t_tol=2e-3, r_tol=1e-3),
        _p2l_case(f"{len(src3) - len(src2)} of the {len(src3)} src points "
                  f"({(len(src3) - len(src2)) / len(src3):.0%}) are 5 m above the scene, max_distance = 0.8 m",
                  src3, dst2, n2, max_distance=0.8, t_tol=2e-3, r_tol=1e-3),
        _p2l_case("two samplings of a box surface, 11° and 0.3 m apart", box_src, box,
                  estimate_normals(box, k=10), max_distance=1.0, t_tol=2e-3, r_tol=1e-3),
        _p2l_case("src and dst identical: T stays the identity, rms 0", dst2[:400].copy(), dst2, n2),
    ]


def _scale(rng, lo: float, hi: float) -> float:
    """A kernel scale k in [lo, hi], with three significant digits (as shown in the description)."""
    return float(f"{rng.uniform(lo, hi):.3g}")


def _tukey_beyond(rng) -> Case:
    k = _scale(rng, 0.5, 3.0)
    beyond = [float(f"{rng.uniform(1.1, 1.5) * k:.3g}"), float(f"{-rng.uniform(3.0, 6.0) * k:.3g}")]
    inside = [float(f"{rng.uniform(0.1, 0.5) * k:.3g}"), float(f"{-rng.uniform(0.8, 0.97) * k:.3g}")]
    r = np.array(inside + beyond)[rng.permutation(4)]
    return Case(f"Tukey, k = {k:g}: residuals {beyond[0]:g} and {beyond[1]:g} lie beyond k (weight exactly 0)",
                (r, "tukey", k))


def _huber_shape(rng) -> Case:
    k = _scale(rng, 0.3, 2.0)
    shape = [(2, 3), (3, 2), (2, 2, 2)][int(rng.integers(3))]
    r = rng.normal(0.0, 3.0 * k, shape)
    r.flat[int(rng.integers(r.size))] = 0.0                  # r = 0: weight 1, no division by 0
    return Case(f"Huber, k = {k:g}: a {shape} array of residuals, one of them 0 (keep the shape)",
                (r, "huber", k), rule="any shape")


def _gm_huge(rng) -> Case:
    k = _scale(rng, 0.05, 0.3)
    big = float(f"{10 ** rng.uniform(5.5, 6.5):.2g}")
    r = np.array([big, -big * rng.uniform(0.5, 1.0), 0.5 * k])[rng.permutation(3)]
    return Case(f"Geman-McClure, k = {k:g}: huge residuals (up to {big:.1e}) get weight ~ 0, no overflow",
                (r, "geman_mcclure", k))


def _cauchy_list(rng) -> Case:
    k = _scale(rng, 0.5, 3.0)
    r = [0.0] + [float(f"{x:.3g}") for x in rng.normal(0.0, 2.0 * k, 4)]
    return Case(f"Cauchy, k = {k:g}: residuals as a Python list", (r, "cauchy", k), rule="a list is fine")


def _welsch_far(rng) -> Case:
    k = _scale(rng, 0.2, 0.5)
    u = rng.uniform(3.0, 4.0)
    far = float(f"{u * k:.3g}")
    r = np.array([far, -far, 0.3 * k])
    return Case(f"Welsch, k = {k:g}: residuals of ±{far:g} (u = {far / k:.2g}) are almost ignored",
                (r, "welsch", k))


def _kw_hidden(rng):
    cases = []
    for name in KERNELS:
        k = float(np.round(rng.uniform(0.05, 3.0), 3))
        r = rng.normal(0, 2 * k, 12)
        r[:2] = [1.01 * k, -0.99 * k]
        cases.append(Case(f"{_KERNEL_NAMES[name]}, k = {k}: random residuals (just above and below k too)",
                          (r, name, k)))
    cases += [
        _tukey_beyond(rng),
        _huber_shape(rng),
        _gm_huge(rng),
        _cauchy_list(rng),
        _welsch_far(rng),
        Case("an unknown kernel name 'bisquare' (invalid)", (np.ones(3), "bisquare", 1.0), raises=ValueError,
             rule="ValueError for an unknown kernel"),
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


def warm_cache() -> None:
    """Generate the drives the generators read in the current context (with a course secret:
    all ``variants``; without: the public hidden one), so no grading or validation run pays."""
    ctx = context()
    if ctx.secret is not None:
        for k in range(max(1, ctx.variants)):
            held_back_drive(ctx.seed("m03.lidar_odometry", "drive", k), ctx.cache_dir)
    else:
        held_back_drive(PUBLIC_DRIVE_SEED + 1, data_root() / ".grading-cache")


def _lo_hidden(rng):
    return [_drive_case(1, "held back")]


def _lo_graded_basic(rng):
    """The visible cell when graded: a held-back drive too (the public stretch's ground truth is
    in every student's data folder)."""
    return [_drive_case(0, "the visible test, graded on a held-back drive")]


def _ds_car(rng, dt: float):
    """delta_T of a car at 5-20 m/s turning at 0.3-0.9 rad/s either way (with some wobble)."""
    return ds_drive(rng.uniform(5.0, 20.0), rng.choice([-1.0, 1.0]) * rng.uniform(0.3, 0.9), dt, rng)


def _ds_inside(rng, t: np.ndarray) -> float:
    """A reference time 15-40 % or 60-85 % into the sweep (not its start, middle or end)."""
    f = rng.uniform(0.15, 0.4) if rng.random() < 0.5 else rng.uniform(0.6, 0.85)
    return float(t.min() + f * (t.max() - t.min()))


def _ds_hidden(rng):
    cases = []
    for i, rate in enumerate((10.0, 20.0)):
        dt = 1.0 / rate
        p, t = ds_sweep(rng, int(rng.integers(300, 600)), rng.uniform(1.0, 500.0), dt)
        t_ref = _ds_inside(rng, t)
        cases.append(ds_case(f"random sweep #{i + 1} at {rate:g} Hz from t = {t.min():.3f} s, t_ref = {t_ref:.4f} s",
                             p, t, _ds_car(rng, dt), dt, t_ref))
    dt = float(np.round(rng.uniform(0.5, 2.0), 2))
    angle = rng.uniform(1.6, 2.6)
    axis = rng.normal(size=3)
    turn = g.se3(g.so3_exp(angle * axis / np.linalg.norm(axis)), rng.uniform(-2.0, 2.0, 3))
    p, t = ds_sweep(rng, 300, rng.uniform(0.0, 50.0), dt)
    t_ref = _ds_inside(rng, t)
    cases.append(ds_case(f"a large rotation: delta_T turns by {np.degrees(angle):.0f}° and moves "
                         f"{np.linalg.norm(turn[:3, 3]):.2f} m in dt = {dt:g} s, a sweep as long, t_ref = {t_ref:.4f} s "
                         f"(the SE(3) exponential, not rotation and translation apart)", p, t, turn, dt, t_ref))
    dt = 0.1
    for share in (rng.uniform(0.3, 0.7), rng.uniform(1.5, 2.5)):
        p, t = ds_sweep(rng, 300, rng.uniform(1.0, 500.0), share * dt)
        t_ref = _ds_inside(rng, t)
        cases.append(ds_case(f"the times span {share * dt:.3f} s, delta_T is the motion over dt = {dt:g} s, "
                             f"t_ref = {t_ref:.4f} s (no normalisation by the span of the times)",
                             p, t, _ds_car(rng, dt), dt, t_ref, rule=DS_SPAN))
    p, t = ds_sweep(rng, 300, rng.uniform(1.0, 500.0), dt)
    t_ref = float(t.max() + rng.uniform(0.02, 0.08))
    cases.append(ds_case(f"t_ref = {t_ref:.4f} s, after the sweep ({t.min():.3f} to {t.max():.3f} s): the frame of "
                         f"the next scan's time", p, t, _ds_car(rng, dt), dt, t_ref, rule=DS_T_REF))
    p, t = ds_sweep(rng, 300, rng.uniform(1.0, 500.0), dt)
    order = rng.permutation(len(t))
    t_ref = _ds_inside(rng, t)
    cases.append(ds_case(f"times in no particular order (points shuffled with them), t_ref = {t_ref:.4f} s",
                         p[order], t[order], _ds_car(rng, dt), dt, t_ref, rule=DS_ANY_ORDER))
    p, t = ds_sweep(rng, 200, rng.uniform(1.0, 500.0), dt)
    v = rng.uniform(5.0, 25.0) * np.array([1.0, rng.uniform(-0.1, 0.1), rng.uniform(-0.05, 0.05)])
    t_ref = _ds_inside(rng, t)
    cases.append(ds_case(f"a pure translation (R = I, θ = 0) at {np.linalg.norm(v):.1f} m/s, t_ref = {t_ref:.4f} s",
                         p, t, g.se3(np.eye(3), v * dt), dt, t_ref, rule=DS_PURE))
    p, t = ds_sweep(rng, 200, rng.uniform(1.0, 500.0), dt)
    k = int(rng.integers(len(t)))
    cases.append(ds_case(f"t_ref = times[{k}] = {t[k]:.4f} s: point {k} stays where it is",
                         p, t, _ds_car(rng, dt), dt, float(t[k]), rule=DS_AT_REF))
    p, t = ds_sweep(rng, 20, 0.0, dt)
    D = ds_drive(10.0, 0.5, dt)
    cases += [
        ds_case("points of shape (N,2) (invalid): ValueError naming points", p[:, :2].copy(), t, D, dt, 0.05,
                raises=ValueError, rule=DS_POINTS, argument="points"),
        ds_case("one time fewer than points (invalid): ValueError naming times", p, t[:-1].copy(), D, dt, 0.05,
                raises=ValueError, rule=DS_TIMES, argument="times"),
        ds_case("delta_T of shape (3,3) (invalid): ValueError naming delta_T", p, t, D[:3, :3].copy(), dt, 0.05,
                raises=ValueError, rule=DS_DELTA, argument="delta_T"),
        ds_case("dt = 0 (invalid): ValueError naming dt", p, t, D, 0.0, 0.05, raises=ValueError, rule=DS_DT,
                argument="dt"),
    ]
    return cases


HIDDEN = {
    'm03.nearest_neighbors': {'hidden': _nn_hidden},
    'm03.voxel_downsample': {'hidden': _vd_hidden},
    'm03.icp_point_to_point': {'hidden': _p2p_hidden},
    'm03.estimate_normals': {'hidden': _en_hidden},
    'm03.icp_point_to_plane': {'hidden': _p2l_hidden},
    'm03.kernel_weight': {'hidden': _kw_hidden},
    'm03.lidar_odometry': {'hidden': _lo_hidden, GRADED_BASIC: _lo_graded_basic},
    'm03.deskew_scan': {'hidden': _ds_hidden},
}
