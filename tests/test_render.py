"""The RGB-D renderer: exact depth of planes, exact projection, texture mapping, z-buffer,
near-plane clipping, sensor effects (noise, exposure, blur, distortion) and bad input."""

from dataclasses import replace
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from odolib.camera import PinholeCamera, T_BODY_OPTICAL, project_points, undistort_points
from odolib.geometry import rot_x, rot_y, rot_z, se3
from odolib.sim.render import (RenderOptions, RgbdRenderer, box_facets, cylinder_facets,
                               kinect_depth_sigma, rect_facet, render_rgbd)
from odolib.sim.textures import make_texture
from odolib.sim.world import Box, Cylinder

CAM = PinholeCamera(300.0, 300.0, 159.5, 119.5, 320, 240)
EXACT = RenderOptions(noise=False, depth_min=0.01, depth_max=100.0, optical_blur=0.0)


def _look_from(position, yaw=0.0, pitch=0.0, roll=0.0):
    """Optical-frame pose of a camera at ``position`` looking along body x rotated by yaw/pitch."""
    T_w_b = se3(rot_z(yaw) @ rot_y(pitch) @ rot_x(roll), position)
    return T_w_b @ T_BODY_OPTICAL


def _wall(x=3.0, material="poster"):
    """A 20 m x 20 m wall in the plane x = const, facing -x (towards the origin)."""
    return rect_facet([x, 0.0, 0.0], [-1.0, 0.0, 0.0], 20.0, 20.0, material, max_size=2.0)


def _analytic_plane_depth(cam, T_w_c, n_w, d_w, uv):
    """Depth z of the plane n_w . X = d_w seen through pixels uv (no distortion)."""
    R, t = T_w_c[:3, :3], T_w_c[:3, 3]
    rays_c = np.column_stack([uv, np.ones(len(uv))]) @ np.linalg.inv(cam.K).T   # z = 1
    rays_w = rays_c @ R.T
    return (d_w - n_w @ t) / (rays_w @ n_w)


def test_plane_depth_matches_analytic_depth():
    T = _look_from([0.2, -0.3, 0.1], yaw=0.4, pitch=-0.2, roll=0.1)
    rgb, depth = render_rgbd(_wall(), T, CAM, EXACT)
    assert rgb.shape == (240, 320, 3) and rgb.dtype == np.uint8
    assert depth.shape == (240, 320) and depth.dtype == np.float32
    assert (depth > 0).all()                      # the wall fills the view
    u, v = CAM.pixel_grid()
    z = _analytic_plane_depth(CAM, T, np.array([1.0, 0.0, 0.0]), 3.0,
                              np.column_stack([u.ravel(), v.ravel()]))
    np.testing.assert_allclose(depth.ravel(), z, rtol=1e-5)


def test_projected_point_lands_on_its_pixel():
    """A 4 cm square 2 m in front of a far wall: the pixel of the projected centre is covered,
    and the centroid of the covered pixels (a whole-pixel block) is within half a pixel."""
    center = np.array([2.0, 0.31, -0.17])
    square = rect_facet(center, [-1.0, 0.0, 0.0], 0.04, 0.04, "screen")
    T = _look_from([0.0, 0.0, 0.0], yaw=0.05, pitch=0.03)
    _, depth = render_rgbd(_wall(6.0) + square, T, CAM, EXACT)
    near = (depth > 0) & (depth < 3.0)
    assert 40 < near.sum() < 60                  # 6 x 6 px expected
    vv, uu = np.nonzero(near)
    centroid = np.array([uu.mean(), vv.mean()])
    T_c_w = np.linalg.inv(T)
    p_c = T_c_w[:3, :3] @ center + T_c_w[:3, 3]
    expected = project_points(CAM.K, p_c[None])[0]
    assert near[int(round(expected[1])), int(round(expected[0]))]
    np.testing.assert_allclose(centroid, expected, atol=0.5)


def test_texture_is_mapped_exactly():
    """Close to a plane (texel footprint < 1 px, mip level 0) every pixel shows the texture at
    the back-projected surface point: rendering == bilinear texture lookup x shading."""
    facet = rect_facet([0.5, 0.0, 0.0], [-1.0, 0.0, 0.0], 2.0, 2.0, "poster",
                       texture_offset=(0.37, 0.11))
    T = _look_from([0.0, 0.0, 0.0], yaw=0.1, pitch=0.05)
    r = RgbdRenderer(facet, CAM, EXACT)
    rgb, depth = r.render(T)
    f = facet[0]
    tex = make_texture("poster")
    u, v = CAM.pixel_grid()
    uv = np.column_stack([u.ravel(), v.ravel()])
    X_c = np.column_stack([uv, np.ones(len(uv))]) @ np.linalg.inv(CAM.K).T * depth.ravel()[:, None]
    X_w = X_c @ T[:3, :3].T + T[:3, 3]
    a = (X_w - f.origin) @ f.axis_u
    b = (X_w - f.origin) @ f.axis_v
    s = (a + f.texture_offset[0]) / tex.texel_size
    t = (b + f.texture_offset[1]) / tex.texel_size
    img = tex.image.astype(np.float32)
    expect = cv2.remap(img, (s % tex.size).astype(np.float32).reshape(u.shape),
                       (t % tex.size).astype(np.float32).reshape(u.shape), cv2.INTER_LINEAR,
                       borderMode=cv2.BORDER_WRAP) * r.scene.shade[0]
    diff = np.abs(rgb.astype(np.float32) - expect)
    assert np.median(diff) <= 1.0
    assert np.percentile(diff, 99) <= 6.0


def test_zbuffer_and_occlusion():
    box = Box(center=[2.0, 0.0, 0.0], size=[0.4, 0.4, 0.4], yaw=0.0, material="wood")
    world = SimpleNamespace(boxes=[box], cylinders=[], terrain=None)
    facets = RgbdRenderer(world, CAM, EXACT).scene.facets + _wall(4.0)
    T = _look_from([0.0, 0.0, 0.0])
    _, depth = render_rgbd(facets, T, CAM, EXACT)
    assert depth[119, 159] == pytest.approx(1.8, abs=1e-5)      # the box's front face
    assert depth[5, 5] == pytest.approx(4.0, abs=1e-4 * 4)      # the wall around it
    # the box's silhouette: its front face spans x = 1.8, |y|, |z| <= 0.2 -> 0.2/1.8*300 px
    half = 0.2 / 1.8 * 300
    row = depth[119]
    cols = np.flatnonzero(row < 3)
    assert abs((cols.max() - cols.min() + 1) - 2 * half) <= 2


def test_facets_behind_or_outside_are_culled_and_near_plane_clipped():
    # a wall behind the camera is invisible: only the background colour, depth 0
    T = _look_from([0.0, 0.0, 0.0], yaw=np.pi)
    rgb, depth = render_rgbd(_wall(3.0), T, CAM, EXACT)
    assert (depth == 0).all()
    assert (rgb == np.asarray(EXACT.background, np.uint8)).all()
    # a floor that passes under the camera crosses the near plane: depth stays exact
    floor = rect_facet([0.0, 0.0, -0.5], [0, 0, 1.0], 20.0, 20.0, "carpet", max_size=5.0)
    T = _look_from([0.0, 0.0, 0.0], pitch=0.6)
    _, depth = render_rgbd(floor, T, CAM, EXACT)
    u, v = CAM.pixel_grid()
    z = _analytic_plane_depth(CAM, T, np.array([0.0, 0.0, 1.0]), -0.5,
                              np.column_stack([u.ravel(), v.ravel()]))
    ok = (z > 0) & (z < 50)
    got = depth.ravel()
    np.testing.assert_allclose(got[ok & (got > 0)], z[ok & (got > 0)], rtol=1e-5)
    assert (got[ok] > 0).mean() > 0.99


def test_primitives_from_world_objects():
    """Boxes and cylinders of odolib.sim.world render where they are; back faces are culled."""
    cyl = Cylinder(center_xy=[2.0, 0.0], radius=0.25, z_min=-1.0, height=2.0, material="metal")
    world = SimpleNamespace(boxes=[], cylinders=[cyl], terrain=None)
    r = RgbdRenderer(world, CAM, EXACT)
    _, depth = r.render(_look_from([0.0, 0.0, 0.0]))
    assert depth[119, 159] == pytest.approx(1.75, abs=0.002)   # front of a 24-gon of r = 0.25
    assert (depth[:, :40] == 0).all()
    n_box = len(box_facets([0, 0, 0], [1, 2, 3], 0.3, "wood", max_size=None))
    assert n_box == 6
    facets = cylinder_facets([0, 0], 0.5, 0.0, 1.0, "metal", sides=16, max_size=None)
    assert len(facets) == 18
    # every face's normal points away from the solid's centre
    for f in box_facets([0, 0, 0], [1, 2, 3], 0.3, "wood", max_size=0.7):
        assert f.normal @ (f.vertices().mean(axis=0)) > 0


def test_deterministic_and_seeded_noise():
    T = _look_from([0.0, 0.0, 0.0], yaw=0.2)
    a = render_rgbd(_wall(), T, CAM, RenderOptions(), rng=3)
    b = render_rgbd(_wall(), T, CAM, RenderOptions(), rng=3)
    c = render_rgbd(_wall(), T, CAM, RenderOptions(), rng=4)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert not np.array_equal(a[0], c[0])


def test_noise_levels_match_the_models():
    T = _look_from([0.0, 0.0, 0.0])
    opt = RenderOptions(depth_max=10.0, optical_blur=0.0)
    _, d_exact = render_rgbd(_wall(2.5, "low_texture_sand"), T, CAM, EXACT)
    rgb_n, d_noisy = render_rgbd(_wall(2.5, "low_texture_sand"), T, CAM, opt, rng=1)
    err = (d_noisy - d_exact)[d_noisy > 0]
    assert np.std(err) == pytest.approx(kinect_depth_sigma(2.5), rel=0.1)
    assert abs(np.mean(err)) < 0.1 * kinect_depth_sigma(2.5)
    rgb_0, _ = render_rgbd(_wall(2.5, "low_texture_sand"), T, CAM, EXACT)
    diff = rgb_n.astype(float) - rgb_0.astype(float)
    level = rgb_0.astype(float).mean()
    expected = np.sqrt(opt.image_noise_std ** 2 + opt.image_noise_shot * level)
    assert np.std(diff) == pytest.approx(expected, rel=0.15)
    # depth range limits: nothing beyond depth_max
    _, d_far = render_rgbd(_wall(12.0), T, CAM, RenderOptions(noise=False))
    assert (d_far == 0).all()
    # dropout removes about the requested share of depth pixels
    _, d_drop = render_rgbd(_wall(2.5), T, CAM, RenderOptions(depth_dropout=0.2), rng=2)
    assert (d_drop == 0).mean() == pytest.approx(0.2, abs=0.02)


def test_exposure_gain_and_bias():
    T = _look_from([0.0, 0.0, 0.0], yaw=0.1)
    r = RgbdRenderer(_wall(), CAM, EXACT)
    base, d0 = r.render(T)
    bright, d1 = r.render(T, gain=1.3, bias=12.0)
    expect = np.clip(1.3 * base.astype(float) + 12.0, 0, 255)
    assert np.abs(bright - expect).max() <= 1.0
    assert np.array_equal(d0, d1)                  # exposure does not touch depth


def test_motion_blur_averages_subframes():
    r = RgbdRenderer(_wall(2.0), CAM, EXACT)
    T = _look_from([0.0, 0.0, 0.0])
    sharp, d_sharp = r.render(T)
    same, _ = r.render(np.stack([T, T, T]))
    assert np.abs(same.astype(int) - sharp.astype(int)).max() <= 1
    sweep = np.stack([_look_from([0, 0, 0], yaw=a) for a in np.linspace(-0.03, 0.03, 7)])
    blurred, d_blur = r.render(sweep)
    # depth comes from the middle pose; the image loses high frequencies
    np.testing.assert_allclose(d_blur, d_sharp, rtol=1e-6)
    energy = lambda img: np.abs(np.diff(cv2.cvtColor(img, cv2.COLOR_RGB2GRAY).astype(float), axis=1)).mean()
    assert energy(blurred) < 0.6 * energy(sharp)


def test_lens_distortion_moves_pixels_as_the_model_says():
    cam = PinholeCamera(300.0, 300.0, 159.5, 119.5, 320, 240, -0.25, 0.08, 0.001, -0.001, 0.0)
    T = _look_from([0.0, 0.0, 0.0], yaw=0.3, pitch=0.2)
    _, depth = render_rgbd(_wall(), T, cam, EXACT)
    u, v = cam.pixel_grid()
    uv_d = np.column_stack([u.ravel(), v.ravel()])
    ideal = undistort_points(uv_d, cam.K, cam.dist, P=cam.K)
    z = _analytic_plane_depth(cam, T, np.array([1.0, 0.0, 0.0]), 3.0, ideal)
    got = depth.ravel()
    assert (got > 0).mean() > 0.99
    # nearest-neighbour remap of depth: within the depth change of half a pixel
    np.testing.assert_allclose(got[got > 0], z[got > 0], rtol=2e-3)
    _, depth_ideal = render_rgbd(_wall(), T, cam, replace(EXACT, distortion=False))
    assert not np.allclose(depth_ideal, depth, rtol=1e-3)


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="T_w_c"):
        render_rgbd(_wall(), np.eye(3), CAM, EXACT)
    with pytest.raises(ValueError, match="T_w_c"):
        render_rgbd(_wall(), np.full((4, 4), np.nan), CAM, EXACT)
    with pytest.raises(TypeError, match="camera"):
        render_rgbd(_wall(), np.eye(4), CAM.K, EXACT)
    with pytest.raises(TypeError, match="options"):
        render_rgbd(_wall(), np.eye(4), CAM, {"noise": False})
    with pytest.raises(ValueError, match="depth_dropout"):
        RenderOptions(depth_dropout=1.5)
    with pytest.raises(ValueError, match="world"):
        RgbdRenderer(SimpleNamespace(boxes=[], cylinders=[], terrain=None), CAM, EXACT)


def test_textures_are_deterministic_tileable_and_textured():
    from odolib.sim.textures import MATERIALS, material_albedo_stats
    a, b, c = make_texture("brick", 0), make_texture("brick", 0), make_texture("brick", 1)
    assert a.image is b.image                                   # memoised, read-only
    assert not a.image.flags.writeable
    assert not np.array_equal(a.image, c.image)
    assert np.array_equal(make_texture("poster", 5).image, make_texture.__wrapped__("poster", 5).image)
    assert len(a.levels) > 5 and a.levels[1].shape[0] == a.size // 2
    orb = cv2.ORB_create(500)
    for m in MATERIALS:
        tex = make_texture(m)
        g = cv2.cvtColor(cv2.resize(tex.image, (512, 512), interpolation=cv2.INTER_AREA),
                         cv2.COLOR_RGB2GRAY)
        n = len(orb.detect(g, None))
        if m == "low_texture_sand":
            assert n < 10 and material_albedo_stats(m)["std"] < 5
        else:
            assert n > 50, (m, n)
    # unknown names get a generic but stable texture
    assert np.array_equal(make_texture("unobtainium").image, make_texture("unobtainium").image)
    with pytest.raises(TypeError, match="material"):
        make_texture("")
