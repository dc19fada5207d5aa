"""Bent-sheet and machined supports: L, U and T brackets, gusseted brackets and pillow blocks.

Profiles are drawn in the (x, z) plane and extruded along y; every family drills through holes, so
each part has genus >= 1.
"""

from __future__ import annotations

import numpy as np

from topomesh.data.cad.primitives import (
    box,
    cyl,
    difference,
    extrude,
    holes,
    inner_fillet,
    m3,
    polygon,
    profile_xz,
    rect,
    span,
    stadium,
    union,
)


def _hole_row(rng, lo: float, hi: float, r: float, max_n: int = 3) -> np.ndarray:
    """1..max_n hole centres spread over [lo, hi] with webs >= 0.05 between holes."""
    n = int(rng.integers(1, max_n + 1))
    n = max(1, min(n, int((hi - lo) / (2 * r + 0.05)) + 1))
    return np.linspace(lo, hi, n) if n > 1 else np.array([(lo + hi) / 2])


def _rows(w: float, r: float, rng) -> np.ndarray:
    """Hole positions across the bracket's width y: one central row or two rows."""
    if w >= 4 * r + 0.2 and rng.random() < 0.5:
        return np.array([-w / 4, w / 4])
    return np.zeros(1)


def l_bracket(rng):
    """L-shaped angle bracket, optional inner fillet, holes through both legs (genus >= 2)."""
    a, b, w, t = 1.0, rng.uniform(0.5, 0.9), rng.uniform(0.3, 0.7), rng.uniform(0.06, 0.15)
    x0, z0 = -a / 2, -b / 2
    sec = rect(a, t, (0.0, z0 + t / 2)) + rect(t, b, (x0 + t / 2, 0.0))
    f = rng.uniform(0.04, 0.12) if rng.random() < 0.6 else 0.0
    if f > 0:
        sec = sec + inner_fillet((x0 + t, z0 + t), f, 1, 1)
    solid = profile_xz(sec, w)
    r = rng.uniform(0.03, min(0.07, w / 5))
    cut = []
    for y in _rows(w, r, rng):
        xs = _hole_row(rng, x0 + t + f + r + 0.05, a / 2 - r - 0.06, r)
        cut += holes([(x, y) for x in xs], r, 4 * t, "z", z0 + t / 2)
        zs = _hole_row(rng, z0 + t + f + r + 0.05, b / 2 - r - 0.06, r, 2)
        cut += holes([(y, z) for z in zs], r, 4 * t, "x", x0 + t / 2)
    return difference(solid, cut)


def u_bracket(rng):
    """U channel bracket: base and two walls, holes in the base and one bore through both walls (genus >= 3)."""
    a, b, w, t = 1.0, rng.uniform(0.35, 0.9), rng.uniform(0.3, 0.7), rng.uniform(0.06, 0.14)
    z0 = -b / 2
    sec = rect(a, t, (0.0, z0 + t / 2)) + rect(t, b, (-a / 2 + t / 2, 0.0)) + rect(t, b, (a / 2 - t / 2, 0.0))
    f = rng.uniform(0.03, 0.1) if rng.random() < 0.5 else 0.0
    if f > 0:
        sec = sec + inner_fillet((-a / 2 + t, z0 + t), f, 1, 1) + inner_fillet((a / 2 - t, z0 + t), f, -1, 1)
    solid = profile_xz(sec, w)
    r = rng.uniform(0.03, min(0.07, w / 5))
    cut = []
    for y in _rows(w, r, rng):
        xs = _hole_row(rng, -a / 2 + t + f + r + 0.05, a / 2 - t - f - r - 0.05, r)
        cut += holes([(x, y) for x in xs], r, 4 * t, "z", z0 + t / 2)
    rb = span(rng, 0.035, min(0.1, w / 3, (b - t - f) / 3))
    zb = span(rng, z0 + t + f + rb + 0.04, b / 2 - rb - 0.04)
    cut.append(cyl(2 * a, rb, "x", (0.0, 0.0, zb)))
    return difference(solid, cut)


def t_bracket(rng):
    """T-section bracket: a flange plate on a central web, holes in both wings and the web (genus >= 3)."""
    a, b, w, t = 1.0, rng.uniform(0.4, 0.9), rng.uniform(0.3, 0.7), rng.uniform(0.06, 0.14)
    tw = rng.uniform(0.06, 0.14)
    zt = b / 2 - t / 2
    sec = rect(a, t, (0.0, zt)) + rect(tw, b, (0.0, 0.0))
    f = rng.uniform(0.03, 0.08) if rng.random() < 0.5 else 0.0
    if f > 0:
        sec = sec + inner_fillet((tw / 2, b / 2 - t), f, 1, -1) + inner_fillet((-tw / 2, b / 2 - t), f, -1, -1)
    solid = profile_xz(sec, w)
    r = rng.uniform(0.03, min(0.06, w / 5))
    cut = []
    for y in _rows(w, r, rng):
        xs = _hole_row(rng, tw / 2 + f + r + 0.05, a / 2 - r - 0.05, r, 2)
        cut += holes([(s * x, y) for x in xs for s in (-1, 1)], r, 4 * t, "z", zt)
        zs = _hole_row(rng, -b / 2 + r + 0.06, b / 2 - t - f - r - 0.05, r, 2)
        cut += holes([(y, z) for z in zs], r, 4 * tw, "x", 0.0)
    return difference(solid, cut)


def gusset_bracket(rng):
    """L bracket stiffened by one central or two side gussets, holes clear of them (genus >= 2)."""
    a, b, w, t = 1.0, rng.uniform(0.5, 0.9), rng.uniform(0.4, 0.8), rng.uniform(0.06, 0.14)
    g = rng.uniform(0.04, 0.07)
    x0, z0 = -a / 2 + t, -b / 2 + t  # the inner corner
    l1, l2 = rng.uniform(0.35, 0.6) * (a - t), rng.uniform(0.35, 0.7) * (b - t)
    parts = [profile_xz(rect(a, t, (0.0, z0 - t / 2)) + rect(t, b, (-a / 2 + t / 2, 0.0)), w)]
    tri = polygon([(x0 - 0.01, z0 - 0.01), (x0 + l1, z0 - 0.01), (x0 - 0.01, z0 + l2)])
    sides = rng.random() < 0.5
    ys = [-(w / 2 - g / 2 - 0.02), w / 2 - g / 2 - 0.02] if sides else [0.0]
    parts += [profile_xz(tri, g, (0.0, y, 0.0)) for y in ys]
    solid = union(parts)
    # holes in the clear band between the gussets (sides) or beside the central one
    hy = [0.0] if sides else [-w / 4, w / 4]
    room = (w / 2 - g - 0.04) if sides else (w / 4 - g / 2 - 0.03)
    r = span(rng, 0.03, min(0.06, room))
    cut = []
    for y in hy:
        cut += holes([(x, y) for x in _hole_row(rng, x0 + r + 0.05, a / 2 - r - 0.05, r, 2)], r, 4 * t, "z",
                     z0 - t / 2)
        cut += holes([(y, z) for z in _hole_row(rng, z0 + r + 0.05, b / 2 - r - 0.05, r, 2)], r, 4 * t, "x",
                     x0 - t / 2)
    return difference(solid, cut)


def pillow_block(rng):
    """Bearing pillow block: base with bolt holes or slots, a bored boss across it, maybe a grease hole
    (genus >= 3)."""
    length, depth, tb = 1.0, rng.uniform(0.25, 0.45), rng.uniform(0.08, 0.16)
    rh = rng.uniform(0.16, 0.26)
    zc = tb / 2 + rng.uniform(0.6, 1.0) * rh
    boss = m3().Manifold.batch_hull([cyl(depth, rh, "y", (0.0, 0.0, zc)), box((2 * rh, depth, 1e-2), (0, 0, tb / 2))])
    bore = rng.uniform(0.45, 0.7) * rh
    solid = union([box((length, depth, tb)), boss])
    xb = length / 2 - rng.uniform(0.08, 0.12)
    rbolt = span(rng, 0.03, min(0.05, depth / 5, xb - rh - 0.06))
    cut = [cyl(2 * depth, bore, "y", (0.0, 0.0, zc))]
    if rng.random() < 0.5:
        cut += holes([(-xb, 0.0), (xb, 0.0)], rbolt, 4 * tb, "z")
    else:  # adjustment slots along the base
        travel = min(0.08, xb - rh - 2 * rbolt - 0.04)
        cut += [extrude(stadium(max(travel, 0.0) + 1e-3, 2 * rbolt, (s * xb, 0.0)), 4 * tb) for s in (-1, 1)]
    if rng.random() < 0.5:
        cut.append(cyl(2 * rh, rng.uniform(0.03, 0.04), "z", (0.0, 0.0, zc + rh)))
    return difference(solid, cut)


BUILDERS = {
    "l_bracket": l_bracket,
    "u_bracket": u_bracket,
    "t_bracket": t_bracket,
    "gusset_bracket": gusset_bracket,
    "pillow_block": pillow_block,
}
