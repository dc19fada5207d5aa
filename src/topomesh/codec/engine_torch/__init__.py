"""The torch engine: the Morton layout as whole-tensor ops on the grid's device (``engine="torch"``,
and ``engine="auto"`` for a CUDA grid or ``decode(data, device="cuda")``): the engine for grids
that live on a GPU.

``layout_morton_write.write`` and ``layout_morton_read.read`` give the streams and grids of
``engine_numpy.layout_morton`` exactly; the compressor still runs on the host.
"""
