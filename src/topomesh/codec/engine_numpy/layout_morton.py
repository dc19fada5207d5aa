"""Layout 1, ``morton``: voxels sorted in Morton order, each stream transformed for a byte compressor.

Streams (then each compressed separately by the container's compressor):
    octree             coordinates as octree child masks (``octree``), about N/3 bytes
    occupancy          N bytes: each voxel's corner case with only the corners it owns in its 2x2x2
                       block, grouped by block context (``occupancy``); with FLAG_RAW_OCCUPANCY (a
                       grid whose voxels disagree on a shared corner, which DMCGrid.validate
                       rejects) the whole cases in Morton order, so that even such a grid comes back
                       exactly
    split              the split bits of the corner-0 edges that cross the surface (the only ones a
                       mesh uses), packed 8 to a byte; with FLAG_ALL_SPLIT_BITS, all 3 bits of every
                       voxel, one byte each (used when some non-crossing edge has its bit set)
    offsets            R - E rows of zig-zag residuals against the case prediction (``quantize``),
                       grouped by context (the row's case and group, stable, so Morton order within a
                       context: the compressor then sees one residual distribution at a time),
                       component-major; with L <= 16 levels, k = floor(log_L 256) consecutive values
                       share one byte (``bitpack.pack_digits``); with 17 <= L <= 48
                       (FLAG_NIBBLE_RESIDUALS) 4-bit codes, 15 escaping to a byte
                       (``bitpack.pack_nibbles``); else 1 (L <= 256) or 2 byte planes
    exception_rows, exception_offsets  as in ``layout_packed``

Decoding gives the voxels in Morton order, whatever order they were encoded in.
"""

from __future__ import annotations

import numpy as np

from topomesh.codec.container import FLAG_ALL_SPLIT_BITS, FLAG_NIBBLE_RESIDUALS, FLAG_RAW_OCCUPANCY
from topomesh.codec.engine_numpy import bitpack as P
from topomesh.codec.engine_numpy import quantize as Q
from topomesh.codec.engine_numpy.layout_packed import read_exceptions, write_exceptions
from topomesh.codec.engine_numpy.occupancy import block_context, decode_occupancy, encode_occupancy
from topomesh.codec.engine_numpy.octree import decode_octree, encode_octree
from topomesh.codec.engine_numpy.records import VoxelRecords, pack_split_bits
from topomesh.codec.errors import CodecError
from topomesh.codec.tables import CORNER0_CROSSING, digits_per_byte, nibble_coded, octree_levels


def _split_mask(case: np.ndarray) -> np.ndarray:
    return CORNER0_CROSSING[case]  # (N, 3) bool


def _context_order(case: np.ndarray, rows: Q.Rows, keep: np.ndarray | None) -> np.ndarray:
    """(R - E,) order of the kept rows in the offsets stream: stable by (case, group)."""
    context = rows.per_row(case)
    if rows.group is not None:
        context = context.astype(np.uint16) * 4 + rows.group.astype(np.uint16)
    if keep is not None:
        context = context[keep]
    return np.argsort(context, kind="stable")  # a radix sort for 8- and 16-bit keys


def _kept(num_rows: int, exception_rows: np.ndarray) -> np.ndarray | None:
    if exception_rows.shape[0] == 0:
        return None
    keep = np.ones(num_rows, dtype=bool)
    keep[exception_rows] = False
    return keep


def write(rec: VoxelRecords, codes: np.ndarray, res: int, levels: int) -> tuple[list[bytes], int]:
    """Streams of records already in Morton order (``codes`` their sorted Morton codes), and flags."""
    split_bits = np.unpackbits(rec.split[:, None], axis=1, count=3, bitorder="little").view(bool)
    mask = _split_mask(rec.case)
    flags = 0
    if bool((split_bits & ~mask).any()):
        flags |= FLAG_ALL_SPLIT_BITS
        split = rec.split.tobytes()
    else:
        split = P.pack_bits(split_bits[mask])
    keep = _kept(rec.q.shape[0], rec.exception_rows)
    pred = Q.predicted_q(rec.rows.per_row(rec.case), rec.rows.group, levels)
    folded = Q.fold_residual(rec.q, pred, levels)
    if keep is not None:
        folded = folded[keep]
    folded = folded[_context_order(rec.case, rec.rows, keep)]
    offsets = _write_residuals(np.ascontiguousarray(folded.T).reshape(-1), levels)
    if nibble_coded(levels):
        flags |= FLAG_NIBBLE_RESIDUALS
    context = block_context(codes)
    occupancy = encode_occupancy(rec.case, context)
    if not np.array_equal(decode_occupancy(occupancy, context), rec.case):
        flags |= FLAG_RAW_OCCUPANCY
        occupancy = rec.case.tobytes()
    streams = [encode_octree(codes, octree_levels(res)).tobytes(), occupancy, split, offsets, *write_exceptions(rec)]
    return streams, flags


def _residual_bytes(levels: int) -> int:
    return 1 if levels <= 256 else 2


def _residual_stream_size(count: int, levels: int, flags: int) -> int | None:
    k = digits_per_byte(levels)
    if flags & FLAG_NIBBLE_RESIDUALS:
        return None  # ceil(count / 2) plus one byte per escape: checked while decoding
    return -(-count // k) if k > 1 else count * _residual_bytes(levels)


def _write_residuals(values: np.ndarray, levels: int) -> bytes:
    if digits_per_byte(levels) > 1:
        return P.pack_digits(values, levels)
    if nibble_coded(levels):
        return P.pack_nibbles(values)
    return P.byte_planes(values, _residual_bytes(levels))


def _read_residuals(data: bytes, count: int, levels: int, flags: int) -> np.ndarray:
    if digits_per_byte(levels) > 1:
        return P.unpack_digits(data, count, levels)
    if flags & FLAG_NIBBLE_RESIDUALS:
        values = P.unpack_nibbles(data, count)
    else:
        values = P.from_byte_planes(data, count, _residual_bytes(levels))
    if values.size and values.max() >= levels:
        raise CodecError(f"offset residual {values.max()} beyond the {levels} levels")
    return values


def expected_sizes(res: int, levels: int, n: int, rows: int, exc: int, flags: int) -> list[int | None]:
    """Exact raw sizes where the header fixes them (None: checked while decoding)."""
    split = n if flags & FLAG_ALL_SPLIT_BITS else None
    return [None, n, split, _residual_stream_size(3 * (rows - exc), levels, flags), 8 * exc, 12 * exc]


def max_sizes(res: int, n: int) -> list[int]:
    return [n * octree_levels(res), n, n, 6 * 4 * n, 8 * 4 * n, 12 * 4 * n]


def read(streams: list[bytes], res: int, levels: int, n: int, rows: int, exc: int, flags: int) -> VoxelRecords:
    coords, context = decode_octree(np.frombuffer(streams[0], dtype=np.uint8), octree_levels(res), n)
    if n and coords.max() >= res:
        raise CodecError(f"voxel coordinate {coords.max()} outside the grid of resolution {res}")
    if flags & FLAG_RAW_OCCUPANCY:
        case = np.frombuffer(streams[1], dtype=np.uint8).copy()
    else:
        case = decode_occupancy(streams[1], context)
    row_table = Q.rows_of(case)
    if row_table.count != rows:
        raise CodecError(f"corner cases imply {row_table.count} vertex rows, the header says {rows}")
    if flags & FLAG_ALL_SPLIT_BITS:
        split = np.frombuffer(streams[2], dtype=np.uint8).copy()
        if n and split.max() > 7:
            raise CodecError("split byte with bits beyond the 3 axes")
    else:
        mask = _split_mask(case)
        bits3 = np.zeros((n, 3), dtype=bool)
        bits3[mask] = P.unpack_bits(streams[2], int(mask.sum()))
        split = pack_split_bits(bits3)
    exc_rows, exc_offsets = read_exceptions(streams[4], streams[5], rows, exc)
    keep = _kept(rows, exc_rows)
    folded = _read_residuals(streams[3], 3 * (rows - exc), levels, flags).reshape(3, rows - exc).T
    ordered = np.empty_like(folded)
    ordered[_context_order(case, row_table, keep)] = folded
    pred = Q.predicted_q(row_table.per_row(case), row_table.group, levels)
    if keep is None:
        q = Q.unfold_residual(ordered, pred, levels)
    else:
        q = np.zeros((rows, 3), dtype=np.int32)
        q[keep] = Q.unfold_residual(ordered, pred[keep], levels)
    return VoxelRecords(coords, case, split, row_table, q, exc_rows, exc_offsets)
