"""Procedural textures (albedo images) for the simulated RGB-D camera.

Each material name of the simulated worlds (``odolib.sim.world``) maps to a generator that draws a
seamlessly tileable RGB albedo image from a seed, with a physical texel size, so that a surface
looks the same from every viewpoint (Lambertian: the colour of a surface point does not depend on
where the camera is). The textures are built to give corner detectors (FAST/ORB) something to
find at every scale a hand-held camera sees - multi-scale noise, bricks, wood grain, stains,
labels and text-like strokes - except ``low_texture_sand``, which is deliberately almost uniform
(like the sand bottom of the underwater monocular-VO thesis, seed 004, fig. 3.2c, where features
are scarce).

Noise fields are fractal (power spectrum ~ 1/f^beta, band-limited) and made in the Fourier
domain, so they tile without seams (Perlin, "An image synthesizer", SIGGRAPH 1985, describes the
idea of band-limited noise for texture; the spectral synthesis follows Saupe, in *The Science of
Fractal Images*, 1988, ch. 2).
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

__all__ = ["Texture", "MATERIALS", "make_texture", "material_albedo_stats"]


@dataclass(frozen=True, eq=False)
class Texture:
    """A tileable albedo image and its mip-map pyramid.

    image: (S,S,3) uint8 RGB albedo (read-only).
    texel_size: edge length of one texel on the surface [m].
    levels: the mip-map pyramid, ``levels[0] is image``, each next level 2x2-block averaged
        (``cv2.resize`` INTER_AREA), down to 8x8 texels; texel (i, j) of level L covers the
        level-0 texels [2^L i, 2^L (i+1)) (pixel-centre convention ``s0 = 2^L sL + (2^L-1)/2``).
    """

    material: str
    image: np.ndarray
    texel_size: float
    levels: tuple

    @property
    def size(self) -> int:
        return int(self.image.shape[0])

    @property
    def extent(self) -> float:
        """Edge length of one tile on the surface [m]."""
        return self.size * self.texel_size


# ------------------------------------------------------------------------------------------
# building blocks
# ------------------------------------------------------------------------------------------

def _fractal(rng: np.random.Generator, n: int, beta: float = 1.0, lo: float = 1.0,
             hi: float | None = None) -> np.ndarray:
    """Tileable (n,n) noise with spectrum ~ 1/f^beta between lo and hi cycles per tile,
    normalised to zero mean and unit standard deviation."""
    w = rng.standard_normal((n, n)).astype(np.float32)
    F = np.fft.rfft2(w)
    fy = np.fft.fftfreq(n)[:, None] * n
    fx = np.fft.rfftfreq(n)[None, :] * n
    f = np.sqrt(fx * fx + fy * fy)
    hi = n / 2 if hi is None else hi
    band = (f >= lo) & (f <= hi)
    amp = np.where(band, np.maximum(f, 1e-9) ** (-beta), 0.0)
    out = np.fft.irfft2(F * amp, s=(n, n)).astype(np.float32)
    out -= out.mean()
    sd = out.std()
    return out / sd if sd > 0 else out


def _colorize(base_rgb, field: np.ndarray, contrast) -> np.ndarray:
    """Float RGB image base * (1 + contrast * field), base in 0..255, contrast per channel."""
    base = np.asarray(base_rgb, np.float32)[None, None, :]
    c = np.broadcast_to(np.asarray(contrast, np.float32), (3,))[None, None, :]
    return base * (1.0 + c * field[:, :, None])


def _to_uint8(img: np.ndarray) -> np.ndarray:
    return np.clip(img + 0.5, 0, 255).astype(np.uint8)


def _rand_color(rng, lo=30, hi=230) -> tuple[int, int, int]:
    return tuple(int(c) for c in rng.integers(lo, hi, size=3))


def _draw_clutter(img: np.ndarray, rng: np.random.Generator, count: int, min_size: int,
                  max_size: int, alpha: float = 1.0, palette=None, text: bool = True) -> None:
    """Draw ``count`` random shapes (polygons, discs, rectangles, strokes, glyph rows) in place."""
    n = img.shape[0]
    layer = img.copy()
    for _ in range(count):
        kind = rng.integers(0, 5 if text else 4)
        col = palette[rng.integers(len(palette))] if palette is not None else _rand_color(rng)
        col = tuple(float(c) for c in col)
        s = int(rng.integers(min_size, max_size + 1))
        x, y = (int(v) for v in rng.integers(s, n - s, size=2))
        if kind == 0:
            k = int(rng.integers(3, 7))
            ang = np.sort(rng.uniform(0, 2 * np.pi, k))
            rad = rng.uniform(0.4, 1.0, k) * s
            pts = np.column_stack([x + rad * np.cos(ang), y + rad * np.sin(ang)]).astype(np.int32)
            cv2.fillPoly(layer, [pts], col, lineType=cv2.LINE_AA)
        elif kind == 1:
            cv2.circle(layer, (x, y), max(2, s // 2), col, -1, lineType=cv2.LINE_AA)
        elif kind == 2:
            w, h = (int(v) for v in rng.integers(max(2, s // 3), s + 1, size=2))
            cv2.rectangle(layer, (x - w // 2, y - h // 2), (x + w // 2, y + h // 2), col, -1)
        elif kind == 3:
            dx, dy = (int(v) for v in rng.integers(-s, s + 1, size=2))
            cv2.line(layer, (x, y), (x + dx, y + dy), col, max(1, s // 10), lineType=cv2.LINE_AA)
        else:
            chars = "ABCDEFGHKMNPRSTUVWXYZ0123456789"
            word = "".join(chars[i] for i in rng.integers(0, len(chars), int(rng.integers(3, 9))))
            scale = s / 30.0
            thick = max(1, int(round(scale * 2)))
            (tw, th), base = cv2.getTextSize(word, cv2.FONT_HERSHEY_SIMPLEX, scale, thick)
            x0, y0 = max(0, x - s), max(0, y - th - thick)
            x1, y1 = min(n, x0 + tw + 2 * thick), min(n, y + base + thick)
            if x1 <= x0 or y1 <= y0:
                continue
            ink = np.zeros((y1 - y0, x1 - x0), np.uint8)   # putText draws on 8-bit images only
            cv2.putText(ink, word, (x - s - x0 if x - s >= 0 else 0, y - y0),
                        cv2.FONT_HERSHEY_SIMPLEX, scale, 255, thick, lineType=cv2.LINE_AA)
            a = (ink.astype(np.float32) / 255.0)[:, :, None]
            roi = layer[y0:y1, x0:x1]
            roi[:] = roi * (1 - a) + np.asarray(col, np.float32) * a
    if alpha >= 1.0:
        img[:] = layer
    else:
        img[:] = (1 - alpha) * img + alpha * layer


# ------------------------------------------------------------------------------------------
# materials
# ------------------------------------------------------------------------------------------

def _wood(rng, n):
    u = np.arange(n, dtype=np.float32)[None, :] / n
    warp = _fractal(rng, n, 1.5, 1, 12) * 0.04
    rings = np.sin(2 * np.pi * (u * 28 + warp * 6 + 0.3 * _fractal(rng, n, 2.0, 1, 6) * 0.5))
    grain = _fractal(rng, n, 0.7, 20)
    field = 0.35 * rings + 0.25 * grain + 0.2 * _fractal(rng, n, 1.2, 1, 16)
    img = _colorize((150, 100, 60), field, (0.45, 0.5, 0.55))
    for _ in range(int(rng.integers(3, 7))):   # knots
        x, y = (int(v) for v in rng.integers(0, n, 2))
        a, b = int(rng.integers(n // 60, n // 25)), int(rng.integers(n // 40, n // 15))
        cv2.ellipse(img, (x, y), (a, b), 0, 0, 360, (70, 40, 22), -1, cv2.LINE_AA)
        cv2.ellipse(img, (x, y), (a // 2, b // 2), 0, 0, 360, (40, 25, 15), -1, cv2.LINE_AA)
    for x in np.linspace(0, n, int(rng.integers(3, 6)), endpoint=False).astype(int)[1:]:
        cv2.line(img, (int(x), 0), (int(x), n), (60, 38, 20), 2)        # plank seams
    _draw_clutter(img, rng, 14, n // 60, n // 18, alpha=0.8,
                  palette=[(40, 30, 25), (200, 190, 160), (90, 120, 160), (170, 60, 50)])
    return img


def _brick(rng, n):
    mortar = np.float32(185)
    img = np.empty((n, n, 3), np.float32)
    img[:] = (mortar, mortar - 5, mortar - 15)
    rows, cols = 16, 5                    # 16 courses and 5 bricks per course per tile
    bh, bw, gap = n / rows, n / cols, max(2, n // 160)
    noise = _fractal(rng, n, 0.9, 4)
    for r in range(rows):
        off = (bw / 2) * (r % 2)
        for c in range(-1, cols + 1):
            x0, x1 = int(round(c * bw + off)) + gap, int(round((c + 1) * bw + off)) - gap
            y0, y1 = int(round(r * bh)) + gap, int(round((r + 1) * bh)) - gap
            col = np.array([rng.uniform(120, 185), rng.uniform(45, 80), rng.uniform(30, 55)])
            xs = np.arange(x0, x1) % n
            img[y0:y1][:, xs] = col.astype(np.float32)
    img *= (1.0 + 0.18 * noise[:, :, None])
    _draw_clutter(img, rng, 20, n // 80, n // 25, alpha=0.45, text=False,
                  palette=[(60, 55, 50), (210, 205, 190), (100, 90, 80)])
    return img


def _concrete(rng, n, base=(150, 150, 145)):
    field = 0.5 * _fractal(rng, n, 1.1, 2) + 0.5 * _fractal(rng, n, 0.4, 60)
    img = _colorize(base, field, 0.18)
    for _ in range(int(rng.integers(6, 12))):   # stains
        x, y = (int(v) for v in rng.integers(0, n, 2))
        r = int(rng.integers(n // 50, n // 12))
        cv2.circle(img, (x, y), r, tuple(float(b) * rng.uniform(0.65, 0.85) for b in base), -1,
                   cv2.LINE_AA)
    for _ in range(int(rng.integers(3, 7))):   # cracks
        pts = np.cumsum(rng.normal(0, n / 40, size=(12, 2)), axis=0) + rng.uniform(0, n, 2)
        cv2.polylines(img, [pts.astype(np.int32)], False, (70, 70, 70), 1, cv2.LINE_AA)
    _draw_clutter(img, rng, 25, n // 80, n // 20, alpha=0.6, text=False,
                  palette=[(90, 90, 88), (200, 200, 195), (120, 110, 100)])
    return img


def _asphalt(rng, n):
    field = 0.6 * _fractal(rng, n, 0.3, 80) + 0.4 * _fractal(rng, n, 1.0, 2, 40)
    img = _colorize((72, 72, 75), field, 0.35)
    speck = rng.random((n, n)) < 0.01
    img[speck] = (160, 160, 160)
    _draw_clutter(img, rng, 10, n // 60, n // 15, alpha=0.5, text=False,
                  palette=[(40, 40, 40), (120, 120, 115)])
    return img


def _grass(rng, n):
    field = 0.6 * _fractal(rng, n, 0.2, 100) + 0.4 * _fractal(rng, n, 1.2, 2, 30)
    img = _colorize((70, 120, 45), field, (0.35, 0.3, 0.4))
    _draw_clutter(img, rng, 40, n // 80, n // 25, alpha=0.6, text=False,
                  palette=[(40, 80, 25), (120, 150, 60), (150, 130, 70)])
    return img


def _carpet(rng, n):
    field = 0.5 * _fractal(rng, n, 0.2, 120) + 0.5 * _fractal(rng, n, 1.0, 3, 60)
    img = _colorize((95, 90, 115), field, 0.28)
    # a woven diamond pattern gives corners at the scale of a few centimetres
    yy, xx = np.mgrid[0:n, 0:n].astype(np.float32)
    period = n / 24
    pat = (np.abs(((xx + yy) / period) % 2 - 1) < 0.18) | (np.abs(((xx - yy) / period) % 2 - 1) < 0.18)
    img[pat] *= 0.7
    _draw_clutter(img, rng, 30, n // 70, n // 20, alpha=0.7, text=False,
                  palette=[(60, 50, 80), (170, 160, 130), (140, 60, 60), (60, 100, 90)])
    return img


def _poster(rng, n):
    img = np.empty((n, n, 3), np.float32)
    img[:] = _rand_color(rng, 170, 250)
    img *= (1.0 + 0.03 * _fractal(rng, n, 1.0, 2)[:, :, None])
    _draw_clutter(img, rng, 90, n // 40, n // 7)
    _draw_clutter(img, rng, 120, n // 60, n // 20)
    return img


def _paper(rng, n):
    img = np.empty((n, n, 3), np.float32)
    img[:] = (232, 230, 222)
    img *= (1.0 + 0.02 * _fractal(rng, n, 1.0, 2)[:, :, None])
    for row in range(n // 24, n - n // 24, n // 22):     # lines of "text"
        x = n // 20
        while x < n - n // 10:
            w = int(rng.integers(n // 40, n // 10))
            cv2.rectangle(img, (x, row), (min(n - 1, x + w), row + max(1, n // 90)), (40, 40, 60),
                          -1)
            x += w + int(rng.integers(n // 120, n // 50))
    _draw_clutter(img, rng, 12, n // 30, n // 8)
    return img


def _car_paint(rng, n):
    img = _colorize(_rand_color(rng, 40, 200), _fractal(rng, n, 1.6, 1, 8), 0.12)
    _draw_clutter(img, rng, 12, n // 40, n // 10, alpha=0.5, text=False,
                  palette=[(20, 20, 20), (200, 200, 200)])
    return img


def _bark(rng, n):
    v = _fractal(rng, n, 1.0, 2)
    streak = cv2.resize(_fractal(rng, n // 8, 0.6, 2), (n, n), interpolation=cv2.INTER_CUBIC)
    streak = np.repeat(streak[:1], n, axis=0) * 0.6 + streak * 0.4
    img = _colorize((95, 70, 50), 0.5 * v + 0.6 * streak, 0.4)
    _draw_clutter(img, rng, 25, n // 60, n // 20, alpha=0.5, text=False,
                  palette=[(50, 35, 25), (140, 120, 90)])
    return img


def _foliage(rng, n):
    img = _colorize((55, 100, 40), _fractal(rng, n, 0.8, 6), (0.5, 0.45, 0.6))
    for _ in range(400):
        x, y = (int(v) for v in rng.integers(0, n, 2))
        r = int(rng.integers(n // 120, n // 40))
        c = (float(rng.uniform(25, 90)), float(rng.uniform(70, 160)), float(rng.uniform(20, 70)))
        cv2.ellipse(img, (x, y), (r, max(1, r // 2)), float(rng.uniform(0, 180)), 0, 360, c, -1,
                    cv2.LINE_AA)
    return img


def _plaster(rng, n):
    img = _colorize((215, 210, 198), 0.6 * _fractal(rng, n, 1.2, 1, 40) +
                    0.4 * _fractal(rng, n, 0.3, 100), 0.06)
    _draw_clutter(img, rng, 30, n // 60, n // 14, alpha=0.55,
                  palette=[(150, 145, 135), (90, 110, 140), (170, 120, 90), (70, 70, 70)])
    return img


def _metal(rng, n):
    brushed = cv2.resize(_fractal(rng, n, 0.5, 10), (n, n))
    brushed = cv2.blur(brushed, (n // 8, 1))
    img = _colorize((160, 165, 170), brushed, 0.25)
    _draw_clutter(img, rng, 18, n // 60, n // 18, alpha=0.7, text=True,
                  palette=[(40, 40, 45), (210, 210, 215), (180, 50, 40)])
    return img


def _plastic(rng, n):
    img = _colorize(_rand_color(rng, 50, 220), _fractal(rng, n, 1.3, 1, 20), 0.1)
    _draw_clutter(img, rng, 30, n // 50, n // 12, alpha=0.9)
    return img


def _fabric(rng, n):
    yy, xx = np.mgrid[0:n, 0:n].astype(np.float32)
    weave = np.sin(2 * np.pi * xx / 6.0) * np.sin(2 * np.pi * yy / 6.0)
    img = _colorize(_rand_color(rng, 60, 180), 0.3 * weave + 0.7 * _fractal(rng, n, 0.8, 3), 0.3)
    _draw_clutter(img, rng, 25, n // 40, n // 12, alpha=0.6, text=False)
    return img


def _screen(rng, n):
    img = np.empty((n, n, 3), np.float32)
    img[:] = (25, 28, 35)
    _draw_clutter(img, rng, 60, n // 40, n // 8,
                  palette=[(60, 120, 200), (230, 230, 230), (200, 80, 60), (80, 180, 90)])
    return img


def _sand(rng, n):
    # very low contrast, large-scale undulation and a fine grain below typical image noise:
    # FAST/ORB find almost nothing above their default thresholds
    field = 0.8 * _fractal(rng, n, 2.0, 1, 6) + 0.2 * _fractal(rng, n, 0.0, 40)
    return _colorize((190, 172, 140), field, 0.025)


def _paving(rng, n):
    img = _concrete(rng, n, base=(165, 160, 150))
    step = n // 8                                   # square pavers with dark joints
    for k in range(0, n, step):
        cv2.line(img, (k, 0), (k, n), (95, 92, 88), max(2, n // 200))
        cv2.line(img, (0, k), (n, k), (95, 92, 88), max(2, n // 200))
    return img


def _glass(rng, n):
    # a window: a vertical sky-to-ground reflection gradient, panes and frames
    yy = np.linspace(0, 1, n, dtype=np.float32)[:, None]
    field = 0.6 * (0.5 - yy) + 0.25 * _fractal(rng, n, 1.5, 1, 8)
    img = _colorize((90, 115, 140), np.broadcast_to(field, (n, n)), (0.4, 0.35, 0.3))
    step = n // 4
    for k in range(0, n, step):
        cv2.line(img, (k, 0), (k, n), (60, 60, 65), max(3, n // 90))
        cv2.line(img, (0, k), (n, k), (60, 60, 65), max(3, n // 90))
    _draw_clutter(img, rng, 10, n // 40, n // 10, alpha=0.35, text=False,
                  palette=[(200, 210, 220), (40, 45, 55)])
    return img


def _painted_wall(rng, n):
    img = _colorize(_rand_color(rng, 185, 235), 0.7 * _fractal(rng, n, 1.3, 1, 30) +
                    0.3 * _fractal(rng, n, 0.3, 120), 0.05)
    # scuffs, pins, switches, notes: a lab wall is not blank
    _draw_clutter(img, rng, 40, n // 80, n // 16, alpha=0.6,
                  palette=[(120, 115, 110), (60, 60, 70), (210, 190, 90), (90, 130, 170)])
    return img


def _cardboard(rng, n):
    field = 0.5 * _fractal(rng, n, 1.0, 2) + 0.5 * _fractal(rng, n, 0.3, 80)
    img = _colorize((170, 130, 85), field, 0.12)
    for _ in range(int(rng.integers(2, 5))):       # tape strips
        y = int(rng.integers(0, n))
        cv2.rectangle(img, (0, y), (n, y + n // 20), (200, 175, 120), -1)
    _draw_clutter(img, rng, 30, n // 40, n // 10, alpha=0.9,
                  palette=[(40, 35, 30), (150, 40, 35), (30, 60, 120)])
    return img


def _generic(rng, n):
    img = _colorize(_rand_color(rng, 60, 200), _fractal(rng, n, 1.0, 2), 0.25)
    _draw_clutter(img, rng, 60, n // 50, n // 10, alpha=0.8)
    return img


#: material -> (generator, texel size [m], tile size [texels])
_SPECS = {
    "wood": (_wood, 0.0015, 1024),
    "brick": (_brick, 0.004, 1024),
    "concrete": (_concrete, 0.004, 1024),
    "asphalt": (_asphalt, 0.005, 1024),
    "grass": (_grass, 0.005, 1024),
    "carpet": (_carpet, 0.003, 1024),
    "poster": (_poster, 0.0012, 1024),
    "paper": (_paper, 0.0006, 512),
    "car_paint": (_car_paint, 0.004, 512),
    "bark": (_bark, 0.002, 512),
    "foliage": (_foliage, 0.004, 512),
    "plaster": (_plaster, 0.004, 1024),
    "metal": (_metal, 0.002, 512),
    "plastic": (_plastic, 0.001, 512),
    "fabric": (_fabric, 0.0015, 512),
    "screen": (_screen, 0.001, 512),
    "low_texture_sand": (_sand, 0.004, 512),
    "paving": (_paving, 0.004, 1024),
    "glass": (_glass, 0.01, 512),
    "painted_wall": (_painted_wall, 0.004, 1024),
    "cardboard": (_cardboard, 0.0015, 512),
}

#: The material names with a dedicated generator; other names get a generic textured look
#: (deterministic in the name).
MATERIALS: tuple[str, ...] = tuple(sorted(_SPECS))


@lru_cache(maxsize=64)
def make_texture(material: str, seed: int = 0) -> Texture:
    """The tileable albedo texture of ``material`` (deterministic in material and seed).

    material: a name from ``MATERIALS``; any other string gets a generic multi-scale texture
        seeded by the name (so each unknown material still looks distinct and stable).
    seed: integer seed; the same (material, seed) always gives the same bytes.

    Results are memoised (they are immutable), so renderers of the same world share them.
    """
    if not isinstance(material, str) or not material:
        raise TypeError(f"material: expected a non-empty string, got {material!r}")
    gen, texel, n = _SPECS.get(material, (_generic, 0.002, 512))
    name_hash = zlib.crc32(material.encode())
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, name_hash])
    img = _to_uint8(gen(rng, n))
    img.setflags(write=False)
    levels = [img]
    while levels[-1].shape[0] > 8:
        nxt = cv2.resize(levels[-1], None, fx=0.5, fy=0.5, interpolation=cv2.INTER_AREA)
        nxt.setflags(write=False)
        levels.append(nxt)
    return Texture(material=material, image=img, texel_size=texel, levels=tuple(levels))


def material_albedo_stats(material: str, seed: int = 0) -> dict:
    """Mean and standard deviation of a material's grey-level albedo (for documentation and
    tests: the low-texture material has a small standard deviation)."""
    g = cv2.cvtColor(make_texture(material, seed).image, cv2.COLOR_RGB2GRAY).astype(float)
    return {"mean": float(g.mean()), "std": float(g.std())}
