"""Building blocks for the CAD part families: solids, 2D profiles and booleans on manifold3d.

manifold3d is imported on first use (``m3()``), so importing the families costs nothing. Lengths are
in the builder's own frame (parts are about one unit across; ``families.build`` rescales them).
Axes are named ``"x" | "y" | "z"``; a solid built along z is turned onto another axis by ``along``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


def m3():
    import manifold3d

    return manifold3d


def segments(radius: float) -> int:
    """Circle segments for a radius (about one every 0.03 units, 24..72, a multiple of 4 so that
    circles keep their axis-aligned extremes)."""
    return int(min(72, max(24, 4 * math.ceil(radius * 210 / 4))))


def along(solid, axis: str):
    """A solid built along +z turned so that +z points along +axis (rotations about the origin)."""
    if axis == "z":
        return solid
    if axis == "x":
        return solid.rotate([0.0, 90.0, 0.0])
    if axis == "y":
        return solid.rotate([-90.0, 0.0, 0.0])
    raise ValueError(f"axis must be x, y or z, got {axis!r}")


def box(size: Sequence[float], center: Sequence[float] = (0.0, 0.0, 0.0)):
    """Axis-aligned box of size (sx, sy, sz) centred at ``center``."""
    return m3().Manifold.cube([float(s) for s in size], center=True).translate([float(c) for c in center])


def cyl(height: float, radius: float, axis: str = "z", center: Sequence[float] = (0.0, 0.0, 0.0),
        radius_top: float | None = None, segs: int | None = None):
    """Cylinder (a cone frustum when ``radius_top`` is given) centred at ``center`` along ``axis``."""
    top = float(radius if radius_top is None else radius_top)
    c = m3().Manifold.cylinder(float(height), float(radius), top, segs or segments(max(radius, top)), center=True)
    return along(c, axis).translate([float(v) for v in center])


def sphere(radius: float, center: Sequence[float] = (0.0, 0.0, 0.0)):
    return m3().Manifold.sphere(float(radius), segments(radius)).translate([float(v) for v in center])


def union(parts):
    """Boolean union of a list of solids."""
    parts = list(parts)
    return parts[0] if len(parts) == 1 else m3().Manifold.batch_boolean(parts, m3().OpType.Add)


def difference(base, cutters):
    """``base`` minus every solid in ``cutters``."""
    cutters = list(cutters)
    return base if not cutters else m3().Manifold.batch_boolean([base, *cutters], m3().OpType.Subtract)


def polygon(points) -> object:
    """CrossSection of one simple polygon, points (N, 2) in either winding."""
    p = np.asarray(points, dtype=np.float64)
    if _signed_area(p) < 0:
        p = p[::-1]
    return m3().CrossSection([p], m3().FillRule.Positive)


def _signed_area(p: np.ndarray) -> float:
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def circle(radius: float, center: Sequence[float] = (0.0, 0.0), segs: int | None = None):
    return m3().CrossSection.circle(float(radius), segs or segments(radius)).translate([float(c) for c in center])


def rect(w: float, h: float, center: Sequence[float] = (0.0, 0.0)):
    return m3().CrossSection.square([float(w), float(h)], center=True).translate([float(c) for c in center])


def rounded_rect(w: float, h: float, radii: Sequence[float] | float, center: Sequence[float] = (0.0, 0.0)):
    """Rectangle w x h whose corners (in order +x+y, -x+y, -x-y, +x-y) are rounded with ``radii``
    (each clipped to half the shorter side; 0 keeps the corner sharp)."""
    r = np.broadcast_to(np.asarray(radii, dtype=np.float64), (4,))
    r = np.clip(r, 0.0, 0.5 * min(w, h) * 0.999)
    pts = []
    for (sx, sy), rc, a0 in zip(((1, 1), (-1, 1), (-1, -1), (1, -1)), r, (0.0, 90.0, 180.0, 270.0), strict=True):
        cx, cy = sx * (w / 2 - rc), sy * (h / 2 - rc)
        if rc <= 1e-9:
            pts.append((sx * w / 2, sy * h / 2))
            continue
        n = max(2, segments(rc) // 4)
        for t in np.radians(np.linspace(a0, a0 + 90.0, n + 1)):
            pts.append((cx + rc * math.cos(t), cy + rc * math.sin(t)))
    return polygon(pts).translate([float(c) for c in center])


def stadium(length: float, width: float, center: Sequence[float] = (0.0, 0.0), angle: float = 0.0):
    """Slot outline: two half-circles of diameter ``width`` whose centres are ``length`` apart, along x
    rotated by ``angle`` degrees."""
    r = width / 2
    s = m3().CrossSection.batch_hull([circle(r, (-length / 2, 0.0)), circle(r, (length / 2, 0.0))])
    return s.rotate(float(angle)).translate([float(c) for c in center])


def extrude(section, height: float, axis: str = "z", center: Sequence[float] = (0.0, 0.0, 0.0),
            scale_top: Sequence[float] = (1.0, 1.0)):
    """A 2D section extruded to ``height`` along +z, centred on its mid-height, turned onto ``axis`` and
    moved to ``center`` (a draft when ``scale_top`` differs from 1)."""
    s = m3().Manifold.extrude(section, float(height), 0, 0.0, [float(v) for v in scale_top])
    return along(s.translate([0.0, 0.0, -float(height) / 2]), axis).translate([float(c) for c in center])


def revolve(section, segs: int = 64, degrees: float = 360.0):
    """Revolve a profile in the (r, z) half-plane (section x = r >= 0, y = z) about the z axis."""
    return m3().Manifold.revolve(section, int(segs), float(degrees))


def ring_positions(n: int, radius: float, phase: float = 0.0) -> np.ndarray:
    """(n, 2) points evenly on a circle."""
    t = phase + 2 * np.pi * np.arange(n) / n
    return np.stack((radius * np.cos(t), radius * np.sin(t)), axis=1)


def grid_positions(nx: int, ny: int, sx: float, sy: float) -> np.ndarray:
    """(nx * ny, 2) points of an nx x ny grid spanning sx x sy, centred on the origin."""
    xs = np.linspace(-sx / 2, sx / 2, nx) if nx > 1 else np.zeros(1)
    ys = np.linspace(-sy / 2, sy / 2, ny) if ny > 1 else np.zeros(1)
    return np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1).reshape(-1, 2)


def holes(points, radius: float, height: float, axis: str = "z", offset: float = 0.0) -> list:
    """Cylinders of ``radius`` through 2D ``points`` (in the plane across ``axis``), ``height`` long,
    centred at ``offset`` along the axis."""
    out = []
    for a, b in np.asarray(points, dtype=np.float64).reshape(-1, 2):
        c = {"z": (a, b, offset), "x": (offset, a, b), "y": (a, offset, b)}[axis]
        out.append(cyl(height, radius, axis, c))
    return out


def profile_xz(section, width: float, center: Sequence[float] = (0.0, 0.0, 0.0)):
    """A 2D section drawn in the (x, z) plane (section y = world z) extruded ``width`` along y,
    centred on y = 0, moved to ``center``."""
    s = m3().Manifold.extrude(section, float(width)).translate([0.0, 0.0, -float(width) / 2])
    return s.rotate([90.0, 0.0, 0.0]).translate([float(c) for c in center])


def inner_fillet(corner: Sequence[float], radius: float, sx: float, sy: float):
    """2D fillet filling the concave corner at ``corner`` whose two legs run towards signs (sx, sy):
    the square of side ``radius`` there minus the circle tangent to both legs."""
    cx, cy = float(corner[0]), float(corner[1])
    d = 0.01 * radius + 1e-3  # overlap the legs so that the union has no touching edges
    sq = rect(radius + d, radius + d, (cx + sx * (radius - d) / 2, cy + sy * (radius - d) / 2))
    return sq - circle(radius, (cx + sx * radius, cy + sy * radius))


def span(rng, lo: float, hi: float) -> float:
    """Uniform in [lo, hi] for bounds computed from other draws; the midpoint when they cross (one draw
    either way, so the stream of later draws does not depend on it)."""
    u = rng.random()
    return lo + u * (hi - lo) if hi > lo else 0.5 * (lo + hi)


def largest_component(solid):
    """The connected piece of largest volume (booleans can leave a solid in several pieces)."""
    pieces = solid.decompose()
    if len(pieces) <= 1:
        return solid
    return max(pieces, key=lambda p: p.volume())


def normalized(solid, size: float = 1.0):
    """The solid moved so that its bounding box is centred on the origin and scaled (uniformly) so that
    its longest side is ``size``."""
    lo, hi = np.asarray(solid.bounding_box()[:3]), np.asarray(solid.bounding_box()[3:])
    extent = float((hi - lo).max())
    if not np.isfinite(extent) or extent <= 0:
        raise ValueError("cannot normalise an empty solid")
    return solid.translate((-(lo + hi) / 2).tolist()).scale([size / extent] * 3)
