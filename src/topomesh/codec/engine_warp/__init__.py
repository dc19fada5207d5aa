"""The warp engine: the Morton layout in compiled warp kernels on the CPU (``engine="warp"``, and
``engine="auto"`` on the CPU where warp can compile CPU kernels).

``layout_morton`` has ``write`` and ``read`` (the same streams and grids as
``engine_numpy.layout_morton``) and launches the kernels of ``kernels_encode`` and
``kernels_decode``.
"""
