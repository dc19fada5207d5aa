"""The Morton layout (``engine_numpy.layout_morton``) read with tensor ops on the target device: the GPU
path of ``decode`` (``engine="torch"``; ``"auto"`` for a CUDA device), the same grid as the numpy
reference (``engine_numpy.layout_morton.read`` + ``engine_numpy.records.grid_from_records``), bit for
bit.

The six raw streams are copied to the device once, in one buffer. Then every pass is a whole-tensor
op (int64 and smaller: no uint64, which CUDA tensors lack): the octree's level starts as iterates of
a prefix sum of child counts, each level expanded by repeating every node its popcount times, the
corner cases by one gather over the 7 lags, the context grouping of occupancy and residuals by
stable sorts, the vertices dequantised in float64 and rounded to float32 as ``tables.dequantise``
does. The host waits twice: once for the octree's level sizes (needed to allocate the levels; each
checked against N before its level is expanded), once for every other check of the streams
(coordinates, owned corners, row count, split bits, exceptions, residual range), fetched together
and raised in the reference's order, with its messages, before any index they guard is used.
"""

from __future__ import annotations

import functools

import numpy as np
import torch

from topomesh.codec import tables
from topomesh.codec.container import FLAG_ALL_SPLIT_BITS, FLAG_NIBBLE_RESIDUALS, FLAG_RAW_OCCUPANCY
from topomesh.codec.errors import CodecError
from topomesh.geometry import dmc_tables as T
from topomesh.geometry.dmc_grid import DMCGrid

_EXCEPTION_KEY = tables.NUM_ROW_CONTEXTS  # sorts after every row context 4 case + group


@functools.cache
def _tables(device: torch.device) -> dict[str, torch.Tensor]:
    """The lookup tables of the layout, once per device."""
    owned, rank, transfer = tables.occupancy_tables()
    byte = np.arange(256)
    bits = ((byte[:, None] >> np.arange(8)) & 1).astype(bool)  # (256, 8): bit j of each byte
    # transfer[t, s, stored_t] flattened, plus one 0 entry that voxels without a voxel `lag` back in their block read
    transfer_flat = np.append(transfer.reshape(-1), np.uint8(0))
    slot = np.arange(8)
    nth_slot = np.zeros((256, 8), dtype=np.int64)  # the j-th set bit of each mask
    for m in range(256):
        present = np.flatnonzero(bits[m])
        nth_slot[m, :present.size] = present
    slot_code = ((slot >> 2) & 1) << 42 | ((slot >> 1) & 1) << 21 | (slot & 1)  # x most significant, packed
    host = {"popcount": tables.POPCOUNT, "bits": bits, "bits3": bits[:, :3],
            "nth_slot": nth_slot.reshape(-1), "slot_code": slot_code[nth_slot].reshape(-1),
            "lags": np.arange(1, 8)[:, None],
            "owned": owned, "rank": rank.astype(np.int64), "transfer": transfer_flat,
            "rows_per_case": tables.ROWS_PER_CASE.astype(np.int64), "crossing": tables.CORNER0_CROSSING}
    return {k: torch.from_numpy(np.ascontiguousarray(v)).to(device) for k, v in host.items()}


@functools.lru_cache(maxsize=64)
def _predicted(levels: int, device: torch.device) -> torch.Tensor:
    """(1024, 3) int32 quantised prediction by row context ``4 case + group``."""
    return torch.from_numpy(np.ascontiguousarray(tables.predicted_table(levels).reshape(-1, 3))).to(device)


@functools.lru_cache(maxsize=64)
def _digits(levels: int, device: torch.device) -> torch.Tensor:
    """(256, k) uint8 base-``levels`` digits of every byte (``tables.digit_table``)."""
    return torch.from_numpy(np.ascontiguousarray(tables.digit_table(levels)[0])).to(device)


def _gather(table: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """``table[idx]`` for an int64 index of any shape (index_select: a plain gather, several times faster
    than advanced indexing on the CPU)."""
    return torch.index_select(table, 0, idx.reshape(-1)).view(*idx.shape, *table.shape[1:])


def _upload(streams: list[bytes], device: torch.device) -> list[torch.Tensor]:
    """The streams as (len,) uint8 views of one device buffer, each starting at a multiple of 16 bytes
    (so that the exception offsets can be viewed as float32): one host copy, one transfer (from pinned
    memory for CUDA, so that it runs while the first kernels are queued)."""
    starts, total = [], 0
    for s in streams:
        starts.append(total)
        total += -(-len(s) // 16) * 16
    if device.type == "cuda":
        host = torch.empty(max(total, 1), dtype=torch.uint8, pin_memory=True)  # cached by torch's host allocator
        view = host.numpy()
        for s, o in zip(streams, starts, strict=True):
            view[o:o + len(s)] = np.frombuffer(s, dtype=np.uint8)
        flat = host.to(device, non_blocking=True)
    else:
        buf = bytearray(max(total, 1))
        for s, o in zip(streams, starts, strict=True):
            buf[o:o + len(s)] = s
        flat = torch.frombuffer(buf, dtype=torch.uint8).to(device)
    return [flat[o:o + len(s)] for s, o in zip(streams, starts, strict=True)]


def _level_sizes(masks: torch.Tensor, depth: int, n: int, tab: dict) -> tuple[list[int], torch.Tensor]:
    """Nodes per octree level (depth + 1,), root first, leaves last, from the masks stream (M,) uint8,
    and the masks' child counts and their exclusive prefix sums P (2, M); CodecError as
    ``engine_numpy.octree.decode_octree``, with its messages.

    Every node but the root is a child, so the levels before l + 1 hold 1 + P[pos_l] nodes: the
    level starts are the iterates pos_{l+1} = 1 + P[pos_l] from pos_0 = 0, one gather each on the
    device (clamped to M + 1, past which the stream has ended), fetched by the host once."""
    m = masks.shape[0]
    if m == 0:
        raise CodecError("octree stream ends at level 0: needs 1 bytes, has 0")
    popcount = _gather(tab["popcount"], masks.long())
    # inclusive scans, one 1-d scan each (on CUDA a scan along a dim of a 2-d tensor is far slower)
    children = torch.cumsum(popcount, dim=0)
    empty = torch.cumsum(masks == 0, dim=0)
    step = torch.cat((torch.ones(1, dtype=torch.int64, device=masks.device), children + 1)).clamp_(max=m + 1)
    step = torch.cat((step, step.new_full((1,), m + 1)))  # (M + 2,): 1 + P[b], and M + 1 stays
    starts = [torch.zeros(1, dtype=torch.int64, device=masks.device)]
    for _ in range(depth + 1):
        starts.append(_gather(step, starts[-1]))
    starts = torch.cat(starts)  # (depth + 2,)
    at = starts.clamp(max=m) - 1  # P and the empty count before each start (exact up to the first failed check)
    before = torch.stack((children, empty)).index_select(1, at.clamp(min=0)) * (at >= 0)
    host = torch.cat((starts, (before[:, 1:] - before[:, :-1]).reshape(-1))).tolist()
    pos, count, empties = host[:depth + 2], host[depth + 2:2 * depth + 3], host[2 * depth + 3:]
    sizes = [1]
    for level in range(depth):
        if pos[level + 1] > m:  # clamped: the level needs its start plus its nodes
            raise CodecError(f"octree stream ends at level {level}: needs {pos[level] + sizes[level]} bytes, has {m}")
        if empties[level]:
            raise CodecError(f"octree node without children at level {level}")
        if count[level] > n:
            raise CodecError(f"octree level {level + 1} has {count[level]} nodes, more than the {n} voxels")
        sizes.append(count[level])
    if pos[depth] != m:
        raise CodecError(f"octree stream has {m - pos[depth]} trailing byte(s)")
    if sizes[-1] != n:
        raise CodecError(f"octree describes {sizes[-1]} voxels, the header says {n}")
    return sizes, torch.stack((popcount, children - popcount))


def _decode_octree(masks: torch.Tensor, depth: int, n: int, tab: dict) -> tuple[torch.Tensor, torch.Tensor]:
    """Leaves (N, 3) int64 in Morton order and their block contexts ``8 mask + slot`` (N,) int64.

    Level by level, the children of K nodes (count of them, already checked): each node repeated
    its popcount times (the Morton order: node-major, slots increasing), the child of global index c
    (over the whole stream) being the j = c - prefix[parent]-th set bit of its parent's mask, looked up
    by ``8 mask + j``. Coordinates are packed ``x << 42 | y << 21 | z`` (< 2**20 each), so that one
    shift makes room for the child's bits on all three axes."""
    sizes, (popcount, prefix) = _level_sizes(masks, depth, n, tab)
    device = masks.device
    lookup = (masks.long() << 3) - prefix  # 8 mask - children before the byte: + c gives 8 mask + j
    xyz = torch.zeros(1, dtype=torch.int64, device=device)
    pos = before = 0  # first byte of the level, children of the bytes before it
    for level in range(depth):
        k, count = sizes[level], sizes[level + 1]
        node = torch.repeat_interleave(popcount[pos:pos + k], output_size=count)  # (count,) parent in [0, k)
        idx = _gather(lookup[pos:pos + k], node) + torch.arange(before, before + count, device=device)
        xyz = (_gather(xyz, node) << 1) | _gather(tab["slot_code"], idx)
        pos, before = pos + k, before + count
    coords = torch.stack(((xyz >> 42) & 0x1FFFFF, (xyz >> 21) & 0x1FFFFF, xyz & 0x1FFFFF), dim=1)
    return coords, (idx & ~7) | _gather(tab["nth_slot"], idx)


def _cases(data: torch.Tensor, context: torch.Tensor, tab: dict) -> tuple[torch.Tensor, torch.Tensor]:
    """Corner cases (N,) uint8 from the context-grouped occupancy stream (N,)
    (``engine_numpy.occupancy.decode_occupancy``), and whether a voxel stores bits of corners it does
    not own (0-d bool).

    A voxel's other corners are copied from the voxels up to 7 places back in its block (blocks are
    contiguous in Morton order; a voxel of rank r in its block has r of them), all 7 lags in one
    gather. Each corner has one owner, so the copied bit sets are disjoint, and their OR a sum (on a
    stream with foreign bits the sum may carry, but that stream is refused before the cases are used)."""
    n = context.shape[0]
    device = context.device
    order = torch.sort(context.to(torch.int16), stable=True).indices
    stored = torch.empty_like(data)
    stored.index_copy_(0, order, data)
    foreign = (stored & ~_gather(tab["owned"], context)).any()
    slot = context & 7
    src_part = (slot << 11) | stored.long()  # transfer[t, s, b] at 2048 t + 256 s + b
    lag = tab["lags"]  # (7, 1): 1..7
    src = _gather(src_part, (torch.arange(n, device=device) - lag).clamp_(min=0))  # (7, N)
    has_src = _gather(tab["rank"], context) >= lag  # (7, N)
    idx = torch.where(has_src, src + (slot << 8), tab["transfer"].shape[0] - 1)  # the spare entry holds 0
    return (stored + _gather(tab["transfer"], idx).sum(dim=0, dtype=torch.uint8)), foreign


def _residuals(data: torch.Tensor, count: int, levels: int, nibbles: bool, stats: list) -> torch.Tensor:
    """The offsets stream's ``count`` folded residuals (count,) (``engine_numpy.layout_morton._read_residuals``);
    appends the range checks (digit symbol max or, nibble-coded, the number of escapes; nonzero
    padding; value max) to ``stats``."""
    k = tables.digits_per_byte(levels)
    zero = torch.zeros((), dtype=torch.int64, device=data.device)
    if nibbles:
        half = (count + 1) // 2
        if data.shape[0] < half:
            raise CodecError(f"nibble stream has {data.shape[0]} bytes, needs {half} for {count} values")
        nib = torch.stack((data[:half] >> 4, data[:half] & 15), dim=1).reshape(-1)
        escaped = nib[:count] == tables.NIBBLE_ESCAPE
        # the escape bytes in order, read safely whatever their number (it is checked after the wait)
        extra = torch.cat((data[half:], data.new_zeros(1))).int()
        idx = (torch.cumsum(escaped, dim=0) - 1).clamp_(0, data.shape[0] - half)
        z = torch.where(escaped, tables.NIBBLE_ESCAPE + _gather(extra, idx), nib[:count].int())
        stats += [escaped.sum(), nib[count:].any().long(), z.max().long() if count else zero]
        return z
    if k > 1:
        if data.shape[0] != -(-count // k):
            raise CodecError(f"digit stream has {data.shape[0]} bytes, expected {-(-count // k)} for {count} values")
        flat = _digits(levels, data.device)[data.long()].reshape(-1)
        stats += [data.max().long() if count else zero, flat[count:].any().long(), zero]
        return flat[:count]
    nbytes = 1 if levels <= 256 else 2
    if data.shape[0] != count * nbytes:
        raise CodecError(f"byte-plane stream has {data.shape[0]} bytes, expected {count} x {nbytes}")
    z = data if nbytes == 1 else data[:count].int() | (data[count:].int() << 8)
    stats += [zero, zero, z.max().long() if count else zero]
    return z


def _exceptions(rows_data: torch.Tensor, offsets_data: torch.Tensor, rows: int, exc: int,
                stats: list) -> tuple[torch.Tensor, torch.Tensor]:
    """Exception row ids (E,) int64 and offsets (E, 3) float32 (``engine_numpy.layout_packed.read_exceptions``);
    appends the checks (bad deltas, last id, non-finite offsets) to ``stats``."""
    if rows_data.shape[0] != 8 * exc:
        raise CodecError(f"byte-plane stream has {rows_data.shape[0]} bytes, expected {exc} x 8")
    if offsets_data.shape[0] != 12 * exc:
        raise CodecError(f"exception offsets: {offsets_data.shape[0]} bytes for {exc} rows")
    planes = rows_data.view(8, exc).long()
    # the 7 low bytes: < 2**56, no int64 overflow; a nonzero top byte is a delta >= 2**56 > rows anyway
    shifts = torch.arange(0, 56, 8, device=planes.device)[:, None]
    deltas = (planes[:7] << shifts).sum(dim=0)
    bad = (planes[7] != 0).any() | (deltas >= rows).any() | (deltas[1:] == 0).any()
    ids = torch.cumsum(deltas, dim=0)  # each delta < rows once ``bad`` is clear: no overflow
    offsets = offsets_data.view(torch.float32).view(exc, 3)
    stats += [bad.long(), ids[-1], (~torch.isfinite(offsets)).any().long()]
    return ids, offsets


def read(streams: list[bytes], res: int, levels: int, n: int, rows: int, exc: int, flags: int, origin,
         voxel_size: float, device) -> DMCGrid:
    """The DMCGrid on ``device`` of the Morton layout's 6 raw streams, whose sizes ``dmc_file._check_counts``
    has checked against the header (n >= 1); CodecError on any inconsistency, as the numpy reference."""
    device = torch.device(device)
    if device.type == "cuda" and device.index is None:  # one cache entry per card, not per spelling
        device = torch.device("cuda", torch.cuda.current_device())
    tab = _tables(device)
    octree, occupancy, split_stream, offsets_stream, exc_rows_stream, exc_offsets_stream = _upload(streams, device)
    coords, context = _decode_octree(octree, tables.octree_levels(res), n, tab)
    if occupancy.shape[0] != n:
        raise CodecError(f"occupancy stream has {occupancy.shape[0]} bytes for {n} voxels")

    # everything checked before the second (and last) wait, computed without any index it guards
    zero = torch.zeros((), dtype=torch.int64, device=device)
    if flags & FLAG_RAW_OCCUPANCY:
        case, foreign = occupancy, zero
    else:
        case, foreign = _cases(occupancy, context, tab)
    case_idx = case.long()
    per_voxel = _gather(tab["rows_per_case"], case_idx)  # (N,)
    crossing = _gather(tab["crossing"], case_idx)  # (N, 3) bool
    all_split = bool(flags & FLAG_ALL_SPLIT_BITS)
    if all_split and split_stream.shape[0] != n:
        raise CodecError(f"split stream has {split_stream.shape[0]} bytes for {n} voxels")
    stats = [coords.max(), foreign.long(), per_voxel.sum(), (per_voxel != 1).any().long(),
             split_stream.max().long() if all_split else crossing.sum()]
    if exc:
        exc_ids, exc_offsets = _exceptions(exc_rows_stream, exc_offsets_stream, rows, exc, stats)
    else:
        stats += [zero, zero, zero]
    kept = rows - exc
    nibbles = bool(flags & FLAG_NIBBLE_RESIDUALS)
    folded = _residuals(offsets_stream, 3 * kept, levels, nibbles, stats)
    (outside, foreign, implied_rows, several, split_value, bad_delta, last_id, non_finite, symbol_max, padding,
     value_max) = torch.stack(stats).tolist()
    if outside >= res:
        raise CodecError(f"voxel coordinate {outside} outside the grid of resolution {res}")
    if foreign:
        raise CodecError("occupancy bits stored for corners that another voxel of the block owns")
    if implied_rows != rows:
        raise CodecError(f"corner cases imply {implied_rows} vertex rows, the header says {rows}")
    if all_split and split_value > 7:
        raise CodecError("split byte with bits beyond the 3 axes")
    if not all_split and split_stream.shape[0] != (split_value + 7) // 8:
        raise CodecError(f"bit stream has {split_stream.shape[0]} bytes, expected {(split_value + 7) // 8} for "
                         f"{split_value} bits")
    if bad_delta:
        raise CodecError("exception rows are not strictly increasing row ids")
    if exc and last_id >= rows:
        raise CodecError(f"exception row {last_id} beyond the {rows} stored rows")
    if non_finite:
        raise CodecError("exception offsets contain NaN or infinite values")
    k = tables.digits_per_byte(levels)
    valid = levels**k
    if k > 1 and valid < 256 and symbol_max >= valid:
        raise CodecError(f"digit symbol {symbol_max} beyond {levels}**{k}")
    if padding:
        raise CodecError(f"nonzero padding in the {'nibble' if nibbles else 'digit'} stream")
    half = (3 * kept + 1) // 2
    if nibbles and symbol_max != offsets_stream.shape[0] - half:
        raise CodecError(f"nibble stream has {offsets_stream.shape[0] - half} escape bytes for {symbol_max} escapes")
    if k == 1 and value_max >= levels:
        raise CodecError(f"offset residual {value_max} beyond the {levels} levels")

    # split bits: whole bytes, or the crossing edges' bits in voxel-major order
    if all_split:
        split = _gather(tab["bits3"], split_stream.long())
    elif split_value == 0:
        split = torch.zeros((n, 3), dtype=torch.bool, device=device)
    else:
        present = crossing.reshape(-1)
        bit = (torch.cumsum(present, dim=0) - 1).clamp_(min=0)
        split = (((_gather(split_stream, bit >> 3).long() >> (bit & 7)) & 1).bool() & present).view(n, 3)

    # rows: voxel and group of each (None: one row a voxel), and their context 4 case + group
    if several:
        voxel = torch.repeat_interleave(torch.arange(n, device=device), per_voxel, output_size=rows)
        start = torch.cumsum(per_voxel, dim=0) - per_voxel
        group = torch.arange(rows, device=device) - _gather(start, voxel)
        row_context = (_gather(case_idx, voxel) << 2) | group
    else:
        voxel = group = None
        row_context = case_idx << 2
    key = row_context.to(torch.int16)
    if exc:
        key.index_fill_(0, exc_ids, _EXCEPTION_KEY)
    # kept rows in stream order: by context, stably (so in row order within one), exceptions last
    order = torch.sort(key, stable=True).indices[:kept]
    z = folded.view(3, kept).T.int()  # (M, 3), component-major stream
    pred = _gather(_predicted(levels, device), _gather(row_context, order))
    q = torch.remainder(pred + ((z >> 1) ^ -(z & 1)), levels)
    offsets = torch.empty((rows, 3), dtype=torch.float32, device=device)
    offsets.index_copy_(0, order, ((q.double() + 0.5) * (1.0 / levels)).float())  # as ``tables.dequantise`` rounds it
    if exc:
        offsets.index_copy_(0, exc_ids, exc_offsets)
    verts = torch.zeros((n, T.MAX_GROUPS, 3), dtype=torch.float32, device=device)
    if voxel is None:
        verts[:, 0] = coords.float() + offsets
    else:
        verts.view(-1, 3).index_copy_(0, voxel * T.MAX_GROUPS + group, _gather(coords, voxel).float() + offsets)
    return DMCGrid(res=int(res), coords=coords, corner_occ=_gather(tab["bits"], case_idx), verts=verts,
                   split_bits=split, origin=tuple(origin), voxel_size=float(voxel_size))
