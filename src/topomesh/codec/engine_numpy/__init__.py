"""The reference engine: the ``.dmc`` layouts in numpy on the CPU (``engine="numpy"``).

``records`` turns a grid into quantised per-voxel records and back; ``layout_packed`` and
``layout_morton`` write and read the two layouts' streams from them, with ``morton`` (codes),
``octree`` (coordinates), ``occupancy`` (corner cases per 2x2x2 block), ``quantize`` (rows,
prediction, residuals) and ``bitpack`` (bit, digit and nibble packing). The other engines must give
its bytes and grids exactly; they reuse its exception streams (``layout_packed.exception_streams``,
``read_exceptions``), a few rows coded on the host.
"""
