"""Hidden cases of module m04 (instructor side; see odolib.grading.hidden).

Every case of valid input is drawn from the generator's rng (the student's seed): points,
intrinsics, descriptors, motions, depth images, and for the rendered image pairs the scene
itself (odolib.grading.exercises.m04._drawn_scene: layout, texture patches, camera pose) and
the motion (a drawn direction, sized like the trap it is about). Cases of invalid input may
coincide between students.
"""

from __future__ import annotations

import functools

import numpy as np
from odolib import direct
from odolib.camera import T_BODY_OPTICAL
from odolib.geometry import invert_pose, rot_z, se3, se3_exp, se3_log, so3_exp, so3_log
from odolib.grading.core import Case
from odolib.grading.exercises.m04 import (KINECT, LARGE_HINT, NONSQUARE, SMALL_K, _ambiguous_binary, _binary_set, _da_verify, _drawn_depth, _drawn_pair, _drawn_scene, _essential_verify, _exact_case, _float_set, _median_flow, _points_in_view, _pose_errors, _rgbd_case, _rgbd_problem, _shared_neighbour_float, _smooth_image, _two_views)

# The words of the stubs' docstrings that state what the cases check (tests/test_fair_specification.py).
PP_RAISES = "raises: ValueError if a point has z <= 0"
PP_INPUTS = "an array or a list of lists; one point as (1,3)"
BP_RAISES = "raises: ValueError for a depth <= 0 or a depth array of the wrong length"
BP_INPUTS = "uv and depth may be Python lists"
MD_RATIO = "distances, not squared distances"
MD_EMPTY = "(0,2) if there are none"
RM_RAISES = "raises: ValueError for fewer than 3 matches or mismatched shapes"
RM_SEED = "None = a fresh random seed"
EE_RAISES = "raises: ValueError for N < 8 or mismatched shapes"
PR_EMPTY = "an empty array if there are none"
PR_DTYPE = "any numeric dtype, e.g. uint8"


def _unit(rng) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def _focal_pair(rng, lo: float, hi: float) -> tuple[float, float]:
    """Two focal lengths [px] that differ by 10-25 % (non-square pixels), whole pixels."""
    fx = float(round(rng.uniform(lo, hi)))
    ratio = rng.uniform(1.1, 1.25)
    fy = float(round(fx * ratio if rng.random() < 0.5 else fx / ratio))
    return fx, fy


def _nonsquare_K(rng) -> np.ndarray:
    fx, fy = _focal_pair(rng, 430.0, 560.0)
    cx, cy = (float(round(v, 1)) for v in (319.5 + rng.uniform(-12, 12), 239.5 + rng.uniform(-12, 12)))
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


# ============================================================================ project_points

def _pp_hidden(rng):
    K = _nonsquare_K(rng)
    z = rng.uniform(1.0, 3.0, 4)
    off_axis = np.column_stack([z * rng.choice([-1, 1], 4) * rng.uniform(0.7, 1.5, 4),
                                z * rng.choice([-1, 1], 4) * rng.uniform(0.7, 1.5, 4), z])
    listed = np.round(_points_in_view(rng, 3), 3).tolist()
    return [
        Case(f"non-square pixels: fx = {K[0, 0]:.0f}, fy = {K[1, 1]:.0f} (which focal length goes with u?)",
             (K, _points_in_view(rng, 8, K))),
        Case("far points (z = 20 ... 60 m)", (KINECT, _points_in_view(rng, 5, z=(20.0, 60.0)))),
        Case("points far off the axis (x, y as large as z): z, not the range, divides", (KINECT, off_axis)),
        Case("a single point as a (1,3) array", (KINECT, _points_in_view(rng, 1)), rule=PP_INPUTS),
        Case("points given as a list of lists", (KINECT, listed), rule=PP_INPUTS),
        Case("200 random points", (NONSQUARE, _points_in_view(rng, 200, NONSQUARE))),
        Case("a point behind the camera (z = -1): ValueError",
             (KINECT, np.array([[0.0, 0.0, 2.0], [0.1, 0.1, -1.0]])), raises=ValueError, rule=PP_RAISES),
        Case("a point on the camera plane (z = 0): ValueError",
             (KINECT, np.array([[0.5, 0.5, 0.0]])), raises=ValueError, rule=PP_RAISES),
    ]


# =============================================================================== backproject

def _bp_hidden(rng):
    K = _nonsquare_K(rng)
    depth = float(round(rng.uniform(2.0, 5.0), 2))
    n = int(rng.integers(2, 5))
    uv = np.round(rng.uniform([0, 0], [640, 480], (n, 2)), 1).tolist()
    d = np.round(rng.uniform(0.5, 5.0, n), 2).tolist()
    return [
        Case(f"non-square pixels: fx = {K[0, 0]:.0f}, fy = {K[1, 1]:.0f}",
             (K, rng.uniform([0, 0], [640, 480], (8, 2)), rng.uniform(0.5, 5, 8))),
        Case(f"the four image corners at {depth:.2f} m (far off the axis the range is much larger than z)",
             (KINECT, np.array([[0.0, 0.0], [639.0, 0.0], [0.0, 479.0], [639.0, 479.0]]), np.full(4, depth))),
        Case(f"{n} pixels and their depths given as Python lists", (KINECT, uv, d), rule=BP_INPUTS),
        Case("300 random pixels", (NONSQUARE, rng.uniform([0, 0], [640, 480], (300, 2)),
                                   rng.uniform(0.3, 8.0, 300))),
        Case("a missing depth (0): ValueError",
             (KINECT, np.array([[10.0, 20.0], [30.0, 40.0]]), np.array([1.0, 0.0])), raises=ValueError,
             rule=BP_RAISES),
        Case("3 pixels but 2 depths: ValueError",
             (KINECT, np.array([[10.0, 20.0], [30.0, 40.0], [5.0, 5.0]]), np.array([1.0, 2.0])),
             raises=ValueError, rule=BP_RAISES),
    ]


# ========================================================================= match_descriptors

def _squared_ratio_trap(rng, ratio: float):
    """Float descriptors: one row of d1 has its nearest neighbour at a distance a and its second
    at b with ratio < a/b < sqrt(ratio) (rejected on distances, accepted on squared distances);
    the other rows have a clear, mutual match. Returns d1, d2, a, b."""
    dim, n = int(rng.integers(2, 9)), int(rng.integers(3, 7))
    for _ in range(200):
        centres = rng.normal(size=(n, dim)) * 12.0
        gaps = np.linalg.norm(centres[:, None] - centres[None], axis=2) + 1e9 * np.eye(n)
        if gaps.min() > 8.0:
            break
    b = rng.uniform(0.6, 2.0)
    a = b * rng.uniform(ratio + 0.25 * (np.sqrt(ratio) - ratio), np.sqrt(ratio) - 0.25 * (np.sqrt(ratio) - ratio))
    def towards(c, r):
        d = rng.normal(size=dim)
        return c + r * d / np.linalg.norm(d)

    d2 = [towards(centres[0], a), towards(centres[0], b)] + [towards(c, rng.uniform(0.05, 0.3)) for c in centres[1:]]
    d1, d2 = centres[rng.permutation(n)], np.array(d2)[rng.permutation(n + 1)]
    return d1, d2, a, b


def _md_hidden(rng):
    a1, a2 = _binary_set(rng, 40, 10, 15)
    c1, c2 = _binary_set(rng, 30, 5, 20, ratio=0.7, cross_check=False)
    f1, f2 = _float_set(rng, 60, 20, 30, dim=128)
    b1, b2 = _ambiguous_binary(rng)
    s1, s2 = _shared_neighbour_float(rng)
    ratio = float(round(rng.uniform(0.7, 0.85), 2))
    q1, q2, qa, qb = _squared_ratio_trap(rng, ratio)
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
        Case(f"nearest at distance {qa:.3f}, second at {qb:.3f} (ratio {qa / qb:.3f}) with ratio {ratio:.2f}: "
             f"the ratio is on distances, not squared distances", (q1, q2), {"ratio": ratio, "cross_check": True},
             rule=MD_RATIO),
        Case("the default arguments (ratio=0.8, cross_check=True)", (a1, a2)),
        Case("five binary descriptors and their exact copies shuffled", (e1, e2),
             {"ratio": 0.8, "cross_check": True}),
        Case("no descriptors in the second image: no matches, an empty (0, 2) array",
             (a1, np.zeros((0, 32), np.uint8)), {"ratio": 0.8, "cross_check": True}, rule=MD_EMPTY),
    ]


# =============================================================================== rgbd_motion

def _rgbd_hidden(rng):
    seeds = [int(s) for s in rng.integers(0, 2**31, 6)]
    cases = []
    P, Q, _, truth = _rgbd_problem(rng, 120, 0.6)
    cases.append(_rgbd_case("120 matches, 60 % wrong, 1000 iterations", P, Q, truth, 0.05,
                            iterations=1000, seed=seeds[0]))
    P, Q, _, truth = _rgbd_problem(rng, 80, 0.25, planar=True)
    cases.append(_rgbd_case("all points on one wall (coplanar), 25 % wrong", P, Q, truth, 0.05, seed=seeds[1]))
    P, Q, _, truth = _rgbd_problem(rng, 90, 0.35, rot_deg=25.0, trans=0.3)
    cases.append(_rgbd_case("a fast motion: 25 deg and 30 cm between the frames, 35 % wrong", P, Q,
                            truth, 0.05, seed=seeds[2]))
    P, Q, _, truth = _rgbd_problem(rng, 400, 0.4)
    cases.append(_rgbd_case("400 matches, 40 % wrong", P, Q, truth, 0.05, seed=seeds[3]))
    P, Q, _, truth = _rgbd_problem(rng, 70, 0.3, threshold=0.02, noise=0.3)
    cases.append(_rgbd_case("a tighter threshold (2 cm) with less noise, 30 % wrong", P, Q, truth,
                            0.02, seed=seeds[4]))
    P, Q, _, truth = _rgbd_problem(rng, 60, 0.3, rot_deg=0.0, trans=0.0)
    cases.append(_rgbd_case("the camera did not move (T = identity up to noise), 30 % wrong", P, Q,
                            truth, 0.05, seed=seeds[5]))
    P, Q, _, truth = _rgbd_problem(rng, 60, 0.3)
    case = _rgbd_case("seed=None (any seed must work), 30 % wrong", P, Q, truth, 0.05, seed=None)
    case.rule = RM_SEED
    cases.append(case)
    cases += [
        Case("only 2 matches: ValueError", (P[:2], Q[:2]), {"threshold": 0.05}, raises=ValueError,
             rule=RM_RAISES),
        Case("10 reference points but 9 current points: ValueError", (P[:10], Q[:9]),
             {"threshold": 0.05}, raises=ValueError, rule=RM_RAISES),
    ]
    return cases


# ===================================================================== essential_eight_point

def _noisy(rng, description: str, n: int, noise: float, **kw) -> Case:
    """A noisy two-view case (as _noisy_case), drawn again until the reference's E encodes the
    motion within half the check's tolerance (0.75 deg, 3 deg): a few draws in a thousand of 40
    points with 1 px noise are too ill-conditioned for any eight-point estimate."""
    from odolib import epipolar
    for _ in range(50):
        x1, x2, T = _two_views(rng, n, noise, **kw)
        if _essential_verify(x1, x2, T, 0.75, 3.0)(epipolar.essential_eight_point(x1, x2)) is None:
            return Case(description, (x1, x2), verify=_essential_verify(x1, x2, T, 1.5, 6.0))
    raise RuntimeError("could not draw a well-conditioned two-view case")


def _ee_hidden(rng):
    forward = [rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), 1.0]
    sideways = [rng.choice([-1.0, 1.0]), rng.uniform(-0.15, 0.15), rng.uniform(-0.1, 0.1)]
    noisy_forward = [rng.uniform(-0.15, 0.15), rng.uniform(-0.15, 0.15), 1.0]
    return [
        _exact_case(rng, "noise-free, forward motion (the epipole inside the image)", 25, direction=forward),
        _exact_case(rng, "noise-free, sideways motion", 25, direction=sideways),
        _exact_case(rng, "noise-free, a 25 deg rotation", 40, rot_deg=25.0),
        _noisy(rng, "150 noisy correspondences", 150, 1e-3),
        _noisy(rng, "40 correspondences with more noise (1 px)", 40, 2e-3, baseline=0.6),
        _noisy(rng, "noisy forward motion", 100, 1e-3, direction=noisy_forward, baseline=0.6),
        _noisy(rng, "noisy, a 20 deg rotation", 80, 1e-3, rot_deg=20.0),
        Case("only 7 correspondences: ValueError", _two_views(rng, 7)[:2], raises=ValueError, rule=EE_RAISES),
        Case("10 points in the first image, 9 in the second: ValueError",
             (lambda a: (a[0], a[1][:9]))(_two_views(rng, 10)), raises=ValueError, rule=EE_RAISES),
    ]


# ===================================================================== photometric_residuals

def _drawn_depth_image(rng, shape=(30, 40)) -> np.ndarray:
    """A smooth bumpy surface 1.6-2.6 m away (the hidden twin of _bumpy_depth)."""
    v, u = np.mgrid[: shape[0], : shape[1]].astype(float)
    p = rng.uniform([4.0, 4.0, 0.0, 0.0], [8.0, 7.0, 2 * np.pi, 2 * np.pi])
    return (rng.uniform(1.8, 2.3) + rng.uniform(0.15, 0.35) * np.sin(u / p[0] + p[2]) * np.cos(v / p[1] + p[3])
            + rng.uniform(-0.004, 0.004) * u + rng.uniform(-0.004, 0.004) * v)


def _small_motion(rng, trans: float, rot_deg: float) -> np.ndarray:
    return se3(so3_exp(_unit(rng) * np.radians(rot_deg)), _unit(rng) * trans)


def _pr_hidden(rng):
    I, I2 = _smooth_image(rng), _smooth_image(rng)
    D = _drawn_depth_image(rng)
    holes = D.copy()
    r0, c0 = int(rng.integers(2, 22)), int(rng.integers(2, 28))
    holes[r0:r0 + int(rng.integers(2, 6)), c0:c0 + int(rng.integers(4, 11))] = 0.0
    holes[int(rng.integers(0, 30)), int(rng.integers(0, 40))] = np.nan
    if rng.random() < 0.5:
        holes[int(rng.integers(0, 30)), :] = 0.0
    else:
        holes[:, int(rng.integers(0, 40))] = 0.0
    T = _small_motion(rng, rng.uniform(0.02, 0.04), rng.uniform(1.0, 2.0))
    side = rng.choice([-1.0, 1.0]) * rng.uniform(0.35, 0.45)
    big = se3(t=[side, rng.uniform(-0.05, 0.05), 0.0])                 # many pixels leave the image
    ahead = float(np.nanmax(D)) + rng.uniform(0.4, 1.2)
    behind = se3(t=[rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), -ahead])
    fx, fy = _focal_pair(rng, 32.0, 44.0)
    cx, cy = (float(round(c + rng.choice([-1.0, 1.0]) * rng.uniform(1.5, m), 1)) for c, m in ((19.5, 4.0), (14.5, 3.0)))
    K2 = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    seed, noise = int(rng.integers(2**62)), [int(n) for n in rng.integers(0, 2**31, 2)]
    motion = _small_motion(rng, rng.uniform(0.02, 0.045), rng.uniform(1.5, 3.0))
    I0, D0, I1, Kr, Tr = _drawn_pair(seed, motion[:3, :3], motion[:3, 3], noise)
    return [
        Case("a depth image with holes (0 = missing, and one NaN): those pixels have no residual",
             (I, holes, I2, SMALL_K, T)),
        Case(f"a large sideways motion ({100 * abs(side):.0f} cm): pixels whose point leaves the current image "
             f"are dropped", (I, D, I2, SMALL_K, big)),
        Case(f"the camera moved {ahead:.1f} m forward past the scene: every point is behind it, no "
             f"residuals (an empty array)", (I, D, I2, SMALL_K, behind), rule=PR_EMPTY),
        Case("random smooth images and a random small motion", (I, D, I2, SMALL_K, T)),
        Case(f"non-square pixels fx = {fx:.0f}, fy = {fy:.0f} and an off-centre principal point "
             f"({cx:.1f}, {cy:.1f})", (I, D, I2, K2, T)),
        Case("the inverse motion (T maps reference into current coordinates, not back)",
             (I, D, I2, SMALL_K, invert_pose(T))),
        Case("a rendered RGB-D pair (160x120) and its true motion", (I0, D0, I1, Kr, Tr)),
        Case("uint8 images", (np.round(I).astype(np.uint8), D, np.round(I2).astype(np.uint8), SMALL_K, T),
             rule=PR_DTYPE),
    ]


# ============================================================================== direct_align

def _second_opinion(I_ref, D_ref, I_cur, K, T_init=None, levels=3):
    """An independent direct alignment (the solution notebook's: forward-compositional
    Gauss-Newton with Huber weights, 2x2 pyramids): a drawn case must suit it too."""
    T = np.eye(4) if T_init is None else np.array(T_init, dtype=float)
    Dr = np.where(np.isfinite(D_ref), D_ref, 0.0)

    def half(a):
        h, w = (a.shape[0] // 2) * 2, (a.shape[1] // 2) * 2
        return 0.25 * (a[0:h:2, 0:w:2] + a[1:h:2, 0:w:2] + a[0:h:2, 1:w:2] + a[1:h:2, 1:w:2])

    def half_depth(d):
        h, w = (d.shape[0] // 2) * 2, (d.shape[1] // 2) * 2
        q = np.stack([d[0:h:2, 0:w:2], d[1:h:2, 0:w:2], d[0:h:2, 1:w:2], d[1:h:2, 1:w:2]])
        good = np.all(q > 0, axis=0) & (q.max(axis=0) - q.min(axis=0) < 0.05 * q.mean(axis=0))
        return np.where(good, q.mean(axis=0), 0.0)

    def bilinear(img, u, v):
        H, W = img.shape
        u0 = np.minimum(np.floor(u).astype(int), W - 2)
        v0 = np.minimum(np.floor(v).astype(int), H - 2)
        a, b = u - u0, v - v0
        return ((1 - a) * (1 - b) * img[v0, u0] + a * (1 - b) * img[v0, u0 + 1]
                + (1 - a) * b * img[v0 + 1, u0] + a * b * img[v0 + 1, u0 + 1])

    pyramid = [(np.asarray(I_ref, float), Dr, np.asarray(I_cur, float), np.asarray(K, float))]
    for _ in range(int(levels) - 1):
        a, d, c, k = pyramid[-1]
        k2 = k.copy()
        k2[0, 0], k2[1, 1] = k[0, 0] / 2, k[1, 1] / 2
        k2[0, 2], k2[1, 2] = (k[0, 2] + 0.5) / 2 - 0.5, (k[1, 2] + 0.5) / 2 - 0.5
        pyramid.append((half(a), half_depth(d), half(c), k2))
    for Il, Dl, Cl, Kl in reversed(pyramid):
        fx, fy, cx, cy = Kl[0, 0], Kl[1, 1], Kl[0, 2], Kl[1, 2]
        gu, gv = np.zeros_like(Cl), np.zeros_like(Cl)
        gu[:, 1:-1] = 0.5 * (Cl[:, 2:] - Cl[:, :-2])
        gv[1:-1, :] = 0.5 * (Cl[2:, :] - Cl[:-2, :])
        vv, uu = np.nonzero(Dl > 0)
        z = Dl[vv, uu]
        X = np.column_stack([(uu - cx) / fx * z, (vv - cy) / fy * z, z])
        I0 = Il[vv, uu]
        H, W = Cl.shape
        for _ in range(20):
            Xc = X @ T[:3, :3].T + T[:3, 3]
            x, y, zc = Xc[:, 0], Xc[:, 1], Xc[:, 2]
            front = zc > 1e-6
            u2 = np.where(front, fx * x / np.where(front, zc, 1) + cx, -1)
            v2 = np.where(front, fy * y / np.where(front, zc, 1) + cy, -1)
            ok = front & (u2 >= 1) & (u2 <= W - 2) & (v2 >= 1) & (v2 <= H - 2)
            if ok.sum() < 10:
                break
            u2, v2, x, y, zc = u2[ok], v2[ok], x[ok], y[ok], zc[ok]
            r = bilinear(Cl, u2, v2) - I0[ok]
            g1, g2 = bilinear(gu, u2, v2) * fx, bilinear(gv, u2, v2) * fy
            Jrho = np.column_stack([g1 / zc, g2 / zc, -(g1 * x + g2 * y) / zc ** 2])
            J = np.hstack([Jrho, np.cross(Xc[ok], Jrho)])
            s = 1.4826 * np.median(np.abs(r)) + 1e-6
            w = np.minimum(1.0, 1.345 * s / np.maximum(np.abs(r), 1e-12))
            xi = -np.linalg.solve(J.T @ (J * w[:, None]) + 1e-9 * np.eye(6), J.T @ (w * r))
            T = se3_exp(xi) @ T
            if np.linalg.norm(xi) < 1e-6:
                break
    return T


def _within(T, T_true, share: float) -> bool:
    """Within ``share`` of the check's tolerance (8 mm, 0.25 deg) of the true motion."""
    et, er = _pose_errors(T, T_true)
    return et < share * 0.008 and er < share * 0.25


def _optical(R_body, t_body) -> np.ndarray:
    """T_cur_ref of the camera when its body moves by (R_body, t_body)."""
    return invert_pose(T_BODY_OPTICAL) @ invert_pose(se3(R_body, t_body)) @ T_BODY_OPTICAL


def _direct_pair(rng, motion, levels: int, *, px=None, trap=False, also=None, tries: int = 40):
    """A rendered pair of a drawn scene and a motion drawn by ``motion(rng) -> (R_body, t_body)``,
    kept only if it is well-conditioned: the reference ends within half the tolerance of the
    true motion with ``levels``. ``px``: a range of the median image motion [px]; the drawn
    motion is scaled into it (by at most -25 % ... +35 %). ``trap`` (the large motions): the
    reference on a single pyramid level must miss the motion (the case is about motions too
    large for one level), and an independent implementation (the solution notebook's) must end
    within 60 % of the tolerance too (near the edge of the basin of convergence, one method may
    find it and another not). ``also(I_ref, D_ref, I_cur, K, T)``: a further condition.
    Returns I_ref, D_ref, I_cur, K, T and the median image motion."""
    for _ in range(tries):
        seed, noise = int(rng.integers(2**62)), [int(n) for n in rng.integers(0, 2**31, 2)]
        R, t = motion(rng)
        if px is not None:
            K = _drawn_scene(seed)[0].K
            scale = rng.uniform(*px) / max(_median_flow(_drawn_depth(seed, noise[0]), K, _optical(R, t)), 1e-9)
            if not 0.75 <= scale <= 1.35:
                continue
            R, t = so3_exp(scale * so3_log(R)), scale * t
        I0, D0, I1, K, T = _drawn_pair(seed, R, t, noise)
        if not _within(direct.direct_align(I0, D0, I1, K, levels=levels), T, 0.5):
            continue
        if trap and _within(direct.direct_align(I0, D0, I1, K, levels=1), T, 1.0):
            continue
        if trap and not _within(_second_opinion(I0, D0, I1, K, levels=levels), T, 0.6):
            continue
        if also is not None and not also(I0, D0, I1, K, T):
            continue
        return I0, D0, I1, K, T, _median_flow(D0, K, T)
    raise RuntimeError("could not draw a well-conditioned direct_align case")


def _sized(trans: float, rot_deg: float):
    """A motion of ``trans`` [m] and ``rot_deg`` in random directions."""
    return lambda rng: (so3_exp(_unit(rng) * np.radians(rot_deg)), _unit(rng) * trans)


def _forward(rng):
    """5-7 cm forward along the optical axis (body x), a few mm sideways, under 0.4 deg of turn."""
    return (so3_exp(_unit(rng) * np.radians(rng.uniform(0.0, 0.4))),
            np.array([rng.uniform(0.05, 0.07), *rng.uniform(-0.004, 0.004, 2)]))


def _pan(rng):
    """A pure rotation of 1.3-2.2 deg about the vertical (body z) axis, either way."""
    return rot_z(rng.choice([-1.0, 1.0]) * np.radians(rng.uniform(1.3, 2.2))), np.zeros(3)


def _size(T) -> tuple[float, float]:
    et, er = _pose_errors(np.eye(4), T)
    return 100 * et, er


@functools.lru_cache(maxsize=4)
def _da_pairs(seed: int):
    """The image pairs of the direct_align cases drawn from ``seed`` (cached: drawing them renders
    and aligns a few dozen pairs; the grader and the tests ask for the same ones more than once)."""
    rng = np.random.default_rng(seed)

    def close_start(I0, D0, I1, K, T):  # the third case starts 90 % of the way on one level
        return _within(direct.direct_align(I0, D0, I1, K, se3_exp(0.9 * se3_log(T)), levels=1), T, 0.5)

    return (_direct_pair(rng, _sized(0.075, 5.3), 3, px=(12.0, 15.0), trap=True, also=close_start),
            _direct_pair(rng, _sized(0.07, 5.0), 4, px=(12.0, 15.0), trap=True),
            _direct_pair(rng, _forward, 3), _direct_pair(rng, _pan, 3), _direct_pair(rng, _sized(0.011, 0.64), 2))


def _da_hidden(rng):
    large, large2, forward, pan, small = _da_pairs(int(rng.integers(2**63)))
    (I0, D0, I1, K, T, px), (J0, E0, J1, K2, T2, px2) = large, large2
    cm, deg = _size(T)
    cm2, deg2 = _size(T2)
    T_close = se3_exp(0.9 * se3_log(T))
    T3, T4, T5 = forward[4], pan[4], small[4]
    turn = np.degrees(so3_log(T4[:3, :3]))[1]                 # about the optical y axis (down): > 0 turns left
    cm5, deg5 = _size(T5)
    return [
        Case(f"a motion of {cm:.1f} cm and {deg:.1f} deg (about {px:.0f} px): too large for a single pyramid "
             f"level, levels=3", (I0, D0, I1, K), {"levels": 3}, verify=_da_verify(T), hint=LARGE_HINT),
        Case(f"another large motion ({cm2:.1f} cm, {deg2:.1f} deg, about {px2:.0f} px) with levels=4",
             (J0, E0, J1, K2), {"levels": 4}, verify=_da_verify(T2), hint=LARGE_HINT),
        Case("the first large motion with a good initial guess T_init (90 % of the way) and levels=1",
             (I0, D0, I1, K), {"T_init": T_close, "levels": 1}, verify=_da_verify(T)),
        Case(f"the camera moves {-100 * T3[2, 3]:.1f} cm forward along its optical axis", forward[:4],
             {"levels": 3}, verify=_da_verify(T3)),
        Case(f"a pure pan of {abs(turn):.1f} deg to the {'left' if turn > 0 else 'right'}", pan[:4],
             {"levels": 3}, verify=_da_verify(T4)),
        Case(f"a small motion ({cm5:.1f} cm, {deg5:.2f} deg) with levels=2", small[:4], {"levels": 2},
             verify=_da_verify(T5)),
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
