"""Vectorised ray casting against a :class:`~odolib.sim.world.World` (boxes, vertical cylinders,
height-field terrain): the geometry behind the simulated LiDAR.

For rays ``x(s) = o + s d`` (``|d| = 1``, s the range [m]) the first hit in ``(0, max_range]``:

* boxes: the slab method (Kay & Kajiya, SIGGRAPH 1986; Williams et al., JGT 2005) in each box's
  frame: ``s_near = max_i min(s1_i, s2_i)``, ``s_far = min_i max(s1_i, s2_i)`` with
  ``s{1,2}_i = (-+h_i - o_i) / d_i``; a hit when ``s_near <= s_far`` and ``s_near > 0``;
* vertical cylinders: the quadratic ``|o_xy + s d_xy - c|^2 = r^2`` for the side and the planes
  ``z = z_min, z_max`` for the caps;
* terrain ``z = h(x, y)``: the root of ``f(s) = o_z + s d_z - h(o_xy + s d_xy)`` by a safeguarded
  Newton iteration (``f'(s) = d_z - grad h . d_xy``) that starts at the plane through the ground
  below the origin and falls back to bisection inside the bracket ``f(lo) > 0 > f(hi)``; rays
  that do not converge to ``|f| < tol`` within the iterations count as misses (they graze the
  ground far away).

Culling: primitives beyond ``max_range`` are skipped, and each remaining primitive is tested
only against the rays inside its azimuth interval seen from the (mean) origin (rays sorted by
azimuth once, then a binary search per primitive); all (ray, primitive) pairs are tested in one
vectorised pass and the nearest hit per ray is kept (``np.minimum.at``), so the cost grows with
the number of rays that can hit something rather than rays x primitives.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..validation import as_array
from .world import MATERIALS, World

__all__ = ["RayHits", "cast_rays"]


@dataclass
class RayHits:
    """Result of :func:`cast_rays` for N rays.

    range: (N,) distance to the first hit along the ray [m], ``inf`` where nothing was hit.
    normal: (N,3) unit surface normals in the world frame at the hits (zeros for misses).
    material: (N,) int index into ``materials`` (-1 for misses).
    materials: the material names the indices refer to.
    """

    range: np.ndarray
    normal: np.ndarray
    material: np.ndarray
    materials: tuple[str, ...]

    @property
    def hit(self) -> np.ndarray:
        """(N,) bool, True where a surface was hit."""
        return np.isfinite(self.range)


def _ranges_to_indices(starts: np.ndarray, stops: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Concatenate ``arange(starts[i], stops[i])`` for all i; also return the owner i of each."""
    lengths = np.maximum(stops - starts, 0)
    total = int(lengths.sum())
    owner = np.repeat(np.arange(len(starts)), lengths)
    if total == 0:
        return np.zeros(0, dtype=np.int64), owner
    offsets = np.cumsum(lengths) - lengths
    pos = np.arange(total) - np.repeat(offsets, lengths) + np.repeat(starts, lengths)
    return pos, owner


def _candidate_pairs(order: np.ndarray, az_sorted: np.ndarray, centre_az: np.ndarray,
                     half_lo: np.ndarray, half_hi: np.ndarray, everything: np.ndarray):
    """(ray index, primitive index) pairs: rays whose azimuth lies in
    ``[centre_az - half_lo, centre_az + half_hi]`` of each primitive (wrapping at +-pi), or all
    rays for primitives flagged in ``everything``."""
    n = len(order)
    lo = (centre_az - half_lo + np.pi) % (2 * np.pi) - np.pi
    hi = (centre_az + half_hi + np.pi) % (2 * np.pi) - np.pi
    a = np.searchsorted(az_sorted, lo, side="left")
    b = np.searchsorted(az_sorted, hi, side="right")
    wrap = lo > hi
    # a plain interval [a, b), or two pieces [a, n) and [0, b) when it wraps
    s1 = np.where(everything, 0, a)
    e1 = np.where(everything, n, np.where(wrap, n, b))
    s2 = np.where(wrap & ~everything, 0, 0)
    e2 = np.where(wrap & ~everything, b, 0)
    starts = np.concatenate([s1, s2])
    stops = np.concatenate([e1, e2])
    pos, owner = _ranges_to_indices(starts, stops)
    owner = owner % len(centre_az)
    return order[pos], owner


def cast_rays(world: World, origins, directions, max_range: float = 100.0,
              terrain_iterations: int = 8, terrain_tol: float = 1e-4) -> RayHits:
    """First hits of rays with the world.

    world: the scene.
    origins: (3,) one origin for all rays, or (N,3) one per ray, in the world frame [m].
    directions: (N,3) unit ray directions in the world frame.
    max_range: longest range reported [m]; farther hits are misses.
    terrain_iterations: Newton/bisection steps for the terrain; terrain_tol: accepted |f| [m].
    """
    d = as_array("directions", directions, shape=(None, 3))
    n = len(d)
    o = as_array("origins", origins)
    if o.shape == (3,):
        o_all = np.broadcast_to(o, (n, 3))
    elif o.shape == (n, 3):
        o_all = o
    else:
        raise ValueError(f"origins: expected shape (3,) or ({n},3), got {o.shape}")
    if not max_range > 0:
        raise ValueError(f"max_range: must be > 0, got {max_range!r}")
    names = tuple(MATERIALS) + tuple(sorted(world.materials() - set(MATERIALS)))
    mat_index = {m: i for i, m in enumerate(names)}
    best = np.full(n, np.inf)
    normal = np.zeros((n, 3))
    material = np.full(n, -1, dtype=np.int16)

    o_ref = o_all.mean(axis=0) if o.ndim == 2 else o
    spread = float(np.max(np.linalg.norm(o_all - o_ref, axis=1))) if o.ndim == 2 else 0.0
    az = np.arctan2(d[:, 1], d[:, 0])
    order = np.argsort(az, kind="stable")
    az_sorted = az[order]
    cache = _world_arrays(world, mat_index)

    # -- terrain first: its hits bound the ranges the primitives must beat --------------------
    idx, s_t, gx, gy = _terrain_hits(world, o_all, d, np.full(n, float(max_range)), terrain_iterations,
                                     terrain_tol)
    if idx.size:
        best[idx] = s_t
        nz = np.stack([-gx, -gy, np.ones_like(gx)], axis=1)
        normal[idx] = nz / np.linalg.norm(nz, axis=1, keepdims=True)
        p = o_all[idx] + s_t[:, None] * d[idx]
        material[idx] = _terrain_materials(world, p, mat_index)
    limit = np.minimum(best, max_range)

    # -- boxes: slab test on the candidate (ray, box) pairs ----------------------------------
    B = cache["boxes"]
    if len(B["center"]):
        rel = B["center"][:, :2] - o_ref[:2]
        dist = np.hypot(rel[:, 0], rel[:, 1])
        near = dist - B["reach"] <= max_range + spread
        k = np.nonzero(near)[0]
        fp = B["footprint"][k] - o_ref[:2]
        a_c = np.arctan2(rel[k, 1], rel[k, 0])
        da = np.angle(np.exp(1j * (np.arctan2(fp[..., 1], fp[..., 0]) - a_c[:, None])))
        margin = np.arcsin(np.minimum(1.0, spread / np.maximum(dist[k] - B["reach"][k], 1e-6))) + 1e-3
        every = dist[k] <= B["reach"][k] + spread + 0.5
        ray, own = _candidate_pairs(order, az_sorted, a_c, -da.min(axis=1) + margin,
                                    da.max(axis=1) + margin, every)
        lo_sin, hi_sin = _elevation_bounds(B["center"][k, 2] - B["half_size"][k, 2] - o_ref[2],
                                           B["center"][k, 2] + B["half_size"][k, 2] - o_ref[2],
                                           dist[k], B["reach"][k], spread, every)
        dmin = np.where(every, 0.0, dist[k] - B["reach"][k] - spread)
        dz = d[ray, 2]
        keep = (dz >= lo_sin[own]) & (dz <= hi_sin[own]) & (dmin[own] < limit[ray])
        ray, own = ray[keep], own[keep]
        box = k[own]
        c, sn = B["cos"][box], B["sin"][box]
        oc = o_all[ray] - B["center"][box]
        dd = d[ray]
        ol = np.stack([c * oc[:, 0] + sn * oc[:, 1], -sn * oc[:, 0] + c * oc[:, 1], oc[:, 2]], axis=1)
        dl = np.stack([c * dd[:, 0] + sn * dd[:, 1], -sn * dd[:, 0] + c * dd[:, 1], dd[:, 2]], axis=1)
        hs = B["half_size"][box]
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / dl
            s1 = (-hs - ol) * inv
            s2 = (hs - ol) * inv
        smin = np.fmin(s1, s2)
        s_near = smin.max(axis=1)
        s_far = np.fmax(s1, s2).min(axis=1)
        ok = (s_near <= s_far) & (s_near > 1e-6) & (s_near < limit[ray])
        ray, box, s_near, smin, dl = ray[ok], box[ok], s_near[ok], smin[ok], dl[ok]
        np.minimum.at(best, ray, s_near)
        win = s_near == best[ray]
        ray, box, smin, dl = ray[win], box[win], smin[win], dl[win]
        ax = np.argmax(smin, axis=1)
        nl = np.zeros((len(ray), 3))
        nl[np.arange(len(ray)), ax] = -np.sign(dl[np.arange(len(ray)), ax])
        c, sn = B["cos"][box], B["sin"][box]
        normal[ray] = np.stack([c * nl[:, 0] - sn * nl[:, 1], sn * nl[:, 0] + c * nl[:, 1], nl[:, 2]], axis=1)
        material[ray] = B["material"][box]

    # -- cylinders -------------------------------------------------------------------------
    C = cache["cylinders"]
    if len(C["radius"]):
        rel = C["center_xy"] - o_ref[:2]
        dist = np.hypot(rel[:, 0], rel[:, 1])
        k = np.nonzero(dist - C["radius"] <= max_range + spread)[0]
        a_c = np.arctan2(rel[k, 1], rel[k, 0])
        every = dist[k] <= C["radius"][k] + spread + 0.2
        half = np.arcsin(np.minimum(1.0, (C["radius"][k] + spread) / np.maximum(dist[k], 1e-9))) + 1e-3
        ray, own = _candidate_pairs(order, az_sorted, a_c, half, half, every)
        lo_sin, hi_sin = _elevation_bounds(C["z_min"][k] - o_ref[2], C["z_max"][k] - o_ref[2],
                                           dist[k], C["radius"][k], spread, every)
        dmin = np.where(every, 0.0, dist[k] - C["radius"][k] - spread)
        limit = np.minimum(best, max_range)
        dz = d[ray, 2]
        keep = (dz >= lo_sin[own]) & (dz <= hi_sin[own]) & (dmin[own] < limit[ray])
        ray, own = ray[keep], own[keep]
        cyl = k[own]
        oo = o_all[ray]
        dd = d[ray]
        r = C["radius"][cyl]
        px = oo[:, 0] - C["center_xy"][cyl, 0]
        py = oo[:, 1] - C["center_xy"][cyl, 1]
        a = dd[:, 0] ** 2 + dd[:, 1] ** 2
        b = px * dd[:, 0] + py * dd[:, 1]
        cc = px * px + py * py - r * r
        disc = b * b - a * cc
        zmin, zmax = C["z_min"][cyl], C["z_max"][cyl]
        with np.errstate(divide="ignore", invalid="ignore"):
            s_side = (-b - np.sqrt(np.maximum(disc, 0.0))) / a
            z_side = oo[:, 2] + s_side * dd[:, 2]
            side_ok = (disc > 0) & (a > 1e-12) & (cc > 0) & (s_side > 1e-6) & (z_side >= zmin) & (z_side <= zmax)
            s_cap = np.where(dd[:, 2] < 0, (zmax - oo[:, 2]) / dd[:, 2], (zmin - oo[:, 2]) / dd[:, 2])
            qx = px + s_cap * dd[:, 0]
            qy = py + s_cap * dd[:, 1]
            cap_ok = (np.abs(dd[:, 2]) > 1e-12) & (s_cap > 1e-6) & (qx * qx + qy * qy <= r * r)
        s_hit = np.where(side_ok, s_side, np.inf)
        use_cap = cap_ok & (s_cap < s_hit)
        s_hit = np.where(use_cap, s_cap, s_hit)
        ok = s_hit < limit[ray]
        ray, cyl, s_hit, use_cap = ray[ok], cyl[ok], s_hit[ok], use_cap[ok]
        px, py, dd, r = px[ok], py[ok], dd[ok], r[ok]
        prev = best.copy()
        np.minimum.at(best, ray, s_hit)
        win = (s_hit == best[ray]) & (s_hit < prev[ray])
        ray, cyl, s_hit, use_cap = ray[win], cyl[win], s_hit[win], use_cap[win]
        px, py, dd, r = px[win], py[win], dd[win], r[win]
        nrm = np.zeros((len(ray), 3))
        nrm[:, 0] = np.where(use_cap, 0.0, (px + s_hit * dd[:, 0]) / r)
        nrm[:, 1] = np.where(use_cap, 0.0, (py + s_hit * dd[:, 1]) / r)
        nrm[:, 2] = np.where(use_cap, -np.sign(dd[:, 2]), 0.0)
        normal[ray] = nrm
        material[ray] = C["material"][cyl]

    best[best > max_range] = np.inf
    miss = ~np.isfinite(best)
    normal[miss] = 0.0
    material[miss] = -1
    return RayHits(best, normal, material, names)


def _elevation_bounds(z_lo: np.ndarray, z_hi: np.ndarray, dist: np.ndarray, reach: np.ndarray,
                      spread: float, everything: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Conservative bounds of ``sin(elevation)`` = d_z of rays that can hit a primitive spanning
    heights [z_lo, z_hi] relative to the origin, within horizontal distances dist -+ reach."""
    z_lo = z_lo - spread
    z_hi = z_hi + spread
    dmin = np.maximum(dist - reach - spread, 0.05)
    dmax = dist + reach + spread
    hi = z_hi / np.hypot(z_hi, np.where(z_hi > 0, dmin, dmax))
    lo = z_lo / np.hypot(z_lo, np.where(z_lo < 0, dmin, dmax))
    return np.where(everything, -2.0, lo - 1e-6), np.where(everything, 2.0, hi + 1e-6)


def _world_arrays(world: World, mat_index: dict) -> dict:
    """Stacked primitive parameters of a world (cached on the world object)."""
    key = ("_raycast_cache", tuple(sorted(mat_index.items())))
    cached = getattr(world, "_raycast_cache", None)
    if cached is not None and cached[0] == key:
        return cached[1]
    b = world.box_arrays()
    boxes = {
        "center": b["center"], "half_size": b["half_size"],
        "cos": np.cos(b["yaw"]), "sin": np.sin(b["yaw"]),
        "reach": np.hypot(b["half_size"][:, 0], b["half_size"][:, 1]),
        "footprint": np.array([bx.footprint() for bx in world.boxes]).reshape(-1, 4, 2),
        "material": np.array([mat_index[m] for m in b["material"]], dtype=np.int16),
    }
    c = world.cylinder_arrays()
    cyls = dict(c)
    cyls["material"] = np.array([mat_index[m] for m in c["material"]], dtype=np.int16)
    out = {"boxes": boxes, "cylinders": cyls}
    object.__setattr__(world, "_raycast_cache", (key, out))
    return out


def _terrain_materials(world: World, p: np.ndarray, mat_index: dict) -> np.ndarray:
    """Material index of the ground at hit points (N,3)."""
    terrain = world.terrain
    out = np.full(len(p), mat_index[terrain.material], dtype=np.int16)
    if terrain.road is not None:
        ad = np.abs(terrain.road.signed_distance(p[:, 0], p[:, 1]))
        out[ad < terrain.road.half_width + terrain.road.sidewalk_width] = mat_index["paving"]
        out[ad < terrain.road.half_width] = mat_index["asphalt"]
    return out


def _map_materials(mats: np.ndarray, mat_index: dict) -> np.ndarray:
    uniq, inv = np.unique(mats.astype(str), return_inverse=True)
    return np.array([mat_index[u] for u in uniq], dtype=np.int16)[inv]


def _terrain_hits(world: World, o: np.ndarray, d: np.ndarray, s_max: np.ndarray, iterations: int,
                  tol: float):
    """First roots of ``f(s) = o_z + s d_z - h(o_xy + s d_xy)`` in (0, s_max].

    Returns (ray indices, ranges, dh/dx, dh/dy at the hits) of the rays that hit the ground.
    """
    terrain = world.terrain
    empty = np.zeros(0)
    h_lo, h_hi = terrain.height_range()
    # Rays that stay above the highest ground within their range cannot hit it.
    z_end = o[:, 2] + s_max * d[:, 2]
    cand = np.nonzero(np.minimum(o[:, 2], z_end) <= h_hi)[0]
    if cand.size == 0:
        return cand, empty, empty, empty
    oc, dc, smax = o[cand], d[cand], s_max[cand]
    if terrain.flat:
        with np.errstate(divide="ignore", invalid="ignore"):
            s = -oc[:, 2] / dc[:, 2]
        good = (dc[:, 2] < 0) & (s > 0) & (s <= smax)
        zeros = np.zeros(int(good.sum()))
        return cand[good], s[good], zeros, zeros
    h0 = terrain.height(oc[:, 0], oc[:, 1])
    f0 = oc[:, 2] - h0
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(dc[:, 2] < -1e-6, -f0 / dc[:, 2], smax)
    s = np.clip(s, 0.0, smax)
    m = len(cand)
    lo = np.zeros(m)
    hi = np.full(m, np.inf)
    active = np.arange(m)
    done_s = np.full(m, np.inf)
    done_gx = np.zeros(m)
    done_gy = np.zeros(m)
    for _ in range(iterations):
        if active.size == 0:
            break
        sa = s[active]
        x = oc[active, 0] + sa * dc[active, 0]
        y = oc[active, 1] + sa * dc[active, 1]
        h, gx, gy = terrain.height_and_gradient(x, y)
        f = oc[active, 2] + sa * dc[active, 2] - h
        fp = dc[active, 2] - gx * dc[active, 0] - gy * dc[active, 1]
        conv = np.abs(f) < tol
        ca = active[conv]
        done_s[ca] = sa[conv]
        done_gx[ca] = gx[conv]
        done_gy[ca] = gy[conv]
        above = f > 0
        la = np.where(above, np.maximum(lo[active], sa), lo[active])
        ha = np.where(~above, np.minimum(hi[active], sa), hi[active])
        lo[active] = la
        hi[active] = ha
        with np.errstate(divide="ignore", invalid="ignore"):
            s_new = sa - f / fp
        bad = ~np.isfinite(s_new) | (s_new <= la) | (s_new >= ha)
        bisect = np.where(np.isfinite(ha), (la + ha) / 2.0,
                          np.minimum(2.0 * np.maximum(sa, 1.0), smax[active]))
        s_new = np.where(bad, bisect, s_new)
        # Rays at the end of their range with the ground still below them: give up.
        hopeless = above & (sa >= smax[active] - 1e-9)
        s[active] = np.clip(s_new, 0.0, smax[active])
        active = active[~conv & ~hopeless]
    good = np.isfinite(done_s) & (done_s > 1e-6) & (done_s <= smax)
    return cand[good], done_s[good], done_gx[good], done_gy[good]
