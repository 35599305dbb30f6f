"""The simulated worlds: primitives, terrain (relief, hill, curbs, flat variant), scenes."""

import numpy as np
import pytest

from odolib.sim.world import (MATERIALS, Box, Cylinder, RoadLoop, Terrain, lab_free_space_clearance,
                              lab_world, urban_world)


@pytest.fixture(scope="module")
def urban():
    return urban_world(0)


def test_box_geometry_faces_point_outwards():
    b = Box([1.0, 2.0, 3.0], [2.0, 4.0, 6.0], yaw=0.3, material="brick")
    c = b.corners()
    assert c.shape == (8, 3)
    assert np.allclose(c.mean(axis=0), b.center)
    assert np.allclose(np.ptp(c[:, 2]), 6.0)
    faces = b.faces()
    assert faces.shape == (6, 4, 3)
    for q in faces:
        n = np.cross(q[1] - q[0], q[3] - q[0])
        assert np.dot(n, q.mean(axis=0) - b.center) > 0  # outward
    fp = b.footprint()
    area = 0.5 * abs(np.dot(fp[:, 0], np.roll(fp[:, 1], -1)) - np.dot(fp[:, 1], np.roll(fp[:, 0], -1)))
    assert area == pytest.approx(8.0)


def test_primitive_bad_input_names_the_argument():
    with pytest.raises(ValueError, match="size"):
        Box([0, 0, 0], [1, -1, 1])
    with pytest.raises(ValueError, match="center"):
        Box([0, 0], [1, 1, 1])
    with pytest.raises(ValueError, match="radius"):
        Cylinder([0, 0], 0.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="extent"):
        Terrain(extent=[1, 0, 0, 1])


def test_road_signed_distance_is_exact_for_a_rounded_rectangle():
    road = RoadLoop()
    a, b = road.half_size
    assert road.signed_distance(0.0, -b) == pytest.approx(0.0)
    assert road.signed_distance(0.0, -b - 3.0) == pytest.approx(3.0)
    assert road.signed_distance(0.0, 0.0) == pytest.approx(-b)
    r = road.corner_radius
    cx, cy = a - r, b - r  # corner arc centre
    p = np.array([cx, cy]) + (r + 2.0) * np.array([np.cos(0.7), np.sin(0.7)])
    assert road.signed_distance(*p) == pytest.approx(2.0)
    gx, gy = road.signed_distance_gradient(*p)
    assert np.hypot(gx, gy) == pytest.approx(1.0)
    assert road.length > 500


def test_terrain_relief_hill_and_curb(urban):
    T = urban.terrain
    rng = np.random.default_rng(0)
    x, y = rng.uniform(-150, 150, 20000), rng.uniform(-120, 120, 20000)
    h = T.height(x, y)
    lo, hi = T.height_range()
    assert lo <= h.min() and h.max() <= hi
    # the hill rises ~4 m towards +x; the relief has a few cm std
    assert T.height(150.0, 0.0) - T.height(-150.0, 0.0) == pytest.approx(4.0, abs=0.5)
    far = np.abs(x) > 140
    west = x < -140
    assert 0.02 < np.std(h[west & far]) < 0.15
    # analytic gradient = finite differences (away from the curb's steep step)
    d = np.abs(np.abs(urban.road.signed_distance(x, y)) - urban.road.half_width)
    ok = d > 0.2
    e = 1e-2  # the relief is evaluated in float32 (~1e-6 m), so no tiny steps
    gx, gy = T.gradient(x, y)
    ngx = (T.height(x + e, y) - T.height(x - e, y)) / (2 * e)
    ngy = (T.height(x, y + e) - T.height(x, y - e)) / (2 * e)
    assert np.abs(gx - ngx)[ok].max() < 1e-3 and np.abs(gy - ngy)[ok].max() < 1e-3
    h2, gx2, gy2 = T.height_and_gradient(x, y)
    assert np.allclose(h2, h) and np.allclose(gx2, gx) and np.allclose(gy2, gy)
    n = T.normal(x[:5], y[:5])
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0) and np.all(n[:, 2] > 0.9)
    # the curb: ~0.12 m step up from the gutter to the sidewalk on the south street
    yb = -urban.road.half_size[1] - urban.road.half_width
    step = T.height(-60.0, yb - 0.2) - T.height(-60.0, yb + 0.01)
    assert step == pytest.approx(0.12, abs=0.03)
    mats = T.material_at(np.array([-60.0, -60.0, -60.0]), np.array([yb + 2, yb - 1, yb - 10]))
    assert list(mats) == ["asphalt", "paving", "grass"]


def test_flat_ground_is_the_plane_z0():
    w = urban_world(0, flat_ground=True)
    x, y = np.meshgrid(np.linspace(-150, 150, 50), np.linspace(-120, 120, 40))
    assert np.all(w.terrain.height(x, y) == 0.0)
    assert np.all(w.terrain.normal(x, y)[..., 2] == 1.0)
    assert w.terrain.height_range() == (0.0, 0.0)


def test_urban_world_is_rich_deterministic_and_keeps_the_road_clear(urban):
    again = urban_world(0)
    assert len(urban.boxes) == len(again.boxes)
    assert all(np.array_equal(a.center, b.center) and a.yaw == b.yaw for a, b in zip(urban.boxes, again.boxes))
    other = urban_world(1)
    assert not np.allclose(other.boxes[0].center, urban.boxes[0].center)
    mats = [b.material for b in urban.boxes]
    buildings = [b for b in urban.boxes if b.size[2] > 4 and b.material not in ("car_paint", "glass", "foliage")]
    assert len(buildings) >= 40
    yaws = np.array([b.yaw for b in buildings]) % (np.pi / 2)
    assert np.ptp(yaws) > 0.5  # varied orientation, not all on a grid
    assert np.ptp([b.size[2] for b in buildings]) > 15  # varied height
    assert mats.count("car_paint") >= 20
    assert sum(c.material == "foliage" for c in urban.cylinders) >= 30
    assert sum(c.material == "metal" for c in urban.cylinders) >= 20
    assert urban.materials() <= set(MATERIALS)
    # nothing but parked cars, signs, and bollards within the driving lanes
    for b in urban.boxes:
        fp = b.footprint()
        d = np.abs(urban.road.signed_distance(fp[:, 0], fp[:, 1]))
        assert d.min() > urban.road.lane_width - 0.5


def test_lab_world_is_a_closed_10m_room_with_furniture():
    w = lab_world(0)
    assert w.terrain.flat and w.terrain.material == "carpet"
    assert np.allclose(w.bounds[:, :2], [[-5.2, -5.2], [5.2, 5.2]])
    assert len(w.boxes) > 40 and "poster" in w.materials()
    # the straight parts of the aisle around the central workbench are free for the robot
    xs = np.linspace(-2.1, 2.1, 50)
    aisle = np.concatenate([np.column_stack([xs, np.full(50, -2.6)]), np.column_stack([xs, np.full(50, 2.6)]),
                            np.column_stack([np.full(50, 3.0), xs * 0.8]), np.column_stack([np.full(50, -3.0), xs * 0.8])])
    assert lab_free_space_clearance(w, aisle).min() > 0.4
    assert lab_free_space_clearance(w, [[1.15, 0.55]])[0] < 0  # inside a leg of the workbench
