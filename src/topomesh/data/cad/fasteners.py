"""Fasteners: hex nuts (plain, flanged, castellated) and bolts (hex head or socket head, ringed threads)."""

from __future__ import annotations

import numpy as np

from topomesh.data.cad.primitives import (
    box,
    circle,
    cyl,
    difference,
    extrude,
    polygon,
    revolve,
    segments,
    union,
)

_COS30 = float(np.cos(np.radians(30.0)))


def _chamfered_hex(R: float, h: float):
    """Hex prism (circumradius R, height h, centred) whose corners are turned off at 30 degrees on the
    top and bottom faces, as on a real nut: the prism intersected with a double-coned disc."""
    hexagon = extrude(circle(R, segs=6), h)
    rf = R * _COS30 * 0.97  # the chamfer starts just inside the flats
    ro = R * 1.05  # clear of the corners, so no surface of the cone body grazes the prism
    rise = (ro - rf) * np.tan(np.radians(30.0))
    pts = [(0.0, -h / 2), (rf, -h / 2), (ro, -h / 2 + rise), (ro, h / 2 - rise), (rf, h / 2), (0.0, h / 2)]
    return hexagon ^ revolve(polygon(pts), 48)


def hex_nut(rng):
    """Hex nut with a chamfered top and bottom, sometimes a washer flange or castle slots (genus 1)."""
    R = 0.5
    h = R * rng.uniform(0.5, 1.2)
    bore = R * _COS30 * rng.uniform(0.45, 0.62)
    style = rng.integers(3)
    parts = [_chamfered_hex(R, h)]
    zmin = -h / 2
    if style == 1:  # washer face
        fh = rng.uniform(0.05, 0.1)
        parts.append(cyl(fh + 0.01, R * rng.uniform(1.0, 1.15), "z", (0.0, 0.0, -h / 2 - fh / 2 + 0.005)))
        zmin -= fh
    solid = union(parts)
    cut = [cyl(4 * h, bore, "z", (0.0, 0.0, 0.0))]
    if style == 2:  # castle slots across the top
        sw, sd = rng.uniform(0.08, 0.14), h * rng.uniform(0.25, 0.4)
        for a in (0.0, 60.0, 120.0):
            cut.append(box((2.5 * R, sw, 2 * sd), (0.0, 0.0, h / 2)).rotate([0.0, 0.0, a]))
    out = difference(solid, cut)
    return out.translate([0.0, 0.0, -(zmin + h / 2) / 2])


def _thread_profile(rs: float, z0: float, z1: float, pitch: float, depth: float, chamfer: float):
    """(r, z) profile of a shank from z0 up to z1 with ringed V threads of ``pitch`` cut ``depth`` deep,
    the free end (z0) chamfered."""
    n = max(1, int((z1 - z0 - chamfer) / pitch))
    pts = [(0.0, z0), (rs - chamfer, z0), (rs, z0 + chamfer)]
    zt = z0 + chamfer
    for _ in range(n):  # a crest flat, then the V
        pts += [(rs, zt + 0.15 * pitch), (rs - depth, zt + 0.5 * pitch), (rs, zt + 0.85 * pitch)]
        zt += pitch
    pts += [(rs, z1), (0.0, z1)]
    return polygon(pts)


def hex_bolt(rng):
    """Bolt: hex head (chamfered, sometimes with a washer face) or socket cap head, a plain shank and a
    ringed thread with a chamfered tip (genus 0)."""
    Rh = rng.uniform(0.12, 0.22)
    hh = Rh * rng.uniform(0.55, 0.9)
    rs = Rh * _COS30 * rng.uniform(0.5, 0.65)
    length = 1.0 - hh
    thread = length * rng.uniform(0.4, 1.0)
    pitch = max(0.05, rs * rng.uniform(0.4, 0.6))
    depth = min(0.3 * pitch, 0.25 * rs)
    shank = revolve(_thread_profile(rs, -length, -length + thread, pitch, depth, 0.12 * rs), segments(rs))
    plain = length - thread + 0.02  # unthreaded shank, overlapping the thread and the head by 0.01
    parts = [shank, cyl(plain, rs, "z", (0.0, 0.0, -(length - thread) / 2))]
    if rng.random() < 0.6:
        parts.append(_chamfered_hex(Rh, hh).translate([0.0, 0.0, hh / 2 - 0.002]))
        if rng.random() < 0.5:
            parts.append(cyl(0.04, Rh * 0.95, "z", (0.0, 0.0, -0.005)))  # washer face, 0.023 proud
        return union(parts)
    rc = Rh * 0.85  # socket head cap screw: round head with a hex socket
    head = revolve(polygon([(0.0, -0.002), (rc, -0.002), (rc, hh - 0.15 * rc), (0.85 * rc, hh), (0.0, hh)]), 48)
    socket = extrude(circle(rc * rng.uniform(0.45, 0.6), segs=6), 1.2 * hh, center=(0.0, 0.0, hh))
    return difference(union([*parts, head]), [socket])


BUILDERS = {"hex_nut": hex_nut, "hex_bolt": hex_bolt}
