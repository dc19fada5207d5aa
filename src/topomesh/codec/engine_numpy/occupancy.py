"""Corner occupancy coded once per 2x2x2 block (what the Morton layout stores for the corner cases).

The 8 voxels of an octree leaf block (same ``morton_code >> 3``) share corners: together they touch
at most the 27 points of a 3x3x3 lattice. Each of those points is *owned* by the first voxel of the
block (in slot order) that touches it; a voxel stores only the bits of the corners it owns, the
others are copied from their owners when decoding. On a surface this keeps ~4.5 of 8 bits a voxel.

The stored bytes (case with the non-owned bits cleared) are then grouped by context ``8 * block
mask + slot``, stably: voxels in the same position of the same block shape own the same corners and
see the surface in similar ways, so the byte compressor sees one distribution at a time (2.9 -> 1.9
bits a voxel with zstd on a remeshed mesh at res 256).
"""

from __future__ import annotations

import numpy as np

from topomesh.codec.errors import CodecError
from topomesh.codec.tables import occupancy_tables


def block_context(codes: np.ndarray) -> np.ndarray:
    """codes: (N,) sorted Morton codes. Returns (N,) int64 context ``8 * block_mask + slot``."""
    if codes.shape[0] == 0:
        return np.zeros(0, np.int64)
    parent = codes >> np.uint64(3)
    slot = (codes & np.uint64(7)).astype(np.int64)
    first = np.flatnonzero(np.concatenate(([True], parent[1:] != parent[:-1])))
    mask = np.bitwise_or.reduceat((1 << slot).astype(np.uint8), first)
    return np.repeat(mask.astype(np.int64) << 3, np.diff(np.append(first, codes.shape[0]))) | slot


def encode_occupancy(case: np.ndarray, context: np.ndarray) -> bytes:
    """case: (N,) uint8 corner cases of voxels in Morton order, context: (N,) their ``block_context``.
    Returns N bytes."""
    owned, _, _ = occupancy_tables()
    return (case & owned[context])[np.argsort(context.astype(np.uint16), kind="stable")].tobytes()


def decode_occupancy(data: bytes, context: np.ndarray) -> np.ndarray:
    """Inverse of ``encode_occupancy``: (N,) uint8 corner cases; CodecError on bits that a voxel does
    not own.

    A voxel's other corners come from the earlier voxels of its block, which sit just before it in
    Morton order: one vectorised pass per lag 1..7 copies the corners shared with the voxel ``lag``
    places back (only owners hold those bits, so the others contribute nothing)."""
    n = context.shape[0]
    if len(data) != n:
        raise CodecError(f"occupancy stream has {len(data)} bytes for {n} voxels")
    owned, rank, transfer = occupancy_tables()
    stored = np.empty(n, dtype=np.uint8)
    stored[np.argsort(context.astype(np.uint16), kind="stable")] = np.frombuffer(data, dtype=np.uint8)
    if bool((stored & ~owned[context]).any()):
        raise CodecError("occupancy bits stored for corners that another voxel of the block owns")
    slot = context & 7
    voxel_rank = rank[context]
    case = stored.copy()
    idx = np.flatnonzero(voxel_rank >= 1)
    for lag in range(1, 8):
        if idx.shape[0] == 0:
            break
        src = idx - lag
        case[idx] |= transfer[slot[src], slot[idx], stored[src]]
        idx = idx[voxel_rank[idx] > lag]
    return case


def pack_bytes_as_bits(bits: np.ndarray) -> np.ndarray:
    """(N, 8) uint8 or bool of 0/1 -> (N,) uint8 with column j at bit j: each row read as one
    little-endian 64-bit word, whose 8 low bits a multiply gathers into the top byte."""
    words = np.ascontiguousarray(bits).view("<u8").reshape(bits.shape[0])
    return ((words * np.uint64(0x0102040810204080)) >> np.uint64(56)).astype(np.uint8)
