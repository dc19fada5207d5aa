"""Gears: involute spur gears (hub, web recess, lightening holes, keyed bore), internal ring gears and racks.

Tooth outlines are 2D (``involute_outline``) extruded with ``manifold3d.CrossSection`` /
``Manifold.extrude``.
"""

from __future__ import annotations

import math

import numpy as np

from topomesh.data.cad.primitives import (
    circle,
    cyl,
    difference,
    extrude,
    polygon,
    profile_xz,
    rect,
    ring_positions,
    span,
    union,
)

PRESSURE_ANGLE = math.radians(20.0)


def _inv(a):
    """The involute function tan(a) - a."""
    return np.tan(a) - a


def involute_outline(teeth: int, tip_radius: float, flank_points: int = 5, backlash: float = 0.0) -> np.ndarray:
    """(N, 2) counter-clockwise outline of an involute spur gear (20 degree pressure angle) with
    ``teeth`` teeth whose tips reach ``tip_radius``: module m = 2 tip / (teeth + 2), root at the pitch
    radius - 1.25 m, radial flanks below the base circle. ``backlash`` thins each tooth (radians at the
    pitch circle, both sides together)."""
    if teeth < 6:
        raise ValueError(f"a spur gear needs >= 6 teeth, got {teeth}")
    m = 2.0 * tip_radius / (teeth + 2)
    rp = m * teeth / 2
    rb = rp * math.cos(PRESSURE_ANGLE)
    rf = rp - 1.25 * m
    half_pitch = math.pi / (2 * teeth) - backlash / 2  # half the tooth's angular thickness at rp
    r_start = max(rb, rf)
    radii = np.linspace(r_start, tip_radius, flank_points)
    # half thickness (angle) at radius r: psi(r) = half_pitch + inv(alpha_p) - inv(alpha_r)
    psi = half_pitch + _inv(PRESSURE_ANGLE) - _inv(np.arccos(np.clip(rb / radii, -1.0, 1.0)))
    psi = np.maximum(psi, 0.02 / teeth)  # never a pointed tip
    pts = []
    for k in range(teeth):
        c = 2 * math.pi * k / teeth
        flank_lo = [(rf, c - psi[0])] if rf < r_start else []  # radial flank down to the root circle
        up = [(r, c - p) for r, p in zip(radii, psi, strict=True)]
        down = [(r, c + p) for r, p in zip(radii[::-1], psi[::-1], strict=True)]
        flank_hi = [(rf, c + psi[0])] if rf < r_start else []
        pts += flank_lo + up + down + flank_hi
    return np.array([(r * math.cos(a), r * math.sin(a)) for r, a in pts])


def spur_gear(rng):
    """Involute spur gear with a bore (sometimes keyed), maybe a hub and a recessed web with holes
    (genus >= 1)."""
    z = int(rng.integers(8, 21))  # module >= 0.045: teeth and gaps >= 0.07 wide at the pitch circle
    ra = 0.5
    width = rng.uniform(0.1, 0.4)
    m = 2 * ra / (z + 2)
    rf = m * z / 2 - 1.25 * m
    bore = rng.uniform(0.1, 0.35) * rf + 0.03
    sec = polygon(involute_outline(z, ra)) - circle(bore)
    if rng.random() < 0.4:  # keyway notch in the bore
        kw = bore * rng.uniform(0.4, 0.6)
        sec = sec - rect(kw, bore, (0.0, bore * 0.9))
    solid = extrude(sec, width)
    rim = rf - 0.06  # keep a rim of >= 0.06 under the teeth
    hub_r = bore + rng.uniform(0.05, 0.1)
    parts, cut = [solid], []
    if rng.random() < 0.5 and hub_r < rim - 0.02:  # hub on one face
        hl = rng.uniform(0.05, 0.2)
        parts.append(cyl(hl + 0.01, hub_r, "z", (0.0, 0.0, width / 2 + hl / 2 - 0.005)))
    if width > 0.18 and rim - hub_r > 0.12 and rng.random() < 0.6:  # recessed web, lightening holes
        web = rng.uniform(0.06, 0.4 * width)
        depth = (width - web) / 2
        ring = circle(rim) - circle(hub_r)
        for s in (-1, 1):
            cut.append(extrude(ring, depth + 0.01, center=(0.0, 0.0, s * (width / 2 - depth / 2 + 0.005))))
        k = int(rng.integers(3, 7))
        rc = (rim + hub_r) / 2
        rl = min(0.35 * (rim - hub_r), 0.7 * rc * math.sin(math.pi / k))
        cut += [cyl(2 * width, rl, "z", (x, y, 0.0)) for x, y in ring_positions(k, rc, rng.uniform(0, math.pi))]
    out = difference(union(parts), cut)
    if len(parts) > 1:  # re-bore through the hub
        out = difference(out, [cyl(4 * width + 1.0, bore, "z")])
    return out


def ring_gear(rng):
    """Internal (ring) gear: a rim whose inside is an involute tooth space, sometimes with bolt holes
    through a wide rim or a flange (genus >= 1)."""
    z = int(rng.integers(10, 21))
    R = 0.5
    rim = rng.uniform(0.07, 0.15)
    width = rng.uniform(0.08, 0.3)
    # the tooth spaces of a ring gear have the shape of an external gear's teeth
    ra = R - rim
    sec = circle(R) - polygon(involute_outline(z, ra, backlash=-0.02 / z))
    solid = extrude(sec, width)
    if rim > 0.11 and rng.random() < 0.6:
        n = int(rng.integers(4, 9))
        pcd = R - rim / 2 + 0.01
        rb = min(0.3 * rim, 0.03 + 0.01 * rng.random())
        solid = difference(solid, [cyl(2 * width, rb, "z", (x, y, 0.0)) for x, y in ring_positions(n, pcd)])
    return solid


def gear_rack(rng):
    """Straight rack: a bar with trapezoidal (straight-flanked involute) teeth, sometimes mounting holes."""
    m = rng.uniform(0.04, 0.08)
    pitch = math.pi * m
    n = max(3, int(0.95 / pitch))
    length = n * pitch
    bar = rng.uniform(0.08, 0.2)
    width = rng.uniform(0.08, 0.3)
    tan = math.tan(PRESSURE_ANGLE)
    pts = [(-length / 2, -bar), (length / 2, -bar), (length / 2, 0.0)]
    for k in range(n - 1, -1, -1):  # right to left along the top: root, flank, tip, flank
        xc = -length / 2 + (k + 0.5) * pitch
        half_root = pitch / 4 + 1.25 * m * tan
        half_tip = pitch / 4 - m * tan
        pts += [(xc + half_root, 0.0), (xc + half_tip, 2.25 * m), (xc - half_tip, 2.25 * m), (xc - half_root, 0.0)]
    pts.append((-length / 2, 0.0))
    solid = profile_xz(polygon(pts), width)
    if bar > 0.12 and rng.random() < 0.6:  # holes through the bar's width
        r = span(rng, 0.03, min(0.045, bar / 4))
        xs = np.linspace(-length / 2 + 0.12, length / 2 - 0.12, int(rng.integers(2, 4)))
        solid = difference(solid, [cyl(2 * width, r, "y", (x, 0.0, -bar / 2)) for x in xs])
    return solid


BUILDERS = {"spur_gear": spur_gear, "ring_gear": ring_gear, "gear_rack": gear_rack}
