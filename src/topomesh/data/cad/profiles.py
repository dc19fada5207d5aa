"""Prismatic extrusions: random polygon profiles and structural sections (I, C, L, T, Z, tubes)."""

from __future__ import annotations

import numpy as np

from topomesh.data.cad.primitives import (
    circle,
    cyl,
    difference,
    extrude,
    m3,
    polygon,
    rect,
    rounded_rect,
    span,
)


def random_profile(rng):
    """A random simple 2D profile about 1 across: a star-shaped polygon of 5..12 corners, or a union of
    2..4 chained overlapping rectangles; features thinner than 0.05 are removed (a morphological
    opening), and corners are sometimes rounded."""
    m = m3()
    if rng.random() < 0.6:
        n = int(rng.integers(5, 13))
        ang = np.sort(2 * np.pi * (np.arange(n) + rng.uniform(-0.35, 0.35, n)) / n)
        rad = rng.uniform(0.25, 0.5, n)
        sec = polygon(np.stack((rad * np.cos(ang), rad * np.sin(ang)), axis=1))
    else:
        w, h = rng.uniform(0.2, 0.8, 2)
        c = np.zeros(2)
        sec = rect(w, h)
        for _ in range(int(rng.integers(1, 4))):  # each rectangle is centred inside the previous one
            c = c + rng.uniform(-0.5, 0.5, 2) * np.array([w, h])
            w, h = rng.uniform(0.15, 0.8, 2)
            sec = sec + rect(w, h, c)
    sec = sec.offset(-0.025, m.JoinType.Round, 2.0, 24).offset(0.025, m.JoinType.Round, 2.0, 24)
    if rng.random() < 0.5:  # fillet the concave corners too (a closing)
        r = rng.uniform(0.02, 0.06)
        sec = sec.offset(r, m.JoinType.Round, 2.0, 24).offset(-r, m.JoinType.Round, 2.0, 24)
    return sec


def extruded_profile(rng):
    """A random profile extruded (sometimes tapered), sometimes with an offset hole through it (genus >= 0)."""
    sec = random_profile(rng)
    if rng.random() < 0.4:  # hollow it: the profile offset inwards by a wall of >= 0.06
        hole = sec.offset(-rng.uniform(0.06, 0.12), m3().JoinType.Round, 2.0, 24)
        if hole.area() > 0.01:
            sec = sec - hole
    height = rng.uniform(0.1, 1.0)
    k = rng.uniform(0.7, 1.0) if rng.random() < 0.3 else 1.0
    return extrude(sec, height, scale_top=(k, k))


def _section(rng, kind: str, h: float, b: float, t: float):
    """2D cross-section of a structural profile in the (x, y) plane, and the axis and x/y offset of its
    web (for holes): (section, hole_axis, hole_xy)."""
    tw = t * rng.uniform(0.7, 1.0)
    if kind == "i_beam":
        s = rect(b, t, (0, h / 2 - t / 2)) + rect(b, t, (0, -h / 2 + t / 2)) + rect(tw, h - t, (0, 0))
        return s, "x", (0.0, 0.0)
    if kind == "channel":
        s = rect(b, t, (0, h / 2 - t / 2)) + rect(b, t, (0, -h / 2 + t / 2)) + rect(tw, h - t, (-b / 2 + tw / 2, 0))
        return s, "x", (-b / 2 + tw / 2, 0.0)
    if kind == "angle":
        s = rect(b, t, (0, -h / 2 + t / 2)) + rect(t, h - t / 2, (-b / 2 + t / 2, t / 4))
        return s, "y", (t / 2, -h / 2 + t / 2)
    if kind == "tee":
        s = rect(b, t, (0, h / 2 - t / 2)) + rect(tw, h - t / 2, (0, -t / 4))
        return s, "x", (0.0, -t / 2)
    if kind == "zee":
        s = (rect(tw, h - t, (0, 0)) + rect(b / 2, t, (b / 4 - tw / 2, h / 2 - t / 2))
             + rect(b / 2, t, (-b / 4 + tw / 2, -h / 2 + t / 2)))
        return s, "x", (0.0, 0.0)
    if kind == "box_tube":
        r = rng.uniform(0.0, 2 * t)
        s = rounded_rect(b, h, r) - rounded_rect(b - 2 * t, h - 2 * t, max(r - t, 0.0))
        return s, "x", (0.0, 0.0)
    R = max(b, h) / 2  # round tube
    return circle(R) - circle(R - t), "x", (0.0, 0.0)


SECTIONS = ("i_beam", "channel", "angle", "tee", "zee", "box_tube", "round_tube")


def structural_profile(rng):
    """A 1-long piece of a structural section (I, channel, angle, tee, zee, box or round tube), sometimes
    with holes through the web and a mitred end (genus 0 for open sections, >= 1 for tubes)."""
    kind = SECTIONS[int(rng.integers(len(SECTIONS)))]
    h, b = rng.uniform(0.2, 0.5), rng.uniform(0.15, 0.5)
    t = span(rng, 0.04, min(0.08, 0.22 * min(h, b)))
    sec, axis, (hx, hy) = _section(rng, kind, h, b, t)
    solid = extrude(sec, 1.0)
    if rng.random() < 0.4:
        r = span(rng, 0.025, min(0.06, 0.3 * (h if axis == "x" else b)))
        zs = np.linspace(-0.3, 0.3, int(rng.integers(1, 4)))
        cut = [cyl(2.0, r, axis, (hx if axis == "y" else 0.0, hy if axis == "x" else 0.0, z)) for z in zs]
        solid = difference(solid, cut)
    if rng.random() < 0.4:  # mitre one end
        a = np.radians(rng.uniform(20.0, 45.0))
        n = [0.0, -np.sin(a), -np.cos(a)] if rng.random() < 0.5 else [-np.sin(a), 0.0, -np.cos(a)]
        solid = solid.trim_by_plane(n, float(-0.5 * np.cos(a) + 0.0))
    return solid


BUILDERS = {"extruded_profile": extruded_profile, "structural_profile": structural_profile}
