"""The tables and constants that define the ``.dmc`` streams, shared by the three engines.

``engine_numpy`` (the reference), ``engine_warp`` and ``engine_torch`` each turn these into arrays
of their own kind, and none derives them another way: that is what keeps their bytes identical.

    quantisation     MAX_OFFSET_BITS, MAX_LEVELS; ``dequantise``: the vertex offset every decoder returns
    rows, prediction ROWS_PER_CASE, CORNER0_CROSSING, PREDICTED_OFFSET, ``predicted_table`` (see
                     ``engine_numpy.quantize``)
    contexts         NUM_ROW_CONTEXTS (4 case + group), NUM_BLOCK_CONTEXTS (8 block mask + slot)
    coordinates      ``spread_table`` (Morton codes by lookup), ``octree_levels``, POPCOUNT
    corner cases     ``occupancy_tables``: the corners each voxel of a 2x2x2 block owns (see
                     ``engine_numpy.occupancy``)
    offsets stream   ``digits_per_byte``, ``digit_table``; the nibble code: NIBBLE_ESCAPE, NIBBLE_LEVELS,
                     MAX_NIBBLE_LEVELS, ``nibble_coded``
"""

from __future__ import annotations

import functools

import numpy as np

from topomesh.geometry import dmc_tables as T

MAX_OFFSET_BITS = 16
MAX_LEVELS = 1 << MAX_OFFSET_BITS
NUM_ROW_CONTEXTS = 4 * 256  # row context 4 case + group (a voxel has at most 4 rows)
NUM_BLOCK_CONTEXTS = 8 * 256  # block context 8 block mask + slot
POPCOUNT = np.array([bin(i).count("1") for i in range(256)], dtype=np.int64)  # (256,) set bits of a byte


def _row_tables() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rows = T.NUM_GROUPS.max(axis=1).astype(np.int64)  # (256,)
    mid = T.CUBE_CORNERS[T.EDGE_CORNERS].mean(axis=1)  # (12, 3) edge midpoints
    pred = np.full((256, T.MAX_GROUPS, 3), 0.5)
    for case in range(256):
        crossing = T.EDGE_GROUP[case, 0] >= 0
        if crossing.any():
            pred[case, :] = mid[crossing].mean(axis=0)
        for g in range(T.NUM_GROUPS[case, 0]):
            pred[case, g] = mid[T.EDGE_GROUP[case, 0] == g].mean(axis=0)
    occ = (np.arange(256)[:, None] >> np.arange(8)) & 1
    corner0_edges = occ[:, [1, 2, 4]] != occ[:, [0]]  # (256, 3) edges 0, 4, 8: along x, y, z from corner 0
    return rows, pred, corner0_edges


# ROWS_PER_CASE (256,) int64: rows stored for a corner case; PREDICTED_OFFSET (256, 4, 3) float64: the
# centroid of the crossing edges' midpoints of each group; CORNER0_CROSSING (256, 3) bool: which corner-0
# edges (x, y, z) cross the surface, the only ones whose split bits are stored
ROWS_PER_CASE, PREDICTED_OFFSET, CORNER0_CROSSING = _row_tables()


@functools.cache
def predicted_table(levels: int) -> np.ndarray:
    """(256, 4, 3) int32: ``PREDICTED_OFFSET`` quantised to ``levels`` levels (shared: do not modify)."""
    return np.minimum(np.floor(PREDICTED_OFFSET * levels), levels - 1).astype(np.int32)


def dequantise(q: np.ndarray, levels: int) -> np.ndarray:
    """Cell-centred float32 value (q + 0.5) / levels of quantised offsets q (any shape), rounded once
    from float64: the offsets every engine decodes to."""
    return ((q.astype(np.float64) + 0.5) * (1.0 / levels)).astype(np.float32)


@functools.cache
def spread_table(bits: int) -> np.ndarray:
    """(2**bits,) uint64: bit i of each ``bits``-bit integer moved to bit 3 i (a Morton code is three
    of these, x shifted by 2, y by 1; shared: do not modify)."""
    v = np.arange(1 << bits, dtype=np.uint64)
    out = np.zeros(1 << bits, dtype=np.uint64)
    for bit in range(bits):
        out |= ((v >> np.uint64(bit)) & np.uint64(1)) << np.uint64(3 * bit)
    return out


def octree_levels(res: int) -> int:
    """Bits per axis (octree depth) needed for coordinates in [0, res)."""
    return max(1, (res - 1).bit_length())


@functools.cache
def occupancy_tables() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """OWNED (2048,) uint8: the corners a voxel owns, by context ``8 * block_mask + slot``;
    RANK (2048,) int64: its index among the block's voxels; TRANSFER (8, 8, 256) uint8: the bits of
    slot s's corners read from the case byte of slot t, for the corners the two share (shared: do not
    modify)."""
    corner = np.array([[c & 1, (c >> 1) & 1, (c >> 2) & 1] for c in range(8)])  # dmc_tables numbering
    slot = np.array([[(s >> 2) & 1, (s >> 1) & 1, s & 1] for s in range(8)])  # Morton: x most significant
    point_id = (slot[:, None, :] + corner[None, :, :]) @ np.array([9, 3, 1])  # (8, 8) in the 3x3x3 lattice
    owned = np.zeros(NUM_BLOCK_CONTEXTS, dtype=np.uint8)
    rank = np.zeros(NUM_BLOCK_CONTEXTS, dtype=np.int64)
    for m in range(1, 256):
        present = [s for s in range(8) if (m >> s) & 1]
        seen: set[int] = set()
        for i, s in enumerate(present):
            rank[8 * m + s] = i
            for c in range(8):
                if int(point_id[s, c]) not in seen:
                    seen.add(int(point_id[s, c]))
                    owned[8 * m + s] |= 1 << c
    byte = np.arange(256)
    transfer = np.zeros((8, 8, 256), dtype=np.uint8)
    for t in range(8):
        for s in range(8):
            for c in range(8):
                hit = np.flatnonzero(point_id[t] == point_id[s, c])
                if hit.size:
                    transfer[t, s] |= (((byte >> hit[0]) & 1) << c).astype(np.uint8)
    return owned, rank, transfer


def digits_per_byte(levels: int) -> int:
    """How many base-``levels`` digits fit in one byte (1 when levels > 16 cannot pair)."""
    k = 1
    while levels ** (k + 1) <= 256:
        k += 1
    return k


@functools.cache
def digit_table(levels: int) -> tuple[np.ndarray, int]:
    """(256, k) uint8 digits of every byte value, first digit most significant, and the number of
    valid symbols levels**k (shared: do not modify)."""
    k = digits_per_byte(levels)
    sym = np.arange(256)
    return ((sym[:, None] // levels ** np.arange(k - 1, -1, -1)) % levels).astype(np.uint8), levels**k


NIBBLE_ESCAPE = 15
NIBBLE_LEVELS = (17, 48)  # the levels the writers nibble-code (``container.FLAG_NIBBLE_RESIDUALS``)
MAX_NIBBLE_LEVELS = 256  # the reader accepts the coding for any one-byte level above 16


def nibble_coded(levels: int) -> bool:
    """Whether writers nibble-code residuals of ``levels`` levels: too many for two digits a byte, few
    enough that most folded residuals are below 15 (at 17-48 levels, 95-99.9% of them on a remeshed
    surface: half the bytes for zstd to read, and 10-15% smaller after it)."""
    return NIBBLE_LEVELS[0] <= levels <= NIBBLE_LEVELS[1]
