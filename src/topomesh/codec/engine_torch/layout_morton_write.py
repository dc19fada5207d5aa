"""The Morton layout (``engine_numpy.layout_morton``) written with tensor ops on the grid's device: the
GPU path of ``encode`` (``engine="torch"``; ``"auto"`` for a CUDA grid), byte for byte the streams of
the numpy reference.

Every pass is a whole-tensor op: Morton codes by table lookup, one sort, segment sums for the
octree and block masks (the child slots of a node are distinct powers of two, so their sum is their
OR), stable sorts for the context grouping. The streams are concatenated on the device and copied
to the host once; a handful of scalar checks (coordinates in range, duplicates, exceptions, which
flags apply) are fetched together. The compressor then runs on the host (``container``).
"""

from __future__ import annotations

import functools

import numpy as np
import torch

from topomesh.codec import tables
from topomesh.codec.container import FLAG_ALL_SPLIT_BITS, FLAG_NIBBLE_RESIDUALS, FLAG_RAW_OCCUPANCY
from topomesh.codec.engine_numpy.layout_packed import exception_streams
from topomesh.codec.errors import CodecError
from topomesh.codec.grid_fields import grid_tensors
from topomesh.geometry.dmc_grid import DMCGrid


@functools.cache
def _tables(device: torch.device) -> dict[str, torch.Tensor]:
    """The lookup tables of the layout, once per device."""
    owned, rank, transfer = tables.occupancy_tables()
    host = {"spread": tables.spread_table(10).astype(np.int64),  # 10 bits -> every third of 30
            "rows_per_case": tables.ROWS_PER_CASE, "crossing": tables.CORNER0_CROSSING, "owned": owned, "rank": rank,
            "transfer": transfer}
    return {k: torch.from_numpy(np.ascontiguousarray(v)).to(device) for k, v in host.items()}


@functools.cache
def _predicted(levels: int, device: torch.device) -> torch.Tensor:
    return torch.from_numpy(tables.predicted_table(levels)).to(device)  # (256, 4, 3) int32


def _bits_to_bytes(bits: torch.Tensor) -> torch.Tensor:
    """(N, K <= 8) bool -> (N,) uint8 with column j at bit j."""
    weights = 1 << torch.arange(bits.shape[1], device=bits.device, dtype=torch.int32)
    return (bits.int() * weights).sum(dim=1).to(torch.uint8)


def morton_codes(coords: torch.Tensor, spread: torch.Tensor) -> torch.Tensor:
    """coords (N, 3) int64 in [0, 2**20) -> (N,) int64 Morton codes (``engine_numpy.morton.morton_encode``)."""
    lo = spread[coords & 1023] | (spread[coords >> 10] << 30)  # (N, 3), coords < 2**20
    return (lo[:, 0] << 2) | (lo[:, 1] << 1) | lo[:, 2]


def _runs(keys: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """For sorted keys (N,): the index of each one's run (N,) and the first index of every run (M,)."""
    first = torch.ones_like(keys, dtype=torch.bool)
    first[1:] = keys[1:] != keys[:-1]
    return torch.cumsum(first, 0) - 1, torch.nonzero(first).squeeze(1)


def _child_masks(codes: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Sorted unique codes (N,) -> each node's run index (N,), its parent's child mask (M,) int64 and
    the parent codes (M,)."""
    parent = codes >> 3
    run, first = _runs(parent)
    masks = torch.zeros(first.shape[0], dtype=torch.int64, device=codes.device)
    masks.index_add_(0, run, 1 << (codes & 7))
    return run, masks, parent[first]


def _octree(codes: torch.Tensor, depth: int) -> tuple[torch.Tensor, torch.Tensor]:
    """The octree stream (M,) uint8 of sorted unique codes, root first (``engine_numpy.octree.encode_octree``), and
    each leaf's block context ``8 mask + slot`` (N,) (``engine_numpy.occupancy.block_context``)."""
    run, masks, cur = _child_masks(codes)
    context = (masks[run] << 3) | (codes & 7)
    per_level = [masks]
    for _ in range(depth - 1):
        _, masks, cur = _child_masks(cur)
        per_level.append(masks)
    return torch.cat(per_level[::-1]).to(torch.uint8), context


def _rebuilt_cases(stored: torch.Tensor, context: torch.Tensor, tab: dict[str, torch.Tensor]) -> torch.Tensor:
    """The cases (N,) uint8 that ``engine_numpy.occupancy.decode_occupancy`` rebuilds from the owned bits ``stored``:
    the corners of a voxel's earlier block mates (at most 7 places back in Morton order) copied in."""
    slot, rank = context & 7, tab["rank"][context]
    case = stored.clone()
    idx = torch.nonzero(rank >= 1).squeeze(1)
    for lag in range(1, 8):
        src = idx - lag
        case[idx] |= tab["transfer"][slot[src], slot[idx], stored[src].long()]
        idx = idx[rank[idx] > lag]
    return case


def _residual_bytes(values: torch.Tensor, levels: int) -> torch.Tensor:
    """Folded residuals (M,) int32 in [0, levels) as the offsets stream
    (``engine_numpy.layout_morton._write_residuals``: digits, nibbles or byte planes)."""
    k = tables.digits_per_byte(levels)
    if k > 1:
        pad = (-values.shape[0]) % k
        v = torch.cat((values, values.new_zeros(pad))).reshape(-1, k)
        weights = levels ** torch.arange(k - 1, -1, -1, device=values.device, dtype=torch.int32)
        return (v * weights).sum(dim=1).to(torch.uint8)  # < 256 by the choice of k
    if tables.nibble_coded(levels):
        nib = torch.clamp(values, max=tables.NIBBLE_ESCAPE)
        nib = torch.cat((nib, nib.new_zeros(nib.shape[0] % 2))).reshape(-1, 2)
        escapes = values[values >= tables.NIBBLE_ESCAPE] - tables.NIBBLE_ESCAPE
        return torch.cat(((nib[:, 0] << 4) | nib[:, 1], escapes)).to(torch.uint8)
    if levels <= 256:
        return values.to(torch.uint8)
    return torch.cat(((values & 255).to(torch.uint8), (values >> 8).to(torch.uint8)))


def _quantise(offsets: torch.Tensor, levels: int) -> tuple[torch.Tensor, torch.Tensor]:
    """``engine_numpy.quantize.quantise`` on a tensor: q (R, 3) int32 (0 on exception rows) and exception (R,) bool."""
    scale = float(levels)
    scaled = offsets * scale  # exact product of two floats of the offsets' precision, rounded once
    bad = ~((scaled >= 0.0) & (scaled <= scale))  # NaN fails both comparisons
    exception = bad.any(dim=1)
    q = torch.clamp(scaled, max=scale - 1).masked_fill(exception[:, None], 0.0).to(torch.int32)
    return q, exception


def _fold(q: torch.Tensor, pred: torch.Tensor, levels: int) -> torch.Tensor:
    """``engine_numpy.quantize.fold_residual`` as int32."""
    r = torch.remainder(q - pred, levels)
    r = torch.where(r >= (levels + 1) // 2, r - levels, r)
    return (r << 1) ^ (r >> 31)


def write(grid: DMCGrid, levels: int) -> tuple[list[bytes], int, int, int, int] | None:
    """The Morton layout's streams of ``grid``, flags, N, R and E (as
    ``engine_warp.layout_morton.write``); None for an empty grid (the numpy path writes it)."""
    coords, occ, verts, split = grid_tensors(grid)
    n, res, dev = coords.shape[0], int(grid.res), coords.device
    if n == 0:
        return None
    tab = _tables(dev)
    lo, hi = torch.stack(coords.aminmax()).tolist()
    if lo < 0 or hi >= res:
        raise CodecError(f"grid.coords must lie in [0, {res}), got values in [{lo}, {hi}]")
    codes = morton_codes(coords, tab["spread"])
    codes, order = torch.sort(codes)
    if n > 1:
        duplicates = int((codes[1:] == codes[:-1]).sum())
        if duplicates:
            raise CodecError(f"grid.coords contain {duplicates} duplicate voxel(s)")
    case = _bits_to_bytes(occ[order])
    split3 = split[order]
    count = tab["rows_per_case"][case.long()]
    voxel = torch.repeat_interleave(torch.arange(n, device=dev), count)
    group = torch.arange(voxel.shape[0], device=dev) - (torch.cumsum(count, 0) - count)[voxel]
    src = order[voxel]
    dtype = torch.float32 if verts.dtype == torch.float32 else torch.float64
    offsets = verts[src, group].to(dtype) - coords[src].to(dtype)  # exact for float32 offsets inside the cell
    q, exception = _quantise(offsets, levels)
    keep = ~exception
    row_case = case[voxel].long()
    folded = _fold(q, _predicted(levels, dev)[row_case, group], levels)[keep]
    context = (row_case * 4 + group)[keep]
    folded = folded[torch.sort(context, stable=True).indices]
    residuals = _residual_bytes(folded.T.reshape(-1), levels)

    crossing = tab["crossing"][case.long()]  # (N, 3) bool
    stray = (split3 & ~crossing).any()
    split_bits = split3[crossing]
    split_bits = torch.cat((split_bits, split_bits.new_zeros((-split_bits.shape[0]) % 8)))
    packed_split = _bits_to_bytes(split_bits.reshape(-1, 8))

    octree, block = _octree(codes, tables.octree_levels(res))
    owned = case & tab["owned"][block]
    occupancy = owned[torch.sort(block, stable=True).indices]
    disagree = (_rebuilt_cases(owned, block, tab) != case).any()
    exc_rows = torch.nonzero(exception).squeeze(1)
    stray, disagree = torch.stack((stray, disagree)).tolist()

    flags = (FLAG_ALL_SPLIT_BITS if stray else 0) | (FLAG_RAW_OCCUPANCY if disagree else 0) \
        | (FLAG_NIBBLE_RESIDUALS if tables.nibble_coded(levels) else 0)
    parts = [octree, case if disagree else occupancy, _bits_to_bytes(split3) if stray else packed_split, residuals]
    host = torch.cat(parts).cpu().numpy()
    streams, pos = [], 0
    for t in parts:
        streams.append(host[pos:pos + t.shape[0]].tobytes())
        pos += t.shape[0]
    exc_offsets = offsets[exc_rows].float().cpu().numpy()
    if not np.isfinite(exc_offsets).all():  # only rows outside [0, 1] can be non-finite
        raise CodecError("grid.verts contains NaN or infinite values")
    streams += exception_streams(exc_rows.cpu().numpy(), exc_offsets)
    return streams, flags, n, int(voxel.shape[0]), int(exc_rows.shape[0])
