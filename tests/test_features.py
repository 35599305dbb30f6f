"""Features: corner responses, detectors, descriptor distances and matching (against OpenCV's
brute-force matcher), KLT tracking, and the errors on bad input."""

import cv2
import numpy as np
import pytest

from odolib import features as F
from odolib.camera import PinholeCamera
from odolib.geometry import invert_pose, rot_z, se3
from odolib.sim.render import RenderOptions, RgbdRenderer, box_facets, rect_facet

CAM = PinholeCamera(260.0, 260.0, 159.5, 119.5, 320, 240)


@pytest.fixture(scope="module")
def images():
    """Two rendered views of a textured scene, 3 cm and 1.5 deg apart: (gray0, gray1, exact
    depth of view 0, true motion T_1_0)."""
    rng = np.random.default_rng(3)
    facets = rect_facet([3.0, 0.0, 0.0], [-1, 0, 0], 8.0, 6.0, "poster", max_size=1.0)
    facets += rect_facet([0.0, 0.0, -1.2], [0, 0, 1], 10.0, 10.0, "carpet", max_size=1.0)
    facets += box_facets([1.8, -0.4, -0.8], [0.5, 0.6, 0.8], 0.4, "cardboard", rng=rng)
    facets += box_facets([2.2, 0.7, -0.9], [0.4, 0.4, 0.6], -0.3, "wood", rng=rng)
    from odolib.camera import T_BODY_OPTICAL
    r = RgbdRenderer(facets, CAM, RenderOptions(depth_max=10.0))
    T0 = se3(rot_z(0.1), [0.0, 0.0, 0.0]) @ T_BODY_OPTICAL
    T1 = se3(rot_z(0.126), [0.03, 0.01, 0.0]) @ T_BODY_OPTICAL
    a, _ = r.render(T0, rng=1)
    b, _ = r.render(T1, rng=2)
    exact = RgbdRenderer(facets, CAM, RenderOptions(depth_max=10.0, noise=False))
    _, depth0 = exact.render(T0)
    return F.to_gray(a), F.to_gray(b), depth0, invert_pose(T1) @ T0


def _corner_image():
    img = np.full((60, 60), 40, np.uint8)
    img[30:, 30:] = 200          # one corner at (30, 30); edges along u = 30 and v = 30
    return cv2.GaussianBlur(img, (5, 5), 1.0)


# ------------------------------------------------------------------------------ responses

def test_harris_and_shi_tomasi_respond_at_corners_not_edges():
    img = _corner_image()
    for kind in ("harris", "shi-tomasi"):
        R = F.corner_response(img, kind)
        assert R.shape == img.shape and R.dtype == np.float32
        v, u = np.unravel_index(np.argmax(R), R.shape)
        assert abs(u - 29.5) <= 2 and abs(v - 29.5) <= 2, (kind, u, v)
        corner, edge, flat = R[30, 30], R[45, 30], R[10, 10]
        assert corner > 10 * max(edge, 0.0) and corner > 10 * abs(flat) + 1e-12
        if kind == "shi-tomasi":
            assert corner > 10 * abs(edge)
    # Harris is negative on an edge (one large eigenvalue), Shi-Tomasi about zero
    assert F.corner_response(img, "harris")[45, 30] < 0


def test_shi_tomasi_is_the_smaller_eigenvalue_of_the_structure_tensor():
    img = np.random.default_rng(0).integers(0, 255, (40, 50)).astype(np.uint8)
    img = cv2.GaussianBlur(img, (5, 5), 1.5)
    g = img.astype(np.float32) / 255.0
    gx = cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3)
    box = lambda a: cv2.boxFilter(a, -1, (3, 3), normalize=False)
    a, b, c = box(gx * gx), box(gx * gy), box(gy * gy)
    lmin = 0.5 * (a + c) - np.sqrt(0.25 * (a - c) ** 2 + b * b)
    R = F.corner_response(img, "shi-tomasi")
    inner = (slice(3, -3), slice(3, -3))
    scale = np.abs(lmin[inner]).max()
    # OpenCV scales the Sobel derivatives by 1/(ksize-1 ... ) conventions: compare up to a factor
    ratio = np.median(R[inner][lmin[inner] > 0.1 * scale] / lmin[inner][lmin[inner] > 0.1 * scale])
    np.testing.assert_allclose(R[inner], ratio * lmin[inner], atol=1e-3 * ratio * scale)


@pytest.mark.parametrize("detector", F.DETECTORS)
def test_detectors_return_pixels_inside_the_image_and_respect_the_mask(images, detector):
    img = images[0]
    uv = F.detect_keypoints(img, detector, 200)
    assert uv.ndim == 2 and uv.shape[1] == 2 and 20 <= len(uv) <= 200
    assert np.all(uv >= -0.5) and np.all(uv[:, 0] <= img.shape[1]) and np.all(uv[:, 1] <= img.shape[0])
    mask = np.zeros(img.shape, np.uint8)
    mask[:, :160] = 1
    uvm = F.detect_keypoints(img, detector, 200, mask=mask)
    assert len(uvm) > 0 and np.all(uvm[:, 0] < 160 + 1)


# ------------------------------------------------------------------------------ distances

def test_hamming_and_l2_distances_agree_with_opencv():
    rng = np.random.default_rng(1)
    a = rng.integers(0, 256, (40, 32), dtype=np.uint8)
    b = rng.integers(0, 256, (30, 32), dtype=np.uint8)
    D = F.descriptor_distances(a, b)
    ref = np.array([[cv2.norm(x, y, cv2.NORM_HAMMING) for y in b] for x in a])
    np.testing.assert_array_equal(D, ref)
    # an odd length (not a multiple of 8 bytes) takes the bytewise path
    np.testing.assert_array_equal(F.descriptor_distances(a[:, :13], b[:, :13]),
                                  [[cv2.norm(x, y, cv2.NORM_HAMMING) for y in b[:, :13]] for x in a[:, :13]])
    fa = rng.normal(size=(20, 128)).astype(np.float32)
    fb = rng.normal(size=(25, 128)).astype(np.float32)
    ref = np.array([[cv2.norm(x, y, cv2.NORM_L2) for y in fb] for x in fa])
    np.testing.assert_allclose(F.descriptor_distances(fa, fb), ref, rtol=1e-5)


def _cv_matches(d1, d2, norm, ratio, cross):
    """The same filters with cv2.BFMatcher: knnMatch(k=2) for the ratio test, a match in the
    other direction for the cross-check."""
    bf = cv2.BFMatcher(norm)
    keep = {}
    for m in bf.knnMatch(d1, d2, k=2):
        best = m[0]
        if ratio is None or len(m) < 2 or best.distance < ratio * m[1].distance:
            keep[best.queryIdx] = best.trainIdx
    if cross:
        back = {m.queryIdx: m.trainIdx for m in bf.match(d2, d1)}
        keep = {i: j for i, j in keep.items() if back.get(j) == i}
    return sorted(keep.items())


def _has_ties(D):
    s = np.sort(D, axis=1)
    t = np.sort(D, axis=0)
    return np.any(s[:, 0] == s[:, 1]) or np.any(t[0] == t[1])


@pytest.mark.parametrize("kind", ["orb", "sift"])
@pytest.mark.parametrize("ratio,cross", [(0.8, True), (0.8, False), (None, True), (0.6, True)])
def test_match_descriptors_agrees_with_opencv_bfmatcher(images, kind, ratio, cross):
    f0 = F.detect_and_describe(images[0], kind, 300)
    f1 = F.detect_and_describe(images[1], kind, 300)
    norm = cv2.NORM_HAMMING if kind == "orb" else cv2.NORM_L2
    got = F.match_descriptors(f0.descriptors, f1.descriptors, ratio=ratio, cross_check=cross)
    assert got.dtype == np.int64 and got.shape[1] == 2
    assert np.all(np.diff(got[:, 0]) > 0), "sorted by i, each i at most once"
    ref = _cv_matches(f0.descriptors, f1.descriptors, norm, ratio, cross)
    D = F.descriptor_distances(f0.descriptors, f1.descriptors)
    if kind == "sift" or not _has_ties(D):
        assert [tuple(p) for p in got.tolist()] == ref
    else:  # Hamming distances tie often; the two may break a tie differently
        agree = len(set(map(tuple, got.tolist())) & set(ref))
        assert agree >= 0.95 * max(len(ref), len(got))


def test_ratio_test_and_cross_check_each_remove_what_they_should():
    # d2 holds a clear match for d1[0], two near-identical candidates for d1[1] (ambiguous),
    # and d1[2], d1[3] both nearest to d2[3] (only one may keep it).
    d1 = np.array([[0.0, 0.0], [5.0, 0.0], [10.0, 0.0], [10.3, 0.0]])
    d2 = np.array([[0.1, 0.0], [5.0, 1.0], [5.0, -1.05], [10.25, 0.0], [30.0, 30.0]])
    both = F.match_descriptors(d1, d2, ratio=0.8, cross_check=True)
    assert both.tolist() == [[0, 0], [3, 3]]
    no_ratio = F.match_descriptors(d1, d2, ratio=None, cross_check=True)
    assert no_ratio.tolist() == [[0, 0], [1, 1], [3, 3]]          # the ambiguous one survives
    no_cross = F.match_descriptors(d1, d2, ratio=0.8, cross_check=False)
    assert no_cross.tolist() == [[0, 0], [2, 3], [3, 3]]          # d2[3] used twice
    # the ratio is on distances: 0.8 on distances is 0.64 on squared distances
    d1 = np.array([[0.0]])
    d2 = np.array([[0.85], [1.0]])
    assert len(F.match_descriptors(d1, d2, ratio=0.8)) == 0
    assert len(F.match_descriptors(d1, d2, ratio=0.9)) == 1
    # the absolute threshold of the SR4000 method
    assert len(F.match_descriptors(d1, d2, ratio=None, max_distance=0.8)) == 0


def test_match_descriptors_edge_cases_and_bad_input():
    a = np.zeros((0, 32), np.uint8)
    b = np.zeros((5, 32), np.uint8)
    assert F.match_descriptors(a, b).shape == (0, 2)
    assert F.match_descriptors(b, a).shape == (0, 2)
    one = F.match_descriptors(np.array([[1.0, 2.0]]), np.array([[1.0, 2.5]]))
    assert one.tolist() == [[0, 0]]                     # one candidate: no second neighbour
    with pytest.raises(TypeError, match="d1"):
        F.match_descriptors(np.zeros((3, 4), np.int32), np.zeros((3, 4), np.int32))
    with pytest.raises(TypeError, match="d1 and d2"):
        F.match_descriptors(np.zeros((3, 4), np.uint8), np.zeros((3, 4)))
    with pytest.raises(ValueError, match="d1 and d2"):
        F.match_descriptors(np.zeros((3, 4)), np.zeros((3, 5)))
    with pytest.raises(ValueError, match="d2"):
        F.match_descriptors(np.zeros((3, 4)), np.zeros(4))
    with pytest.raises(ValueError, match="ratio"):
        F.match_descriptors(np.zeros((3, 4)), np.ones((3, 4)), ratio=0.0)
    with pytest.raises(ValueError, match="d1"):
        F.match_descriptors(np.full((3, 4), np.nan), np.ones((3, 4)))


def test_each_filter_lowers_the_share_of_wrong_matches(images):
    """Measured against ground truth (exact depth and motion of the rendered pair): a match
    is wrong when it lies more than 3 px from where its point really projects."""
    g0, g1, depth0, T_1_0 = images
    f0 = F.detect_and_describe(g0, "orb", 500)
    f1 = F.detect_and_describe(g1, "orb", 500)

    def wrong_share(**kw):
        p = F.match_descriptors(f0.descriptors, f1.descriptors, **kw)
        e = F.true_match_error(f0.uv[p[:, 0]], f1.uv[p[:, 1]], depth0, CAM.K, T_1_0)
        e = e[np.isfinite(e)]
        return np.mean(e > 3.0), len(e)

    raw, n_raw = wrong_share(ratio=None, cross_check=False)
    ratio, _ = wrong_share(ratio=0.8, cross_check=False)
    cross, _ = wrong_share(ratio=None, cross_check=True)
    both, n_both = wrong_share(ratio=0.8, cross_check=True)
    assert raw > 0.2 and both < 0.5 * raw, (raw, ratio, cross, both)   # tiled textures repeat
    assert ratio < raw and cross < raw and both <= min(ratio, cross)
    assert n_both > 80 and n_both < n_raw


def test_true_match_error_is_zero_for_exact_reprojections():
    K = CAM.K
    D = np.full((240, 320), 2.0)
    T = se3(rot_z(0.01), [0.05, 0.0, 0.02])
    uv = np.array([[100.0, 80.0], [200.0, 150.0], [10.0, 10.0]])
    X = np.column_stack([uv, np.ones(3)]) @ np.linalg.inv(K).T * 2.0
    Xc = X @ T[:3, :3].T + T[:3, 3]
    uvc = (Xc @ K.T)[:, :2] / (Xc @ K.T)[:, 2:]
    np.testing.assert_allclose(F.true_match_error(uv, uvc, D, K, T), 0.0, atol=1e-9)
    D[10, 10] = 0.0
    e = F.true_match_error(uv, uvc + [3.0, 4.0], D, K, T)
    np.testing.assert_allclose(e[:2], 5.0)
    assert np.isnan(e[2])


# ------------------------------------------------------------------------------ tracking

def test_klt_tracks_a_subpixel_shift_and_rejects_lost_points(images):
    img = images[0]
    shift = np.array([3.3, -2.1])
    M = np.array([[1.0, 0.0, shift[0]], [0.0, 1.0, shift[1]]])
    moved = cv2.warpAffine(img, M, img.shape[::-1], flags=cv2.INTER_LINEAR,
                           borderMode=cv2.BORDER_REFLECT)
    uv = F.detect_keypoints(img, "shi-tomasi", 150)
    uv = uv[(uv[:, 0] > 20) & (uv[:, 0] < 300) & (uv[:, 1] > 20) & (uv[:, 1] < 220)]
    uv1, ok = F.track_klt(img, moved, uv)
    assert ok.mean() > 0.9
    np.testing.assert_allclose(np.median(uv1[ok] - uv[ok], axis=0), shift, atol=0.05)
    assert np.percentile(np.linalg.norm(uv1[ok] - uv[ok] - shift, axis=1), 90) < 0.2
    # a region replaced by noise in the second image: its points fail the forward-backward test
    broken = moved.copy()
    broken[:, :120] = np.random.default_rng(0).integers(0, 255, (240, 120))
    uv1, ok = F.track_klt(img, broken, uv)
    left = uv[:, 0] < 100
    assert ok[left].mean() < 0.3 and ok[uv[:, 0] > 220].mean() > 0.8
    assert F.track_klt(img, moved, np.zeros((0, 2)))[0].shape == (0, 2)
    with pytest.raises(ValueError, match="cur"):
        F.track_klt(img, img[:100], uv)


def test_descriptors_of_given_keypoints(images):
    uv = F.detect_keypoints(images[0], "fast", 200)
    f = F.describe_keypoints(images[0], uv, "orb")
    assert f.descriptors.dtype == np.uint8 and f.descriptors.shape[1] == 32 and 0 < len(f) <= len(uv)
    s = F.describe_keypoints(images[0], uv[:20], "sift")
    assert s.descriptors.dtype == np.float32 and s.descriptors.shape == (len(s), 128)
    assert len(f.subset(np.arange(3))) == 3
    with pytest.raises(ValueError, match="descriptor"):
        F.describe_keypoints(images[0], uv, "brisk")
    with pytest.raises(ValueError, match="image"):
        F.to_gray(np.zeros((4, 4, 4)))
    with pytest.raises(ValueError, match="detector"):
        F.detect_keypoints(images[0], "surf")
