"""Direct photometric alignment: the residual's definition, sign, bilinear sampling and
exclusions, the Jacobian, and convergence of Gauss-Newton on rendered images."""

import cv2
import numpy as np
import pytest

from odolib.camera import PinholeCamera, T_BODY_OPTICAL
from odolib.direct import (_Level, depth_pyramid, direct_align, huber_weights, image_pyramid,
                           photometric_residuals, t_distribution_weights)
from odolib.geometry import invert_pose, rot_x, rot_y, rot_z, rotation_angle, se3, se3_exp
from odolib.sim.render import RenderOptions, RgbdRenderer, box_facets, rect_facet

CAM = PinholeCamera(260.0, 260.0, 159.5, 119.5, 320, 240)
K = CAM.K


def _ramp(a=2.0, b=3.0, c=10.0):
    u, v = CAM.pixel_grid()
    return a * u + b * v + c


def test_identity_gives_zero_residuals_for_all_pixels_with_depth():
    I = np.random.default_rng(0).uniform(0, 255, CAM.shape)
    D = np.full(CAM.shape, 2.0)
    D[10:20, 30:60] = 0.0                       # missing depth
    D[50, 50] = np.nan
    r, mask = photometric_residuals(I, D, I, K, np.eye(4), return_mask=True)
    assert r.shape == (CAM.width * CAM.height - 300 - 1,)
    assert np.abs(r).max() < 1e-9
    assert not mask[10:20, 30:60].any() and not mask[50, 50]
    assert mask.sum() == len(r)


def test_sign_is_current_minus_reference():
    I = _ramp()
    D = np.full(CAM.shape, 1.5)
    r = photometric_residuals(I, D, I + 7.0, K, np.eye(4))
    np.testing.assert_allclose(r, 7.0)


def test_bilinear_subpixel_sampling_and_outside_pixels():
    """A fronto-parallel plane at depth 2 m and a sideways translation of 0.3 px: on the ramp
    I = 2u + 3v the residual is exactly 2 * 0.3 everywhere (nearest-pixel sampling gives 0)."""
    I = _ramp()
    D = np.full(CAM.shape, 2.0)
    shift_px = 0.3
    T = se3(t=[shift_px * 2.0 / CAM.fx, 0.0, 0.0])   # x_cur = x_ref + t -> u_cur = u_ref + 0.3
    r, mask = photometric_residuals(I, D, I, K, T, return_mask=True)
    np.testing.assert_allclose(r, 2.0 * shift_px, atol=1e-9)
    # u_cur = u + 0.3 <= W - 1 excludes the last column only
    assert mask[:, :-1].all() and not mask[:, -1].any()
    # a 10.5 px shift drops 11 columns
    T = se3(t=[10.5 * 2.0 / CAM.fx, 0.0, 0.0])
    r, mask = photometric_residuals(I, D, I, K, T, return_mask=True)
    assert mask.sum() == CAM.height * (CAM.width - 11)
    np.testing.assert_allclose(r, 21.0, atol=1e-9)
    # points behind the current camera are excluded
    T = se3(t=[0.0, 0.0, -3.0])
    assert len(photometric_residuals(I, D, I, K, T)) == 0


def test_residuals_agree_with_an_opencv_peer():
    """Same residuals through cv2.projectPoints + cv2.remap (an independent code path)."""
    rng = np.random.default_rng(1)
    I_ref = cv2.GaussianBlur(rng.uniform(0, 255, CAM.shape), (0, 0), 2.0)
    I_cur = cv2.GaussianBlur(rng.uniform(0, 255, CAM.shape), (0, 0), 2.0)
    D = rng.uniform(1.0, 3.0, CAM.shape)
    T = se3(rot_z(0.02) @ rot_x(-0.01), [0.03, -0.02, 0.05])
    r, mask = photometric_residuals(I_ref, D, I_cur, K, T, return_mask=True)
    v, u = np.nonzero(mask)
    X = np.column_stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones(len(u))]) * D[v, u][:, None]
    rvec, _ = cv2.Rodrigues(T[:3, :3])
    uv, _ = cv2.projectPoints(X, rvec, T[:3, 3], K, None)
    uv = uv[:, 0].astype(np.float32)
    n = len(uv)                      # cv2.remap wants maps below 32767 rows: use a block
    pad = (-n) % 256
    mx = np.concatenate([uv[:, 0], np.zeros(pad, np.float32)]).reshape(-1, 256)
    my = np.concatenate([uv[:, 1], np.zeros(pad, np.float32)]).reshape(-1, 256)
    peer = cv2.remap(I_cur.astype(np.float32), mx, my, cv2.INTER_LINEAR).ravel()[:n] - I_ref[v, u]
    np.testing.assert_allclose(r, peer, atol=2e-2)


def test_jacobian_matches_finite_differences():
    """Eq. (2): d/dxi I_ref(pi(exp(xi) X)) at xi = 0, checked numerically. On a quadratic image
    central differences are exact, and a symmetric finite difference of the bilinear image at
    a pixel centre equals them."""
    u, v = CAM.pixel_grid()
    I = (0.002 * (u - 100) ** 2 - 0.001 * (v - 80) ** 2 + 0.0005 * u * v + u).astype(np.float32)
    D = (2.0 + np.linspace(0, 1, CAM.width) + 0 * v).astype(np.float32)
    lvl = _Level(I, D, K, semi_dense=False, min_gradient=0.0, stride=7)
    rng = np.random.default_rng(2)
    pick = rng.choice(lvl.n, 50, replace=False)
    X = lvl.X[pick, 0].astype(float)
    eps = 1e-6
    I64 = I.astype(float)

    def bilinear(uu, vv):
        u0, v0 = np.floor(uu).astype(int), np.floor(vv).astype(int)
        a, b = uu - u0, vv - v0
        return ((1 - a) * (1 - b) * I64[v0, u0] + a * (1 - b) * I64[v0, u0 + 1]
                + (1 - a) * b * I64[v0 + 1, u0] + a * b * I64[v0 + 1, u0 + 1])

    for k in range(6):
        xi = np.zeros(6)
        xi[k] = eps
        vals = []
        for sgn in (1, -1):
            Tk = se3_exp(sgn * xi)
            Y = X @ Tk[:3, :3].T + Tk[:3, 3]
            vals.append(bilinear(K[0, 0] * Y[:, 0] / Y[:, 2] + K[0, 2],
                                 K[1, 1] * Y[:, 1] / Y[:, 2] + K[1, 2]))
        num = (vals[0] - vals[1]) / (2 * eps)
        np.testing.assert_allclose(lvl.Jt[k, pick], num, rtol=1e-3, atol=1e-3 * np.abs(num).max())


def test_pyramids_keep_the_pixel_centre_convention():
    I = _ramp(1.0, 0.0, 0.0)                          # I = u
    pyr = image_pyramid(I, 3)
    assert [p.shape for p in pyr] == [(240, 320), (120, 160), (60, 80)]
    half = CAM.scaled(0.5)
    # level-1 pixel i sits at level-0 u = 2 i + 0.5
    np.testing.assert_allclose(pyr[1][0, :4], [0.5, 2.5, 4.5, 6.5])
    assert half.cx == pytest.approx((CAM.cx + 0.5) / 2 - 0.5)
    D = np.full(CAM.shape, 2.0, np.float32)
    D[0, 0] = 0.0                                     # a missing value is ignored
    D[100:102, 100] = 5.0                             # a block across a depth edge is dropped
    dp = depth_pyramid(D, 2)
    assert dp[1][0, 0] == pytest.approx(2.0)
    assert dp[1][50, 50] == 0.0


def test_robust_weights():
    rng = np.random.default_rng(3)
    r = rng.normal(0, 2.0, 20000)
    r[:1000] = 200.0                                  # outliers
    w, sigma = t_distribution_weights(r)
    assert w[:1000].max() < 0.01 and np.median(w[1000:]) > 0.8
    assert 1.5 < sigma < 3.0
    w, sigma = huber_weights(r)
    assert sigma == pytest.approx(2.0 * 1.05, rel=0.15)
    assert w[:1000].max() < 0.03 and np.all(w[1000:][np.abs(r[1000:]) < 2] == 1.0)


# ------------------------------------------------------------------------------------------
# alignment on rendered images
# ------------------------------------------------------------------------------------------

def _scene():
    rng = np.random.default_rng(5)
    facets = rect_facet([3.0, 0.0, 0.0], [-1, 0, 0], 8.0, 6.0, "poster", max_size=1.0)
    facets += rect_facet([0.0, 0.0, -1.2], [0, 0, 1], 10.0, 10.0, "carpet", max_size=1.0)
    facets += rect_facet([0.0, 3.0, 0.0], [0, -1, 0], 8.0, 6.0, "brick", max_size=1.0)
    facets += box_facets([1.8, -0.4, -0.8], [0.5, 0.6, 0.8], 0.4, "cardboard", rng=rng)
    facets += box_facets([2.2, 0.7, -0.9], [0.4, 0.4, 0.6], -0.3, "wood", rng=rng)
    return facets


@pytest.fixture(scope="module")
def renderer():
    return RgbdRenderer(_scene(), CAM, RenderOptions(depth_max=10.0))


def _frames(renderer, T_ref, T_cur):
    rgb0, d0 = renderer.render(T_ref, rng=1)
    rgb1, _ = renderer.render(T_cur, rng=2)
    g = lambda im: cv2.cvtColor(im, cv2.COLOR_RGB2GRAY)
    return g(rgb0), d0, g(rgb1), invert_pose(T_cur) @ T_ref


def _errors(T_est, T_gt):
    E = invert_pose(T_gt) @ T_est
    return np.linalg.norm(E[:3, 3]), np.degrees(rotation_angle(E[:3, :3]))


def test_direct_align_recovers_a_frame_to_frame_motion(renderer):
    T_ref = se3(rot_z(0.2), [0.0, 0.3, 0.0]) @ T_BODY_OPTICAL
    T_cur = se3(rot_z(0.215) @ rot_y(0.008), [0.012, 0.305, 0.006]) @ T_BODY_OPTICAL
    I0, D0, I1, T_gt = _frames(renderer, T_ref, T_cur)
    e0 = _errors(np.eye(4), T_gt)
    T, info = direct_align(I0, D0, I1, K, levels=3, return_info=True)
    et, er = _errors(T, T_gt)
    assert et < 1e-3 and er < 0.05, (et, er, e0)
    assert et < 0.1 * e0[0] and er < 0.1 * e0[1]
    # the residual at the estimate is at the image-noise level, much smaller than at identity
    r_est = photometric_residuals(I0, D0, I1, K, T)
    r_id = photometric_residuals(I0, D0, I1, K, np.eye(4))
    assert np.median(np.abs(r_est)) < 0.5 * np.median(np.abs(r_id))
    assert len(info.iterations) == 3
    for kw in (dict(weights="huber"), dict(weights="none"), dict(semi_dense=True),
               dict(finest_level=1), dict(stride=2)):
        et, er = _errors(direct_align(I0, D0, I1, K, levels=3, **kw), T_gt)
        assert et < 3e-3 and er < 0.15, (kw, et, er)


def test_a_motion_too_large_for_one_level_needs_the_pyramid(renderer):
    T_ref = se3(rot_z(0.2), [0.0, 0.3, 0.0]) @ T_BODY_OPTICAL
    T_cur = se3(rot_z(0.26) @ rot_x(0.02), [0.05, 0.33, 0.02]) @ T_BODY_OPTICAL   # ~16 px
    I0, D0, I1, T_gt = _frames(renderer, T_ref, T_cur)
    et1, er1 = _errors(direct_align(I0, D0, I1, K, levels=1), T_gt)
    et4, er4 = _errors(direct_align(I0, D0, I1, K, levels=4), T_gt)
    assert et4 < 2e-3 and er4 < 0.1, (et4, er4)
    assert er1 > 10 * er4 and er1 > 0.5
    # a good initial guess makes one level enough
    T_init = se3_exp(0.9 * np.asarray(__import__("odolib.geometry", fromlist=["se3_log"]).se3_log(T_gt)))
    et, er = _errors(direct_align(I0, D0, I1, K, T_init=T_init, levels=1), T_gt)
    assert et < 2e-3 and er < 0.1


def test_direct_align_bad_input():
    I = np.zeros(CAM.shape)
    D = np.ones(CAM.shape)
    with pytest.raises(ValueError, match="I_ref"):
        direct_align(np.zeros((240, 320, 3)), D, I, K)
    with pytest.raises(ValueError, match="D_ref"):
        direct_align(I, np.ones((10, 10)), I, K)
    with pytest.raises(ValueError, match="I_cur"):
        direct_align(I, D, np.zeros((100, 100)), K)
    with pytest.raises(ValueError, match="levels"):
        direct_align(I, D, I, K, levels=0)
    with pytest.raises(ValueError, match="levels"):
        direct_align(I, D, I, K, levels=7)
    with pytest.raises(ValueError, match="weights"):
        direct_align(I, D, I, K, weights="cauchy")
    with pytest.raises(ValueError, match="T_init"):
        direct_align(I, D, I, K, T_init=np.eye(3))
    with pytest.raises(ValueError, match="T"):
        photometric_residuals(I, D, I, K, np.zeros((4, 4)))
    with pytest.raises(ValueError, match="D_ref"):
        photometric_residuals(I, -D, I, K, np.eye(4))
    # a flat image gives no usable pixels: the initial guess comes back unchanged
    T0 = se3(t=[0.01, 0, 0])
    np.testing.assert_allclose(direct_align(I, D, I, K, T_init=T0), T0)



def test_affine_brightness_model_absorbs_an_exposure_change(renderer):
    T_ref = se3(rot_z(0.2), [0.0, 0.3, 0.0]) @ T_BODY_OPTICAL
    T_cur = se3(rot_z(0.215) @ rot_y(0.008), [0.012, 0.305, 0.006]) @ T_BODY_OPTICAL
    I0, D0, I1, T_gt = _frames(renderer, T_ref, T_cur)
    I1b = np.clip(1.12 * I1.astype(np.float32) + 6.0, 0, 255)     # the exposure went up
    plain = _errors(direct_align(I0, D0, I1, K), T_gt)
    const = _errors(direct_align(I0, D0, I1b, K), T_gt)
    T, info = direct_align(I0, D0, I1b, K, brightness="affine", return_info=True)
    aff = _errors(T, T_gt)
    assert const[0] > 2 * aff[0]                      # brightness constancy is violated
    assert aff[0] < 1e-3 and aff[1] < 0.05
    assert aff[0] < plain[0] + 5e-4
    gain, offset = info.brightness
    assert gain == pytest.approx(1.12, abs=0.03) and offset == pytest.approx(6.0, abs=4.0)
    with pytest.raises(ValueError, match="brightness"):
        direct_align(I0, D0, I1, K, brightness="gamma")
