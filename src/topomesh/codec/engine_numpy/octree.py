"""Lossless coding of a set of voxels as octree child masks (what the lossless stage stores for coordinates).

A set of unique Morton codes at ``levels`` bits per axis is the leaf level of an octree. Level by
level from the root, each occupied node writes one byte whose bit ``s`` says whether child slot ``s``
(see ``morton``) is occupied; the children of the nodes of one level are the nodes of the next, in
Morton order. A surface of N voxels costs about N/3 bytes before entropy coding, against 30 bits a
voxel for raw coordinates at res 1024, and decoding gives the voxels back sorted in Morton order.
"""

from __future__ import annotations

import numpy as np

from topomesh.codec.errors import CodecError
from topomesh.codec.tables import POPCOUNT

_ONE = np.uint64(1)


def encode_octree(codes: np.ndarray, levels: int) -> np.ndarray:
    """codes: (N,) uint64 strictly increasing Morton codes of ``levels`` bits per axis.
    Returns (M,) uint8 child masks, root first, each level in Morton order."""
    per_level = []
    cur = codes
    for _ in range(levels):
        if cur.shape[0] == 0:
            break
        parent = cur >> np.uint64(3)
        first = np.flatnonzero(np.concatenate(([True], parent[1:] != parent[:-1])))
        slot_bits = (_ONE << (cur & np.uint64(7))).astype(np.uint8)
        per_level.append(np.bitwise_or.reduceat(slot_bits, first))
        cur = parent[first]
    return np.concatenate(per_level[::-1]) if per_level else np.zeros(0, dtype=np.uint8)


def decode_octree(masks: np.ndarray, levels: int, num_leaves: int) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of ``encode_octree``: masks (M,) uint8 -> the leaves in Morton order, as coordinates
    (num_leaves, 3) int64 and their block context ``8 * parent_mask + slot`` (num_leaves,) int64 (see
    ``occupancy``), both built level by level (no Morton code to untangle).

    CodecError if the masks do not describe exactly ``num_leaves`` leaves in exactly M bytes; no level
    is expanded before its size has been checked against ``num_leaves``.
    """
    if num_leaves == 0:
        if masks.shape[0]:
            raise CodecError(f"octree stream has {masks.shape[0]} bytes for an empty grid")
        return np.zeros((0, 3), dtype=np.int64), np.zeros(0, dtype=np.int64)
    xyz = np.zeros((3, 1), dtype=np.int32)
    axis_shift = np.array([[2], [1], [0]], dtype=np.int32)
    pos = 0
    level_masks = masks[:0]
    node = slot = np.zeros(0, dtype=np.int64)
    for level in range(levels):
        n = xyz.shape[1]
        level_masks = masks[pos:pos + n]
        if level_masks.shape[0] != n:
            raise CodecError(f"octree stream ends at level {level}: needs {pos + n} bytes, has {masks.shape[0]}")
        if not level_masks.all():
            raise CodecError(f"octree node without children at level {level}")
        pos += n
        children = int(POPCOUNT[level_masks].sum())
        if children > num_leaves:
            raise CodecError(f"octree level {level + 1} has {children} nodes, more than the {num_leaves} voxels")
        node, slot = np.nonzero(np.unpackbits(level_masks[:, None], axis=1, bitorder="little"))
        xyz = (xyz[:, node] << 1) | ((slot.astype(np.int32) >> axis_shift) & 1)
    if pos != masks.shape[0]:
        raise CodecError(f"octree stream has {masks.shape[0] - pos} trailing byte(s)")
    if xyz.shape[1] != num_leaves:
        raise CodecError(f"octree describes {xyz.shape[1]} voxels, the header says {num_leaves}")
    context = (level_masks[node].astype(np.int64) << 3) | slot
    return np.ascontiguousarray(xyz.T, dtype=np.int64), context
