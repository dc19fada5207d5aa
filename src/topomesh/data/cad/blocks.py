"""Prismatic blocks: chamfered and filleted blocks, pocketed housings and thin-walled open shells."""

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
    m3,
    rounded_rect,
    span,
    union,
)


def chamfered_block(rng):
    """Box with a random subset of its 12 edges chamfered at 45 degrees (different sizes), sometimes
    with a drilled hole (genus 0 or 1)."""
    size = np.array([1.0, *rng.uniform(0.3, 1.0, 2)])
    size = size[rng.permutation(3)]
    solid = box(size)
    h = size / 2
    cmax = 0.3 * size.min()
    for axis in range(3):
        u, v = [a for a in range(3) if a != axis]
        for su in (-1, 1):
            for sv in (-1, 1):
                if rng.random() < 0.6:
                    c = rng.uniform(0.04, max(0.041, cmax))
                    n = np.zeros(3)
                    n[u], n[v] = -su, -sv  # inward normal of the chamfer plane
                    n /= np.sqrt(2.0)
                    solid = solid.trim_by_plane(n.tolist(), float(-(h[u] + h[v] - c) / np.sqrt(2.0)))
    if rng.random() < 0.4:  # a drilled hole along the shortest side
        a = int(np.argmin(size))
        r = rng.uniform(0.05, 0.2) * size[[i for i in range(3) if i != a]].min()
        solid = difference(solid, [cyl(2 * size[a], r, "xyz"[a])])
    return solid


def _layers_hull(section_at, height: float, radius: float, steps: int = 4):
    """Hull of thin slabs of the convex ``section_at(inset)`` stacked so that the top and bottom edges are
    rounded with ``radius`` (quarter-circle insets)."""
    slabs = []
    for k in range(steps + 1):
        a = 0.5 * np.pi * k / steps
        inset = radius * (1 - np.cos(a))
        z = height / 2 - radius * (1 - np.sin(a))
        s = section_at(inset)
        for sz in (-1, 1):
            slabs.append(extrude(s, 1e-3, center=(0.0, 0.0, sz * (z - 5e-4))))
    return m3().Manifold.batch_hull(slabs)


def filleted_block(rng):
    """Block with individually rounded vertical edges, rounded or drafted top and bottom edges, and
    sometimes a round blind pocket or a bore (genus 0 or 1)."""
    w, d = 1.0, rng.uniform(0.4, 1.0)
    hgt = rng.uniform(0.2, 0.8)
    radii = rng.uniform(0.0, 0.3, 4) * min(w, d)
    style = rng.integers(2)
    if style == 0:  # all horizontal edges rounded too
        rh = rng.uniform(0.03, 0.3) * min(hgt, min(w, d))

        def section_at(inset):
            return rounded_rect(w - 2 * inset, d - 2 * inset, np.maximum(radii - inset, 0.0))

        solid = _layers_hull(section_at, hgt, rh)
    else:  # a moulding draft: the top face smaller than the bottom
        k = rng.uniform(0.8, 0.95)
        solid = extrude(rounded_rect(w, d, radii), hgt, scale_top=(k, k))
    feature = rng.integers(3)
    if feature == 1:
        r = rng.uniform(0.08, 0.25) * min(w, d)
        depth = hgt * rng.uniform(0.3, 0.7)
        solid = difference(solid, [cyl(2 * depth, r, "z", (0.0, 0.0, hgt / 2))])
    elif feature == 2:
        r = rng.uniform(0.05, 0.2) * min(w, d)
        solid = difference(solid, [cyl(2 * hgt, r, "z")])
    return solid


def pocketed_housing(rng):
    """Housing: rounded block with one or two blind pockets, corner bosses with bolt holes, and
    sometimes a side bore into a pocket (genus >= 4)."""
    w, d, hgt = 1.0, rng.uniform(0.5, 1.0), rng.uniform(0.25, 0.6)
    rc = rng.uniform(0.03, 0.15)
    outer = extrude(rounded_rect(w, d, rc), hgt)
    wall = rng.uniform(0.05, 0.09)
    floor = rng.uniform(0.06, 0.15)
    depth = hgt - floor
    rb = rng.uniform(0.03, 0.045)  # bolt hole
    boss = rb + rng.uniform(0.04, 0.06)
    iw, idp = w - 2 * wall, d - 2 * wall
    bx, by = w / 2 - wall - boss * 0.6, d / 2 - wall - boss * 0.6  # boss centres, inside the pocket's corners
    if rng.random() < 0.5:  # one pocket
        pockets = [rounded_rect(iw, idp, rng.uniform(0.02, 0.1))]
    else:  # two pockets split by a rib
        rib = rng.uniform(0.05, 0.08)
        pw = (iw - rib) / 2
        pockets = [rounded_rect(pw, idp, rng.uniform(0.02, 0.06), (s * (rib + pw) / 2, 0.0)) for s in (-1, 1)]
    cavity = None
    for p in pockets:
        cavity = p if cavity is None else cavity + p
    for x, y in grid_positions(2, 2, 2 * bx, 2 * by):
        cavity = cavity - circle(boss, (x, y))
    solid = difference(outer, [extrude(cavity, depth + 0.02, center=(0.0, 0.0, hgt / 2 - depth / 2 + 0.01))])
    cut = holes(grid_positions(2, 2, 2 * bx, 2 * by), rb, 2 * hgt)
    if rng.random() < 0.5:  # a bearing bore through the end wall into the pocket
        r = span(rng, 0.04, min(0.12, depth / 2 - 0.03, idp / 2 - 0.04))
        cut.append(cyl(wall * 3, r, "x", (w / 2, 0.0, hgt / 2 - depth / 2)))
    return difference(solid, cut)


def open_shell(rng):
    """Thin-walled open container (box, rounded box, cylinder or drafted tray), walls 3.5..7 % of its
    size, sometimes with a rim lip or an inner divider (genus 0)."""
    w, d, hgt = 1.0, rng.uniform(0.4, 1.0), rng.uniform(0.25, 0.9)
    t = rng.uniform(0.035, 0.07)
    shape = rng.integers(4)
    if shape == 0:
        outer, inner = box((w, d, hgt)), box((w - 2 * t, d - 2 * t, hgt), (0.0, 0.0, t))
    elif shape == 1:
        r = rng.uniform(0.08, 0.3) * min(w, d)
        outer = extrude(rounded_rect(w, d, r), hgt)
        inner = extrude(rounded_rect(w - 2 * t, d - 2 * t, r - t), hgt, center=(0.0, 0.0, t))
    elif shape == 2:
        d = w
        outer, inner = cyl(hgt, w / 2), cyl(hgt, w / 2 - t, "z", (0.0, 0.0, t))
    else:  # a tray with drafted walls: both surfaces flare by the same ratio
        k = rng.uniform(1.05, 1.2)
        r = rng.uniform(0.02, 0.15)
        base = rounded_rect(w / k, d / k, r)
        outer = extrude(base, hgt, scale_top=(k, k))
        # the inner surface is the outer one shifted up by t and scaled in by the wall
        sx, sy = (w / k - 2 * t) / (w / k), (d / k - 2 * t) / (d / k)
        inner = extrude(base.scale([sx, sy]), hgt, center=(0.0, 0.0, t), scale_top=(k, k))
    solid = difference(outer, [inner])
    if rng.random() < 0.3 and shape < 2:  # a divider across the middle, from the floor up, lower than the walls
        top = -hgt / 2 + hgt * rng.uniform(0.5, 0.9)
        z0 = -hgt / 2 + t / 2
        solid = union([solid, box((t, d - t, top - z0), (0.0, 0.0, (top + z0) / 2))])
    if rng.random() < 0.3 and shape != 3:  # an outward lip around the rim
        lip = rng.uniform(0.04, 0.08)
        ring = (extrude(rounded_rect(w + 2 * lip, d + 2 * lip, 0.02), t, center=(0.0, 0.0, hgt / 2 - t / 2))
                if shape != 2 else cyl(t, w / 2 + lip, "z", (0.0, 0.0, hgt / 2 - t / 2)))
        solid = union([solid, difference(ring, [inner])])
    return solid


BUILDERS = {
    "chamfered_block": chamfered_block,
    "filleted_block": filleted_block,
    "pocketed_housing": pocketed_housing,
    "open_shell": open_shell,
}
