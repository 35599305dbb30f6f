"""The desk scene of the hand-held RGB-D sequence ``desk-rgbd``.

An office of 6 m x 6 m x 2.8 m (x, y in [-3, 3] m, z up from the floor at 0) with a block of
four desks in the middle (as the four desks of TUM RGB-D's fr1/desk, Sturm et al. 2012):
monitors, keyboards, books, papers, mugs and boxes on the desks, chairs, a shelf and posters
on the walls - plus, south of the desks, a large plain sand-coloured rug (material
``low_texture_sand``) where the camera of the sequence's low-texture segment looks at nothing
but an almost uniform surface (the sand-bottom situation of the underwater VO thesis, seed 004).

Built from the primitives of ``odolib.sim.world`` (boxes and cylinders on a flat carpet floor);
deterministic in ``seed``.
"""

from __future__ import annotations

import numpy as np

from .world import Box, Cylinder, Terrain, World

__all__ = ["desk_world", "DESK_BLOCK", "SAND_RUG", "ROOM_HALF", "DESK_HEIGHT"]

ROOM_HALF = 3.0          #: half the room's side [m]
ROOM_HEIGHT = 2.8        #: [m]
DESK_HEIGHT = 0.75       #: height of the desk tops [m]
#: (x_min, x_max, y_min, y_max) of the four-desk block [m]
DESK_BLOCK = (-1.6, 1.6, -0.8, 0.8)
#: (x_min, x_max, y_min, y_max) of the low-texture rug [m]
SAND_RUG = (-1.3, 1.3, -2.85, -1.25)


def desk_world(seed: int = 0) -> World:
    """The office with four desks, objects and a low-texture rug (see the module docstring)."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 4004]))
    L, H, T = ROOM_HALF, ROOM_HEIGHT, 0.15
    boxes: list[Box] = [
        Box([0, -L - T / 2, H / 2], [2 * L + 2 * T, T, H], 0.0, "painted_wall"),
        Box([0, L + T / 2, H / 2], [2 * L + 2 * T, T, H], 0.0, "painted_wall"),
        Box([-L - T / 2, 0, H / 2], [T, 2 * L, H], 0.0, "brick"),
        Box([L + T / 2, 0, H / 2], [T, 2 * L, H], 0.0, "painted_wall"),
        Box([0, 0, H + 0.05], [2 * L + 2 * T, 2 * L + 2 * T, 0.1], 0.0, "plaster"),
    ]
    cylinders: list[Cylinder] = []

    # the rug: 5 mm thick, on the carpet
    x0, x1, y0, y1 = SAND_RUG
    boxes.append(Box([(x0 + x1) / 2, (y0 + y1) / 2, 0.0025], [x1 - x0, y1 - y0, 0.005], 0.0,
                     "low_texture_sand"))

    # four desks in a 2 x 2 block, each 1.6 m x 0.8 m
    bx0, bx1, by0, by1 = DESK_BLOCK
    w, d, h = (bx1 - bx0) / 2, (by1 - by0) / 2, DESK_HEIGHT
    for i in range(2):
        for j in range(2):
            cx = bx0 + w * (i + 0.5)
            cy = by0 + d * (j + 0.5)
            boxes.append(Box([cx, cy, h - 0.015], [w - 0.01, d - 0.01, 0.03], 0.0, "wood"))
            for sx in (-1, 1):
                for sy in (-1, 1):
                    boxes.append(Box([cx + sx * (w / 2 - 0.06), cy + sy * (d / 2 - 0.06), (h - 0.03) / 2],
                                     [0.04, 0.04, h - 0.03], 0.0, "metal"))
            # a drawer unit under one side
            boxes.append(Box([cx + 0.5 * w / 2, cy, 0.3], [0.4, 0.5, 0.6], 0.0, "plastic"))
            _desk_items(boxes, cylinders, rng, cx, cy, w, d, h, facing=-1 if j == 0 else 1)

    # chairs at the outer long sides of the block
    for cx in (-0.8, 0.8):
        for side in (-1, 1):
            cy = side * (by1 + 0.45)
            yaw = rng.uniform(-0.3, 0.3)
            boxes.append(Box([cx, cy, 0.45], [0.45, 0.45, 0.06], yaw, "fabric"))
            boxes.append(Box([cx + 0.1 * np.sin(yaw) * side, cy + side * 0.22, 0.75], [0.45, 0.06, 0.55],
                             yaw, "fabric"))
            cylinders.append(Cylinder([cx, cy], 0.03, 0.05, 0.38, "metal"))
            cylinders.append(Cylinder([cx, cy], 0.28, 0.0, 0.05, "plastic"))

    # a shelf with books along the west (brick) wall, cabinets in the corners
    boxes.append(Box([-L + 0.2, 1.0, 1.0], [0.35, 1.6, 2.0], 0.0, "wood"))
    for k in range(3):
        z = 0.45 + 0.55 * k
        y = 0.25
        while y < 1.75:
            bw = rng.uniform(0.03, 0.07)
            bh = rng.uniform(0.2, 0.32)
            boxes.append(Box([-L + 0.42, y + bw / 2, z + bh / 2], [0.12, bw, bh], 0.0,
                             ["poster", "paper", "cardboard", "fabric"][rng.integers(4)]))
            y += bw + rng.uniform(0.0, 0.02)
    boxes.append(Box([L - 0.3, L - 0.4, 0.6], [0.5, 0.7, 1.2], 0.0, "metal"))
    boxes.append(Box([L - 0.3, -L + 0.4, 0.5], [0.5, 0.7, 1.0], 0.0, "cardboard"))
    # plants: a pot and a crown
    for px, py in ((-L + 0.4, -L + 0.4), (L - 0.4, 0.2)):
        cylinders.append(Cylinder([px, py], 0.18, 0.0, 0.4, "plastic"))
        cylinders.append(Cylinder([px, py], 0.3, 0.4, 0.7, "foliage"))
    # posters and a whiteboard 5 mm in front of the walls
    for k in range(9):
        wall = k % 3
        along = rng.uniform(-2.2, 2.2)
        pw, ph = rng.uniform(0.5, 1.1), rng.uniform(0.5, 0.9)
        z = rng.uniform(1.2, 2.0)
        if wall == 0:
            boxes.append(Box([along, -L + 0.0025, z], [pw, 0.005, ph], 0.0, "poster"))
        elif wall == 1:
            boxes.append(Box([along, L - 0.0025, z], [pw, 0.005, ph], 0.0, "poster"))
        else:
            boxes.append(Box([L - 0.0025, along, z], [0.005, pw, ph], 0.0, "poster"))
    terrain = Terrain(extent=np.array([-L, L, -L, L]), flat=True, material="carpet")
    bounds = np.array([[-L - T, -L - T, 0.0], [L + T, L + T, H + 0.1]])
    return World("desk", tuple(boxes), tuple(cylinders), terrain, bounds, None)


def _desk_items(boxes, cylinders, rng, cx, cy, w, d, h, facing: int) -> None:
    """Objects on one desk top centred at (cx, cy), the user sitting on the ``facing`` side."""
    top = h
    back = cy - facing * d * 0.3          # monitors stand at the side away from the user
    # monitor: stand, foot, screen
    mx = cx + rng.uniform(-0.3, 0.3)
    boxes.append(Box([mx, back, top + 0.01], [0.22, 0.18, 0.02], 0.0, "plastic"))
    boxes.append(Box([mx, back, top + 0.12], [0.05, 0.03, 0.2], 0.0, "plastic"))
    boxes.append(Box([mx, back + facing * 0.03, top + 0.4], [0.55, 0.03, 0.34], 0.0, "screen"))
    # keyboard and mouse in front of it
    ky = cy + facing * d * 0.1
    boxes.append(Box([mx, ky, top + 0.012], [0.44, 0.14, 0.024], rng.normal(0, 0.05), "plastic"))
    boxes.append(Box([mx + 0.32, ky, top + 0.015], [0.06, 0.1, 0.03], rng.normal(0, 0.2), "plastic"))
    # papers and books
    for k in range(rng.integers(2, 4)):           # stacked 1 mm apart: no coplanar overlap
        px = cx + rng.uniform(-0.6, 0.6) * w / 2
        py = cy + rng.uniform(-0.5, 0.8) * d / 2 * facing
        boxes.append(Box([px, py, top + 0.001 + 0.001 * k], [0.21, 0.297, 0.002],
                         rng.uniform(-0.6, 0.6), "paper"))
    for _ in range(rng.integers(1, 4)):
        bw, bd, bh = rng.uniform(0.15, 0.25), rng.uniform(0.2, 0.3), rng.uniform(0.02, 0.06)
        px = cx + rng.uniform(-0.8, 0.8) * w / 2
        py = cy + rng.uniform(-0.6, 0.6) * d / 2
        z = top + 0.006
        for _ in range(rng.integers(1, 4)):        # a small stack
            boxes.append(Box([px, py, z + bh / 2], [bw, bd, bh], rng.uniform(-0.4, 0.4),
                             ["poster", "cardboard", "fabric", "paper"][rng.integers(4)]))
            z += bh
    # mugs, a pen holder, a box
    for _ in range(rng.integers(1, 3)):
        cylinders.append(Cylinder([cx + rng.uniform(-0.7, 0.7) * w / 2, cy + rng.uniform(-0.6, 0.6) * d / 2],
                                  0.04, top, 0.1, "plastic"))
    cylinders.append(Cylinder([cx - 0.6 * w / 2, back], 0.035, top, 0.12, "metal"))
    if rng.random() < 0.7:
        sz = rng.uniform([0.15, 0.12, 0.08], [0.35, 0.3, 0.25])
        boxes.append(Box([cx + rng.uniform(-0.7, 0.7) * w / 2, cy + rng.uniform(-0.4, 0.4) * d / 2,
                          top + sz[2] / 2], sz, rng.uniform(-0.8, 0.8), "cardboard"))
