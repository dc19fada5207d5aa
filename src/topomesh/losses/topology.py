"""Topology loss: BCE of the predicted corner occupancy against the GT signs."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from topomesh.geometry.dmc_grid import DMCGrid
from topomesh.geometry.grid import SparseGrid
from topomesh.losses.items import corner_items, item_mean
from topomesh.models.targets import gt_corner_occupancy


def occupancy_bce_per_item(grid: SparseGrid, corner_logits: torch.Tensor, gt: DMCGrid,
                           voxel_batch: torch.Tensor | None = None, num_items: int = 1) -> torch.Tensor:
    """(num_items,) ``occupancy_bce`` of each grid of a tiled batch (``voxel_batch`` (N,) the item of
    each voxel; None for a single grid)."""
    if corner_logits.shape != (grid.num_corners,):
        raise ValueError(f"corner_logits must have shape ({grid.num_corners},), got {tuple(corner_logits.shape)}")
    target, _ = gt_corner_occupancy(grid, gt)
    bce = F.binary_cross_entropy_with_logits(corner_logits, target.to(corner_logits.dtype), reduction="none")
    return item_mean(bce, corner_items(grid, voxel_batch), num_items)


def occupancy_bce(grid: SparseGrid, corner_logits: torch.Tensor, gt: DMCGrid) -> torch.Tensor:
    """Mean BCE over the corners of the predicted ``grid`` (0 without corners).

    Args:
        grid: predicted sparse grid (C corners).
        corner_logits: (C,) occupancy logits (> 0 inside).
        gt: the GT record at the same resolution. Predicted corners that are not GT corners count as
            outside (the GT keeps only surface voxels, so such corners lie off the surface band).
    """
    return occupancy_bce_per_item(grid, corner_logits, gt)[0]
