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
  that do not converge within the iterations count as misses (they graze the ground far away).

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
              terrain_iterations: int = 16, terrain_tol: float = 3e-3) -> RayHits:
    """First hits of rays with the world.

    world: the scene.
    origins: (3,) one origin for all rays, or (N,3) one per ray, in the world frame [m].
    directions: (N,3) unit ray directions in the world frame.
    max_range: longest range reported [m]; farther hits are misses.
    terrain_iterations: Newton/bisection steps for the terrain; terrain_tol: |f| [m] below
        which a last Newton step is taken and accepted (its error is of order |f|^2).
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

    limit = np.full(n, float(max_range))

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
        keep = (dz >= lo_sin[own]) & (dz <= hi_sin[own])
        ray, own = ray[keep], own[keep]
        # front to back in distance bands: near boxes first, so that their hits cull the
        # pairs of the boxes behind them
        band = np.digitize(dmin[own], (25.0, 60.0))
        hits_r, hits_b, hits_s = [], [], []
        for bnd in range(3):
            sel = (band == bnd)
            r, bx = ray[sel], k[own[sel]]
            sel = dmin[own[sel]] < np.minimum(best, max_range)[r]
            r, bx = r[sel], bx[sel]
            if r.size == 0:
                continue
            s_near = _slab(o_all, d, r, bx, B)
            ok = s_near <= max_range
            r, bx, s_near = r[ok], bx[ok], s_near[ok]
            np.minimum.at(best, r, s_near)
            hits_r.append(r)
            hits_b.append(bx)
            hits_s.append(s_near)
        if hits_r:
            ray, box, s_near = np.concatenate(hits_r), np.concatenate(hits_b), np.concatenate(hits_s)
            win = s_near == best[ray]
            ray, box, s_near = ray[win], box[win], s_near[win]
            # the face hit: the box-frame coordinate closest to its half size
            c, sn = B["cos"][box], B["sin"][box]
            p = o_all[ray] + s_near[:, None] * d[ray] - B["center"][box]
            pl = np.stack([c * p[:, 0] + sn * p[:, 1], -sn * p[:, 0] + c * p[:, 1], p[:, 2]], axis=1)
            rel_face = np.abs(pl) / B["half_size"][box]
            ax = np.argmax(rel_face, axis=1)
            nl = np.zeros((len(ray), 3))
            nl[np.arange(len(ray)), ax] = np.sign(pl[np.arange(len(ray)), ax])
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

    # -- terrain last, only up to the nearest primitive hit -------------------------------------
    idx, s_t, gx, gy = _terrain_hits(world, o_all, d, np.minimum(best, max_range), terrain_iterations,
                                     terrain_tol)
    closer = s_t < best[idx]
    idx, s_t, gx, gy = idx[closer], s_t[closer], gx[closer], gy[closer]
    if idx.size:
        best[idx] = s_t
        nz = np.stack([-gx, -gy, np.ones_like(gx)], axis=1)
        normal[idx] = nz / np.linalg.norm(nz, axis=1, keepdims=True)
        p = o_all[idx] + s_t[:, None] * d[idx]
        material[idx] = _terrain_materials(world, p, mat_index)

    best[best > max_range] = np.inf
    miss = ~np.isfinite(best)
    normal[miss] = 0.0
    material[miss] = -1
    return RayHits(best, normal, material, names)


def _slab(o: np.ndarray, d: np.ndarray, ray: np.ndarray, box: np.ndarray, B: dict) -> np.ndarray:
    """Slab test of rays ``ray`` against boxes ``box`` (pairs), in float32: the entry range
    ``s_near`` of each pair, ``inf`` where the ray misses the box or starts inside it."""
    f32 = np.float32
    c = B["cos32"][box]
    sn = B["sin32"][box]
    ctr = B["center32"][box]
    hs = B["half32"][box]
    oo = o[ray].astype(f32)
    dd = d[ray].astype(f32)
    ocx, ocy, ocz = oo[:, 0] - ctr[:, 0], oo[:, 1] - ctr[:, 1], oo[:, 2] - ctr[:, 2]
    comps = ((c * ocx + sn * ocy, c * dd[:, 0] + sn * dd[:, 1], hs[:, 0]),
             (c * ocy - sn * ocx, c * dd[:, 1] - sn * dd[:, 0], hs[:, 1]),
             (ocz, dd[:, 2], hs[:, 2]))
    near = np.full(len(ray), -np.inf, dtype=f32)
    far = np.full(len(ray), np.inf, dtype=f32)
    with np.errstate(divide="ignore", invalid="ignore"):
        for ol, dl, h in comps:
            inv = f32(1.0) / dl
            s1 = (-h - ol) * inv
            s2 = (h - ol) * inv
            np.maximum(near, np.fmin(s1, s2), out=near)
            np.minimum(far, np.fmax(s1, s2), out=far)
    ok = (near <= far) & (near > 1e-6)
    return np.where(ok, near.astype(float), np.inf)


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
    boxes["cos32"] = boxes["cos"].astype(np.float32)
    boxes["sin32"] = boxes["sin"].astype(np.float32)
    boxes["center32"] = boxes["center"].astype(np.float32)
    boxes["half32"] = boxes["half_size"].astype(np.float32)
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


def _terrain_hits(world: World, o: np.ndarray, d: np.ndarray, s_max: np.ndarray, iterations: int,
                  tol: float):
    """First roots of ``f(s) = o_z + s d_z - h(o_xy + s d_xy)`` in (0, s_max].

    Start: the plane through the ground below each origin, refined by two Newton steps on the
    hill alone (cheap); then safeguarded Newton steps on the full height field, each on the
    rays that have not converged yet. Returns (ray indices, ranges, dh/dx, dh/dy at the hits)
    of the rays that hit the ground.
    """
    terrain = world.terrain
    empty = np.zeros(0)
    # Rays that stay above the highest ground along their way cannot hit it.
    z_end = o[:, 2] + s_max * d[:, 2]
    h_hi = terrain.height_upper_bound(o[:, 0], o[:, 0] + s_max * d[:, 0])
    cand = np.nonzero(np.minimum(o[:, 2], z_end) <= h_hi)[0]
    if cand.size == 0:
        return cand, empty, empty, empty
    ox, oy, oz = (np.ascontiguousarray(o[cand, i]) for i in range(3))
    dx, dy, dz = (np.ascontiguousarray(d[cand, i]) for i in range(3))
    smax = s_max[cand]
    if terrain.flat:
        with np.errstate(divide="ignore", invalid="ignore"):
            s = -oz / dz
        good = (dz < 0) & (s > 0) & (s <= smax)
        zeros = np.zeros(int(good.sum()))
        return cand[good], s[good], zeros, zeros
    # initial guess: the ground plane below the (mean) origin, then Newton on the hill (plus
    # that local offset) only, which is cheap
    H, x0, w = terrain.hill_height, terrain.hill_x, terrain.hill_width
    om = o.mean(axis=0) if o.strides[0] != 0 else o[0]
    h0 = float(terrain.height(om[0], om[1]))
    offset = h0 - H / 2.0 * (1.0 + np.tanh((om[0] - x0) / w))
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(dz < -1e-6, (h0 - oz) / dz, smax)
    s = np.clip(s, 0.0, smax)
    for _ in range(2):
        th = np.tanh((ox + s * dx - x0) / w)
        g = oz + s * dz - H / 2.0 * (1.0 + th) - offset
        gp = dz - H / (2.0 * w) * (1.0 - th * th) * dx
        with np.errstate(divide="ignore", invalid="ignore"):
            step = np.where(gp < -1e-9, g / gp, 0.0)
        s = np.clip(s - step, 0.0, smax)
    m = len(cand)
    idx = np.arange(m)
    lo = np.zeros(m)
    hi = np.full(m, np.inf)
    out_s = np.full(m, np.inf)
    out_gx = np.zeros(m)
    out_gy = np.zeros(m)
    for _ in range(iterations):
        if idx.size == 0:
            break
        x = ox + s * dx
        y = oy + s * dy
        h, gx, gy = terrain.height_and_gradient(x, y)
        f = oz + s * dz - h
        fp = dz - gx * dx - gy * dy
        with np.errstate(divide="ignore", invalid="ignore"):
            s_new = s - f / fp
        # |f| < tol: one more Newton step lands within ~f^2 of the root (quadratic convergence)
        conv = (np.abs(f) < tol) & np.isfinite(s_new) & (np.abs(s_new - s) < 0.05)
        if np.any(conv):
            out_s[idx[conv]] = s_new[conv]
            out_gx[idx[conv]] = gx[conv]
            out_gy[idx[conv]] = gy[conv]
        above = f > 0
        lo = np.where(above, np.maximum(lo, s), lo)
        hi = np.where(above, hi, np.minimum(hi, s))
        bad = ~np.isfinite(s_new) | (s_new <= lo) | (s_new >= hi)
        if np.any(bad):
            bis = np.where(np.isfinite(hi), (lo + hi) / 2.0, np.minimum(2.0 * np.maximum(s, 1.0), smax))
            s_new = np.where(bad, bis, s_new)
        # rays at the end of their range with the ground still below them give up
        keep = ~conv & ~(above & (s >= smax - 1e-9))
        s_new = np.clip(s_new, 0.0, smax)
        if not np.all(keep):
            idx, s, lo, hi = idx[keep], s_new[keep], lo[keep], hi[keep]
            ox, oy, oz, dx, dy, dz, smax = (a[keep] for a in (ox, oy, oz, dx, dy, dz, smax))
        else:
            s = s_new
    good = np.isfinite(out_s) & (out_s > 1e-6) & (out_s <= s_max[cand])
    return cand[good], out_s[good], out_gx[good], out_gy[good]
