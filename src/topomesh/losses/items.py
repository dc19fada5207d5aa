"""Per-item means of a tiled batch (``models.tiling``): a loss term computed once over all grids of a
batch, then averaged over each grid's own entries, equals the term computed on each grid alone."""

from __future__ import annotations

import torch

from topomesh.geometry.grid import SparseGrid
from topomesh.models.sparse.tensor import index_counts


def item_mean(values: torch.Tensor, item: torch.Tensor | None, num_items: int) -> torch.Tensor:
    """(B,) mean of the entries of each item: values (M,) or (M, K) (K entries per row), item (M,)
    the item of each row (None: all rows belong to item 0 of 1). An item without entries gets 0
    (still attached to the graph)."""
    v = values if values.dim() == 2 else values.reshape(values.shape[0], 1)
    k = v.shape[1]
    if item is None:
        item = torch.zeros(v.shape[0], dtype=torch.long, device=v.device)
    total = v.new_zeros(num_items).index_add(0, item, v.sum(dim=1))
    count = index_counts(item, num_items, v.dtype) * k
    return total / count.clamp(min=1)


def voxel_items(grid: SparseGrid, voxel_batch: torch.Tensor | None) -> torch.Tensor:
    """(N,) item of each voxel: ``voxel_batch``, or zeros for a single grid."""
    if voxel_batch is None:
        return torch.zeros(grid.num_voxels, dtype=torch.long, device=grid.device)
    return voxel_batch


def corner_items(grid: SparseGrid, voxel_batch: torch.Tensor | None) -> torch.Tensor:
    """(C,) item of each corner (the item of the voxels around it; grids of a tiled batch share no
    corner, so every writer writes the same value)."""
    if voxel_batch is None:
        return torch.zeros(grid.num_corners, dtype=torch.long, device=grid.device)
    out = torch.zeros(grid.num_corners, dtype=torch.long, device=grid.device)
    return out.scatter_(0, grid.voxel_corners.reshape(-1), voxel_batch.repeat_interleave(8))
