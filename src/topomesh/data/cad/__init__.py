"""Procedural CAD part families (manifold3d solids), registered in ``families``.

One module per group: ``plates`` (hole grids, bolt circles, slots, counterbores, ribs), ``brackets``
(L / U / T / gusseted brackets, pillow blocks), ``rotational`` (flanges, keyed shafts, stepped
cylinders, pulleys, revolved profiles), ``fasteners`` (nuts, bolts), ``pipes`` (tees, elbows),
``gears`` (involute spur and ring gears, racks), ``blocks`` (chamfered and filleted blocks, pocketed
housings, thin-walled shells), ``profiles`` (random and structural extrusions) and ``composite``
(boolean unions and differences of the others). ``primitives`` holds the shared solids and 2D
sections. manifold3d is imported on first use.
"""

from topomesh.data.cad.families import FAMILIES, WITH_HOLES, build

__all__ = ["FAMILIES", "WITH_HOLES", "build"]
