"""A fast CPU renderer of textured Lambertian worlds for the simulated RGB-D camera.

The pipeline of ``RgbdRenderer.render`` reads as its steps:

1. *cull*: drop facets behind the camera, outside the view frustum, beyond ``max_distance``
   or facing away (bounding-sphere and back-face tests, vectorised over all facets);
2. *clip* each remaining facet polygon against the near plane (Sutherland & Hodgman 1974);
3. *rasterise* front to back: the exact inverse depth of a plane is an affine function of the
   pixel, ``1/z = (n_c^T K^-1 [u, v, 1]^T) / d_c`` for the plane ``n_c^T X = d_c`` in the camera
   frame, so each facet's depth is evaluated at every pixel centre and z-tested; the polygon
   mask comes from ``cv2.fillConvexPoly`` with sub-pixel vertices;
4. *texture*: the map from texel coordinates (s, t) of a planar facet to pixels is the
   homography ``H = K [tau R u, tau R v, R o' + t]`` (Hartley & Zisserman 2004, sec. 8.1.1, a
   plane seen by a pinhole camera), so ``cv2.warpPerspective`` fills the facet's bounding box
   from the mip-map level whose texel footprint matches a pixel (Williams, "Pyramidal
   parametrics", SIGGRAPH 1983; the level is log2 of the longer texel-space derivative at the
   centre of the facet's visible box, OpenGL's rule), with ``BORDER_WRAP`` tiling;
5. *shade*: albedo x (ambient + diffuse max(0, n.l)) with a light fixed in the world, so a surface
   point has the same brightness from every camera pose (brightness constancy);
6. *sensor*: lens distortion (remap of an ideal image rendered on a larger canvas), optical
   blur (Gaussian PSF), exposure gain/bias, image noise (read + shot), depth range limits,
   Kinect-like depth noise and dropout.

Worlds come from ``odolib.sim.world`` (boxes, cylinders, terrain); ``world_facets`` converts them
to planar convex facets (6 quads per box, a prism of quads plus two caps per cylinder, a grid of
quads or triangles for the terrain). Frames: ``T_w_c`` is the pose of the *optical* camera frame
(x right, y down, z forward) in the world; depth is z in that frame [m], 0 where invalid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from ..camera import PinholeCamera, undistort_points
from ..geometry import invert_pose
from ..validation import as_array, as_pose
from .textures import Texture, make_texture

__all__ = [
    "Facet",
    "RenderOptions",
    "RgbdRenderer",
    "render_rgbd",
    "world_facets",
    "box_facets",
    "cylinder_facets",
    "terrain_facets",
    "rect_facet",
    "kinect_depth_sigma",
]


# ------------------------------------------------------------------------------------------
# scene description
# ------------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class Facet:
    """A planar convex polygon with a texture frame.

    origin: (3,) world point of the local coordinates (0, 0) [m].
    axis_u, axis_v: (3,) orthonormal in-plane axes; the texture's columns run along u and its
        rows along v, so seen from the front the texture appears unmirrored with u to the right
        and v downwards. The front normal is ``n = v x u``.
    polygon: (k,2) convex polygon vertices in local (u, v) coordinates [m], k >= 3.
    material: texture name (``odolib.sim.textures``).
    two_sided: visible from both sides (thin objects); closed solids use one-sided facets.
    texture_offset: (2,) offset [m] added to the local coordinates before texturing, so that
        surfaces of the same material do not show the same patch.
    texture_transform: 0..7, one of the 8 rotations/reflections of the texture square
        (``_DIHEDRAL``), so that faces of the same material differ more.
    tint: optional (3,) RGB factors of the albedo (objects of the same material in different
        colours); None = the texture's own colours.
    """

    origin: np.ndarray
    axis_u: np.ndarray
    axis_v: np.ndarray
    polygon: np.ndarray
    material: str
    two_sided: bool = False
    texture_offset: np.ndarray = field(default_factory=lambda: np.zeros(2))
    texture_transform: int = 0
    tint: tuple | None = None

    @property
    def normal(self) -> np.ndarray:
        return np.cross(self.axis_v, self.axis_u)

    def vertices(self) -> np.ndarray:
        """(k,3) world coordinates of the polygon vertices [m]."""
        return self.origin + self.polygon[:, :1] * self.axis_u + self.polygon[:, 1:2] * self.axis_v


def _frame_from_normal(normal, down_hint=(0.0, 0.0, -1.0)) -> tuple[np.ndarray, np.ndarray]:
    """In-plane axes (u, v) with v as close to ``down_hint`` as possible and v x u = normal."""
    n = np.asarray(normal, float)
    n = n / np.linalg.norm(n)
    d = np.asarray(down_hint, float)
    v = d - n * (n @ d)
    if np.linalg.norm(v) < 1e-6:          # horizontal face: "down" along -y of the world
        d = np.array([0.0, -1.0, 0.0])
        v = d - n * (n @ d)
    v /= np.linalg.norm(v)
    u = np.cross(n, v)
    return u, v


def rect_facet(center, normal, width: float, height: float, material: str, *,
               down_hint=(0.0, 0.0, -1.0), two_sided: bool = False, texture_offset=(0.0, 0.0),
               max_size: float | None = None) -> list[Facet]:
    """A rectangle of ``width`` along u and ``height`` along v centred at ``center`` facing
    ``normal``; split into pieces of at most ``max_size`` [m] (same texture frame)."""
    u, v = _frame_from_normal(normal, down_hint)
    c = np.asarray(center, float)
    origin = c - 0.5 * width * u - 0.5 * height * v
    return _split_rect(origin, u, v, float(width), float(height), material, two_sided,
                       np.asarray(texture_offset, float), max_size)


#: The 8 symmetries of the square as 2x2 matrices: local (a, b) = D (s, t) tau - offset.
_DIHEDRAL = tuple(np.array(m, float) for m in (
    [[1, 0], [0, 1]], [[0, -1], [1, 0]], [[-1, 0], [0, -1]], [[0, 1], [-1, 0]],
    [[-1, 0], [0, 1]], [[1, 0], [0, -1]], [[0, 1], [1, 0]], [[0, -1], [-1, 0]]))


def _split_rect(origin, u, v, w, h, material, two_sided, offset, max_size,
                transform: int = 0) -> list[Facet]:
    nu = 1 if not max_size else max(1, math.ceil(w / max_size - 1e-9))
    nv = 1 if not max_size else max(1, math.ceil(h / max_size - 1e-9))
    du, dv = w / nu, h / nv
    out = []
    for i in range(nu):
        for j in range(nv):
            o = origin + i * du * u + j * dv * v
            poly = np.array([[0.0, 0.0], [du, 0.0], [du, dv], [0.0, dv]])
            out.append(Facet(o, u, v, poly, material, two_sided, offset + [i * du, j * dv],
                             transform))
    return out


def box_facets(center, size, yaw: float, material: str, *, rng=None,
               max_size: float | None = 1.0) -> list[Facet]:
    """The 6 outward faces of a box (split into pieces <= max_size).

    center: (3,) centre [m]; size: (3,) full extents along the box's own x, y, z [m];
    yaw: rotation about the world z axis [rad]; material: texture name;
    rng: optional Generator for random texture offsets per face.
    """
    c = as_array("center", center, shape=(3,))
    s = as_array("size", size, shape=(3,))
    if np.any(s <= 0):
        raise ValueError(f"size: box extents must be > 0, got {s.tolist()}")
    cy, sy = math.cos(yaw), math.sin(yaw)
    ax = np.array([[cy, sy, 0.0], [-sy, cy, 0.0], [0.0, 0.0, 1.0]])   # rows: box x, y, z axes
    faces = []
    for k in range(3):
        for sign in (1.0, -1.0):
            n = sign * ax[k]
            fc = c + sign * 0.5 * s[k] * ax[k]
            others = [i for i in range(3) if i != k]
            # vertical faces: v points down; top and bottom: v along the box's -y axis
            u, v = _frame_from_normal(n, -ax[1] if k == 2 else (0.0, 0.0, -1.0))
            # the face extents along u and v
            ext = {i: s[i] for i in others}
            w = sum(abs(u @ ax[i]) * ext[i] for i in others)
            h = sum(abs(v @ ax[i]) * ext[i] for i in others)
            off = rng.uniform(0, 10.0, 2) if rng is not None else np.zeros(2)
            tr = int(rng.integers(8)) if rng is not None else 0
            origin = fc - 0.5 * w * u - 0.5 * h * v
            faces += _split_rect(origin, u, v, w, h, material, False, off, max_size, tr)
    return faces


def cylinder_facets(center_xy, radius: float, z_min: float, height: float, material: str, *,
                    sides: int | None = None, rng=None, max_size: float | None = 1.0,
                    caps: bool = True) -> list[Facet]:
    """A vertical cylinder as a prism of ``sides`` quads plus top and bottom caps.

    center_xy: (2,) axis position [m]; radius [m]; z_min: bottom height [m]; height [m];
    sides: number of side facets (default: facets of ~5 cm, 12..48).
    """
    cxy = as_array("center_xy", center_xy, shape=(2,))
    if radius <= 0 or height <= 0:
        raise ValueError(f"radius, height: must be > 0, got {radius!r}, {height!r}")
    if sides is None:
        sides = int(np.clip(math.ceil(2 * math.pi * radius / 0.05), 12, 48))
    off = rng.uniform(0, 10.0, 2) if rng is not None else np.zeros(2)
    tr = int(rng.integers(8)) if rng is not None else 0
    ang = np.linspace(0, 2 * np.pi, sides + 1)
    # the prism's faces touch the circle at their middles' ends: use the circumscribed polygon
    # corners on the circle (inscribed polygon), good enough for sides >= 12
    facets = []
    arc = 0.0
    for i in range(sides):
        p0 = np.array([cxy[0] + radius * math.cos(ang[i]), cxy[1] + radius * math.sin(ang[i])])
        p1 = np.array([cxy[0] + radius * math.cos(ang[i + 1]), cxy[1] + radius * math.sin(ang[i + 1])])
        w = float(np.linalg.norm(p1 - p0))
        mid = 0.5 * (p0 + p1)
        n = np.array([mid[0] - cxy[0], mid[1] - cxy[1], 0.0])
        u, v = _frame_from_normal(n)
        origin = np.array([mid[0], mid[1], z_min + height]) - 0.5 * w * u
        facets += _split_rect(origin, u, v, w, float(height), material, False,
                              off + [arc, 0.0], max_size, tr)
        arc += w
    if caps:
        circle = np.column_stack([radius * np.cos(ang[:-1]), radius * np.sin(ang[:-1])])
        for z, n in ((z_min + height, (0.0, 0.0, 1.0)), (z_min, (0.0, 0.0, -1.0))):
            u, v = _frame_from_normal(n)
            center = np.array([cxy[0], cxy[1], z])
            pts3 = np.column_stack([circle, np.zeros(sides)])
            local = np.column_stack([pts3 @ u, pts3 @ v]) + radius
            facets.append(Facet(center - radius * u - radius * v, u, v, local, material, False,
                                off + [3.0, 3.0], tr))
    return facets


def terrain_facets(terrain, bounds=None, spacing: float = 0.5, rng=None,
                   max_facet_size: float | None = 1.0) -> list[Facet]:
    """A terrain height field as facets over ``bounds``.

    terrain: object with a vectorised ``height(x, y)`` [m], a ``material`` attribute and
        optionally ``flat`` (bool), ``extent`` (x_min, x_max, y_min, y_max) and
        ``material_at(x, y)`` (per-point material keys, e.g. asphalt on the road).
    bounds: (x_min, y_min, x_max, y_max) [m] of the rendered region (default: the extent).
    spacing: grid step of a non-flat terrain [m]: a cell whose corners are coplanar becomes a
        quad, others two triangles. A flat terrain of one material becomes quads of
        ``max_facet_size``.
    """
    if bounds is None:
        ext = getattr(terrain, "extent", None)
        if ext is None:
            raise ValueError("terrain: has no extent; pass bounds=(x_min, y_min, x_max, y_max)")
        bounds = (ext[0], ext[2], ext[1], ext[3])
    x0, y0, x1, y1 = (float(b) for b in bounds)
    if not (x1 > x0 and y1 > y0):
        raise ValueError(f"bounds: expected (x_min, y_min, x_max, y_max) with min < max, got {bounds}")
    off = rng.uniform(0, 10.0, 2) if rng is not None else np.zeros(2)
    material = getattr(terrain, "material", "concrete")
    material_at = getattr(terrain, "material_at", None)
    if getattr(terrain, "flat", False) and getattr(terrain, "road", None) is None:
        z = float(np.asarray(terrain.height(0.5 * (x0 + x1), 0.5 * (y0 + y1))))
        # seen from above: u = +x, v = -y (texture rows run south)
        origin = np.array([x0, y1, z])
        return _split_rect(origin, np.array([1.0, 0.0, 0.0]), np.array([0.0, -1.0, 0.0]),
                           x1 - x0, y1 - y0, material, False, off, max_facet_size)
    nx = max(1, math.ceil((x1 - x0) / spacing - 1e-9))
    ny = max(1, math.ceil((y1 - y0) / spacing - 1e-9))
    xs = np.linspace(x0, x1, nx + 1)
    ys = np.linspace(y0, y1, ny + 1)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    Z = np.asarray(terrain.height(X, Y), float).reshape(X.shape)
    if material_at is not None:
        xc, yc = np.meshgrid(0.5 * (xs[1:] + xs[:-1]), 0.5 * (ys[1:] + ys[:-1]), indexing="ij")
        mats = np.asarray(material_at(xc, yc), dtype=object).reshape(xc.shape)
    else:
        mats = np.full((nx, ny), material, dtype=object)
    facets = []
    for i in range(nx):
        for j in range(ny):
            P = np.array([[X[i, j], Y[i, j], Z[i, j]], [X[i + 1, j], Y[i + 1, j], Z[i + 1, j]],
                          [X[i + 1, j + 1], Y[i + 1, j + 1], Z[i + 1, j + 1]],
                          [X[i, j + 1], Y[i, j + 1], Z[i, j + 1]]])
            planar = abs(P[0, 2] + P[2, 2] - P[1, 2] - P[3, 2]) < 1e-9
            polys = [P] if planar else [P[[0, 1, 2]], P[[0, 2, 3]]]
            for Q in polys:
                n = np.cross(Q[1] - Q[0], Q[2] - Q[0])
                n /= np.linalg.norm(n)
                if n[2] < 0:
                    n = -n
                u, v = _frame_from_normal(n, (0.0, -1.0, 0.0))
                # texture frame anchored to world x, y so neighbouring cells continue the pattern
                o = Q[0]
                local = np.column_stack([(Q - o) @ u, (Q - o) @ v])
                tex = off + [o[:2] @ u[:2], o[:2] @ v[:2]]
                facets.append(Facet(o, u, v, local, str(mats[i, j]), False, np.asarray(tex)))
    return facets


#: Materials whose objects get a random colour tint each (plastic things come in colours).
_TINTED_MATERIALS = frozenset({"plastic", "fabric", "car_paint", "cardboard", "metal"})


def world_facets(world, seed: int = 0, max_facet_size: float = 1.0,
                 terrain_spacing: float = 0.5, terrain_bounds=None) -> list[Facet]:
    """All facets of a world from ``odolib.sim.world`` (duck-typed on its attributes).

    world: has ``boxes`` (center, size, yaw, material), ``cylinders`` (center_xy, radius,
        z_min, height, material), optionally ``terrain`` (height(x, y), material) and
        ``bounds`` (x_min, y_min, x_max, y_max) or (2,2)/(2,3) min/max corners, and optionally
        ``facets`` (extra ``Facet`` objects, e.g. posters).
    seed: seed of the random texture offsets; max_facet_size: split faces larger than this [m].
    terrain_spacing: grid step of the terrain [m]; terrain_bounds: region of terrain to build
        (default ``world.bounds``).
    """
    rng = np.random.default_rng(seed)
    facets: list[Facet] = []

    def tinted(fs, material):
        if material not in _TINTED_MATERIALS:
            return fs
        tint = tuple(float(v) for v in rng.uniform(0.55, 1.15, 3))
        return [replace(f, tint=tint) for f in fs]

    for b in getattr(world, "boxes", ()) or ():
        facets += tinted(box_facets(b.center, b.size, float(getattr(b, "yaw", 0.0)), b.material,
                                    rng=rng, max_size=max_facet_size), b.material)
    for c in getattr(world, "cylinders", ()) or ():
        facets += tinted(cylinder_facets(c.center_xy, float(c.radius), float(c.z_min),
                                         float(c.height), c.material, rng=rng,
                                         max_size=max_facet_size), c.material)
    terrain = getattr(world, "terrain", None)
    if terrain is not None:
        bounds = terrain_bounds
        if bounds is None and getattr(terrain, "extent", None) is None:
            bounds = _xy_bounds(world)
        facets += terrain_facets(terrain, bounds, spacing=terrain_spacing, rng=rng,
                                 max_facet_size=max_facet_size)
    facets += list(getattr(world, "facets", ()) or ())
    return facets


def _xy_bounds(world):
    b = getattr(world, "bounds", None)
    if b is None:
        return None
    a = np.asarray(b, float)
    if a.shape == (4,):
        return tuple(a)
    if a.ndim == 2 and a.shape[0] == 2:
        return (a[0, 0], a[0, 1], a[1, 0], a[1, 1])
    raise ValueError(f"world.bounds: expected (x_min, y_min, x_max, y_max) or a (2,2)/(2,3) "
                     f"array of min/max corners, got shape {a.shape}")


# ------------------------------------------------------------------------------------------
# options and noise models
# ------------------------------------------------------------------------------------------

def kinect_depth_sigma(z):
    """Axial depth noise of a Kinect v1 [m] at depth z [m]:
    ``sigma_z = 0.0012 + 0.0019 (z - 0.4)^2`` (Nguyen, Izadi & Lovell, "Modeling Kinect sensor
    noise for improved 3D reconstruction and tracking", 3DIMPVT 2012, eq. 6, for surfaces
    facing the sensor)."""
    z = np.asarray(z, float)
    return 0.0012 + 0.0019 * (z - 0.4) ** 2


@dataclass(frozen=True)
class RenderOptions:
    """Settings of the simulated RGB-D camera (all documented defaults are realistic for a
    Kinect-class sensor; ``noise=False`` gives exact images and depth).

    noise: master switch for image and depth noise and depth dropout.
    image_noise_std: read noise [grey levels, 0..255].
    image_noise_shot: shot-noise variance per grey level (variance = std^2 + shot * I).
    depth_noise_scale: multiplier of the Kinect axial noise model (``kinect_depth_sigma``).
    depth_dropout: fraction of valid depth pixels randomly set to 0 (missing), when noise is on.
    depth_min, depth_max: valid depth range [m]; outside it depth is 0 (the colour stays).
    gain, bias: exposure: ``I' = gain I + bias`` before noise and clipping [-, grey levels].
    optical_blur: standard deviation of the Gaussian point-spread function of the lens and
        sensor [px] (0 = none). Real RGB-D colour images are soft (sigma ~0.5-1 px); without
        it the rendered textures reach the Nyquist limit and bilinear interpolation errors
        dominate photometric residuals.
    distortion: apply the camera's plumb-bob distortion (if it has coefficients).
    trilinear: blend the two nearest mip-map levels (smoother, about 2x slower).
    low_texture: draw every surface with the ``low_texture_sand`` material.
    ambient, diffuse, light_direction: Lambertian shading with a light fixed in the world.
    background: RGB of pixels that see no surface (depth 0).
    near: near clipping distance [m]; max_distance: facets beyond are not drawn [m].
    """

    noise: bool = True
    image_noise_std: float = 1.0
    image_noise_shot: float = 0.015
    depth_noise_scale: float = 1.0
    depth_dropout: float = 0.0
    depth_min: float = 0.3
    depth_max: float = 8.0
    gain: float = 1.0
    bias: float = 0.0
    optical_blur: float = 0.7
    distortion: bool = True
    trilinear: bool = False
    low_texture: bool = False
    ambient: float = 0.45
    diffuse: float = 0.55
    light_direction: tuple = (0.35, 0.25, 0.9)
    background: tuple = (150, 180, 215)
    near: float = 0.05
    max_distance: float = 40.0

    def __post_init__(self):
        for name in ("image_noise_std", "image_noise_shot", "depth_noise_scale", "depth_dropout",
                     "depth_min", "ambient", "diffuse", "near", "optical_blur"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name}: must be >= 0, got {getattr(self, name)!r}")
        if not self.depth_max > self.depth_min:
            raise ValueError(f"depth_max: must exceed depth_min ({self.depth_min}), "
                             f"got {self.depth_max!r}")
        if not 0 <= self.depth_dropout < 1:
            raise ValueError(f"depth_dropout: expected a fraction in [0, 1), got {self.depth_dropout!r}")
        if not self.near > 0:
            raise ValueError(f"near: must be > 0, got {self.near!r}")

    def without_noise(self) -> "RenderOptions":
        return replace(self, noise=False)


# ------------------------------------------------------------------------------------------
# the renderer
# ------------------------------------------------------------------------------------------

class _CompiledScene:
    """Facets as arrays for vectorised culling plus per-facet data for rasterising."""

    def __init__(self, facets: list[Facet], textures: dict[str, Texture], options: RenderOptions):
        if not facets:
            raise ValueError("world: has no surfaces to render")
        self.facets = facets
        self.textures = textures
        verts = [f.vertices() for f in facets]
        self.verts = verts
        self.centers = np.array([v.mean(axis=0) for v in verts])
        self.radii = np.array([np.linalg.norm(v - c, axis=1).max() for v, c in zip(verts, self.centers)])
        self.normals = np.array([f.normal for f in facets])
        self.origins = np.array([f.origin for f in facets])
        self.two_sided = np.array([f.two_sided for f in facets])
        light = np.asarray(options.light_direction, float)
        light = light / np.linalg.norm(light)
        cosl = self.normals @ light
        cosl = np.where(self.two_sided, np.abs(cosl), np.maximum(cosl, 0.0))
        self.shade = options.ambient + options.diffuse * cosl
        self.tint = [None if f.tint is None else tuple(float(self.shade[k]) * np.asarray(f.tint))
                     for k, f in enumerate(facets)]     # shade x tint per channel, or None
        # texture frame: texel (s, t) -> local (a, b) = D (s, t) tau - offset -> world point
        # o + a u + b v; the offset is reduced modulo the tile so texel coordinates stay small
        self.tex_M = []
        for f in facets:
            tex = textures[f.material]
            tau = tex.texel_size
            D = _DIHEDRAL[int(f.texture_transform) % 8]
            off = np.mod(np.asarray(f.texture_offset, float), tex.extent)
            o = f.origin - off[0] * f.axis_u - off[1] * f.axis_v
            cs = tau * (D[0, 0] * f.axis_u + D[1, 0] * f.axis_v)
            ct = tau * (D[0, 1] * f.axis_u + D[1, 1] * f.axis_v)
            self.tex_M.append(np.column_stack([cs, ct, o]))
        self.tex_M = np.array(self.tex_M)                       # (M,3,3)
        kmax = max(len(v) for v in verts)
        self.nverts = np.array([len(v) for v in verts])
        self.verts_padded = np.array([np.vstack([v, np.repeat(v[-1:], kmax - len(v), axis=0)])
                                      for v in verts])          # (M,kmax,3), last vertex repeated
        self.tex_of = [textures[f.material] for f in facets]


def _clip_near(P: np.ndarray, near: float) -> np.ndarray:
    """Sutherland-Hodgman clipping of a convex polygon (k,3) in the camera frame to z >= near."""
    inside = P[:, 2] >= near
    if inside.all():
        return P
    if not inside.any():
        return P[:0]
    out = []
    k = len(P)
    for i in range(k):
        a, b = P[i], P[(i + 1) % k]
        ia, ib = inside[i], inside[(i + 1) % k]
        if ia:
            out.append(a)
        if ia != ib:
            s = (near - a[2]) / (b[2] - a[2])
            out.append(a + s * (b - a))
    return np.array(out)


class RgbdRenderer:
    """Renders colour and depth images of a world for one camera.

    world: a world of ``odolib.sim.world`` (or any object with ``boxes``, ``cylinders``,
        ``terrain``, ``bounds``; see ``world_facets``) or a list of ``Facet``. A non-flat
        terrain over a large extent makes many facets: pass ``terrain_bounds`` to render a part.
    camera: ``PinholeCamera`` (intrinsics, image size, optional distortion).
    options: ``RenderOptions``.
    seed: seed of the textures and texture offsets (the scene's look); the noise of a frame is
        drawn from the ``rng`` passed to ``render``.
    max_facet_size: faces larger than this are split [m] (bounds the mip-level error);
    terrain_spacing, terrain_bounds: see ``world_facets``.

    Building the renderer generates the textures (about 0.1 s per material, memoised across
    renderers); rendering a 640x480 frame of an indoor scene takes a few tens of ms.
    """

    def __init__(self, world, camera: PinholeCamera, options: RenderOptions | None = None,
                 seed: int = 0, max_facet_size: float = 1.0, terrain_spacing: float = 0.5,
                 terrain_bounds=None):
        if not isinstance(camera, PinholeCamera):
            raise TypeError(f"camera: expected a PinholeCamera, got {type(camera).__name__}")
        self.camera = camera
        self.options = options if options is not None else RenderOptions()
        if not isinstance(self.options, RenderOptions):
            raise TypeError(f"options: expected RenderOptions, got {type(self.options).__name__}")
        if isinstance(world, (list, tuple)) and all(isinstance(f, Facet) for f in world):
            facets = list(world)
        else:
            facets = world_facets(world, seed=seed, max_facet_size=max_facet_size,
                                  terrain_spacing=terrain_spacing, terrain_bounds=terrain_bounds)
        if self.options.low_texture:
            facets = [replace(f, material="low_texture_sand") for f in facets]
        textures = {m: make_texture(m, seed) for m in sorted({f.material for f in facets})}
        self.scene = _CompiledScene(facets, textures, self.options)
        self._setup_canvas()

    # -- the ideal (undistorted) canvas and the distortion map ---------------------------
    def _setup_canvas(self):
        cam = self.camera
        self._remap = None
        if self.options.distortion and cam.has_distortion:
            u, v = cam.pixel_grid()
            ideal = undistort_points(np.column_stack([u.ravel(), v.ravel()]), cam.K, cam.dist,
                                     P=cam.K)
            umin, vmin = np.floor(ideal.min(axis=0)) - 2
            umax, vmax = np.ceil(ideal.max(axis=0)) + 2
            # a canvas at most twice the image size (strong barrel distortion shows corners)
            umin, umax = max(umin, -cam.width / 2), min(umax, 1.5 * cam.width)
            vmin, vmax = max(vmin, -cam.height / 2), min(vmax, 1.5 * cam.height)
            self._canvas = replace(cam.undistorted(), cx=cam.cx - umin, cy=cam.cy - vmin,
                                   width=int(umax - umin + 1), height=int(vmax - vmin + 1))
            mx = (ideal[:, 0] - umin).reshape(cam.shape).astype(np.float32)
            my = (ideal[:, 1] - vmin).reshape(cam.shape).astype(np.float32)
            self._remap = (mx, my)
        else:
            self._canvas = cam.undistorted()
        c = self._canvas
        self._K = c.K
        self._Kinv = np.linalg.inv(c.K)
        corners = np.array([[-0.5, -0.5, 1], [c.width - 0.5, -0.5, 1],
                            [c.width - 0.5, c.height - 0.5, 1], [-0.5, c.height - 0.5, 1]]) @ self._Kinv.T
        planes = np.cross(corners, np.roll(corners, -1, axis=0))
        self._side_planes = planes / np.linalg.norm(planes, axis=1, keepdims=True)
        self._U, self._V = (g.astype(np.float32) for g in c.pixel_grid())

    # -- public -------------------------------------------------------------------------
    def render(self, T_w_c, rng: np.random.Generator | int | None = None, *, gain: float | None = None,
               bias: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Colour and depth images seen from ``T_w_c``.

        T_w_c: (4,4) pose of the optical camera frame in the world, or an (S,4,4) stack of
            poses over the exposure time: the colour image is then the mean of the S sub-frame
            renders (motion blur) and the depth is the middle pose's.
        rng: Generator or seed of the noise of this frame (None: seed 0).
        gain, bias: override the options' exposure for this frame.

        Returns ``rgb`` (H,W,3) uint8 and ``depth`` (H,W) float32 [m] (z in the camera frame,
        0 = no measurement).
        """
        T = np.asarray(T_w_c, float)
        if T.ndim == 2:
            poses = as_pose("T_w_c", T, sizes=(4,))[None]
        elif T.ndim == 3 and T.shape[1:] == (4, 4) and len(T) >= 1:
            poses = T
        else:
            raise ValueError(f"T_w_c: expected a (4,4) pose or an (S,4,4) stack of poses over the "
                             f"exposure, got shape {T.shape}")
        if not np.all(np.isfinite(poses)):
            raise ValueError("T_w_c: contains non-finite values")
        opt = self.options
        gain = opt.gain if gain is None else float(gain)
        bias = opt.bias if bias is None else float(bias)
        if not isinstance(rng, np.random.Generator):
            rng = np.random.default_rng(0 if rng is None else rng)

        mid = len(poses) // 2
        acc = None
        depth = None
        for i, P in enumerate(poses):
            rgb8, invz = self._render_ideal(P)
            if len(poses) == 1:
                acc = rgb8.astype(np.float32)
            elif acc is None:
                acc = rgb8.astype(np.float32) * np.float32(1.0 / len(poses))
            else:
                cv2.scaleAdd(rgb8.astype(np.float32), 1.0 / len(poses), acc, acc)
            if i == mid:
                depth = invz
        img = acc
        if self._remap is not None:
            mx, my = self._remap
            img = cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            depth = cv2.remap(depth, mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                              borderValue=0)
        z = np.zeros_like(depth)
        np.divide(np.float32(1.0), depth, out=z, where=depth > 0)
        return self._sensor(img, z, gain, bias, rng)

    # -- steps ----------------------------------------------------------------------------
    def _visible(self, T_c_w: np.ndarray) -> np.ndarray:
        """Indices of facets that survive frustum, distance and back-face culling, front first."""
        s = self.scene
        R, t = T_c_w[:3, :3], T_c_w[:3, 3]
        cc = s.centers @ R.T + t
        r = s.radii
        keep = cc[:, 2] > self.options.near - r
        keep &= np.linalg.norm(cc, axis=1) - r < self.options.max_distance
        keep &= np.all(cc @ self._side_planes.T > -r[:, None], axis=1)
        cam_w = -R.T @ t
        facing = np.einsum("ij,ij->i", cam_w - s.origins, s.normals)
        keep &= s.two_sided | (facing > 1e-9)
        idx = np.flatnonzero(keep)
        order = np.argsort(np.linalg.norm(cc[idx], axis=1) - r[idx], kind="stable")
        return idx[order]

    def _render_ideal(self, T_w_c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """uint8 RGB (shaded albedo, before the sensor) and float32 inverse depth on the canvas."""
        s = self.scene
        opt = self.options
        c = self._canvas
        W, H = c.width, c.height
        T_c_w = invert_pose(T_w_c)
        R, t = T_c_w[:3, :3], T_c_w[:3, 3]
        rgb = np.empty((H, W, 3), np.uint8)
        rgb[:] = np.asarray(opt.background, np.uint8)
        invz = np.zeros((H, W), np.float32)
        K, Kinv = self._K, self._Kinv
        vis = self._visible(T_c_w)
        if len(vis) == 0:
            return rgb, invz
        # per-facet geometry of all visible facets at once
        Pc = s.verts_padded[vis] @ R.T + t                            # (n,k,3) camera frame
        clip = (Pc[:, :, 2] < opt.near).any(axis=1)
        z = np.where(clip[:, None], 1.0, Pc[:, :, 2])
        uv_all = (Pc @ K.T)[:, :, :2] / z[:, :, None]
        n_c = s.normals[vis] @ R.T
        d_c = np.einsum("ij,ij->i", n_c, s.origins[vis] @ R.T + t)
        with np.errstate(divide="ignore", invalid="ignore"):
            abc = (n_c @ Kinv) / d_c[:, None]                          # 1/z = a u + b v + c
        M = R @ s.tex_M[vis]                                          # (n,3,3)
        M[:, :, 2] += t
        Hm = K @ M                                                    # texel -> pixel
        ok = np.abs(d_c) > 1e-9
        G0 = np.zeros_like(Hm)
        G0[ok] = np.linalg.inv(Hm[ok])                                # pixel -> texel
        shade = s.shade[vis]
        for j, i in enumerate(vis):
            if not ok[j]:
                continue
            if clip[j]:
                P = _clip_near(Pc[j, : s.nverts[i]], opt.near)
                if len(P) < 3:
                    continue
                uvw = P @ K.T
                uv = uvw[:, :2] / uvw[:, 2:3]
            else:
                uv = uv_all[j, : s.nverts[i]]
            x0 = max(int(math.floor(uv[:, 0].min())), 0)
            x1 = min(int(math.ceil(uv[:, 0].max())) + 1, W)
            y0 = max(int(math.floor(uv[:, 1].min())), 0)
            y1 = min(int(math.ceil(uv[:, 1].max())) + 1, H)
            if x1 <= x0 or y1 <= y0:
                continue
            a, b, cc = abc[j]
            # exact inverse depth of the plane at every pixel centre of the box
            iz = cv2.addWeighted(self._U[y0:y1, x0:x1], float(a), self._V[y0:y1, x0:x1], float(b),
                                 float(cc))
            mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
            cv2.fillConvexPoly(mask, np.round((uv - (x0, y0)) * 16.0).astype(np.int32), 255,
                               lineType=cv2.LINE_8, shift=4)
            # z-test (the buffer holds 0 = nothing yet, so iz > buffer also means iz > 0)
            m = cv2.bitwise_and(cv2.compare(iz, invz[y0:y1, x0:x1], cv2.CMP_GT), mask)
            bx, by, bw, bh = cv2.boundingRect(m)
            if bw == 0:
                continue
            X0, Y0 = x0 + bx, y0 + by
            G = G0[j].copy()                                          # box pixel -> texel
            G[:, 2] += G[:, 0] * X0 + G[:, 1] * Y0
            warped = self._warp(s.tex_of[i], G, bw, bh, opt.trilinear)
            tint = s.tint[i]
            if tint is None:
                shaded = cv2.convertScaleAbs(warped, alpha=float(shade[j]))
            else:
                shaded = cv2.multiply(warped, (*tint, 0.0))
            m = m[by:by + bh, bx:bx + bw]
            cv2.copyTo(shaded, m, rgb[Y0:Y0 + bh, X0:X0 + bw])
            cv2.copyTo(iz[by:by + bh, bx:bx + bw], m, invz[Y0:Y0 + bh, X0:X0 + bw])
        return rgb, invz

    @staticmethod
    def _warp(tex: Texture, G: np.ndarray, bw: int, bh: int, trilinear: bool) -> np.ndarray:
        """Texture of a facet over its visible box; G maps box pixels to level-0 texels."""
        # texels per pixel at the centre of the visible box, OpenGL's rule: the longer of the
        # two texel-space derivative vectors d(s,t)/dx and d(s,t)/dy
        (g00, g01, g02), (g10, g11, g12), (g20, g21, g22) = G.tolist()
        px, py = 0.5 * (bw - 1), 0.5 * (bh - 1)
        q0, q1, q2 = g00 * px + g01 * py + g02, g10 * px + g11 * py + g12, g20 * px + g21 * py + g22
        iq = 1.0 / (q2 * q2)
        rho = max(math.hypot(g00 * q2 - q0 * g20, g10 * q2 - q1 * g20),
                  math.hypot(g01 * q2 - q0 * g21, g11 * q2 - q1 * g21)) * iq
        lam = min(math.log2(rho) if rho > 1 else 0.0, len(tex.levels) - 1)

        def level(L: int) -> np.ndarray:
            if L == 0:
                A = G
            else:                                    # level-0 texel -> level-L texel
                sc = 2.0 ** L
                A = np.array([[1 / sc, 0.0, -(sc - 1) / (2 * sc)], [0.0, 1 / sc, -(sc - 1) / (2 * sc)],
                              [0.0, 0.0, 1.0]]) @ G
            return cv2.warpPerspective(tex.levels[L], A, (bw, bh),
                                       flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                       borderMode=cv2.BORDER_WRAP)

        if not trilinear:
            return level(int(round(lam)))
        L0 = int(math.floor(lam))
        fr = lam - L0
        if fr < 1e-3 or L0 + 1 >= len(tex.levels):
            return level(L0)
        return cv2.addWeighted(level(L0), 1.0 - fr, level(L0 + 1), fr, 0.0)

    def _sensor(self, img: np.ndarray, z: np.ndarray, gain: float, bias: float,
                rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        opt = self.options
        if opt.optical_blur > 0:
            img = cv2.GaussianBlur(img, (0, 0), opt.optical_blur, borderType=cv2.BORDER_REPLICATE)
        if gain != 1.0 or bias != 0.0:
            img = img * np.float32(gain) + np.float32(bias)
        if opt.noise and (opt.image_noise_std > 0 or opt.image_noise_shot > 0):
            std = cv2.sqrt(cv2.max(img, 0.0) * np.float32(opt.image_noise_shot)
                           + np.float32(opt.image_noise_std ** 2))
            img = img + std * _gaussian_noise(rng, img.shape)
        rgb = np.clip(img + 0.5, 0, 255).astype(np.uint8)
        valid = (z >= opt.depth_min) & (z <= opt.depth_max)
        if opt.noise:
            if opt.depth_noise_scale > 0:
                dz = z - np.float32(0.4)
                sigma = (np.float32(0.0012) + np.float32(0.0019) * dz * dz) \
                    * np.float32(opt.depth_noise_scale)     # kinect_depth_sigma, in float32
                z = z + sigma * _gaussian_noise(rng, z.shape)
            if opt.depth_dropout > 0:
                valid &= rng.random(z.shape) >= opt.depth_dropout
        depth = np.where(valid, z, 0.0).astype(np.float32)
        return rgb, depth


def _gaussian_noise(rng: np.random.Generator, shape) -> np.ndarray:
    """Unit-variance Gaussian noise quantised to 256 levels (inverse CDF of random bytes, tails
    cut at 2.9 sigma): four times faster than ``standard_normal`` for image noise."""
    q = rng.integers(0, 256, size=shape, dtype=np.uint8)
    return _NOISE_LUT[q]


def _make_noise_lut() -> np.ndarray:
    from scipy.special import ndtri
    lut = ndtri((np.arange(256) + 0.5) / 256.0)
    lut = (lut / lut.std()).astype(np.float32)
    lut.setflags(write=False)
    return lut


_NOISE_LUT = _make_noise_lut()


def render_rgbd(world, T_w_c, camera: PinholeCamera, options: RenderOptions | None = None,
                seed: int = 0, rng=None) -> tuple[np.ndarray, np.ndarray]:
    """Render one RGB-D frame (convenience wrapper; for a stream build one ``RgbdRenderer``).

    world: a world of ``odolib.sim.world`` or a list of ``Facet``.
    T_w_c: (4,4) pose of the optical camera frame in the world (or (S,4,4) for motion blur).
    camera: ``PinholeCamera``; options: ``RenderOptions`` (default: realistic noise on).
    seed: the scene's texture seed; rng: Generator or seed of the frame's noise.

    Returns ``(rgb (H,W,3) uint8, depth (H,W) float32 [m], 0 = invalid)``.
    """
    return RgbdRenderer(world, camera, options, seed=seed).render(T_w_c, rng)
