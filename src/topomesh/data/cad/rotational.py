"""Turned parts: flanges, keyed shafts, stepped cylinders, pulleys and free revolutions of random profiles.

Profiles are drawn in the (r, z) half-plane and revolved about z (``primitives.revolve``).
"""

from __future__ import annotations

import numpy as np

from topomesh.data.cad.primitives import (
    box,
    cyl,
    difference,
    holes,
    m3,
    polygon,
    rect,
    revolve,
    ring_positions,
    segments,
    span,
)


def _band(r0: float, r1: float, z0: float, z1: float):
    """Profile rectangle r0..r1 x z0..z1 of the (r, z) half-plane."""
    return rect(r1 - r0, z1 - z0, ((r0 + r1) / 2, (z0 + z1) / 2))


def stepped_profile(radii, heights, bore: float = 0.0, chamfer: float = 0.0):
    """(r, z) profile of coaxial steps of ``radii`` stacked along z with ``heights`` (centred on z = 0),
    the exposed outer edges of each step chamfered by up to ``chamfer``, bored to ``bore``."""
    radii, heights = np.asarray(radii, float), np.asarray(heights, float)
    z = np.concatenate(([0.0], np.cumsum(heights))) - heights.sum() / 2
    sec = None
    for i, r in enumerate(radii):
        lo_exposed = i == 0 or radii[i - 1] < r
        hi_exposed = i == len(radii) - 1 or radii[i + 1] < r
        step_below = 0.0 if i == 0 else radii[i - 1]
        step_above = 0.0 if i == len(radii) - 1 else radii[i + 1]
        c_lo = min(chamfer, 0.45 * (r - max(bore, step_below if lo_exposed else 0.0)), 0.3 * heights[i])
        c_hi = min(chamfer, 0.45 * (r - max(bore, step_above if hi_exposed else 0.0)), 0.3 * heights[i])
        c_lo, c_hi = (c_lo if lo_exposed else 0.0), (c_hi if hi_exposed else 0.0)
        # the thinner of two neighbours reaches 1e-3 into the thicker one, so the 2D union has no
        # touching edges and the thicker one's shoulder stays flat
        z0 = z[i] - (0.0 if i == 0 or lo_exposed else 1e-3)
        z1 = z[i + 1] + (0.0 if i == len(radii) - 1 or hi_exposed else 1e-3)
        pts = [(bore, z0), (r - c_lo, z0), (r, z0 + c_lo), (r, z1 - c_hi), (r - c_hi, z1), (bore, z1)]
        p = polygon(pts)
        sec = p if sec is None else sec + p
    return sec


def flange(rng):
    """Pipe flange: disc, hub, optional raised face, bore and a bolt circle (genus = bolts + 1)."""
    R = 0.5
    tf = rng.uniform(0.08, 0.2)
    bore = rng.uniform(0.08, 0.15)
    rh = bore + rng.uniform(0.06, 0.12)
    hh = rng.uniform(0.05, 0.35)
    sec = _band(bore, R, 0.0, tf) + _band(bore, rh, 0.0, tf + hh)
    if rng.random() < 0.5:  # raised face on the other side
        sec = sec + _band(bore, span(rng, rh + 0.03, R - 0.15), -rng.uniform(0.02, 0.05), 0.01)
    solid = revolve(sec, segments(R))
    n = int(rng.integers(4, 13))
    pcd = span(rng, rh + 0.08, R - 0.08)
    rb = span(rng, 0.03, min(0.05, pcd * np.sin(np.pi / n) * 0.6, R - pcd - 0.03, pcd - rh - 0.03))
    return difference(solid, holes(ring_positions(n, pcd, rng.uniform(0, np.pi)), rb, 3 * (tf + hh), "z"))


def keyed_shaft(rng):
    """Shaft with chamfered ends, journals, one or two keyways and maybe a flat or a circlip groove."""
    r = rng.uniform(0.07, 0.16)
    n = int(rng.integers(1, 4))
    radii = [r, *(r * rng.uniform(0.6, 0.9, n - 1))]
    if n == 3:
        radii = [radii[1], r, radii[2]]  # journals either side of the main body
    heights = rng.uniform(0.2, 0.5, n)
    heights = heights / heights.sum()
    solid = revolve(stepped_profile(radii, heights, chamfer=rng.uniform(0.01, 0.03)), segments(r))
    z = np.concatenate(([0.0], np.cumsum(heights))) - 0.5
    cut = []
    for i in range(int(rng.integers(1, 3))):
        k = i if i < n else 0
        ri, hi = radii[k], heights[k]
        w, depth = ri * rng.uniform(0.4, 0.6), ri * rng.uniform(0.25, 0.4)
        length = hi * rng.uniform(0.4, 0.7)
        zc = (z[k] + z[k + 1]) / 2
        ends = [cyl(2 * depth, w / 2, "x", (ri, 0.0, zc + s * (length - w) / 2)) for s in (-1, 1)]
        cut.append(m3().Manifold.batch_hull(ends).rotate([0.0, 0.0, 180.0 * i]))
    extra = rng.integers(3)
    if extra == 1:  # a wrench flat on the last step
        ri = radii[-1]
        cut.append(box((1.0, 1.0, heights[-1] * 0.6), (ri * 0.75 + 0.5, 0.0, z[-1] - heights[-1] * 0.3 + 1e-3)))
    elif extra == 2:  # a circlip groove
        k = int(rng.integers(n))
        g = rng.uniform(0.025, 0.04)
        zg = span(rng, z[k] + 2 * g, z[k + 1] - 2 * g)
        rg = radii[k] - max(0.02, 0.2 * radii[k])
        cut.append(revolve(_band(rg, radii[k] + 0.05, zg - g / 2, zg + g / 2), segments(radii[k])))
    return difference(solid, cut)


def stepped_cylinder(rng):
    """2..5 coaxial steps with chamfers, sometimes a through bore (genus 1) or a blind one."""
    n = int(rng.integers(2, 6))
    radii = rng.uniform(0.12, 0.5, n)
    heights = rng.uniform(0.1, 0.4, n)
    heights = heights / heights.sum() * rng.uniform(0.6, 1.0)
    kind = rng.integers(3)
    bore = rng.uniform(0.04, radii.min() - 0.04) if kind == 1 and radii.min() > 0.1 else 0.0
    solid = revolve(stepped_profile(radii, heights, bore=bore, chamfer=rng.uniform(0.0, 0.05)), segments(0.5))
    if kind == 2:  # blind centre hole from the top
        rb = rng.uniform(0.03, 0.6 * radii[-1])
        d = heights[-1] * rng.uniform(0.4, 0.9)
        solid = difference(solid, [cyl(2 * d, rb, "z", (0.0, 0.0, heights.sum() / 2))])
    return solid


def pulley(rng):
    """V-belt pulley: hub, web and rim with 1..3 grooves, a bore and maybe lightening holes (genus >= 1)."""
    R = 0.5
    width = rng.uniform(0.15, 0.4)
    ng = int(rng.integers(1, 1 + max(1, min(3, int(width / 0.12)))))  # groove pitch >= 0.12
    bore = rng.uniform(0.05, 0.12)
    rh = bore + rng.uniform(0.05, 0.1)
    hub_len = width * rng.uniform(1.0, 1.6)
    rim_in = R - rng.uniform(0.1, 0.16)
    web = rng.uniform(0.05, 0.35) * width + 0.04
    sec = (_band(bore, rh, -hub_len / 2, hub_len / 2) + _band(bore, rim_in + 0.01, -web / 2, web / 2)
           + _band(rim_in, R, -width / 2, width / 2))
    pitch = width / ng
    depth = min(rng.uniform(0.04, 0.08), (R - rim_in) * 0.6)
    for i in range(ng):  # V grooves, 40 degrees apart at the flanks
        zc = -width / 2 + pitch * (i + 0.5)
        top = 0.42 * pitch
        bottom = max(top - 2 * depth * np.tan(np.radians(20)), 0.25 * top)
        out = top / 2 + 0.02 * np.tan(np.radians(20))  # the flanks carried on 0.02 past the rim
        sec = sec - polygon([(R - depth, zc - bottom / 2), (R + 0.02, zc - out), (R + 0.02, zc + out),
                             (R - depth, zc + bottom / 2)])
    solid = revolve(sec, segments(R))
    if rng.random() < 0.6 and rim_in - rh > 0.14:
        k = int(rng.integers(3, 7))
        rc = (rim_in + rh) / 2
        rl = min(0.3 * (rim_in - rh), rc * np.sin(np.pi / k) * 0.7)
        solid = difference(solid, holes(ring_positions(k, rc), rl, 2 * hub_len, "z"))
    return solid


def revolved_profile(rng):
    """Revolution of a random smooth radius profile r(z) (knobs, vases, spindles), maybe bored through."""
    k = int(rng.integers(4, 9))
    zk = np.linspace(-0.5, 0.5, k)
    rk = rng.uniform(0.1, 0.5, k)
    z = np.linspace(-0.5, 0.5, 28)
    # a monotone cubic through the knots (no overshoot below the smallest radius)
    from scipy.interpolate import PchipInterpolator

    r = PchipInterpolator(zk, rk)(z)
    bore = rng.uniform(0.03, r.min() - 0.04) if rng.random() < 0.4 and r.min() > 0.08 else 0.0
    pts = [(bore, -0.5), *zip(r, z, strict=True), (bore, 0.5)]
    return revolve(polygon(pts), segments(float(r.max())))


BUILDERS = {
    "flange": flange,
    "keyed_shaft": keyed_shaft,
    "stepped_cylinder": stepped_cylinder,
    "pulley": pulley,
    "revolved_profile": revolved_profile,
}
