"""Layout 0, ``packed``: fixed-width records in the caller's voxel order (the paper's format).

Streams:
    records            N words of ``3*B + 11`` bits, B = bits per axis: x, y, z, corner case (8), split (3),
                       each rounded up to whole bytes (6 bytes a voxel at res 1024)
    offsets            R words of ``3*b`` bits (qx, qy, qz), b = bits of a level in [0, L), rounded up to
                       whole bytes (4 bytes at b = 10)
    exception_rows     E row ids, delta coded, 8 byte planes
    exception_offsets  E x 3 float32

No sort and no entropy coding: the fastest layout, and the only one that keeps the voxel order.
"""

from __future__ import annotations

import numpy as np

from topomesh.codec.engine_numpy import bitpack as P
from topomesh.codec.engine_numpy import quantize as Q
from topomesh.codec.engine_numpy.records import VoxelRecords
from topomesh.codec.errors import CodecError
from topomesh.codec.tables import octree_levels

MAX_AXIS_BITS = 17  # 3 * 17 + 11 bits fill one 64-bit word
MAX_RES = 1 << MAX_AXIS_BITS


def record_bytes(res: int) -> int:
    return (3 * octree_levels(res) + 11 + 7) // 8


def offset_bytes(levels: int) -> int:
    return (3 * Q.level_bits(levels) + 7) // 8


def write(rec: VoxelRecords, res: int, levels: int) -> list[bytes]:
    b = octree_levels(res)
    if b > MAX_AXIS_BITS:
        raise CodecError(f"the packed layout supports res <= {MAX_RES}, got {res}; use lossless_stage")
    c = rec.coords
    words = P.join_fields([c[:, 0], c[:, 1], c[:, 2], rec.case, rec.split], [b, b, b, 8, 3])
    offsets = P.join_fields([rec.q[:, 0], rec.q[:, 1], rec.q[:, 2]], [Q.level_bits(levels)] * 3)
    return [P.pack_words(words, record_bytes(res)), P.pack_words(offsets, offset_bytes(levels)),
            *write_exceptions(rec)]


def expected_sizes(res: int, levels: int, n: int, rows: int, exc: int) -> list[int]:
    return [n * record_bytes(res), rows * offset_bytes(levels), 8 * exc, 12 * exc]


def read(streams: list[bytes], res: int, levels: int, n: int, rows: int, exc: int) -> VoxelRecords:
    b = octree_levels(res)
    x, y, z, case, split = P.split_fields(P.unpack_words(streams[0], n, record_bytes(res)), [b, b, b, 8, 3])
    coords = np.stack((x, y, z), axis=1)
    case = case.astype(np.uint8)
    row_table = Q.rows_of(case)
    if row_table.count != rows:
        raise CodecError(f"corner cases imply {row_table.count} vertex rows, the header says {rows}")
    if n and coords.max() >= res:
        raise CodecError(f"voxel coordinate {coords.max()} outside the grid of resolution {res}")
    words = P.unpack_words(streams[1], rows, offset_bytes(levels))
    q = np.stack(P.split_fields(words, [Q.level_bits(levels)] * 3), axis=1)
    if q.size and q.max() >= levels:
        raise CodecError(f"quantised offset {q.max()} beyond the {levels} levels")
    exc_rows, exc_offsets = read_exceptions(streams[2], streams[3], rows, exc)
    return VoxelRecords(coords, case, split.astype(np.uint8), row_table, q.astype(np.int32), exc_rows, exc_offsets)


def write_exceptions(rec: VoxelRecords) -> list[bytes]:
    return exception_streams(rec.exception_rows, rec.exception_offsets)


def exception_streams(rows: np.ndarray, offsets: np.ndarray) -> list[bytes]:
    """The two exception streams of row ids (E,) increasing and their offsets (E, 3)."""
    deltas = np.diff(rows, prepend=0)
    return [P.byte_planes(deltas, 8), np.ascontiguousarray(offsets, dtype="<f4").tobytes()]


def read_exceptions(rows_data: bytes, offsets_data: bytes, rows: int, exc: int) -> tuple[np.ndarray, np.ndarray]:
    """Exception row ids (E,) int64, strictly increasing in [0, rows), and their offsets (E, 3) float32."""
    deltas = P.from_byte_planes(rows_data, exc, 8)
    if exc and (deltas.max() >= rows or (deltas[1:] == 0).any()):
        raise CodecError("exception rows are not strictly increasing row ids")
    ids = np.cumsum(deltas.astype(np.int64))  # each delta < rows <= 4N: no overflow
    if exc and ids[-1] >= rows:
        raise CodecError(f"exception row {ids[-1]} beyond the {rows} stored rows")
    if len(offsets_data) != 12 * exc:
        raise CodecError(f"exception offsets: {len(offsets_data)} bytes for {exc} rows")
    offsets = np.frombuffer(offsets_data, dtype="<f4").reshape(exc, 3).astype(np.float32)
    if not np.isfinite(offsets).all():
        raise CodecError("exception offsets contain NaN or infinite values")
    return ids, offsets
