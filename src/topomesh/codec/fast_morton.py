"""The Morton layout (``layout_morton``) written and read by compiled warp kernels: byte for byte the
same streams, and the same grid back, as the numpy reference, 10-40x faster.

The kernels run on the CPU (the streams are host bytes; a grid on another device is copied over,
and a decoded one copied to ``device``). Warp compiles them on first use (seconds, once per machine:
the binaries are cached). ``write`` handles float32 vertices and grids with voxels; it returns None
for the rest (float64 vertices, whose offsets the reference computes in float64; empty grids), which
then take the numpy path.
"""

from __future__ import annotations

import functools

import numpy as np
import torch
import warp as wp

from topomesh.codec import bitpack as P
from topomesh.codec import kernels_decode as KD
from topomesh.codec import kernels_encode as KE
from topomesh.codec import quantize as Q
from topomesh.codec.container import FLAG_ALL_SPLIT_BITS, FLAG_RAW_OCCUPANCY
from topomesh.codec.errors import CodecError
from topomesh.codec.layout_packed import exception_streams, read_exceptions
from topomesh.codec.occupancy import _tables as occupancy_tables
from topomesh.codec.octree import octree_levels
from topomesh.codec.records import grid_arrays
from topomesh.geometry import dmc_tables as T
from topomesh.geometry.dmc_grid import DMCGrid
from topomesh.utils.warp_setup import init_warp

CPU = "cpu"
NUM_ROW_CONTEXTS = 4 * 256  # 4 case + group
NUM_BLOCK_CONTEXTS = 8 * 256  # 8 block mask + slot


@functools.cache
def _tables() -> dict[str, wp.array]:
    init_warp()
    owned, rank, transfer = occupancy_tables()
    crossing = (Q.CORNER0_CROSSING.astype(np.int32) << np.arange(3, dtype=np.int32)).sum(axis=1)
    host = {"rows_per_case": Q.ROWS_PER_CASE.astype(np.int32), "crossing": crossing.astype(np.int32),
            "popcount": np.array([bin(i).count("1") for i in range(256)], dtype=np.int32),
            "owned": owned, "rank": rank.astype(np.int32), "transfer": np.ascontiguousarray(transfer)}
    return {k: wp.array(v, device=CPU) for k, v in host.items()}


@functools.cache
def _predicted(levels: int) -> wp.array:
    return wp.array(np.ascontiguousarray(Q._predicted_table(levels)), dtype=wp.int32, device=CPU)


def _wp(a: np.ndarray, dtype) -> wp.array:
    """A warp view of a contiguous numpy array (no copy)."""
    return wp.array(np.ascontiguousarray(a), dtype=dtype, device=CPU, copy=False)


def _exclusive_scan(histogram: wp.array) -> wp.array:
    h = histogram.numpy()
    return wp.array(np.cumsum(h, dtype=np.int32) - h, dtype=wp.int32, device=CPU)


def _launch(kernel, dim: int, inputs: list) -> None:
    wp.launch(kernel, dim=dim, inputs=inputs, device=CPU)


def _sort_by_code(codes: wp.array, n: int, key_bits: int) -> tuple[wp.array, wp.array]:
    """Sorted codes (N,) and their input indices (N,) int32 (identity when already sorted)."""
    counts = wp.zeros(2, dtype=wp.int32, device=CPU)
    if n > 1:
        _launch(KE.order_check, n - 1, [codes, counts])
    unsorted, _ = counts.numpy()
    if not unsorted:
        return codes, wp.array(np.arange(n, dtype=np.int32), device=CPU)
    keys = wp.empty(2 * n, dtype=wp.uint64, device=CPU)
    values = wp.empty(2 * n, dtype=wp.int32, device=CPU)
    wp.copy(keys, codes, count=n)
    values.numpy()[:n] = np.arange(n, dtype=np.int32)
    wp.utils.radix_sort_pairs(keys, values, n, 0, key_bits)
    codes = keys[:n]
    counts.zero_()
    _launch(KE.order_check, n - 1, [codes, counts])
    duplicates = int(counts.numpy()[1])
    if duplicates:
        raise CodecError(f"grid.coords contain {duplicates} duplicate voxel(s)")
    return codes, values[:n]


def write(grid: DMCGrid, levels: int) -> tuple[list[bytes], int, int, int, int] | None:
    """The Morton layout's streams of ``grid`` (as ``layout_morton.write`` after ``records_from_grid``),
    flags, N, R and E; None where the numpy path must do it (see the module docstring)."""
    coords, occ, verts, split = grid_arrays(grid)
    n, res = coords.shape[0], int(grid.res)
    if n == 0 or verts.dtype != np.float32 or n >= 1 << 29:
        return None
    tab = _tables()
    w_coords = _wp(coords, wp.int64)
    codes = wp.empty(n, dtype=wp.uint64, device=CPU)
    case_in = wp.empty(n, dtype=wp.uint8, device=CPU)
    split_in = wp.empty(n, dtype=wp.uint8, device=CPU)
    bad = wp.zeros(1, dtype=wp.int32, device=CPU)
    _launch(KE.voxel_keys, n, [w_coords, _wp(occ.view(np.uint8), wp.uint8), _wp(split.view(np.uint8), wp.uint8),
                               wp.int64(res), codes, case_in, split_in, bad])
    if int(bad.numpy()[0]):
        raise CodecError(f"grid.coords must lie in [0, {res}), got {int(bad.numpy()[0])} voxel(s) outside")
    depth = octree_levels(res)
    codes, order = _sort_by_code(codes, n, 3 * depth)

    case = wp.empty(n, dtype=wp.uint8, device=CPU)
    split8 = wp.empty(n, dtype=wp.uint8, device=CPU)
    row_start = wp.empty(n, dtype=wp.int32, device=CPU)
    split_bits = wp.zeros((3 * n + 7) // 8, dtype=wp.uint8, device=CPU)
    totals = wp.zeros(3, dtype=wp.int32, device=CPU)
    _launch(KE.rows_serial, 1, [n, order, case_in, split_in, tab["rows_per_case"], tab["crossing"], case, split8,
                                row_start, split_bits, totals])
    rows, num_bits, stray = (int(v) for v in totals.numpy())

    folded = wp.empty((rows, 3), dtype=wp.uint16, device=CPU)
    row_context = wp.empty(rows, dtype=wp.int32, device=CPU)
    histogram = wp.zeros(NUM_ROW_CONTEXTS, dtype=wp.int32, device=CPU)
    exc_count = wp.zeros(1, dtype=wp.int32, device=CPU)
    _launch(KE.quantise_rows, n, [order, w_coords, _wp(verts, wp.float32), case, row_start, tab["rows_per_case"],
                                  _predicted(levels), levels, folded, row_context, histogram, exc_count])
    exc = int(exc_count.numpy()[0])
    exc_streams = _exceptions(row_context, row_start, order, coords, verts) if exc else exception_streams(
        np.zeros(0, np.int64), np.zeros((0, 3), np.float32))
    offsets = _residual_stream(folded, row_context, histogram, rows, rows - exc, levels)

    flags = 0
    if stray:
        flags |= FLAG_ALL_SPLIT_BITS
        split_stream = split8.numpy().tobytes()
    else:
        split_stream = split_bits.numpy()[:(num_bits + 7) // 8].tobytes()
    occupancy, octree, raw_case = _occupancy_and_octree(codes, case, n, depth)
    if raw_case:
        flags |= FLAG_RAW_OCCUPANCY
        occupancy = case.numpy().tobytes()
    return [octree, occupancy, split_stream, offsets, *exc_streams], flags, n, rows, exc


def _exceptions(row_context: wp.array, row_start: wp.array, order: wp.array, coords: np.ndarray,
                verts: np.ndarray) -> list[bytes]:
    """Exception streams from the rows marked -1 in ``row_context``; CodecError on non-finite offsets."""
    rows = np.flatnonzero(row_context.numpy() < 0)
    starts = row_start.numpy()
    voxel = np.searchsorted(starts, rows, side="right") - 1
    src = order.numpy()[voxel]
    offsets = (verts[src, rows - starts[voxel]] - coords[src].astype(np.float32)).astype(np.float32)
    if not np.isfinite(offsets).all():
        raise CodecError("grid.verts contains NaN or infinite values")
    return exception_streams(rows.astype(np.int64), offsets)


def _residual_stream(folded: wp.array, row_context: wp.array, histogram: wp.array, rows: int, kept: int,
                     levels: int) -> bytes:
    k = P.digits_per_byte(levels)
    two_bytes = int(levels > 256)
    values = wp.empty(3 * kept * (1 + two_bytes), dtype=wp.uint8, device=CPU)
    _launch(KE.scatter_residuals_serial, 1, [rows, kept, folded, row_context, _exclusive_scan(histogram), two_bytes,
                                             values])
    if k == 1:
        return values.numpy().tobytes()
    packed = wp.empty(-(-3 * kept // k), dtype=wp.uint8, device=CPU)
    _launch(KE.pack_digits, packed.shape[0], [values, 3 * kept, levels, k, packed])
    return packed.numpy().tobytes()



def _occupancy_and_octree(codes: wp.array, case: wp.array, n: int, depth: int) -> tuple[bytes, bytes, bool]:
    """The occupancy stream, the octree stream, and whether neighbours disagree on a shared corner."""
    tab = _tables()
    masks = wp.empty(n, dtype=wp.uint8, device=CPU)
    parents = wp.empty(n, dtype=wp.uint64, device=CPU)
    context = wp.empty(n, dtype=wp.int32, device=CPU)
    stored = wp.empty(n, dtype=wp.uint8, device=CPU)
    histogram = wp.zeros(NUM_BLOCK_CONTEXTS, dtype=wp.int32, device=CPU)
    totals = wp.zeros(2, dtype=wp.int32, device=CPU)
    _launch(KE.blocks_serial, 1, [n, codes, case, tab["owned"], tab["transfer"], masks, parents, context, stored,
                                  histogram, totals])
    blocks, disagree = (int(v) for v in totals.numpy())
    occupancy = b""
    if not disagree:
        out = wp.empty(n, dtype=wp.uint8, device=CPU)
        _launch(KE.scatter_bytes_serial, 1, [n, stored, context, _exclusive_scan(histogram), out])
        occupancy = out.numpy().tobytes()
    per_level = [masks.numpy()[:blocks]]
    count = blocks
    for _ in range(depth - 1):
        up_masks = wp.empty(count, dtype=wp.uint8, device=CPU)
        up = wp.empty(count, dtype=wp.uint64, device=CPU)
        _launch(KE.octree_level_serial, 1, [count, parents, up_masks, up, totals])
        count = int(totals.numpy()[0])
        per_level.append(up_masks.numpy()[:count])
        parents = up
    return occupancy, np.concatenate(per_level[::-1]).tobytes(), bool(disagree)


def read(streams: list[bytes], res: int, levels: int, n: int, rows: int, exc: int, flags: int, origin,
         voxel_size: float, device) -> DMCGrid:
    """Inverse of ``write``: the DMCGrid of the Morton layout's raw streams, whose sizes
    ``dmc_file._check_counts`` has checked against the header (n >= 1); CodecError on any
    inconsistency, found before a kernel could index past an array."""
    tab = _tables()
    coords, context = _decode_octree(np.frombuffer(streams[0], dtype=np.uint8), octree_levels(res), n, res)
    case = wp.empty(n, dtype=wp.uint8, device=CPU)
    if flags & FLAG_RAW_OCCUPANCY:
        case.numpy()[:] = np.frombuffer(streams[1], dtype=np.uint8)
    else:
        histogram = wp.zeros(NUM_BLOCK_CONTEXTS, dtype=wp.int32, device=CPU)
        _launch(KD.histogram_serial, 1, [n, context, histogram])
        stored = wp.empty(n, dtype=wp.uint8, device=CPU)
        totals = wp.zeros(1, dtype=wp.int32, device=CPU)
        _launch(KD.occupancy_serial, 1, [n, _wp(np.frombuffer(streams[1], dtype=np.uint8), wp.uint8), context,
                                         _exclusive_scan(histogram), tab["owned"], tab["rank"], tab["transfer"],
                                         stored, case, totals])
        if int(totals.numpy()[0]):
            raise CodecError("occupancy bits stored for corners that another voxel of the block owns")
    row_start = wp.empty(n, dtype=wp.int32, device=CPU)
    bit_start = wp.empty(n, dtype=wp.int32, device=CPU)
    totals = wp.zeros(2, dtype=wp.int32, device=CPU)
    _launch(KD.rows_serial, 1, [n, case, tab["rows_per_case"], tab["crossing"], tab["popcount"], row_start, bit_start,
                                totals])
    implied_rows, num_bits = (int(v) for v in totals.numpy())
    if implied_rows != rows:
        raise CodecError(f"corner cases imply {implied_rows} vertex rows, the header says {rows}")
    split_stream = np.frombuffer(streams[2], dtype=np.uint8)
    if flags & FLAG_ALL_SPLIT_BITS:
        if split_stream.max() > 7:
            raise CodecError("split byte with bits beyond the 3 axes")
    elif len(split_stream) != (num_bits + 7) // 8:
        raise CodecError(f"bit stream has {len(split_stream)} bytes, expected {(num_bits + 7) // 8} for "
                         f"{num_bits} bits")
    exc_rows, exc_offsets = read_exceptions(streams[4], streams[5], rows, exc)
    kept = rows - exc
    exception_index = np.full(rows, -1, dtype=np.int32)
    exception_index[exc_rows] = np.arange(exc, dtype=np.int32)
    exception_index = _wp(exception_index, wp.int32)
    histogram = wp.zeros(NUM_ROW_CONTEXTS, dtype=wp.int32, device=CPU)
    _launch(KD.kept_contexts, n, [case, row_start, tab["rows_per_case"], exception_index, histogram])
    position = wp.empty(rows, dtype=wp.int32, device=CPU)
    _launch(KD.row_positions_serial, 1, [n, case, row_start, tab["rows_per_case"], exception_index,
                                         _exclusive_scan(histogram), position])
    data = _residual_values(streams[3], 3 * kept, levels)
    occ = np.empty((n, 8), dtype=np.uint8)
    split = np.empty((n, 3), dtype=np.uint8)
    verts = np.empty((n, T.MAX_GROUPS, 3), dtype=np.float32)
    beyond = wp.zeros(1, dtype=wp.int32, device=CPU)
    _launch(KD.voxels_out, n, [case, coords, row_start, tab["rows_per_case"], position, data, kept, levels,
                               int(levels > 256), _predicted(levels), _wp(exc_offsets.reshape(exc, 3), wp.float32),
                               _wp(split_stream, wp.uint8), int(bool(flags & FLAG_ALL_SPLIT_BITS)), bit_start,
                               tab["crossing"], _wp(occ, wp.uint8), _wp(split, wp.uint8), _wp(verts, wp.float32),
                               beyond])
    if int(beyond.numpy()[0]):
        raise CodecError(f"offset residual beyond the {levels} levels")
    return DMCGrid(res=int(res), coords=torch.from_numpy(coords.numpy()).to(device),
                   corner_occ=torch.from_numpy(occ.view(np.bool_)).to(device),
                   verts=torch.from_numpy(verts).to(device),
                   split_bits=torch.from_numpy(split.view(np.bool_)).to(device),
                   origin=tuple(origin), voxel_size=float(voxel_size))


def _residual_values(data: bytes, count: int, levels: int) -> wp.array:
    """The offsets stream's ``count`` folded residuals as bytes (k = ``digits_per_byte`` > 1: unpacked
    digits; else the stream's one or two byte planes, range-checked by ``voxels_out``); CodecError on
    digit symbols >= levels**k or nonzero padding digits (``bitpack.unpack_digits``)."""
    k = P.digits_per_byte(levels)
    sym = np.frombuffer(data, dtype=np.uint8)
    if k == 1:
        return _wp(sym if sym.size else np.zeros(1, np.uint8), wp.uint8)
    table, valid = P._digit_table(levels)
    if valid < 256 and sym.size and int(sym.max()) >= valid:
        raise CodecError(f"digit symbol {sym.max()} beyond {levels}**{k}")
    if count % k and table[sym[-1], count % k:].any():
        raise CodecError("nonzero padding in the digit stream")
    out = wp.empty(max(count, 1), dtype=wp.uint8, device=CPU)
    if sym.size:
        _launch(KD.unpack_digits, sym.size, [_wp(sym, wp.uint8), count, k, _digit_table(levels), out])
    return out


@functools.cache
def _digit_table(levels: int) -> wp.array:
    return wp.array(np.ascontiguousarray(P._digit_table(levels)[0]), dtype=wp.uint8, device=CPU)


def _decode_octree(masks: np.ndarray, depth: int, n: int, res: int) -> tuple[wp.array, wp.array]:
    """Leaves (N, 3) int64 and block contexts (N,) of the octree stream, level by level; each level's
    size is checked before it is expanded (``octree.decode_octree``)."""
    tab = _tables()
    w_masks = _wp(masks, wp.uint8) if masks.size else wp.zeros(1, dtype=wp.uint8, device=CPU)
    xyz = wp.zeros((1, 3), dtype=wp.int32, device=CPU)
    totals = wp.zeros(2, dtype=wp.int32, device=CPU)
    pos, nodes = 0, 1
    for level in range(depth):
        if pos + nodes > masks.shape[0]:
            raise CodecError(f"octree stream ends at level {level}: needs {pos + nodes} bytes, has {masks.shape[0]}")
        _launch(KD.octree_count_serial, 1, [w_masks, pos, nodes, tab["popcount"], totals])
        children, empty = (int(v) for v in totals.numpy())
        if empty:
            raise CodecError(f"octree node without children at level {level}")
        if children > n:
            raise CodecError(f"octree level {level + 1} has {children} nodes, more than the {n} voxels")
        if level < depth - 1:
            child = wp.empty((children, 3), dtype=wp.int32, device=CPU)
            _launch(KD.octree_expand_serial, 1, [w_masks, pos, nodes, xyz, child])
            xyz = child
        else:
            coords = wp.empty((children, 3), dtype=wp.int64, device=CPU)
            context = wp.empty(children, dtype=wp.int32, device=CPU)
            _launch(KD.octree_leaves_serial, 1, [w_masks, pos, nodes, xyz, res, coords, context, totals])
            outside = int(totals.numpy()[0])
        pos, nodes = pos + nodes, children
    if pos != masks.shape[0]:
        raise CodecError(f"octree stream has {masks.shape[0] - pos} trailing byte(s)")
    if nodes != n:
        raise CodecError(f"octree describes {nodes} voxels, the header says {n}")
    if outside:
        raise CodecError(f"{outside} voxel coordinate(s) outside the grid of resolution {res}")
    return coords, context
