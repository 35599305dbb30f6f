"""The simulated 3-D world: a few primitives (boxes, vertical cylinders, a height-field terrain).

Every sensor of the simulator observes the same :class:`World`: the LiDAR casts rays against it
(``odolib.sim.raycast``), the RGB-D camera renders it (``odolib.sim.render``), and the vehicles
drive on its terrain (``odolib.sim.motion``).

Frames and units: the world frame ``w`` is East-North-Up (x east, y north, z up) [m], the local
tangent plane at the GNSS origin of a sequence (``odolib.sim.gnss``). Angles are radians.

Primitives
----------
* :class:`Box`: an oriented box, ``center`` (3,) and full extents ``size`` (3,) [m], rotated by
  ``yaw`` [rad] about the world z axis (boxes never roll or pitch). Buildings, parked cars,
  walls, furniture, posters (thin boxes), hedges.
* :class:`Cylinder`: a vertical cylinder of ``radius`` from ``z_min`` to ``z_min + height`` around
  ``center_xy``. Poles, tree trunks, tree crowns, pillars, bins.
* :class:`Terrain`: the ground as a smooth height field ``z = h(x, y)``: a hill (a smooth step
  of a few metres), random relief of a few cm to dm, and along the road of a :class:`RoadLoop` a
  cambered road surface and a curb (a step of 0.12 m to the sidewalk). ``flat=True`` gives
  ``h = 0`` everywhere (the floor of the lab, or the flat-ground variant that reproduces the
  point-to-point ICP undershoot on ring-structured scans).

Materials are plain string keys (see :data:`MATERIALS`); the renderer maps each key to a
procedural texture and the LiDAR to a reflectivity.

Worlds: :func:`urban_world` (a city block with a >= 500 m road loop for the car) and
:func:`lab_world` (a 10 m x 10 m lab for the differential-drive robot, as in the 120 s
experiment of the thesis seed). The desk scene for the hand-held RGB-D camera is built by the
camera module (``odolib.sim.rgbd_sequences``) from the same primitives.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable

import numpy as np

from ..validation import as_array

__all__ = [
    "MATERIALS", "Box", "Cylinder", "RoadLoop", "Terrain", "World",
    "urban_world", "lab_world", "lab_free_space_clearance", "smoothstep",
]

#: Every material key a world of this module uses (the renderer and LiDAR know all of them).
MATERIALS: tuple[str, ...] = (
    "asphalt", "paving", "grass", "concrete", "brick", "plaster", "glass", "metal", "car_paint",
    "bark", "foliage", "wood", "carpet", "poster", "painted_wall", "cardboard",
    "low_texture_sand",
)


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def smoothstep(u):
    """C1 smooth step: 0 for u <= 0, ``3u^2 - 2u^3`` on [0, 1], 1 for u >= 1 (vectorised)."""
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


# --------------------------------------------------------------------------------------------
# Primitives
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class Box:
    """An oriented box.

    center: (3,) centre in the world [m].
    size: (3,) full extents along the box's own x, y, z axes [m] (all > 0).
    yaw: rotation about the world z axis [rad]; the box frame is ``R = Rz(yaw)``.
    material: a key of :data:`MATERIALS` (one material for all six faces).
    """

    center: np.ndarray
    size: np.ndarray
    yaw: float = 0.0
    material: str = "concrete"

    def __post_init__(self) -> None:
        c = as_array("center", self.center, shape=(3,))
        s = as_array("size", self.size, shape=(3,))
        if np.any(s <= 0):
            raise ValueError(f"size: every extent must be > 0 m, got {s.tolist()}")
        object.__setattr__(self, "center", _readonly(c))
        object.__setattr__(self, "size", _readonly(s))
        object.__setattr__(self, "yaw", float(self.yaw))

    @property
    def half_size(self) -> np.ndarray:
        """(3,) half extents [m]."""
        return self.size / 2.0

    @property
    def rotation(self) -> np.ndarray:
        """(3,3) ``R_w_o`` of the box frame (a yaw rotation)."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    @property
    def pose(self) -> np.ndarray:
        """(4,4) ``T_w_o``: box-frame coordinates (origin at the centre) into the world."""
        T = np.eye(4)
        T[:3, :3] = self.rotation
        T[:3, 3] = self.center
        return T

    @property
    def z_min(self) -> float:
        return float(self.center[2] - self.size[2] / 2.0)

    @property
    def z_max(self) -> float:
        return float(self.center[2] + self.size[2] / 2.0)

    def corners(self) -> np.ndarray:
        """(8,3) corners in the world; index bits (x, y, z) = (i & 1, i & 2, i & 4) select +half."""
        i = np.arange(8)
        signs = np.stack([(i & 1) > 0, (i & 2) > 0, (i & 4) > 0], axis=1) * 2.0 - 1.0
        return self.center + (signs * self.half_size) @ self.rotation.T

    def faces(self) -> np.ndarray:
        """(6,4,3) the six faces as quads of world points, counter-clockwise seen from outside
        (so ``cross(p1 - p0, p3 - p0)`` is the outward normal). Order: -x, +x, -y, +y, -z, +z."""
        c = self.corners()
        quads = [(0, 4, 6, 2), (1, 3, 7, 5), (0, 1, 5, 4), (2, 6, 7, 3), (0, 2, 3, 1), (4, 5, 7, 6)]
        return np.stack([c[list(q)] for q in quads])

    def footprint(self) -> np.ndarray:
        """(4,2) the corners of the box's ground footprint (x, y) [m], counter-clockwise."""
        return self.corners()[[0, 1, 3, 2], :2]


@dataclass(frozen=True, eq=False)
class Cylinder:
    """A vertical cylinder (axis along world z).

    center_xy: (2,) axis position [m]; radius [m] > 0; z_min: bottom [m]; height [m] > 0.
    material: a key of :data:`MATERIALS`.
    """

    center_xy: np.ndarray
    radius: float
    z_min: float
    height: float
    material: str = "metal"

    def __post_init__(self) -> None:
        c = as_array("center_xy", self.center_xy, shape=(2,))
        if not self.radius > 0:
            raise ValueError(f"radius: must be > 0 m, got {self.radius!r}")
        if not self.height > 0:
            raise ValueError(f"height: must be > 0 m, got {self.height!r}")
        object.__setattr__(self, "center_xy", _readonly(c))
        object.__setattr__(self, "radius", float(self.radius))
        object.__setattr__(self, "z_min", float(self.z_min))
        object.__setattr__(self, "height", float(self.height))

    @property
    def z_max(self) -> float:
        return self.z_min + self.height


# --------------------------------------------------------------------------------------------
# Road and terrain
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class RoadLoop:
    """A closed road around a rectangular city block with rounded corners.

    The road's *centreline* is the boundary of a rounded rectangle: ``center`` (2,), half
    extents ``half_size`` (2,) [m], corner radius ``corner_radius`` [m]. ``half_width`` is the
    distance from the centreline to each curb [m] (two driving lanes of ``lane_width`` and a
    parking strip each side); the sidewalk of ``sidewalk_width`` [m] lies beyond each curb.
    """

    center: np.ndarray = field(default_factory=lambda: np.zeros(2))
    half_size: np.ndarray = field(default_factory=lambda: np.array([85.0, 55.0]))
    corner_radius: float = 20.0
    half_width: float = 5.5
    lane_width: float = 3.5
    sidewalk_width: float = 3.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _readonly(as_array("center", self.center, shape=(2,))))
        hs = as_array("half_size", self.half_size, shape=(2,))
        if not 0 < self.corner_radius < hs.min():
            raise ValueError(f"corner_radius: must lie in (0, {hs.min()}) m, got {self.corner_radius}")
        object.__setattr__(self, "half_size", _readonly(hs))

    def signed_distance(self, x, y) -> np.ndarray:
        """Signed distance [m] of points to the centreline: > 0 outside the block, < 0 inside.

        Exact distance to a rounded rectangle (the inner rectangle grown by a disk):
        ``q = |p - c| - (b - r)``, ``d = |max(q, 0)| + min(max(q_x, q_y), 0) - r``.
        """
        qx = np.abs(np.asarray(x, dtype=float) - self.center[0]) - (self.half_size[0] - self.corner_radius)
        qy = np.abs(np.asarray(y, dtype=float) - self.center[1]) - (self.half_size[1] - self.corner_radius)
        outside = np.hypot(np.maximum(qx, 0.0), np.maximum(qy, 0.0))
        return outside + np.minimum(np.maximum(qx, qy), 0.0) - self.corner_radius

    def signed_distance_gradient(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """(d/dx, d/dy) of :meth:`signed_distance` (a unit vector, away from the block)."""
        px = np.asarray(x, dtype=float) - self.center[0]
        py = np.asarray(y, dtype=float) - self.center[1]
        qx = np.abs(px) - (self.half_size[0] - self.corner_radius)
        qy = np.abs(py) - (self.half_size[1] - self.corner_radius)
        corner = (qx > 0) & (qy > 0)
        n = np.hypot(qx, qy)
        n = np.where(n > 0, n, 1.0)
        gx = np.where(corner, qx / n, np.where(qx >= qy, 1.0, 0.0))
        gy = np.where(corner, qy / n, np.where(qx >= qy, 0.0, 1.0))
        return gx * np.sign(px + (px == 0)), gy * np.sign(py + (py == 0))

    @property
    def length(self) -> float:
        """Length of the centreline [m]."""
        a, b = self.half_size - self.corner_radius
        return float(4.0 * (a + b) + 2.0 * np.pi * self.corner_radius)


@dataclass(frozen=True, eq=False)
class Terrain:
    """The ground: a smooth height field ``z = h(x, y)`` [m].

    ``h = hill + relief + road`` where

    * hill: ``hill_height / 2 * (1 + tanh((x - hill_x) / hill_width))``, a slope rising towards
      +x (maximum grade ``hill_height / (2 hill_width)``);
    * relief: ``sum_i a_i sin(k_i . (x, y) + phase_i)``, plane waves of random direction with
      wavelengths from 4 to 40 m, amplitudes proportional to the wavelength, scaled to a
      standard deviation of ``relief_std`` [m];
    * road (with a ``road``): with ``d`` the distance to the road's centreline, a cambered road
      ``-camber (d / half_width)^2`` for ``|d| < half_width``, then a curb: a step up by
      ``curb_height`` over ``curb_width`` (a C1 smooth step), and the raised sidewalk and
      ground beyond.

    ``flat=True`` makes ``h = 0`` everywhere (no hill, relief, camber or curb).

    extent: (4,) ``(x_min, x_max, y_min, y_max)`` of the modelled ground [m]; the height field
        continues beyond it, but renderers draw only this rectangle.
    material: the material of the ground away from the road (e.g. "grass", "carpet").
    """

    extent: np.ndarray
    flat: bool = False
    material: str = "grass"
    road: RoadLoop | None = None
    hill_height: float = 4.0
    hill_x: float = 30.0
    hill_width: float = 25.0
    relief_std: float = 0.06
    curb_height: float = 0.12
    curb_width: float = 0.05
    camber: float = 0.05
    seed: int = 0
    waves: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        ext = as_array("extent", self.extent, shape=(4,))
        if not (ext[0] < ext[1] and ext[2] < ext[3]):
            raise ValueError(f"extent: expected (x_min, x_max, y_min, y_max) with min < max, got {ext}")
        object.__setattr__(self, "extent", _readonly(ext))
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, 7341]))
        k = 10
        lam = np.exp(rng.uniform(np.log(4.0), np.log(40.0), k))
        amp = lam / np.sqrt(np.sum(lam ** 2) / 2.0) * self.relief_std
        ang = rng.uniform(0, 2 * np.pi, k)
        kvec = (2 * np.pi / lam)[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        phase = rng.uniform(0, 2 * np.pi, k)
        waves = np.column_stack([amp, kvec, phase])  # (k, 4): a, kx, ky, phase
        object.__setattr__(self, "waves", _readonly(waves))

    # -- the height field ------------------------------------------------------------------
    def height(self, x, y) -> np.ndarray:
        """Ground height ``h(x, y)`` [m] (vectorised, broadcasting x and y)."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        if self.flat:
            return np.zeros(np.broadcast(x, y).shape)
        h = self.hill_height / 2.0 * (1.0 + np.tanh((x - self.hill_x) / self.hill_width))
        h = h + self._relief(x, y, False)[0]
        if self.road is not None:
            h = h + self._road_terms(x, y, False)[0]
        return h

    def _relief(self, x: np.ndarray, y: np.ndarray, with_gradient: bool):
        """The sum of plane waves and its gradient. Evaluated in float32 (SIMD sin/cos, ~30x
        faster than float64 here; height error < 1e-5 m), accumulated and returned in float64."""
        x32 = np.asarray(x, dtype=np.float32)
        y32 = np.asarray(y, dtype=np.float32)
        w32 = self.waves.astype(np.float32)
        shape = np.broadcast(x32, y32).shape
        h = np.zeros(shape, dtype=np.float32)
        gx = np.zeros(shape, dtype=np.float32) if with_gradient else None
        gy = np.zeros(shape, dtype=np.float32) if with_gradient else None
        for a, kx, ky, ph in w32:
            arg = kx * x32 + ky * y32 + ph
            h += a * np.sin(arg)
            if with_gradient:
                c = np.cos(arg)
                gx += (a * kx) * c
                gy += (a * ky) * c
        h = h.astype(float)
        if with_gradient:
            return h, gx.astype(float), gy.astype(float)
        return h, None, None

    def _road_terms(self, x, y, with_gradient: bool):
        """Camber and curb ``p(|d|)`` and its gradient ``p'(|d|) sign(d) grad d`` (float32
        inside; d = signed distance to the road centreline, see RoadLoop.signed_distance)."""
        road = self.road
        px = np.asarray(x, dtype=np.float32) - np.float32(road.center[0])
        py = np.asarray(y, dtype=np.float32) - np.float32(road.center[1])
        qx = np.abs(px) - np.float32(road.half_size[0] - road.corner_radius)
        qy = np.abs(py) - np.float32(road.half_size[1] - road.corner_radius)
        mx = np.maximum(qx, np.float32(0))
        my = np.maximum(qy, np.float32(0))
        outside = np.sqrt(mx * mx + my * my)
        d = outside + np.minimum(np.maximum(qx, qy), np.float32(0)) - np.float32(road.corner_radius)
        ad = np.abs(d)
        hw = np.float32(road.half_width)
        cw = np.float32(self.curb_width)
        r = np.minimum(ad / hw, np.float32(1))
        u = np.clip((ad - hw) / cw, np.float32(0), np.float32(1))
        prof = np.float32(-self.camber) * r * r + np.float32(self.curb_height) * (u * u * (np.float32(3) - np.float32(2) * u))
        if not with_gradient:
            return prof.astype(float), None, None
        dprof = np.where(ad < hw, np.float32(-2.0 * self.camber) * ad / (hw * hw), np.float32(0)) \
            + np.float32(6.0 * self.curb_height / self.curb_width) * u * (np.float32(1) - u)
        safe = np.where(outside > 0, outside, np.float32(1))
        along_x = qx >= qy
        gdx = np.where(outside > 0, mx / safe, along_x.astype(np.float32))
        gdy = np.where(outside > 0, my / safe, (~along_x).astype(np.float32))
        k = np.sign(d) * dprof
        return (prof.astype(float), (k * gdx * np.sign(px + (px == 0))).astype(float),
                (k * gdy * np.sign(py + (py == 0))).astype(float))

    def gradient(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """``(dh/dx, dh/dy)`` [m/m] (analytic, vectorised)."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        shape = np.broadcast(x, y).shape
        if self.flat:
            return np.zeros(shape), np.zeros(shape)
        th = np.tanh((x - self.hill_x) / self.hill_width)
        gx = self.hill_height / (2.0 * self.hill_width) * (1.0 - th ** 2) + np.zeros(shape)
        _, rx, ry = self._relief(x, y, True)
        gx = gx + rx
        gy = np.zeros(shape) + ry
        if self.road is not None:
            _, qx, qy = self._road_terms(x, y, True)
            gx = gx + qx
            gy = gy + qy
        return gx, gy

    def height_and_gradient(self, x, y) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(h, dh/dx, dh/dy)`` in one pass (what a ray caster's Newton iteration needs)."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        shape = np.broadcast(x, y).shape
        if self.flat:
            return np.zeros(shape), np.zeros(shape), np.zeros(shape)
        th = np.tanh((x - self.hill_x) / self.hill_width)
        h = self.hill_height / 2.0 * (1.0 + th)
        gx = self.hill_height / (2.0 * self.hill_width) * (1.0 - th * th)
        rh, rx, ry = self._relief(x, y, True)
        h = h + rh
        gx = gx + rx
        gy = np.zeros(shape) + ry
        if self.road is not None:
            qh, qx, qy = self._road_terms(x, y, True)
            h = h + qh
            gx = gx + qx
            gy = gy + qy
        return h, gx, gy

    def normal(self, x, y) -> np.ndarray:
        """Unit upward normals ``(-h_x, -h_y, 1) / |.|``, shape ``broadcast(x, y).shape + (3,)``."""
        gx, gy = self.gradient(x, y)
        n = np.stack([-gx, -gy, np.ones_like(gx)], axis=-1)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)

    def height_range(self) -> tuple[float, float]:
        """Conservative ``(h_min, h_max)`` [m] of the height field everywhere."""
        if self.flat:
            return 0.0, 0.0
        amp = float(np.sum(np.abs(self.waves[:, 0])))
        lo = -amp - (self.camber if self.road is not None else 0.0)
        hi = self.hill_height + amp + (self.curb_height if self.road is not None else 0.0)
        return lo, hi

    def height_upper_bound(self, x_min, x_max) -> np.ndarray:
        """Conservative upper bound of ``h(x, y)`` over ``x in [x_min, x_max]`` and any y [m]
        (the hill rises monotonically with x), vectorised."""
        x_max = np.maximum(np.asarray(x_min, dtype=float), np.asarray(x_max, dtype=float))
        if self.flat:
            return np.zeros(np.shape(x_max))
        amp = float(np.sum(np.abs(self.waves[:, 0])))
        extra = amp + (self.curb_height if self.road is not None else 0.0)
        return self.hill_height / 2.0 * (1.0 + np.tanh((x_max - self.hill_x) / self.hill_width)) + extra

    def max_slope(self) -> float:
        """An upper bound of ``|grad h|`` away from curbs [m/m]."""
        if self.flat:
            return 0.0
        waves = float(np.sum(np.abs(self.waves[:, 0]) * np.hypot(self.waves[:, 1], self.waves[:, 2])))
        return self.hill_height / (2.0 * self.hill_width) + waves + 2.0 * self.camber / 5.0

    def material_at(self, x, y) -> np.ndarray:
        """Material keys (array of str) of the ground at points: "asphalt" on the road,
        "paving" on the sidewalk, :attr:`material` elsewhere."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        out = np.full(np.broadcast(x, y).shape, self.material, dtype=object)
        if self.road is not None:
            ad = np.abs(self.road.signed_distance(x, y))
            out[ad < self.road.half_width + self.road.sidewalk_width] = "paving"
            out[ad < self.road.half_width] = "asphalt"
        return out


# --------------------------------------------------------------------------------------------
# The world
# --------------------------------------------------------------------------------------------

@dataclass(eq=False)
class World:
    """A static scene: primitives on a terrain.

    name: a short identifier ("urban", "lab", ...).
    boxes: tuple of :class:`Box`; cylinders: tuple of :class:`Cylinder`.
    terrain: the ground :class:`Terrain`.
    bounds: (2,3) ``[[x_min, y_min, z_min], [x_max, y_max, z_max]]`` containing everything [m].
    road: the :class:`RoadLoop` the car drives on, or None.
    """

    name: str
    boxes: tuple[Box, ...]
    cylinders: tuple[Cylinder, ...]
    terrain: Terrain
    bounds: np.ndarray
    road: RoadLoop | None = None

    def __post_init__(self) -> None:
        self.boxes = tuple(self.boxes)
        self.cylinders = tuple(self.cylinders)
        for i, b in enumerate(self.boxes):
            if not isinstance(b, Box):
                raise TypeError(f"boxes[{i}]: expected a Box, got {type(b).__name__}")
        for i, c in enumerate(self.cylinders):
            if not isinstance(c, Cylinder):
                raise TypeError(f"cylinders[{i}]: expected a Cylinder, got {type(c).__name__}")
        self.bounds = _readonly(as_array("bounds", self.bounds, shape=(2, 3)))

    def box_arrays(self) -> dict[str, np.ndarray]:
        """Stacked box parameters for vectorised code: ``center`` (M,3), ``half_size`` (M,3),
        ``yaw`` (M,), ``material`` (M,) object array."""
        m = len(self.boxes)
        return {
            "center": np.array([b.center for b in self.boxes]).reshape(m, 3),
            "half_size": np.array([b.half_size for b in self.boxes]).reshape(m, 3),
            "yaw": np.array([b.yaw for b in self.boxes], dtype=float),
            "material": np.array([b.material for b in self.boxes], dtype=object),
        }

    def cylinder_arrays(self) -> dict[str, np.ndarray]:
        """Stacked cylinder parameters: ``center_xy`` (K,2), ``radius``, ``z_min``, ``z_max`` (K,),
        ``material`` (K,) object array."""
        k = len(self.cylinders)
        return {
            "center_xy": np.array([c.center_xy for c in self.cylinders]).reshape(k, 2),
            "radius": np.array([c.radius for c in self.cylinders], dtype=float),
            "z_min": np.array([c.z_min for c in self.cylinders], dtype=float),
            "z_max": np.array([c.z_max for c in self.cylinders], dtype=float),
            "material": np.array([c.material for c in self.cylinders], dtype=object),
        }

    def materials(self) -> set[str]:
        """Every material key used by this world."""
        out = {b.material for b in self.boxes} | {c.material for c in self.cylinders}
        out.add(self.terrain.material)
        if self.terrain.road is not None:
            out |= {"asphalt", "paving"}
        return out


# --------------------------------------------------------------------------------------------
# Builders
# --------------------------------------------------------------------------------------------

def _rect_overlap(a: np.ndarray, b: np.ndarray, margin: float = 0.0) -> bool:
    """Whether two convex (4,2) footprints overlap (separating-axis test), grown by margin."""
    for poly in (a, b):
        for i in range(4):
            e = poly[(i + 1) % 4] - poly[i]
            n = np.array([-e[1], e[0]]) / np.hypot(*e)
            pa, pb = a @ n, b @ n
            if pa.max() + margin < pb.min() or pb.max() + margin < pa.min():
                return False
    return True


def _loop_frame(road: RoadLoop, u: float, offset: float) -> tuple[np.ndarray, np.ndarray]:
    """Point and outward normal at arc length u [m] along the centreline, offset outward [m].

    u = 0 is the middle of the south side, increasing counter-clockwise.
    """
    a, b = road.half_size - road.corner_radius
    r = road.corner_radius
    segs = [("s", 2 * a, (0.0, -1.0)), ("c", np.pi / 2 * r, (a, -b, -np.pi / 2)),
            ("s", 2 * b, (1.0, 0.0)), ("c", np.pi / 2 * r, (a, b, 0.0)),
            ("s", 2 * a, (0.0, 1.0)), ("c", np.pi / 2 * r, (-a, b, np.pi / 2)),
            ("s", 2 * b, (-1.0, 0.0)), ("c", np.pi / 2 * r, (-a, -b, np.pi))]
    u = (u + a) % road.length  # start of the first segment is the south-west end of the side
    for kind, length, par in segs:
        if u <= length:
            break
        u -= length
    if kind == "s":
        n = np.array(par)
        t = np.array([-n[1], n[0]])
        ends = {(0.0, -1.0): np.array([-a, -b - r]), (1.0, 0.0): np.array([a + r, -b]),
                (0.0, 1.0): np.array([a, b + r]), (-1.0, 0.0): np.array([-a - r, b])}
        p = ends[par] + u * t
    else:
        cx, cy, ang0 = par
        ang = ang0 + u / r
        n = np.array([np.cos(ang), np.sin(ang)])
        p = np.array([cx, cy]) + r * n
    return road.center + p + offset * n, n


def urban_world(seed: int = 0, flat_ground: bool = False, parked_cars: bool = True,
                street_furniture: bool = True) -> World:
    """A city block for the car: a road loop of about 530 m around a block, buildings of varied
    size and orientation on both sides, street lamps and sign poles, trees, hedges, benches and
    parked cars, on a terrain with a hill (4 m rise towards the east), relief (6 cm std) and
    curbs (0.12 m). Deterministic in ``seed``.

    flat_ground: put the same objects on the plane z = 0 (no relief, hill or curbs).
    parked_cars: False removes the parked cars (everything else stays where it is).
    street_furniture: False removes lamps, sign posts, bollards, benches, bins and hedges
        (buildings and trees stay): an open campus.
    """
    rng = np.random.default_rng(np.random.SeedSequence([seed, 1001]))
    road = RoadLoop()
    ext = np.array([-160.0, 160.0, -125.0, 125.0])
    terrain = Terrain(extent=ext, flat=flat_ground, material="grass", road=road, seed=seed)
    hw, sw = road.half_width, road.sidewalk_width
    boxes: list[Box] = []
    cylinders: list[Cylinder] = []
    footprints: list[np.ndarray] = []

    def ground(xy: np.ndarray) -> np.ndarray:
        return terrain.height(xy[..., 0], xy[..., 1])

    def try_box(center_xy, size_xy, yaw, height, material, min_road_dist, z_offset=0.0,
                sink=0.5, register=True) -> bool:
        c, s = np.cos(yaw), np.sin(yaw)
        R2 = np.array([[c, -s], [s, c]])
        loc = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * np.asarray(size_xy) / 2.0
        fp = center_xy + loc @ R2.T
        dense = np.concatenate([fp, (fp + np.roll(fp, -1, axis=0)) / 2.0, [center_xy]])
        if np.any(np.abs(road.signed_distance(dense[:, 0], dense[:, 1])) < min_road_dist):
            return False
        if register and any(_rect_overlap(fp, other, margin=1.0) for other in footprints):
            return False
        hs = ground(dense)
        z0 = hs.min() - sink + z_offset
        z1 = hs.max() + z_offset + height
        boxes.append(Box([center_xy[0], center_xy[1], (z0 + z1) / 2.0],
                         [size_xy[0], size_xy[1], z1 - z0], yaw, material))
        if register:
            footprints.append(fp)
        return True

    def tangent_yaw(n: np.ndarray) -> float:
        return float(np.arctan2(n[1], n[0]) + np.pi / 2.0)

    # Buildings along both sides of the road (outside the loop and inside the block), and a
    # second row further out; a slot that does not fit is retried smaller and less rotated.
    facade_materials = ("brick", "plaster", "concrete", "glass", "brick", "plaster")
    rows = ((+1.0, (1.0, 5.0), (8.0, 22.0), (5.0, 25.0)), (-1.0, (1.0, 4.0), (8.0, 16.0), (4.0, 14.0)),
            (+1.0, (30.0, 45.0), (10.0, 25.0), (8.0, 30.0)))
    for side, setback_range, depth_range, height_range in rows:
        u = rng.uniform(0, 10)
        while u < road.length - 5:
            frontage = rng.uniform(8.0, 30.0)
            depth = rng.uniform(*depth_range)
            height = rng.uniform(*height_range)
            setback = hw + sw + rng.uniform(*setback_range)
            turn = rng.uniform(-np.pi / 4, np.pi / 4) if rng.random() < 0.25 else rng.normal(0, np.radians(6))
            material = facade_materials[rng.integers(6)]
            if rng.random() < 0.12:  # an open lot / parking area instead of a building
                u += frontage + rng.uniform(4, 12)
                continue
            for attempt in range(4):
                f, d_ = frontage * 0.8 ** attempt, depth * 0.8 ** attempt
                p, n = _loop_frame(road, u + f / 2, side * (setback + d_ / 2))
                if try_box(p, (f, d_), tangent_yaw(n) + turn * 0.5 ** attempt, height, material,
                           min_road_dist=hw + sw + 0.8):
                    break
            u += frontage + rng.uniform(3.0, 12.0)

    # Parked cars in the parking strips (|d| between lanes and curb), only along straights.
    first_car = len(boxes)
    a, b = road.half_size - road.corner_radius
    quarter = np.pi / 2 * road.corner_radius
    straight_ranges = [(-a + 3, a - 3, 0), (a + quarter + 3, a + quarter + 2 * b - 3, 1)]
    half_loop = road.length / 2
    for side in (+1.0, -1.0):
        for lo, hi, _ in straight_ranges:
            for shift in (0.0, half_loop):
                u = lo + shift + rng.uniform(0, 8)
                while u < hi + shift - 5:
                    if rng.random() < 0.55:
                        p, n = _loop_frame(road, u, side * (hw - 1.05))
                        yaw = tangent_yaw(n) + rng.normal(0, np.radians(2)) + (np.pi if rng.random() < 0.5 else 0.0)
                        length, width = rng.uniform(3.9, 4.9), rng.uniform(1.7, 1.9)
                        try_box(p, (length, width), yaw, 0.75, "car_paint", min_road_dist=0.0,
                                z_offset=0.3, sink=0.0, register=False)
                        cab = p + 0.1 * np.array([np.cos(yaw), np.sin(yaw)])
                        try_box(cab, (length * 0.55, width * 0.9), yaw, 0.45, "glass",
                                min_road_dist=0.0, z_offset=1.05, sink=0.0, register=False)
                        u += length + rng.uniform(0.8, 2.5)
                    else:
                        u += rng.uniform(5.0, 15.0)

    if not parked_cars:
        del boxes[first_car:]

    # Street lamps, sign posts and bollards on the sidewalks; trees on the grass strip.
    for side in (+1.0, -1.0):
        u = rng.uniform(0, 10)
        while u < road.length:
            p, _ = _loop_frame(road, u, side * (hw + 0.6))
            z = float(ground(p))
            cylinders.append(Cylinder(p, rng.uniform(0.08, 0.13), z - 0.2, rng.uniform(6.0, 8.5), "metal"))
            u += rng.uniform(18.0, 32.0)
        u = rng.uniform(0, 20)
        while u < road.length:
            kind = rng.random()
            p, n = _loop_frame(road, u, side * (hw + rng.uniform(1.2, 2.6)))
            z = float(ground(p))
            if kind < 0.35:  # a sign: post plus a panel
                cylinders.append(Cylinder(p, 0.04, z - 0.2, 2.6, "metal"))
                yaw = tangent_yaw(n) + np.pi / 2 + rng.normal(0, 0.3)
                boxes.append(Box([p[0], p[1], z + 2.2], [0.05, rng.uniform(0.5, 0.9), 0.6], yaw, "metal"))
            elif kind < 0.6:  # a row of bollards
                t = np.array([-n[1], n[0]])
                for j in range(rng.integers(3, 7)):
                    q = p + j * 1.5 * t
                    cylinders.append(Cylinder(q, 0.1, float(ground(q)) - 0.1, 1.0, "concrete"))
            elif kind < 0.8:  # a bench or a bin
                if rng.random() < 0.5:
                    boxes.append(Box([p[0], p[1], z + 0.25], [1.8, 0.6, 0.5], tangent_yaw(n), "wood"))
                else:
                    cylinders.append(Cylinder(p, 0.3, z - 0.05, 1.0, "metal"))
            else:  # a hedge
                q, n2 = _loop_frame(road, u, side * (hw + sw + 0.8))
                boxes.append(Box([q[0], q[1], float(ground(q)) + 0.5], [rng.uniform(4, 12), 0.9, 1.4],
                                 tangent_yaw(n2), "foliage"))
            u += rng.uniform(10.0, 30.0)
        u = rng.uniform(0, 15)
        while u < road.length:
            if rng.random() < 0.7:
                p, _ = _loop_frame(road, u, side * (hw + sw + rng.uniform(1.5, 3.0)))
                _tree(cylinders, p, float(ground(p)), rng)
            u += rng.uniform(8.0, 25.0)

    # A small park in the middle of the block.
    for _ in range(25):
        p = rng.uniform([-45, -20], [45, 20])
        fp = p + np.array([[-3, -3], [3, -3], [3, 3], [-3, 3]])
        if not any(_rect_overlap(fp, other) for other in footprints):
            _tree(cylinders, p, float(ground(p)), rng)

    if not street_furniture:
        boxes = [b for b in boxes if b.material not in ("metal", "wood", "foliage")]
        cylinders = [c for c in cylinders if c.material in ("bark", "foliage")]
    zlo, zhi = terrain.height_range()
    top = max([b.z_max for b in boxes] + [c.z_max for c in cylinders] + [zhi])
    bounds = np.array([[ext[0], ext[2], zlo - 1.0], [ext[1], ext[3], top]])
    name = "urban" + ("-flat" if flat_ground else "") + ("" if parked_cars else "-no-cars") + \
        ("" if street_furniture else "-open")
    return World(name, tuple(boxes), tuple(cylinders), terrain, bounds, road)


def _tree(cylinders: list, p: np.ndarray, z: float, rng: np.random.Generator) -> None:
    """A tree: a trunk (bark) and a crown (foliage) as two cylinders."""
    trunk_h = rng.uniform(2.0, 3.5)
    cylinders.append(Cylinder(p, rng.uniform(0.12, 0.3), z - 0.2, trunk_h + 0.5, "bark"))
    cylinders.append(Cylinder(p, rng.uniform(1.2, 2.6), z + trunk_h, rng.uniform(2.0, 4.5), "foliage"))


def lab_world(seed: int = 0) -> World:
    """A 10 m x 10 m lab (x, y in [-5, 5] m, walls 3 m high, a ceiling): tables along the walls,
    shelves, cabinets, cardboard boxes, a central workbench, a pillar, bins, and posters on the
    walls, on a flat carpet floor (z = 0). The free space keeps a ring-shaped aisle of at least
    1.5 m around the workbench for the robot. Deterministic in ``seed``.
    """
    rng = np.random.default_rng(np.random.SeedSequence([seed, 2002]))
    L, H, T = 10.0, 3.0, 0.2
    boxes: list[Box] = [
        Box([0, -L / 2 - T / 2, H / 2], [L + 2 * T, T, H], 0.0, "painted_wall"),
        Box([0, L / 2 + T / 2, H / 2], [L + 2 * T, T, H], 0.0, "painted_wall"),
        Box([-L / 2 - T / 2, 0, H / 2], [T, L, H], 0.0, "painted_wall"),
        Box([L / 2 + T / 2, 0, H / 2], [T, L, H], 0.0, "painted_wall"),
        Box([0, 0, H + 0.05], [L + 2 * T, L + 2 * T, 0.1], 0.0, "plaster"),  # ceiling
    ]
    cylinders: list[Cylinder] = []

    def table(cx, cy, yaw, w=1.6, d=0.8, h=0.75, material="wood"):
        boxes.append(Box([cx, cy, h - 0.02], [w, d, 0.04], yaw, material))
        c, s = np.cos(yaw), np.sin(yaw)
        for sx in (-1, 1):
            for sy in (-1, 1):
                lx, ly = sx * (w / 2 - 0.05), sy * (d / 2 - 0.05)
                boxes.append(Box([cx + c * lx - s * ly, cy + s * lx + c * ly, (h - 0.04) / 2],
                                 [0.05, 0.05, h - 0.04], yaw, "metal"))

    # Tables along the south and north walls, with objects on them.
    for x in (-3.2, -1.2, 1.2, 3.2):
        for y, yaw in ((-4.5, 0.0), (4.5, 0.0)):
            if rng.random() < 0.85:
                table(x + rng.uniform(-0.2, 0.2), y, yaw)
                for _ in range(rng.integers(1, 4)):
                    sz = rng.uniform([0.15, 0.15, 0.1], [0.5, 0.4, 0.45])
                    boxes.append(Box([x + rng.uniform(-0.5, 0.5), y + rng.uniform(-0.2, 0.2), 0.75 + sz[2] / 2],
                                     sz, rng.uniform(-0.5, 0.5), rng.choice(["cardboard", "wood", "poster", "metal"])))
    # Shelves and cabinets along the west and east walls.
    for y in (-3.0, -1.0, 1.0, 3.0):
        boxes.append(Box([-4.75, y + rng.uniform(-0.3, 0.3), 1.0], [0.45, 1.2, 2.0], 0.0, "wood"))
        if rng.random() < 0.7:
            boxes.append(Box([4.7, y + rng.uniform(-0.3, 0.3), 0.65], [0.55, 0.9, 1.3], 0.0, "metal"))
    # Cardboard boxes on the floor in the corners.
    for cx, cy in ((-4.2, -3.9), (4.1, 3.9), (4.0, -3.8), (-4.0, 3.8)):
        for _ in range(rng.integers(1, 3)):
            sz = rng.uniform([0.3, 0.3, 0.25], [0.7, 0.6, 0.6])
            boxes.append(Box([cx + rng.uniform(-0.2, 0.2), cy + rng.uniform(-0.2, 0.2), sz[2] / 2], sz,
                             rng.uniform(-0.6, 0.6), "cardboard"))
    # The central workbench and a pillar; bins near the walls.
    table(0.0, 0.0, 0.0, w=2.4, d=1.2, h=0.9, material="wood")
    boxes.append(Box([0.4, 0.1, 1.05], [0.6, 0.4, 0.3], 0.2, "cardboard"))
    boxes.append(Box([-0.6, -0.2, 1.0], [0.35, 0.3, 0.2], -0.4, "metal"))
    cylinders.append(Cylinder([1.9, 1.6], 0.25, 0.0, H, "concrete"))
    cylinders.append(Cylinder([-3.9, -2.0], 0.22, 0.0, 0.6, "metal"))
    cylinders.append(Cylinder([3.9, 1.9], 0.2, 0.0, 0.5, "metal"))
    # Posters on the walls (thin boxes 1 cm in front of the wall surface).
    for i in range(12):
        wall = i % 4
        along = -3.5 + 7.0 * rng.random()
        w, h = rng.uniform(0.5, 1.2), rng.uniform(0.5, 1.0)
        z = rng.uniform(1.2, 2.2)
        if wall == 0:
            boxes.append(Box([along, -L / 2 + 0.005, z], [w, 0.01, h], 0.0, "poster"))
        elif wall == 1:
            boxes.append(Box([along, L / 2 - 0.005, z], [w, 0.01, h], 0.0, "poster"))
        elif wall == 2:
            boxes.append(Box([-L / 2 + 0.005, along, z], [0.01, w, h], 0.0, "poster"))
        else:
            boxes.append(Box([L / 2 - 0.005, along, z], [0.01, w, h], 0.0, "poster"))
    terrain = Terrain(extent=np.array([-L / 2, L / 2, -L / 2, L / 2]), flat=True, material="carpet")
    bounds = np.array([[-L / 2 - T, -L / 2 - T, 0.0], [L / 2 + T, L / 2 + T, H + 0.1]])
    return World("lab", tuple(boxes), tuple(cylinders), terrain, bounds, None)


def lab_free_space_clearance(world: World, xy: Iterable) -> np.ndarray:
    """Horizontal clearance [m] from points (N,2) to the nearest box or cylinder that reaches
    below 0.5 m height (what a ground robot can hit); used to check robot paths."""
    xy = np.atleast_2d(np.asarray(xy, dtype=float))
    best = np.full(len(xy), np.inf)
    for b in world.boxes:
        if b.z_min > 0.5 or b.size[0] > 9 and b.size[1] > 9:
            continue
        c, s = np.cos(b.yaw), np.sin(b.yaw)
        d = xy - b.center[:2]
        local = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)
        q = np.abs(local) - b.half_size[:2]
        dist = np.hypot(np.maximum(q[:, 0], 0), np.maximum(q[:, 1], 0)) + np.minimum(q.max(axis=1), 0)
        best = np.minimum(best, dist)
    for cyl in world.cylinders:
        if cyl.z_min > 0.5:
            continue
        best = np.minimum(best, np.hypot(*(xy - cyl.center_xy).T) - cyl.radius)
    return best
