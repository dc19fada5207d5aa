"""Boolean compositions of the other families: unions (coaxial stacks and free assemblies) and
differences (a part with other parts or primitives cut out of it)."""

from __future__ import annotations

import numpy as np

from topomesh.data.cad import blocks, brackets, fasteners, gears, pipes, plates, profiles, rotational
from topomesh.data.cad.primitives import box, cyl, difference, largest_component, normalized, sphere, union

# parts built around the z axis: they stack coaxially
COAXIAL = {**rotational.BUILDERS, "spur_gear": gears.spur_gear, "ring_gear": gears.ring_gear,
           "hex_nut": fasteners.hex_nut, "hex_bolt": fasteners.hex_bolt}
ANY = {**plates.BUILDERS, **brackets.BUILDERS, **rotational.BUILDERS, **gears.BUILDERS, **fasteners.BUILDERS,
       **pipes.BUILDERS, **blocks.BUILDERS, **profiles.BUILDERS}
# solid-ish parts worth cutting into, and shapes that make recognisable cuts
BASES = {k: ANY[k] for k in ("chamfered_block", "filleted_block", "stepped_cylinder", "revolved_profile",
                             "extruded_profile", "plate_grid_holes", "keyed_shaft", "counterbored_block")}
CUTTERS = {k: ANY[k] for k in ("spur_gear", "hex_nut", "extruded_profile", "revolved_profile", "stepped_cylinder",
                               "hex_bolt", "filleted_block")}


def _pick(rng, table: dict):
    names = sorted(table)
    return table[names[int(rng.integers(len(names)))]]


def _quarter_turn(rng):
    """A random rotation by multiples of 90 degrees (assemblies keep their parts axis-aligned)."""
    return [90.0 * float(rng.integers(4)) for _ in range(3)]


def boolean_union(rng):
    """Union of 2..3 parts: a coaxial stack (shaft-like parts along one axis, overlapping) or a free
    assembly of any parts with quarter-turn rotations, placed so that they touch; only one connected
    piece is kept."""
    n = int(rng.integers(2, 4))
    if rng.random() < 0.5:
        parts, z = [], 0.0
        for _ in range(n):
            p = normalized(_pick(rng, COAXIAL)(rng), rng.uniform(0.4, 0.8))
            lo, hi = p.bounding_box()[2], p.bounding_box()[5]
            overlap = rng.uniform(0.15, 0.4) * (hi - lo)
            if parts:
                z += -lo - overlap
            parts.append(p.translate([0.0, 0.0, z]))
            z += hi
        spread = 0.0
    else:
        parts = [normalized(_pick(rng, ANY)(rng), rng.uniform(0.5, 0.9)).rotate(_quarter_turn(rng)) for _ in range(n)]
        spread = 0.35
    offsets = rng.uniform(-1.0, 1.0, (n, 3)) * spread
    for _ in range(4):  # pull the parts together until they form one piece
        out = union([p.translate(o.tolist()) for p, o in zip(parts, offsets, strict=True)])
        if len(out.decompose()) == 1:
            return out
        offsets = offsets * 0.5
    return largest_component(out)


def _cutter(rng, scale: float):
    kind = rng.integers(4)
    if kind == 0:
        return sphere(scale / 2)
    if kind == 1:
        return cyl(scale, scale * rng.uniform(0.15, 0.4), "xyz"[int(rng.integers(3))])
    if kind == 2:
        return box(rng.uniform(0.3, 1.0, 3) * scale).rotate(rng.uniform(0.0, 90.0, 3).tolist())
    return normalized(_pick(rng, CUTTERS)(rng), scale).rotate(_quarter_turn(rng))


def boolean_difference(rng):
    """A base part minus 1..3 cutters (primitives or other parts, scaled 0.25..0.6) placed across its
    surface; the largest remaining piece is kept."""
    base = normalized(_pick(rng, BASES)(rng))
    lo, hi = np.asarray(base.bounding_box()[:3]), np.asarray(base.bounding_box()[3:])
    vol = base.volume()
    out = base
    for _ in range(int(rng.integers(1, 4))):
        c = _cutter(rng, rng.uniform(0.25, 0.6))
        # centre on a random face of the bounding box, anywhere across it
        pos = lo + rng.uniform(0.15, 0.85, 3) * (hi - lo)
        a = int(rng.integers(3))
        pos[a] = lo[a] if rng.random() < 0.5 else hi[a]
        cand = largest_component(difference(out, [c.translate(pos.tolist())]))
        if cand.volume() > 0.4 * vol:  # never cut the part down to a sliver
            out = cand
    return out


BUILDERS = {"boolean_union": boolean_union, "boolean_difference": boolean_difference}
