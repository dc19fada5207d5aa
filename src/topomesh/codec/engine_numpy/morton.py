"""Morton (Z-order) codes of voxel coordinates, up to 21 bits per axis.

The code interleaves the bits of ``(x, y, z)`` with x the most significant of each triple, so that
``code >> 3`` is the voxel's parent in an octree and ``code & 7 = 4*bx + 2*by + bz`` its child slot.
"""

from __future__ import annotations

import numpy as np

from topomesh.codec.tables import spread_table

MAX_AXIS_BITS = 21
_EVERY_THIRD_BIT = 0x1249249249249249
_COMPACT = (  # (shift, mask) steps that move bit 3*i of a code back to bit i
    (2, 0x10C30C30C30C30C3),
    (4, 0x100F00F00F00F00F),
    (8, 0x001F0000FF0000FF),
    (16, 0x001F00000000FFFF),
    (32, (1 << MAX_AXIS_BITS) - 1),
)
_LUT_BITS = 11


def _compact(v: np.ndarray) -> np.ndarray:
    v = v & np.uint64(_EVERY_THIRD_BIT)
    for shift, mask in _COMPACT:
        v = (v ^ (v >> np.uint64(shift))) & np.uint64(mask)
    return v


def _spread(v: np.ndarray) -> np.ndarray:
    """Bit i of each integer (< 2**21) moved to bit 3*i, by two lookups in ``tables.spread_table``."""
    lut = spread_table(_LUT_BITS)
    v = v.astype(np.int64, copy=False)
    low = lut[v & ((1 << _LUT_BITS) - 1)]
    if int(v.max(initial=0)) < 1 << _LUT_BITS:
        return low
    return low | (lut[(v >> _LUT_BITS) & ((1 << (MAX_AXIS_BITS - _LUT_BITS)) - 1)] << np.uint64(3 * _LUT_BITS))


def morton_encode(coords: np.ndarray) -> np.ndarray:
    """coords: (N, 3) non-negative integers < 2**21. Returns (N,) uint64 codes."""
    return (_spread(coords[:, 0]) << np.uint64(2)) | (_spread(coords[:, 1]) << np.uint64(1)) | _spread(coords[:, 2])


def morton_decode(codes: np.ndarray) -> np.ndarray:
    """Inverse of ``morton_encode``: codes (N,) uint64 -> (N, 3) int64."""
    codes = codes.astype(np.uint64, copy=False)
    out = np.empty((codes.shape[0], 3), dtype=np.int64)
    for axis in range(3):
        out[:, axis] = _compact(codes >> np.uint64(2 - axis))
    return out
