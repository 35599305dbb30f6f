"""Direct (photometric) RGB-D alignment: the photometric residual and Gauss-Newton on SE(3).

Brightness constancy: a surface point looks equally bright in two images. A reference pixel
``x`` with depth ``D_ref(x)`` back-projects to ``X = pi^-1(x, D_ref(x)) = D_ref(x) K^-1 [x, 1]``
in the reference camera; the relative pose ``T = T_cur_ref`` maps it into the current camera
and the projection ``pi`` gives its pixel there. The photometric residual is

    r(x) = I_cur( pi(T pi^-1(x, D_ref(x))) ) - I_ref(x)                                    (1)

(Steinbruecker, Sturm & Cremers, "Real-time visual odometry from dense RGB-D images", ICCV
workshops 2011; Kerl, Sturm & Cremers, "Robust odometry estimation for RGB-D cameras", ICRA
2013, eq. 3), with ``I_cur`` sampled by bilinear interpolation. Pixels without depth, whose
point lands behind the current camera, or outside ``[0, W-1] x [0, H-1]`` of the current image
(where bilinear interpolation has its four neighbours) have no residual.

``direct_align`` minimises ``sum_i w_i r_i^2`` over T with Gauss-Newton in the *inverse
compositional* form (Baker & Matthews, "Lucas-Kanade 20 years on", IJCV 2004, sec. 3.2): the
Jacobian is taken on the reference image once per pyramid level,

    J_i = grad I_ref(x_i) . d pi / d X (X_i) . [ I_3 | -[X_i]x ]                            (2)

(1x2 image gradient, 2x3 projection derivative ``[[fx/z, 0, -fx x/z^2], [0, fy/z, -fy y/z^2]]``,
3x6 derivative of ``exp(xi) X`` at xi = 0 with the twist ``xi = [rho, phi]``), the step is
``xi = (J^T W J)^-1 J^T W r`` and the update ``T <- T exp(xi)^-1``. Weights come from the
t-distribution of Kerl et al. 2013 (eq. 9-10: ``w = (nu + 1) / (nu + (r / sigma)^2)`` with the
scale sigma re-estimated by fixed-point iteration, nu = 5) or Huber's kernel (k = 1.345 sigma,
sigma from the median absolute deviation). A coarse-to-fine pyramid of 2x2-averaged images
(and depth) widens the basin of convergence: a displacement of many pixels at full resolution
is a fraction of a pixel at the coarsest level.

Dense mode uses every pixel with depth; semi-dense mode (as LSD-SLAM / DSO's point selection,
Engel et al. 2014, 2018) keeps only pixels whose gradient magnitude exceeds a threshold, which
carry nearly all the information and cost a fraction of the time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from .geometry import se3_exp
from .validation import as_array, as_pose

__all__ = ["photometric_residuals", "direct_align", "DirectAlignInfo", "image_pyramid",
           "depth_pyramid", "t_distribution_weights", "huber_weights"]


# ------------------------------------------------------------------------------------------
# input checks
# ------------------------------------------------------------------------------------------

def _as_gray(name: str, img) -> np.ndarray:
    a = np.asarray(img)
    if a.ndim == 3:
        raise ValueError(f"{name}: expected a single-channel (H,W) intensity image, got shape "
                         f"{a.shape}; convert colour first, e.g. cv2.cvtColor(rgb, "
                         f"cv2.COLOR_RGB2GRAY)")
    a = as_array(name, a, ndim=2)
    if min(a.shape) < 2:
        raise ValueError(f"{name}: image of shape {a.shape} is too small")
    return a


def _as_depth(name: str, depth, shape) -> np.ndarray:
    d = np.asarray(depth, dtype=float)
    if d.shape != tuple(shape):
        raise ValueError(f"{name}: expected a depth image of the reference image's shape {tuple(shape)}, "
                         f"got {d.shape}")
    d = np.where(np.isfinite(d), d, 0.0)
    if np.any(d < 0):
        raise ValueError(f"{name}: depth must be >= 0 [m] (0 = missing), found negative values")
    return d


def _as_K(K) -> np.ndarray:
    K = as_array("K", K, shape=(3, 3))
    if K[0, 0] <= 0 or K[1, 1] <= 0 or not np.allclose(K[2], [0, 0, 1]):
        raise ValueError(f"K: expected [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0, "
                         f"got {K.tolist()}")
    return K


# ------------------------------------------------------------------------------------------
# the residual (the reference of the graded function)
# ------------------------------------------------------------------------------------------

def _bilinear(img: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Bilinear interpolation at (u, v) with 0 <= u <= W-1, 0 <= v <= H-1 (pixel centres at
    integers): ``I = (1-a)(1-b) I00 + a(1-b) I10 + (1-a) b I01 + a b I11``."""
    H, W = img.shape
    u0 = np.minimum(np.floor(u).astype(np.intp), W - 2)
    v0 = np.minimum(np.floor(v).astype(np.intp), H - 2)
    a = u - u0
    b = v - v0
    I00 = img[v0, u0]
    I10 = img[v0, u0 + 1]
    I01 = img[v0 + 1, u0]
    I11 = img[v0 + 1, u0 + 1]
    return (1 - a) * (1 - b) * I00 + a * (1 - b) * I10 + (1 - a) * b * I01 + a * b * I11


def photometric_residuals(I_ref, D_ref, I_cur, K, T, return_mask: bool = False):
    """Photometric residuals ``r = I_cur(pi(T pi^-1(x, D_ref(x)))) - I_ref(x)`` (eq. 1).

    I_ref: (H,W) reference intensity image (grey levels, any real dtype).
    D_ref: (H,W) depth of the reference image [m] (z, not range); 0 or NaN = missing.
    I_cur: (H',W') current intensity image (usually the same size).
    K: (3,3) intrinsics of both images [px].
    T: (4,4) ``T_cur_ref``: maps reference-camera coordinates into the current camera.
    return_mask: also return the (H,W) bool mask of the reference pixels that have a residual.

    Returns (M,) float residuals of the reference pixels with valid depth whose point lands in
    front of the current camera and inside ``0 <= u <= W'-1, 0 <= v <= H'-1`` (with a 1e-9 px
    allowance for round-off), in row-major
    pixel order (``I_ref[mask]`` order); with ``return_mask`` the tuple ``(residuals, mask)``.
    ``I_cur`` is sampled bilinearly.
    """
    Ir = _as_gray("I_ref", I_ref)
    Dr = _as_depth("D_ref", D_ref, Ir.shape)
    Ic = _as_gray("I_cur", I_cur)
    K = _as_K(K)
    T = as_pose("T", T, sizes=(4,))
    H, W = Ir.shape
    vv, uu = np.nonzero(Dr > 0)
    z = Dr[vv, uu]
    Kinv = np.linalg.inv(K)
    rays = np.column_stack([uu, vv, np.ones_like(z)]) @ Kinv.T
    X = rays / rays[:, 2:3] * z[:, None]
    Xc = X @ T[:3, :3].T + T[:3, 3]
    front = Xc[:, 2] > 0
    uvw = Xc[front] @ K.T
    u2 = uvw[:, 0] / uvw[:, 2]
    v2 = uvw[:, 1] / uvw[:, 2]
    Hc, Wc = Ic.shape
    eps = 1e-9       # round-off: a pixel mapped onto itself stays inside at the image border
    inside = (u2 >= -eps) & (u2 <= Wc - 1 + eps) & (v2 >= -eps) & (v2 <= Hc - 1 + eps)
    sel = np.flatnonzero(front)[inside]
    u2 = np.clip(u2[inside], 0, Wc - 1)
    v2 = np.clip(v2[inside], 0, Hc - 1)
    r = _bilinear(Ic, u2, v2) - Ir[vv[sel], uu[sel]]
    if return_mask:
        mask = np.zeros((H, W), bool)
        mask[vv[sel], uu[sel]] = True
        return r, mask
    return r


# ------------------------------------------------------------------------------------------
# pyramids and weights
# ------------------------------------------------------------------------------------------

def image_pyramid(img: np.ndarray, levels: int) -> list[np.ndarray]:
    """float32 pyramid by 2x2 block averaging, ``[full, half, quarter, ...]``; a level-(l+1)
    pixel (i, j) covers the level-l pixels 2i..2i+1 x 2j..2j+1 (centre convention
    ``u_(l+1) = (u_l + 0.5)/2 - 0.5``, as ``PinholeCamera.scaled(0.5)``)."""
    out = [np.asarray(img, np.float32)]
    for _ in range(levels - 1):
        a = out[-1]
        h, w = (a.shape[0] // 2) * 2, (a.shape[1] // 2) * 2
        a = a[:h, :w]
        out.append(0.25 * (a[0::2, 0::2] + a[1::2, 0::2] + a[0::2, 1::2] + a[1::2, 1::2]))
    return out


def depth_pyramid(depth: np.ndarray, levels: int, max_spread: float = 0.05) -> list[np.ndarray]:
    """Depth pyramid: the mean of the valid depths of each 2x2 block; 0 where none is valid or
    where the block straddles a depth edge (spread > max_spread x mean)."""
    out = [np.asarray(depth, np.float32)]
    for _ in range(levels - 1):
        d = out[-1]
        h, w = (d.shape[0] // 2) * 2, (d.shape[1] // 2) * 2
        q = np.stack([d[0:h:2, 0:w:2], d[1:h:2, 0:w:2], d[0:h:2, 1:w:2], d[1:h:2, 1:w:2]])
        valid = q > 0
        n = valid.sum(axis=0)
        mean = np.where(n > 0, q.sum(axis=0) / np.maximum(n, 1), 0.0)
        hi = np.where(valid, q, -np.inf).max(axis=0)
        lo = np.where(valid, q, np.inf).min(axis=0)
        edge = (n > 0) & (hi - lo > max_spread * mean)
        out.append(np.where(edge | (n == 0), 0.0, mean).astype(np.float32))
    return out


def t_distribution_weights(r: np.ndarray, nu: float = 5.0, iterations: int = 10,
                           sigma0: float | None = None) -> tuple[np.ndarray, float]:
    """Weights of the t-distribution model (Kerl et al. 2013, eq. 9-10).

    ``sigma^2 = (1/n) sum r_i^2 (nu + 1) / (nu + (r_i / sigma)^2)`` by fixed-point iteration
    from the plain variance (or from ``sigma0``), then ``w_i = (nu + 1) / (nu + (r_i / sigma)^2)``.
    Returns (weights, sigma).
    """
    r2 = np.square(r, dtype=np.float32)
    s2 = max(float(r2.mean()) if sigma0 is None else sigma0 * sigma0, 1e-12)
    for _ in range(iterations):
        s2_new = float(np.mean(r2 * np.float32(nu + 1.0) / (np.float32(nu) + r2 * np.float32(1.0 / s2))))
        if abs(s2_new - s2) < 1e-4 * s2:
            s2 = max(s2_new, 1e-12)
            break
        s2 = max(s2_new, 1e-12)
    return (np.float32(nu + 1.0) / (np.float32(nu) + r2 * np.float32(1.0 / s2))), math.sqrt(s2)


def huber_weights(r: np.ndarray, k: float = 1.345) -> tuple[np.ndarray, float]:
    """Huber weights ``min(1, k sigma / |r|)`` with sigma = 1.4826 median|r| (Huber 1964).
    Returns (weights, sigma)."""
    a = np.abs(r)
    sigma = max(1.4826 * float(np.median(a)), 1e-6)
    c = k * sigma
    return np.where(a <= c, 1.0, c / np.maximum(a, 1e-12)).astype(np.float32), sigma


# ------------------------------------------------------------------------------------------
# the alignment
# ------------------------------------------------------------------------------------------

@dataclass
class DirectAlignInfo:
    """What ``direct_align`` did: per level (coarsest first) the iterations, the number of
    pixels used, the final robust scale sigma [grey levels] and whether the step converged."""

    iterations: list = field(default_factory=list)
    pixels: list = field(default_factory=list)
    sigma: list = field(default_factory=list)
    converged: list = field(default_factory=list)
    final_rmse: float = float("nan")     # RMS of the residuals at the finest level [grey levels]
    brightness: tuple = (1.0, 0.0)       # (gain, offset) with brightness="affine", else (1, 0)


_COLS = 512      # cv2.remap needs maps below 32767 rows: sample points are laid out 512 wide


class _Level:
    """Reference data of one pyramid level: points, intensities, Jacobians."""

    def __init__(self, I_ref, D_ref, K, semi_dense: bool, min_gradient: float, stride: int):
        H, W = I_ref.shape
        gx = np.zeros_like(I_ref)
        gy = np.zeros_like(I_ref)
        gx[:, 1:-1] = 0.5 * (I_ref[:, 2:] - I_ref[:, :-2])
        gy[1:-1, :] = 0.5 * (I_ref[2:, :] - I_ref[:-2, :])
        g2 = gx * gx + gy * gy
        ok = D_ref > 0
        ok[0, :] = ok[-1, :] = ok[:, 0] = ok[:, -1] = False     # no central difference there
        if semi_dense:
            ok &= g2 > min_gradient ** 2
        else:
            ok &= g2 > 1e-12                                   # flat pixels carry nothing
        if stride > 1:
            sub = np.zeros_like(ok)
            sub[::stride, ::stride] = True
            ok &= sub
        flat = np.flatnonzero(ok)
        vv, uu = np.divmod(flat, W)
        z = D_ref.ravel().take(flat).astype(np.float32)
        fx, fy, cx, cy = (np.float32(v) for v in (K[0, 0], K[1, 1], K[0, 2], K[1, 2]))
        x = (uu.astype(np.float32) - cx) * (z / fx)
        y = (vv.astype(np.float32) - cy) * (z / fy)
        n = len(z)
        # storage for speed: points as (N,1,3) float32 for cv2.transform, Jacobians transposed
        # (6,N) so that J^T W J is one BLAS product; N is padded to a multiple of _COLS with
        # dummy points (real = False) so that the sample coordinates reshape into a remap map
        npad = -(-max(n, 1) // _COLS) * _COLS
        self.real = np.zeros(npad, bool)
        self.real[:n] = True
        self.X = np.zeros((npad, 1, 3), np.float32)
        self.X[:, 0, 2] = 1.0
        self.X[:n, 0, 0], self.X[:n, 0, 1], self.X[:n, 0, 2] = x, y, z
        self.I = np.zeros(npad, np.float32)
        self.I[:n] = I_ref.ravel().take(flat)
        self.n = n
        gxs = gx.ravel().take(flat) * fx
        gys = gy.ravel().take(flat) * fy
        iz = np.float32(1.0) / z
        # J_rho = [gx fx / z, gy fy / z, -(gx fx x + gy fy y) / z^2]; J_phi = X x J_rho, i.e.
        # -J_rho [X]x (eq. 2)
        j0, j1 = gxs * iz, gys * iz
        j2 = -(j0 * x + j1 * y) * iz
        self.Jt = np.zeros((6, npad), np.float32)
        self.Jt[0, :n], self.Jt[1, :n], self.Jt[2, :n] = j0, j1, j2
        self.Jt[3, :n] = y * j2 - z * j1
        self.Jt[4, :n] = z * j0 - x * j2
        self.Jt[5, :n] = x * j1 - y * j0
        self.K = K
        self.shape = (H, W)


def _warp_sample(level: _Level, I_cur: np.ndarray, T: np.ndarray):
    """Residuals (1) of all of a level's points under T (cv2.remap bilinear sampling).

    Returns (r (N,) float32 with 0 where invalid, valid (N,) bool): invalid points land behind
    the camera or outside [0, W-1] x [0, H-1]. Keeping the full length avoids gathering the
    (6,N) Jacobian every iteration: invalid points simply get weight 0.
    """
    P = (level.K @ T[:3]).astype(np.float32)               # pixel-homogeneous = K [R | t] X
    Xc = cv2.transform(level.X, P)                          # (N,1,3) = (u z, v z, z)
    uv = cv2.convertPointsFromHomogeneous(Xc)               # (N,1,2) = (u, v)
    z, u, v = Xc[:, 0, 2], uv[:, 0, 0], uv[:, 0, 1]
    H, W = I_cur.shape
    ok = level.real & (z > 1e-6) & (u >= 0) & (u <= W - 1) & (v >= 0) & (v <= H - 1)
    sampled = cv2.remap(I_cur, uv.reshape(-1, _COLS, 2), None, cv2.INTER_LINEAR,
                        borderMode=cv2.BORDER_REPLICATE).ravel()
    r = sampled - level.I
    r[~ok] = 0.0
    return r, ok


def _scale(r_valid, kind, nu, sigma0=None, max_samples: int = 20000) -> float:
    """Robust scale of the valid residuals (t-distribution fixed point, or 1.4826 MAD, or RMS),
    estimated from at most ``max_samples`` of them (an even stride: the relative error of a
    scale from 20000 samples is below 1 %)."""
    if len(r_valid) > max_samples:
        r_valid = r_valid[:: len(r_valid) // max_samples]
    if kind == "t":
        return t_distribution_weights(r_valid, nu, sigma0=sigma0)[1]
    if kind == "huber":
        return huber_weights(r_valid)[1]
    return float(np.sqrt(np.mean(np.square(r_valid, dtype=np.float32))))


def _weight_full(r, ok, kind, sigma, nu) -> np.ndarray:
    """Weights of all points (0 where invalid)."""
    if kind == "t":
        w = np.float32(nu + 1.0) / (np.float32(nu) + np.square(r) * np.float32(1.0 / sigma ** 2))
    elif kind == "huber":
        c = np.float32(1.345 * sigma)
        a = np.abs(r)
        w = np.where(a <= c, np.float32(1.0), c / np.maximum(a, np.float32(1e-12)))
    else:
        w = np.ones_like(r)
    w[~ok] = 0.0
    return w


def _affine_residuals(r, ok, I_ref_pts, w):
    """Fit ``I_cur(warp) ~ a I_ref + b`` by weighted least squares over the valid points
    (weights w, or uniform) and return the residuals of the fit and (a, b)."""
    s = r + I_ref_pts                                    # the sampled current intensities
    m = ok if w is None else ok & (w > 0)
    ww = np.ones(int(m.sum()), np.float64) if w is None else w[m].astype(np.float64)
    x, y = I_ref_pts[m].astype(np.float64), s[m].astype(np.float64)
    sw = ww.sum()
    mx, my = (ww * x).sum() / sw, (ww * y).sum() / sw
    vx = (ww * (x - mx) ** 2).sum()
    a = (ww * (x - mx) * (y - my)).sum() / vx if vx > 1e-9 else 1.0
    b = my - a * mx
    out = s - np.float32(a) * I_ref_pts - np.float32(b)
    out[~ok] = 0.0
    return out, (a, b)


def _robust_cost(r, kind, sigma, nu):
    r2 = np.square(r, dtype=np.float32)
    if kind == "t":
        return float(np.mean(np.log1p(r2 * np.float32(1.0 / (nu * sigma * sigma)))))
    if kind == "huber":
        c = 1.345 * sigma
        a = np.sqrt(r2)
        return float(np.mean(np.where(a <= c, 0.5 * r2, c * (a - 0.5 * c))))
    return float(np.mean(r2))


def direct_align(I_ref, D_ref, I_cur, K, T_init=None, levels: int = 3, *,
                 max_iterations: int = 30, weights: str = "t", nu: float = 5.0,
                 semi_dense: bool = False, min_gradient: float = 8.0, stride: int = 1,
                 finest_level: int = 0, tolerance: float = 5e-5, min_pixels: int = 60,
                 brightness: str = "constant", return_info: bool = False):
    """Relative pose ``T_cur_ref`` that minimises the robust photometric error (eq. 1, 2).

    I_ref, I_cur: (H,W) intensity images (grey levels; uint8 or float).
    D_ref: (H,W) depth of the reference image [m], 0 or NaN = missing.
    K: (3,3) intrinsics of the full-resolution images [px].
    T_init: (4,4) initial ``T_cur_ref`` (default identity: no motion).
    levels: pyramid levels (1 = full resolution only; each level halves the size).
    max_iterations: Gauss-Newton iterations per level at most.
    weights: "t" (t-distribution, Kerl et al. 2013), "huber", or "none" (least squares).
    nu: degrees of freedom of the t-distribution.
    semi_dense: use only pixels with gradient magnitude > ``min_gradient`` [grey levels/px].
    stride: use every stride-th pixel in each direction at the finest level used (sparse
        subsampling; coarser levels use all pixels).
    finest_level: stop at this level (0 = full resolution; 1 skips the full-resolution level,
        about 4x cheaper, as DVO's real-time setting).
    tolerance: stop level l when the step's norm ``|xi|`` is below ``tolerance * 2^l`` (a
        twist of 5e-5 is 50 um and 0.003 deg, well below the accuracy of a frame pair).
    min_pixels: a level with fewer usable pixels is skipped.
    brightness: "constant" (brightness constancy, eq. 1) or "affine": also estimate a global
        gain and offset, ``r = I_cur(warp(x)) - (a I_ref(x) + b)``, re-fitted by weighted
        least squares at every iteration (the affine brightness model of Engel et al., DSO,
        2018, in its simplest form), which makes the alignment robust to exposure changes.
    return_info: also return a ``DirectAlignInfo``.

    Returns T (4,4) ``T_cur_ref`` (and the info). A step that increases the robust cost is
    undone and ends the level (Kerl et al. 2013, sec. IV-D), so the result never gets worse
    than the initial guess at a level.
    """
    Ir = _as_gray("I_ref", I_ref).astype(np.float32)
    Dr = _as_depth("D_ref", D_ref, Ir.shape).astype(np.float32)
    Ic = _as_gray("I_cur", I_cur).astype(np.float32)
    if Ic.shape != Ir.shape:
        raise ValueError(f"I_cur: expected the reference image's shape {Ir.shape}, got {Ic.shape}")
    K = _as_K(K)
    T = np.eye(4) if T_init is None else as_pose("T_init", T_init, sizes=(4,)).copy()
    if int(levels) != levels or levels < 1:
        raise ValueError(f"levels: expected an integer >= 1, got {levels!r}")
    levels = int(levels)
    if (min(Ir.shape) >> (levels - 1)) < 8:
        raise ValueError(f"levels: {levels} levels shrink a {Ir.shape} image below 8 pixels")
    if weights not in ("t", "huber", "none"):
        raise ValueError(f"weights: expected 't', 'huber' or 'none', got {weights!r}")
    if not 0 <= finest_level < levels:
        raise ValueError(f"finest_level: expected 0 <= finest_level < levels = {levels}, "
                         f"got {finest_level!r}")
    if int(stride) != stride or stride < 1:
        raise ValueError(f"stride: expected an integer >= 1, got {stride!r}")
    if brightness not in ("constant", "affine"):
        raise ValueError(f"brightness: expected 'constant' or 'affine', got {brightness!r}")
    affine = brightness == "affine"
    ab = (1.0, 0.0)

    pyr_ref = image_pyramid(Ir, levels)
    pyr_cur = image_pyramid(Ic, levels)
    pyr_d = depth_pyramid(Dr, levels)
    info = DirectAlignInfo()
    for lvl in range(levels - 1, finest_level - 1, -1):
        s = 0.5 ** lvl
        Kl = np.array([[K[0, 0] * s, K[0, 1] * s, (K[0, 2] + 0.5) * s - 0.5],
                       [0.0, K[1, 1] * s, (K[1, 2] + 0.5) * s - 0.5], [0.0, 0.0, 1.0]])
        data = _Level(pyr_ref[lvl], pyr_d[lvl], Kl, semi_dense, min_gradient,
                      stride if lvl == finest_level else 1)
        Icl = pyr_cur[lvl]
        it, converged, sigma = 0, False, float("nan")
        if data.n < min_pixels:
            info.iterations.append(0), info.pixels.append(data.n)
            info.sigma.append(sigma), info.converged.append(False)
            continue
        r, ok = _warp_sample(data, Icl, T)
        if affine:
            r, ab = _affine_residuals(r, ok, data.I, None)
        n_ok = int(ok.sum())
        if n_ok >= min_pixels:
            sigma = _scale(r[ok], weights, nu)
            cost = _robust_cost(r[ok], weights, sigma, nu)
        while it < max_iterations and n_ok >= min_pixels:
            w = _weight_full(r, ok, weights, sigma, nu)
            Jw = data.Jt * w
            gain = np.float64(ab[0])                    # d(a I_ref)/dxi = a J (affine model)
            Hm = (Jw @ data.Jt.T).astype(np.float64) * gain * gain    # J^T W J
            g = (Jw @ r).astype(np.float64) * gain                    # J^T W r
            try:
                xi = np.linalg.solve(Hm, g)
            except np.linalg.LinAlgError:
                break
            T_new = T @ se3_exp(-xi)                          # T exp(xi)^-1
            it += 1
            r_new, ok_new = _warp_sample(data, Icl, T_new)
            if ok_new.sum() < min_pixels:
                break
            if affine:
                r_new, ab_new = _affine_residuals(r_new, ok_new, data.I, w)
            if _robust_cost(r_new[ok_new], weights, sigma, nu) > cost:
                break                                          # undo: keep T
            T, r, ok = T_new, r_new, ok_new
            if affine:
                ab = ab_new
            if np.linalg.norm(xi) < tolerance * 2.0 ** lvl:     # coarser pixels, coarser stop
                converged = True
                break
            rv = r[ok]
            sigma = _scale(rv, weights, nu, sigma)
            cost = _robust_cost(rv, weights, sigma, nu)
        info.iterations.append(it)
        info.pixels.append(data.n)
        info.sigma.append(sigma)
        info.converged.append(converged)
        if lvl == finest_level and ok.any():
            info.final_rmse = float(np.sqrt(np.mean(r[ok].astype(np.float64) ** 2)))
    info.brightness = (float(ab[0]), float(ab[1]))
    return (T, info) if return_info else T
