"""Regularisers: FlexiCubes' L_dev and the corner consistency term (TRELLIS)."""

from __future__ import annotations

from collections.abc import Mapping

import torch

from topomesh.geometry.flexicubes import DMCMesh
from topomesh.geometry.grid import SparseGrid
from topomesh.losses.items import item_mean, voxel_items
from topomesh.models.decoder.output import corner_mean
from topomesh.models.sparse.tensor import index_counts


def flexicubes_dev_per_item(mesh: DMCMesh, voxel_batch: torch.Tensor | None = None,
                            num_items: int = 1) -> torch.Tensor:
    """(num_items,) ``flexicubes_dev`` of each grid of a tiled batch (``voxel_batch`` (N,) the item of
    each voxel; None for a single grid)."""
    topo = mesh.topology
    items = voxel_items(topo.grid, voxel_batch)[topo.vert_voxel]
    return item_mean(mesh.reg_dev, items, num_items)


def flexicubes_dev(mesh: DMCMesh) -> torch.Tensor:
    """Mean over dual vertices of L_dev (FlexiCubes eq. 8, ``mesh.reg_dev``); 0 for an empty mesh."""
    return flexicubes_dev_per_item(mesh)[0]


def corner_consistency_per_item(grid: SparseGrid, voxel_corner_values: Mapping[str, torch.Tensor],
                                voxel_batch: torch.Tensor | None = None, num_items: int = 1) -> torch.Tensor:
    """(num_items,) ``corner_consistency`` of each grid of a tiled batch (``voxel_batch`` (N,) the item
    of each voxel; None for a single grid)."""
    idx = grid.voxel_corners  # (N, 8)
    for name, v in voxel_corner_values.items():
        if v.dim() != 3 or v.shape[:2] != idx.shape:
            raise ValueError(f"{name} must have shape ({idx.shape[0]}, 8, K), got {tuple(v.shape)}")
    if not voxel_corner_values:
        raise ValueError("voxel_corner_values is empty")
    # every attribute has the same entries, so the sum over attributes of their means is the mean of
    # the summed deviations: one average for all of them
    v = torch.cat(list(voxel_corner_values.values()), dim=2)  # (N, 8, K total)
    dev = (v - corner_mean(grid, v)[idx]).square().sum(dim=2)  # (N, 8)
    shared = (index_counts(idx.reshape(-1), grid.num_corners) > 1)[idx]  # (N, 8)
    items = torch.where(shared, voxel_items(grid, voxel_batch)[:, None], num_items)  # unshared: extra item
    return item_mean(dev.reshape(-1), items.reshape(-1), num_items + 1)[:num_items]


def corner_consistency(grid: SparseGrid, voxel_corner_values: Mapping[str, torch.Tensor]) -> torch.Tensor:
    """Variance of each corner attribute across the voxels that share the corner, summed over the
    attributes and averaged over the (voxel, corner) entries of corners shared by 2+ voxels.

    Args:
        grid: the sparse grid (N voxels).
        voxel_corner_values: name -> (N, 8, K) per-voxel values at the voxels' corners.
    """
    return corner_consistency_per_item(grid, voxel_corner_values)[0]
