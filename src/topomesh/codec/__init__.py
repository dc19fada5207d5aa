"""The ``.dmc`` codec: compact, fast files for DMC records (``topomesh.geometry.dmc_grid.DMCGrid``).

    data = encode(grid, offset_bits=10)        # Morton order + octree/residual coding + zstd
    grid2 = decode(data)                        # CodecError on any invalid input
    info(data)                                  # header, counts and stream sizes

The lossless stage runs as compiled warp kernels on the CPU (``fast_morton``) and as tensor ops on
the GPU (``torch_morton_write`` / ``torch_morton_read``: ``engine="auto"`` picks them for a CUDA
grid and for ``decode(data, device="cuda")``); ``engine="numpy"`` runs the numpy reference. All
three write the same bytes and read back the same grid.

See ``dmc_file`` for what is kept exactly and ``container`` for the byte layout.
"""

from topomesh.codec.container import FORMAT_VERSION, MAGIC
from topomesh.codec.dmc_file import DEFAULT_MAX_VOXELS, DMCInfo, decode, encode, info, sort_by_key
from topomesh.codec.errors import CodecError

__all__ = ["DEFAULT_MAX_VOXELS", "FORMAT_VERSION", "MAGIC", "CodecError", "DMCInfo", "decode", "encode", "info",
           "sort_by_key"]
