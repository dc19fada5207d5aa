"""Pipe fittings: tees and crosses, and elbows (a swept bend with straight legs), all hollow (genus >= 1)."""

from __future__ import annotations

from topomesh.data.cad.primitives import circle, cyl, difference, revolve, segments, union


def pipe_tee(rng):
    """Tee (or, one time in four, a cross) of thick-walled pipes with optional end collars (genus 2 or 3)."""
    R = rng.uniform(0.12, 0.25)
    Rb = R * rng.uniform(0.6, 1.0)
    t = rng.uniform(0.035, 0.07)
    lb = rng.uniform(0.25, 0.5)
    cross = rng.random() < 0.25
    collar = rng.random() < 0.5
    c, lc = rng.uniform(0.02, 0.05), rng.uniform(0.04, 0.1)
    outer = [cyl(1.0, R, "x")]
    inner = [cyl(1.2, R - t, "x")]
    for s in (1, -1) if cross else (1,):
        outer.append(cyl(lb, Rb, "z", (0.0, 0.0, s * lb / 2)))
        inner.append(cyl(lb + 0.1, Rb - t, "z", (0.0, 0.0, s * (lb + 0.1) / 2)))
        if collar:
            outer.append(cyl(lc, Rb + c, "z", (0.0, 0.0, s * (lb - lc / 2))))
    if collar:
        outer += [cyl(lc, R + c, "x", (s * (0.5 - lc / 2), 0.0, 0.0)) for s in (-1, 1)]
    return difference(union(outer), inner)


def pipe_elbow(rng):
    """Pipe bend of 45..180 degrees with straight legs and optional end collars (genus 1)."""
    R = rng.uniform(0.1, 0.2)
    t = rng.uniform(0.03, 0.06)
    bend = R * rng.uniform(1.8, 3.0)
    angle = float(rng.uniform(45.0, 180.0))
    legs = rng.uniform(0.0, 0.4, 2)
    collar = rng.random() < 0.5
    c, lc = rng.uniform(0.02, 0.04), rng.uniform(0.04, 0.08)
    segs = max(8, int(segments(bend) * angle / 360.0))  # revolve spreads its segments over the angle

    def leg(length, radius, end, extra=0.0):
        # along -y from the bend's start (end 0), or along the bend's direction from its far end (end 1)
        y0, y1 = (-length - extra, 1e-3 + extra) if end == 0 else (-1e-3 - extra, length + extra)
        c_ = cyl(y1 - y0, radius, "y", (bend, (y0 + y1) / 2, 0.0))
        return c_ if end == 0 else c_.rotate([0.0, 0.0, angle])

    outer = [revolve(circle(R, (bend, 0.0)), segs, angle)]
    inner = [revolve(circle(R - t, (bend, 0.0)), segs, angle)]
    for e in (0, 1):
        if legs[e] > 0.02:
            outer.append(leg(legs[e], R, e))
        inner.append(leg(legs[e], R - t, e, extra=0.05))
        if collar:
            end = legs[e] if legs[e] > 0.02 else 0.0
            y = (-end, -end + lc) if e == 0 else (end - lc, end)
            ring = cyl(lc, R + c, "y", (bend, (y[0] + y[1]) / 2, 0.0))
            outer.append(ring if e == 0 else ring.rotate([0.0, 0.0, angle]))
    return difference(union(outer), inner)


BUILDERS = {"pipe_tee": pipe_tee, "pipe_elbow": pipe_elbow}
