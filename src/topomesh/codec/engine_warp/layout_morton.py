"""The Morton layout (``engine_numpy.layout_morton``) written and read by compiled warp kernels: byte
for byte the same streams, and the same grid back, as the numpy reference (``engine="numpy"``), in a
handful of passes over the voxels instead of dozens of numpy ones (3-6x faster on large grids).

Encoding: one pass in input order (Morton code, case, split byte, quantised and folded offsets per
voxel, sequential reads of the grid), a counting sort of the codes (by the top digit, then each bucket
in cache; warp's radix sort beyond res 1024), then two passes in Morton order side by side on two
threads (residual and split streams; blocks: occupancy and the octree's last level). Decoding: the
octree level by level, one pass for the corner cases (and the row histogram), one for the outputs, in
two halves on two threads.

The kernels run on the CPU (the streams are host bytes; a grid on another device is copied over,
and a decoded one copied to ``device``). Warp compiles them on first use (seconds, once per machine:
the binaries are cached). ``write`` handles float32 vertices and grids of 1 to ``MAX_VOXELS`` voxels; it
returns None for the rest (float64 vertices, whose offsets the reference computes in float64; empty
or huge grids), which then take the numpy path, as ``dmc_file.decode`` does for their files.
"""

from __future__ import annotations

import functools

import numpy as np
import torch
import warp as wp

from topomesh.codec import tables
from topomesh.codec.container import FLAG_ALL_SPLIT_BITS, FLAG_NIBBLE_RESIDUALS, FLAG_RAW_OCCUPANCY, thread_pool
from topomesh.codec.engine_numpy.layout_packed import exception_streams, read_exceptions
from topomesh.codec.engine_warp import kernels_decode as KD
from topomesh.codec.engine_warp import kernels_encode as KE
from topomesh.codec.errors import CodecError
from topomesh.codec.grid_fields import grid_arrays
from topomesh.geometry import dmc_tables as T
from topomesh.geometry.dmc_grid import DMCGrid
from topomesh.utils.warp_setup import init_warp

CPU = "cpu"
MAX_VOXELS = 1 << 26  # kernel indices are int32: 6 R <= 24 N values of the offsets stream must stay below 2**31


@functools.cache
def _tables() -> dict[str, wp.array]:
    init_warp()
    owned, rank, transfer = tables.occupancy_tables()
    crossing = (tables.CORNER0_CROSSING.astype(np.int32) << np.arange(3, dtype=np.int32)).sum(axis=1)
    expand = (((np.arange(256)[:, None] >> np.arange(8)) & 1).astype(np.uint8)).view("<u8").reshape(256)
    axes = [[a for a in range(3) if m >> a & 1] for m in range(8)]  # the axes of each crossing mask m
    # at 8 m + v: split byte v's bits on the axes of m moved down (compact), and the inverse (deposit)
    compact = np.array([sum((v >> a & 1) << j for j, a in enumerate(axes[m])) for m in range(8) for v in range(8)],
                       dtype=np.int32)
    deposit = np.array([sum((v >> j & 1) << a for j, a in enumerate(axes[m])) for m in range(8) for v in range(8)],
                       dtype=np.int32)
    host = {"compact": compact, "deposit": deposit, "spread": tables.spread_table(10), "expand": expand,
            "rows_per_case": tables.ROWS_PER_CASE.astype(np.int32), "crossing": crossing.astype(np.int32),
            "popcount": tables.POPCOUNT.astype(np.int32),
            "owned": owned, "rank": rank.astype(np.int32), "transfer": np.ascontiguousarray(transfer)}
    for module in (KE, KD):  # loaded here, once, not by two threads racing at their first launch
        wp.load_module(module, device=CPU)
    return {k: wp.array(v, device=CPU) for k, v in host.items()}


@functools.cache
def _predicted(levels: int) -> wp.array:
    return wp.array(np.ascontiguousarray(tables.predicted_table(levels)), dtype=wp.int32, device=CPU)


@functools.cache
def _dequantised(levels: int) -> wp.array:
    """The float32 offset (q + 0.5) / levels of each level q (``tables.dequantise``)."""
    return wp.array(tables.dequantise(np.arange(levels), levels), dtype=wp.float32, device=CPU)


def _wp(a: np.ndarray, dtype) -> wp.array:
    """A warp view of a contiguous numpy array (no copy)."""
    return wp.array(np.ascontiguousarray(a), dtype=dtype, device=CPU, copy=False)


def _exclusive_scan(histogram: wp.array | np.ndarray) -> wp.array:
    h = histogram if isinstance(histogram, np.ndarray) else histogram.numpy()
    return wp.array(np.cumsum(h, dtype=np.int32) - h, dtype=wp.int32, device=CPU)


def _launch(kernel, dim: int, inputs: list) -> None:
    wp.launch(kernel, dim=dim, inputs=inputs, device=CPU)


def _both(first, second):
    """Run two independent steps on two threads (a warp CPU launch releases the GIL); their results."""
    pending = thread_pool().submit(first)
    out = second()
    return pending.result(), out


SORT_KEY_BITS = 30  # codes of up to 30 bits (res <= 1024) take the counting sort: index and code in a word
_SERIAL_SORT = 1 << 16  # below this many voxels, a thread hand-off costs more than it saves


def _top_shift(key_bits: int) -> int:
    """Shift of the top 10-bit digit of ``KE.sort_top_pass`` for codes of ``key_bits`` bits; -1: warp's
    uint64 radix sort instead."""
    return max(0, key_bits - 10) if key_bits <= SORT_KEY_BITS else -1


def _sort_by_code(codes: wp.array, words: wp.array, n: int, key_bits: int, unordered: int,
                  top_histogram: np.ndarray) -> tuple[wp.array, wp.array, wp.array]:
    """Codes (N,) in increasing order, their input indices (N,) int32 (identity when already
    strictly increasing: ``unordered`` pairs are not; duplicates are counted by ``blocks_pass_serial``)
    and ``words`` (N,) in that order.
    Codes of <= 30 bits: a counting sort by the top 10-bit digit (``KE.sort_top_pass``, from its
    histogram (2 halves, 1024) in ``voxel_records``), then each bucket in cache (``KE.sort_buckets``),
    both on two threads; longer ones: warp's radix sort."""
    if not unordered:
        return codes, wp.array(np.arange(n, dtype=np.int32), device=CPU), words
    shift = _top_shift(key_bits)
    if shift < 0:
        keys = wp.empty(2 * n, dtype=wp.uint64, device=CPU)
        values = wp.empty(2 * n, dtype=wp.int32, device=CPU)
        wp.copy(keys, codes, count=n)
        values.numpy()[:n] = np.arange(n, dtype=np.int32)
        wp.utils.radix_sort_pairs(keys, values, n, 0, key_bits)
        return keys[:n], values[:n], _wp(words.numpy()[values.numpy()[:n]], wp.uint16)
    packed = wp.empty(n, dtype=wp.uint64, device=CPU)  # then the sorted codes, in place
    temp = codes  # the input codes are read once, by the first pass
    order = wp.empty(n, dtype=wp.int32, device=CPU)
    sorted_words = wp.empty(n, dtype=wp.uint16, device=CPU)
    total = top_histogram.sum(axis=0)
    bucket_start = np.zeros(1025, dtype=np.int32)
    np.cumsum(total, out=bucket_start[1:])
    first = _wp(bucket_start[:-1].copy(), wp.int32)  # consumed
    passes = -(-shift // 10)
    cursors = wp.empty((2, 2048), dtype=wp.int32, device=CPU)
    w_start = _wp(bucket_start, wp.int32)
    tail = [passes, packed, temp]
    out = [packed, order, words, sorted_words]
    if n < _SERIAL_SORT:
        _launch(KE.sort_top_pass, 1, [0, n, shift, codes, first, packed])
        _launch(KE.sort_buckets, 1, [0, 1024, w_start, *tail, cursors[0], *out])
        return packed, order, sorted_words
    half = n // 2
    second = _wp(bucket_start[:-1] + top_histogram[0], wp.int32)
    _both(lambda: _launch(KE.sort_top_pass, 1, [0, half, shift, codes, first, packed]),
          lambda: _launch(KE.sort_top_pass, 1, [half, n, shift, codes, second, packed]))
    split = int(np.searchsorted(bucket_start, half))
    _both(lambda: _launch(KE.sort_buckets, 1, [0, split, w_start, *tail, cursors[0], *out]),
          lambda: _launch(KE.sort_buckets, 1, [split, 1024, w_start, *tail, cursors[1], *out]))
    return packed, order, sorted_words


def write(grid: DMCGrid, levels: int) -> tuple[list[bytes], int, int, int, int] | None:
    """The Morton layout's streams of ``grid`` (as ``engine_numpy.layout_morton.write`` after
    ``records_from_grid``), flags, N, R and E; None where the numpy path must do it (see the module
    docstring)."""
    coords, occ, verts, split = grid_arrays(grid)
    n, res = coords.shape[0], int(grid.res)
    if not 0 < n <= MAX_VOXELS or verts.dtype != np.float32:
        return None
    tab = _tables()
    codes = wp.empty(n, dtype=wp.uint64, device=CPU)
    two_bytes = int(levels > 256)
    words = wp.empty(n, dtype=wp.uint16, device=CPU)
    record8 = wp.empty((n, 12) if not two_bytes else (1, 12), dtype=wp.uint8, device=CPU)
    record16 = wp.empty((n, 12) if two_bytes else (1, 12), dtype=wp.uint16, device=CPU)
    row_histograms = wp.zeros((2, tables.NUM_ROW_CONTEXTS), dtype=wp.int32, device=CPU)
    counters = wp.zeros((2, 4), dtype=wp.int32, device=CPU)
    depth = tables.octree_levels(res)
    key_shift = _top_shift(3 * depth)
    top_histogram = wp.zeros((2, 1024), dtype=wp.int32, device=CPU)
    occ_words = np.ascontiguousarray(occ).view("<u8").reshape(n)
    common = [_wp(coords, wp.int64), _wp(occ_words, wp.uint64), _wp(split.view(np.uint8), wp.uint8),
              _wp(verts, wp.float32), wp.int64(res), levels, tab["spread"], tab["rows_per_case"], _predicted(levels),
              codes, words, two_bytes, record8, record16]
    half = n // 2
    _both(lambda: _launch(KE.voxel_records, half, [0, *common, row_histograms[0], counters[0], key_shift,
                                                   top_histogram[0]]),
          lambda: _launch(KE.voxel_records, n - half, [half, *common, row_histograms[1], counters[1], key_shift,
                                                       top_histogram[1]]))
    outside, exc, rows, unordered = (int(v) for v in counters.numpy().sum(axis=0))
    if outside:
        raise CodecError(f"grid.coords must lie in [0, {res}), got {outside} voxel(s) outside")
    code_array = codes.numpy()
    if 0 < half and code_array[half] <= code_array[half - 1]:
        unordered += 1
    codes, order, words = _sort_by_code(codes, words, n, 3 * depth, unordered, top_histogram.numpy())

    kept, k = rows - exc, tables.digits_per_byte(levels)
    row_cursor = wp.array(np.cumsum(row_histograms.numpy().sum(axis=0), dtype=np.int32)
                          - row_histograms.numpy().sum(axis=0), dtype=wp.int32, device=CPU)
    case = wp.empty(n, dtype=wp.uint8, device=CPU)
    split8 = wp.empty(n, dtype=wp.uint8, device=CPU)
    split_bits = wp.zeros((3 * n + 7) // 8, dtype=wp.uint8, device=CPU)
    residuals = wp.empty(max(1, 3 * kept * (1 + two_bytes)), dtype=wp.uint8, device=CPU)
    exception_rows = wp.empty((exc, 3), dtype=wp.int32, device=CPU)
    row_totals = wp.zeros(2, dtype=wp.int32, device=CPU)

    def split_pass():  # on the thread with less to do: rows_pass's, unless it packs digits
        _launch(KE.split_pass_serial, 1, [n, words, tab["crossing"], tab["compact"], tab["popcount"], case, split8,
                                          split_bits, row_totals])

    def rows_pass():
        if k == 1:
            split_pass()
        _launch(KE.rows_pass_serial, 1, [n, order, words, record8, record16, tab["rows_per_case"], row_cursor, kept,
                                         two_bytes, residuals, exception_rows])
        if tables.nibble_coded(levels):
            coded = wp.empty(max(1, 3 * kept + (3 * kept + 1) // 2), dtype=wp.uint8, device=CPU)
            escapes = wp.zeros(1, dtype=wp.int32, device=CPU)
            _launch(KE.pack_nibbles_serial, 1, [residuals, 3 * kept, coded, escapes])
            return coded.numpy()[:(3 * kept + 1) // 2 + int(escapes.numpy()[0])].tobytes()
        if k == 1:
            return residuals.numpy()[:3 * kept * (1 + two_bytes)].tobytes()
        packed = wp.empty(-(-3 * kept // k), dtype=wp.uint8, device=CPU)
        if kept:
            _launch(KE.pack_digits, packed.shape[0], [residuals, 3 * kept, levels, k, packed])
        return packed.numpy().tobytes()

    def blocks():
        if k > 1:
            split_pass()
        return _blocks(codes, words, n, depth)

    offsets, (occupancy, octree, disagree, duplicates) = _both(rows_pass, blocks)
    if duplicates:
        raise CodecError(f"grid.coords contain {duplicates} duplicate voxel(s)")
    num_bits, stray = (int(v) for v in row_totals.numpy())
    exc_streams = _exceptions(exception_rows.numpy(), order.numpy(), coords, verts)
    flags = FLAG_NIBBLE_RESIDUALS if tables.nibble_coded(levels) else 0
    if stray:
        flags |= FLAG_ALL_SPLIT_BITS
        split_stream = split8.numpy().tobytes()
    else:
        split_stream = split_bits.numpy()[:(num_bits + 7) // 8].tobytes()
    if disagree:
        flags |= FLAG_RAW_OCCUPANCY
        occupancy = case.numpy().tobytes()
    return [octree, occupancy, split_stream, offsets, *exc_streams], flags, n, rows, exc


def _exceptions(exception_rows: np.ndarray, order: np.ndarray, coords: np.ndarray, verts: np.ndarray) -> list[bytes]:
    """The two exception streams from (row id, Morton voxel index, group) (E, 3); CodecError on
    non-finite offsets."""
    rows, voxel, group = exception_rows.T.astype(np.int64)
    src = order[voxel]
    offsets = (verts[src, group] - coords[src].astype(np.float32)).astype(np.float32).reshape(-1, 3)
    if not np.isfinite(offsets).all():
        raise CodecError("grid.verts contains NaN or infinite values")
    return exception_streams(rows, offsets)


def _blocks(codes: wp.array, words: wp.array, n: int,
            depth: int) -> tuple[bytes, bytes, bool, int]:
    """The occupancy stream (empty where neighbours disagree on a shared corner: the caller stores the
    whole cases then), the octree stream, whether they disagree, and the number of duplicate codes."""
    tab = _tables()
    masks = wp.empty(n, dtype=wp.uint8, device=CPU)
    parents = wp.empty(n, dtype=wp.uint64, device=CPU)
    context = wp.empty(n, dtype=wp.int32, device=CPU)
    stored = wp.empty(n, dtype=wp.uint8, device=CPU)
    histogram = wp.zeros(tables.NUM_BLOCK_CONTEXTS, dtype=wp.int32, device=CPU)
    totals = wp.zeros(3, dtype=wp.int32, device=CPU)
    _launch(KE.blocks_pass_serial, 1, [n, codes, words, tab["owned"], tab["transfer"], masks, parents, context,
                                       stored, histogram, totals])
    blocks, disagree, duplicates = (int(v) for v in totals.numpy())
    occupancy = b""
    if duplicates:
        return occupancy, b"", bool(disagree), duplicates
    if not disagree:
        out = wp.empty(n, dtype=wp.uint8, device=CPU)
        _launch(KE.scatter_bytes_serial, 1, [n, stored, context, _exclusive_scan(histogram), out])
        occupancy = out.numpy().tobytes()
    return occupancy, _octree(masks.numpy()[:blocks], parents, blocks, depth), bool(disagree), 0


def _octree(last_level: np.ndarray, parents: wp.array, count: int, depth: int) -> bytes:
    """The octree stream: the levels above the last one from the block parents (count,), root first."""
    per_level = [last_level]
    totals = wp.zeros(1, dtype=wp.int32, device=CPU)
    for _ in range(depth - 1):
        masks = wp.empty(count, dtype=wp.uint8, device=CPU)
        up = wp.empty(count, dtype=wp.uint64, device=CPU)
        _launch(KE.octree_level_serial, 1, [count, parents, masks, up, totals])
        count = int(totals.numpy()[0])
        per_level.append(masks.numpy()[:count])
        parents = up
    return np.concatenate(per_level[::-1]).tobytes()


def read(streams: list[bytes], res: int, levels: int, n: int, rows: int, exc: int, flags: int, origin,
         voxel_size: float, device) -> DMCGrid:
    """Inverse of ``write``: the DMCGrid of the Morton layout's raw streams, whose sizes
    ``dmc_file._check_counts`` has checked against the header (n >= 1); CodecError on any
    inconsistency, found before a kernel could index past an array."""
    tab = _tables()
    w_masks, parents, parent_pos, block_histogram = _decode_octree(np.frombuffer(streams[0], dtype=np.uint8),
                                                                   tables.octree_levels(res), n)
    exc_rows, exc_offsets = read_exceptions(streams[4], streams[5], rows, exc)
    w_exc_rows = _wp(exc_rows.astype(np.int32), wp.int32) if exc else wp.zeros(1, dtype=wp.int32, device=CPU)
    case = wp.empty(n, dtype=wp.uint8, device=CPU)
    stored = wp.empty(n, dtype=wp.uint8, device=CPU)
    row_histogram = wp.zeros(tables.NUM_ROW_CONTEXTS, dtype=wp.int32, device=CPU)
    mid_histogram = wp.zeros(tables.NUM_ROW_CONTEXTS, dtype=wp.int32, device=CPU)
    totals = wp.zeros(6, dtype=wp.int32, device=CPU)
    mid = n // 2
    coords = wp.empty((n, 3), dtype=wp.int64, device=CPU)
    leaf_totals = wp.zeros(1, dtype=wp.int32, device=CPU)
    nodes = parents.shape[0]
    occupancy = np.frombuffer(streams[1], dtype=np.uint8)
    kept = rows - exc

    def leaves_and_residuals():
        _launch(KD.octree_leaves_serial, 1, [w_masks, parent_pos, nodes, parents, res, coords, leaf_totals])
        return _residual_values(streams[3], 3 * kept, levels, flags)  # independent of the cases: the shorter side

    cases_inputs = [nodes, w_masks, parent_pos, int(bool(flags & FLAG_RAW_OCCUPANCY)),
                    _wp(occupancy if occupancy.size else np.zeros(1, np.uint8), wp.uint8),
                    wp.empty(n, dtype=wp.uint8, device=CPU), _exclusive_scan(block_histogram), tab["owned"],
                    tab["rank"], tab["transfer"], tab["rows_per_case"], tab["crossing"], tab["popcount"], w_exc_rows,
                    exc, stored, case, row_histogram, mid, mid_histogram, totals]
    # the leaves' coordinates (and the offsets stream's digits) on one thread, their corner cases on the other
    data, _ = _both(leaves_and_residuals, lambda: _launch(KD.cases_serial, 1, cases_inputs))
    if int(leaf_totals.numpy()[0]):
        raise CodecError(f"{int(leaf_totals.numpy()[0])} voxel coordinate(s) outside the grid of resolution {res}")
    foreign, implied_rows, num_bits, mid_rows, mid_exc, mid_bits = (int(v) for v in totals.numpy())
    if foreign:
        raise CodecError("occupancy bits stored for corners that another voxel of the block owns")
    if implied_rows != rows:
        raise CodecError(f"corner cases imply {implied_rows} vertex rows, the header says {rows}")
    split_stream = np.frombuffer(streams[2], dtype=np.uint8)
    if flags & FLAG_ALL_SPLIT_BITS:
        if split_stream.max() > 7:
            raise CodecError("split byte with bits beyond the 3 axes")
    elif len(split_stream) != (num_bits + 7) // 8:
        raise CodecError(f"bit stream has {len(split_stream)} bytes, expected {(num_bits + 7) // 8} for "
                         f"{num_bits} bits")
    occ = np.empty((n, 8), dtype=np.uint8)
    split = np.empty((n, 3), dtype=np.uint8)
    verts = np.empty((n, T.MAX_GROUPS, 3), dtype=np.float32)
    beyond = wp.zeros(1, dtype=wp.int32, device=CPU)
    cursor = np.cumsum(row_histogram.numpy(), dtype=np.int32) - row_histogram.numpy()
    common = [case, coords, tab["rows_per_case"], w_exc_rows, exc, _wp(exc_offsets.reshape(exc, 3), wp.float32)]
    rest = [data, kept, levels, int(levels > 256), _predicted(levels), _dequantised(levels),
            _wp(split_stream if split_stream.size else np.zeros(1, np.uint8), wp.uint8),
            int(bool(flags & FLAG_ALL_SPLIT_BITS)), tab["crossing"], tab["expand"], tab["deposit"], tab["popcount"],
            max(split_stream.size, 1) - 1,
            _wp(occ.view("<u8").reshape(n), wp.uint64), _wp(split, wp.uint8), _wp(verts, wp.float32), beyond]
    # the two halves on two threads, the second starting from the state cases_serial noted at voxel mid
    first, second = _wp(cursor, wp.int32), _wp(cursor + mid_histogram.numpy(), wp.int32)  # both consumed
    _both(lambda: _launch(KD.voxels_serial, 1, [0, mid, 0, 0, 0, *common, first, *rest]),
          lambda: _launch(KD.voxels_serial, 1, [mid, n, mid_rows, mid_exc, mid_bits, *common, second, *rest]))
    if int(beyond.numpy()[0]):
        raise CodecError(f"offset residual beyond the {levels} levels")
    return DMCGrid(res=int(res), coords=torch.from_numpy(coords.numpy()).to(device),
                   corner_occ=torch.from_numpy(occ.view(np.bool_)).to(device),
                   verts=torch.from_numpy(verts).to(device),
                   split_bits=torch.from_numpy(split.view(np.bool_)).to(device),
                   origin=tuple(origin), voxel_size=float(voxel_size))


def _residual_values(data: bytes, count: int, levels: int, flags: int) -> wp.array:
    """The offsets stream's ``count`` folded residuals as bytes (k = ``digits_per_byte`` > 1: unpacked
    digits; FLAG_NIBBLE_RESIDUALS: decoded nibbles; else the stream's one or two byte planes,
    range-checked by ``voxels_out``); CodecError on digit symbols >= levels**k, nonzero padding
    (``engine_numpy.bitpack.unpack_digits``, ``unpack_nibbles``) or escape bytes that do not match
    the escapes."""
    k = tables.digits_per_byte(levels)
    sym = np.frombuffer(data, dtype=np.uint8)
    if flags & FLAG_NIBBLE_RESIDUALS:
        if sym.size < (count + 1) // 2:
            raise CodecError(f"nibble stream has {sym.size} bytes, needs {(count + 1) // 2} for {count} values")
        out = wp.empty(max(count, 1), dtype=wp.uint8, device=CPU)
        totals = wp.zeros(2, dtype=wp.int32, device=CPU)
        if count:
            _launch(KD.unpack_nibbles_serial, 1, [_wp(sym, wp.uint8), sym.size, count, levels, out, totals])
        bad, beyond = (int(v) for v in totals.numpy())
        if bad or (not count and sym.size):
            raise CodecError("nibble stream: escape bytes do not match its escapes, or nonzero padding")
        if beyond:
            raise CodecError(f"offset residual beyond the {levels} levels")
        return out
    if k == 1:
        return _wp(sym if sym.size else np.zeros(1, np.uint8), wp.uint8)
    table, valid = tables.digit_table(levels)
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
    return wp.array(np.ascontiguousarray(tables.digit_table(levels)[0]), dtype=wp.uint8, device=CPU)


def _decode_octree(masks: np.ndarray, depth: int, n: int) -> tuple[wp.array, wp.array, int, np.ndarray]:
    """The octree stream's masks (as a warp array), its last level's nodes (N', 3) int32 and the
    position of their masks, and the histogram (2048,) of the leaves' block contexts, level by level;
    each level's size is checked before it is expanded (``engine_numpy.octree.decode_octree``), and the leaf count
    against n."""
    tab = _tables()
    w_masks = _wp(masks, wp.uint8) if masks.size else wp.zeros(1, dtype=wp.uint8, device=CPU)
    xyz = wp.zeros((1, 3), dtype=wp.int32, device=CPU)
    totals = wp.zeros(2, dtype=wp.int32, device=CPU)
    histogram = wp.zeros(256, dtype=wp.int32, device=CPU)
    pos, nodes, parent_pos = 0, 1, 0
    for level in range(depth):
        if pos + nodes > masks.shape[0]:
            raise CodecError(f"octree stream ends at level {level}: needs {pos + nodes} bytes, has {masks.shape[0]}")
        last = int(level == depth - 1)
        _launch(KD.octree_count_serial, 1, [w_masks, pos, nodes, tab["popcount"], totals, last, histogram])
        children, empty = (int(v) for v in totals.numpy())
        if empty:
            raise CodecError(f"octree node without children at level {level}")
        if children > n:
            raise CodecError(f"octree level {level + 1} has {children} nodes, more than the {n} voxels")
        if not last:
            child = wp.empty((children, 3), dtype=wp.int32, device=CPU)
            _launch(KD.octree_expand_serial, 1, [w_masks, pos, nodes, xyz, child])
            xyz = child
        parent_pos = pos
        pos, nodes = pos + nodes, children
    if pos != masks.shape[0]:
        raise CodecError(f"octree stream has {masks.shape[0] - pos} trailing byte(s)")
    if nodes != n:
        raise CodecError(f"octree describes {nodes} voxels, the header says {n}")
    slots = (np.arange(256)[:, None] >> np.arange(8)) & 1  # context 8 m + s: a child in slot s of mask m
    return w_masks, xyz, parent_pos, (histogram.numpy()[:, None] * slots).reshape(-1).astype(np.int32)
