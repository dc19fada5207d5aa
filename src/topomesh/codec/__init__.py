"""The ``.dmc`` codec: compact, fast files for DMC records (``topomesh.geometry.dmc_grid.DMCGrid``).

    data = encode(grid, offset_bits=10)        # Morton order + octree/residual coding + zstd
    grid2 = decode(data)                        # CodecError on any invalid input
    grid3 = decode(data, device="cuda")         # built on the GPU by the torch engine
    info(data)                                  # header, counts and stream sizes

The format is defined once, at this level: ``container`` (header, stream table, compressors),
``tables`` (the lookup tables and constants every engine uses), ``grid_fields`` (the checks of a
grid that every engine runs first) and ``dmc_file`` (``encode``, ``decode``, ``info`` and the
choice of engine). Three engines implement it; all write the same bytes and read back the same grid
(the tests hold the other two to the reference):

    engine_numpy  the reference, numpy on the CPU. Runs for ``engine="numpy"``; always for the packed
                  layout (``lossless_stage=False``) and for empty grids; under ``engine="auto"``
                  where warp cannot compile CPU kernels.
    engine_warp   compiled warp kernels on the CPU, the Morton layout only. ``engine="auto"`` picks it
                  for a grid on the CPU and for a decode onto the CPU (float64 vertices and grids over
                  ``engine_warp.layout_morton.MAX_VOXELS`` voxels take the reference).
    engine_torch  tensor ops on the grid's device, the Morton layout only: the engine for grids that
                  live on a GPU. ``engine="auto"`` picks it to encode a CUDA grid and for
                  ``decode(data, device="cuda")``, so that only the streams cross between host and
                  GPU; on the CPU it runs only when asked for (``engine="torch"``).

The compressor (zstd, zlib, lzma) always runs on the host. See ``dmc_file`` for what is kept exactly
and ``container`` for the byte layout.
"""

from topomesh.codec.container import FORMAT_VERSION, MAGIC
from topomesh.codec.dmc_file import DEFAULT_MAX_VOXELS, DMCInfo, decode, encode, info, sort_by_key
from topomesh.codec.errors import CodecError

__all__ = ["DEFAULT_MAX_VOXELS", "FORMAT_VERSION", "MAGIC", "CodecError", "DMCInfo", "decode", "encode", "info",
           "sort_by_key"]
