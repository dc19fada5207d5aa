"""Flat parts: plates with hole grids and bolt circles, slotted plates, counterbored blocks, ribbed plates.

Each builder takes a ``numpy.random.Generator`` and returns a manifold3d solid about one unit across.
"""

from __future__ import annotations

import numpy as np

from topomesh.data.cad.primitives import (
    box,
    circle,
    cyl,
    difference,
    extrude,
    grid_positions,
    holes,
    rect,
    ring_positions,
    rounded_rect,
    span,
    stadium,
    union,
)


def _outline(rng, w: float, h: float):
    """Plate outline: sharp, uniformly rounded or per-corner rounded rectangle."""
    style = rng.integers(3)
    if style == 0:
        return rect(w, h)
    r = rng.uniform(0.04, 0.2) * min(w, h) if style == 1 else rng.uniform(0.0, 0.25, 4) * min(w, h)
    return rounded_rect(w, h, r)


def plate_grid_holes(rng):
    """Plate with an nx x ny grid of through holes (genus nx * ny)."""
    w, h, t = 1.0, rng.uniform(0.45, 1.0), rng.uniform(0.05, 0.18)
    margin = rng.uniform(0.08, 0.15)
    # hole pitch >= 0.12 so that holes (diameter >= 0.06) and the webs between them survive remeshing at 64³
    nx = int(rng.integers(2, 6))
    ny = int(rng.integers(1, min(4, 1 + int((h - 2 * margin) / 0.12)) + 1))
    px, py = (w - 2 * margin) / (nx - 1), (h - 2 * margin) / max(ny - 1, 1)
    room = min(px, py if ny > 1 else px, 2 * margin)
    r = rng.uniform(max(0.03, 0.2 * room), 0.35 * room)
    sec = _outline(rng, w, h)
    for x, y in grid_positions(nx, ny, w - 2 * margin, h - 2 * margin):
        sec = sec - circle(r, (x, y))
    return extrude(sec, t)


def plate_bolt_circle(rng):
    """Round or square plate with a central bore and a circle of 3..10 bolt holes (genus n + 1)."""
    n = int(rng.integers(3, 11))
    t = rng.uniform(0.06, 0.2)
    bore = rng.uniform(0.08, 0.2)
    pcd = rng.uniform(bore + 0.12, 0.38)
    # holes of diameter >= 0.06 with webs >= 0.05 between them and to the bore and the rim
    hole = span(rng, 0.03, min(0.06, pcd * np.sin(np.pi / n) - 0.025, 0.4 * (pcd - bore), 0.5 - pcd - 0.04))
    outer = circle(0.5) if rng.random() < 0.5 else rounded_rect(1.0, 1.0, rng.uniform(0.0, 0.15))
    sec = outer - circle(bore)
    for x, y in ring_positions(n, pcd, rng.uniform(0, np.pi)):
        sec = sec - circle(hole, (x, y))
    return extrude(sec, t)


def slotted_plate(rng):
    """Plate with 1..4 parallel slots (stadium holes), optionally a row of round holes (genus = holes)."""
    w, h, t = 1.0, rng.uniform(0.4, 0.9), rng.uniform(0.05, 0.16)
    n = int(rng.integers(1, 1 + max(1, min(4, int(h / 0.2)))))
    width = rng.uniform(0.065, min(0.12, 0.4 * h / n))  # webs between slots >= 0.6 h / n >= 0.12
    length = rng.uniform(0.15, 0.45)
    sec = _outline(rng, w, h)
    shift = rng.uniform(-0.05, 0.05)
    for i in range(n):
        sec = sec - stadium(length, width, (shift, -h / 2 + h / n * (i + 0.5)))
    if rng.random() < 0.5:  # mounting holes beside the slots
        r = rng.uniform(0.03, 0.04)
        for x in (-w / 2 + 0.075, w / 2 - 0.075):
            sec = sec - circle(r, (x, 0.0))
    return extrude(sec, t)


def counterbored_block(rng):
    """Block with 1..4 counterbored (or countersunk) through holes (genus = holes)."""
    sx, sy, sz = 1.0, rng.uniform(0.4, 1.0), rng.uniform(0.2, 0.5)
    r = rng.uniform(0.04, 0.08)
    rc = r * rng.uniform(1.5, 1.9)
    margin = rc + rng.uniform(0.04, 0.1)  # counterbore to the block's edge
    fits = [int(s - 2 * margin >= 2 * rc + 0.05) for s in (sx, sy)]  # room for a second hole (web >= 0.05)
    nx, ny = 1 + fits[0] * int(rng.integers(2)), 1 + fits[1] * int(rng.integers(2))
    depth = sz * rng.uniform(0.25, 0.5)
    cutters = []
    sink = rng.random() < 0.35
    for x, y in grid_positions(nx, ny, sx - 2 * margin, sy - 2 * margin):
        cutters.append(cyl(2 * sz, r, "z", (x, y, 0.0)))
        if sink:  # cone from rc at the top face down to r
            cutters.append(cyl(rc - r + 1e-3, r, "z", (x, y, sz / 2 - (rc - r) / 2 + 5e-4), radius_top=rc))
        else:
            cutters.append(cyl(depth + 0.02, rc, "z", (x, y, sz / 2 - depth / 2 + 0.01)))
    return difference(box((sx, sy, sz)), cutters)


def ribbed_plate(rng):
    """Base plate with parallel or crossed stiffening ribs on top, sometimes a border and corner holes."""
    w, h, t = 1.0, rng.uniform(0.5, 1.0), rng.uniform(0.05, 0.12)
    rib_t, rib_h = rng.uniform(0.04, 0.07), rng.uniform(0.08, 0.25)
    drilled = rng.random() < 0.5
    inset = rng.uniform(0.12, 0.18) if drilled else rng.uniform(0.0, 0.08)  # rib-free border
    parts = [box((w, h, t))]
    z = t / 2 + rib_h / 2 - 1e-3
    for x in np.linspace(-w / 2 + inset + rib_t / 2, w / 2 - inset - rib_t / 2, int(rng.integers(2, 6))):
        parts.append(box((rib_t, h - 2 * inset, rib_h), (x, 0.0, z)))
    if rng.random() < 0.5:  # cross ribs
        for y in np.linspace(-h / 2 + inset + rib_t / 2, h / 2 - inset - rib_t / 2, int(rng.integers(2, 5))):
            parts.append(box((w - 2 * inset, rib_t, rib_h), (0.0, y, z)))
    solid = union(parts)
    if drilled:  # corner holes in the border, clear of the ribs
        r = rng.uniform(0.03, inset / 2 - 0.015)
        solid = difference(solid, holes(grid_positions(2, 2, w - inset, h - inset), r, 4 * t))
    return solid


BUILDERS = {
    "plate_grid_holes": plate_grid_holes,
    "plate_bolt_circle": plate_bolt_circle,
    "slotted_plate": slotted_plate,
    "counterbored_block": counterbored_block,
    "ribbed_plate": ribbed_plate,
}
