"""Registry of the CAD part families: name -> builder, in a fixed order (the class labels).

``build(name, rng)`` runs a family's builder and returns its solid as one connected piece, centred on
the origin with its longest side 1 (see ``primitives.normalized``). Builders only draw from ``rng``,
so a part is a pure function of the generator's state.
"""

from __future__ import annotations

from collections.abc import Callable

from topomesh.data.cad import blocks, brackets, composite, fasteners, gears, pipes, plates, profiles, rotational
from topomesh.data.cad.primitives import largest_component, normalized

FAMILIES: dict[str, Callable] = {
    **plates.BUILDERS,
    **brackets.BUILDERS,
    **rotational.BUILDERS,
    **fasteners.BUILDERS,
    **pipes.BUILDERS,
    **gears.BUILDERS,
    **blocks.BUILDERS,
    **profiles.BUILDERS,
    **composite.BUILDERS,
}

# families whose every part has at least one through hole (genus >= 1)
WITH_HOLES = frozenset({
    "plate_grid_holes", "plate_bolt_circle", "slotted_plate", "counterbored_block", "l_bracket", "u_bracket",
    "t_bracket", "gusset_bracket", "pillow_block", "flange", "pulley", "hex_nut", "pipe_tee", "pipe_elbow",
    "spur_gear", "ring_gear", "pocketed_housing",
})


def build(name: str, rng):
    """Part of family ``name`` drawn from ``rng`` (a ``numpy.random.Generator``): a manifold3d solid in
    one piece, centred, longest side 1."""
    if name not in FAMILIES:
        raise ValueError(f"unknown CAD part family {name!r}; choose from {list(FAMILIES)}")
    solid = largest_component(FAMILIES[name](rng))
    if solid.is_empty() or solid.volume() <= 0:
        raise RuntimeError(f"CAD family {name!r} built an empty solid")
    return normalized(solid)
