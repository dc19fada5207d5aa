"""The codec's view of a DMC record: flat numpy arrays, vertices already quantised.

``VoxelRecords`` is what a layout writes and reads back; ``records_from_grid`` and ``grid_from_records``
convert from and to ``DMCGrid``. All integer work is numpy on the CPU.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from topomesh.codec.engine_numpy import quantize as Q
from topomesh.codec.engine_numpy.morton import morton_encode
from topomesh.codec.engine_numpy.occupancy import pack_bytes_as_bits
from topomesh.codec.errors import CodecError
from topomesh.codec.grid_fields import grid_arrays
from topomesh.codec.tables import dequantise
from topomesh.geometry import dmc_tables as T
from topomesh.geometry.dmc_grid import DMCGrid


@dataclass
class VoxelRecords:
    """Per voxel: coords (N, 3) int64 (None in the encoder of the Morton layout, which only needs the
    Morton codes), case (N,) uint8 (bit c = corner c inside), split (N,) uint8
    (bit a = split bit of axis a). Per stored row (``rows``, see ``quantize.rows_of``): q (R, 3) int32
    quantised offsets (0 on exception rows); exception_rows (E,) int64 increasing, exception_offsets
    (E, 3) float32 exact offsets of those rows."""

    coords: np.ndarray | None
    case: np.ndarray
    split: np.ndarray
    rows: Q.Rows
    q: np.ndarray
    exception_rows: np.ndarray
    exception_offsets: np.ndarray

    @property
    def num_voxels(self) -> int:
        return self.case.shape[0]


def pack_split_bits(split: np.ndarray) -> np.ndarray:
    """(N, 3) bool -> (N,) uint8 with axis a at bit a."""
    b = split.view(np.uint8)
    return b[:, 0] | (b[:, 1] << 1) | (b[:, 2] << 2)


def records_from_grid(grid: DMCGrid, levels: int, morton: bool) -> tuple[VoxelRecords, np.ndarray | None]:
    """Check and quantise a grid's record to ``levels`` levels a coordinate. With ``morton`` the voxels are sorted in
    Morton order (CodecError on duplicates) and their sorted codes returned as well."""
    res = grid.res
    coords, occ, verts, split = grid_arrays(grid)
    n = coords.shape[0]
    if n and (coords.min() < 0 or coords.max() >= res):
        raise CodecError(f"grid.coords must lie in [0, {res}), got values in [{coords.min()}, {coords.max()}]")
    case, split8 = pack_bytes_as_bits(occ), pack_split_bits(split)
    codes, order = None, None
    if morton:
        codes = morton_encode(coords)
        if n > 1 and not bool((codes[1:] > codes[:-1]).all()):
            order = np.argsort(codes)
            codes = codes[order]
        if n > 1 and not bool((codes[1:] != codes[:-1]).all()):
            raise CodecError(f"grid.coords contain {int((codes[1:] == codes[:-1]).sum())} duplicate voxel(s)")
    rows = Q.rows_of(case)  # the row count per voxel does not depend on the order
    if rows.voxel is None:
        # one row a voxel: quantise in the input order and permute integers afterwards (cheaper than floats)
        q, exc, exc_offsets = _quantise_rows(verts[:, 0], coords, levels)
        if order is not None:
            inverse = np.empty_like(order)
            inverse[order] = np.arange(n)
            q, sorted_rows = q[order], inverse[exc]
            by_row = np.argsort(sorted_rows)
            exc, exc_offsets = sorted_rows[by_row], exc_offsets[by_row]
    else:
        src = np.arange(n) if order is None else order
        rows = Q.rows_of(case[src])
        q, exc, exc_offsets = _quantise_rows(verts[src[rows.voxel], rows.group], coords[src][rows.voxel], levels)
    if morton:  # the Morton layout stores codes, not coordinates
        coords = None
        if order is not None:
            case, split8 = case[order], split8[order]
    return VoxelRecords(coords, case, split8, rows, q, exc, exc_offsets), codes


def _quantise_rows(vrows: np.ndarray, corner: np.ndarray, levels: int):
    """Quantise rows (R, 3) of vertices against their voxels' corner 0 (R, 3) int."""
    # float32 verts: vertex - integer corner inside the cell is exact in float32
    dtype = np.float32 if vrows.dtype == np.float32 else np.float64
    offsets = vrows - corner.astype(dtype)
    q, exception = Q.quantise(offsets, levels)
    exc = np.flatnonzero(exception)
    exc_offsets = offsets[exc].astype(np.float32)
    if not np.isfinite(exc_offsets).all():  # only rows outside [0, 1] can be non-finite
        raise CodecError("grid.verts contains NaN or infinite values")
    return q, exc, exc_offsets


def grid_from_records(rec: VoxelRecords, res: int, levels: int, origin, voxel_size: float, device) -> DMCGrid:
    """Dequantise into a DMCGrid on ``device`` (verts float32; rows that were not stored are 0)."""
    n = rec.num_voxels
    offsets = dequantise(rec.q, levels)
    offsets[rec.exception_rows] = rec.exception_offsets
    rows = rec.rows
    verts = np.zeros((n, T.MAX_GROUPS, 3), dtype=np.float32)
    absolute = rows.per_row(rec.coords).astype(np.float32) + offsets
    if rows.voxel is None:
        verts[:, 0] = absolute
    else:
        verts[rows.voxel, rows.group] = absolute
    occ = np.unpackbits(rec.case[:, None], axis=1, bitorder="little").view(bool)
    split = np.unpackbits(rec.split[:, None], axis=1, count=3, bitorder="little").view(bool)
    return DMCGrid(res=int(res), coords=torch.from_numpy(rec.coords).to(device),
                   corner_occ=torch.from_numpy(occ).to(device), verts=torch.from_numpy(verts).to(device),
                   split_bits=torch.from_numpy(split).to(device), origin=tuple(origin), voxel_size=float(voxel_size))
