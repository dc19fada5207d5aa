"""Normalisation of sparse voxel features: per voxel (LayerNorm) or per grid (GroupNorm)."""

from __future__ import annotations

import torch
from torch import nn

from topomesh.models.sparse.tensor import SparseVoxelTensor, index_counts


class SparseLayerNorm(nn.LayerNorm):
    """LayerNorm over the channels of each voxel (statistics never mix voxels)."""

    def forward(self, x: SparseVoxelTensor) -> SparseVoxelTensor:  # type: ignore[override]
        return x.replace(super().forward(x.feats))


class SparseGroupNorm(nn.Module):
    """GroupNorm over the voxels of each grid of the batch: mean and variance per (grid, group) over
    all its voxels and the group's channels, as ``nn.GroupNorm`` on a dense volume holding only them.

    Args:
        num_groups: groups (must divide ``num_channels``).  num_channels: C.  eps: variance floor.
    """

    def __init__(self, num_groups: int, num_channels: int, eps: float = 1e-5, affine: bool = True):
        super().__init__()
        if num_channels % num_groups:
            raise ValueError(f"num_groups ({num_groups}) must divide num_channels ({num_channels})")
        self.num_groups, self.num_channels, self.eps = num_groups, num_channels, eps
        self.weight = nn.Parameter(torch.ones(num_channels)) if affine else None
        self.bias = nn.Parameter(torch.zeros(num_channels)) if affine else None

    def forward(self, x: SparseVoxelTensor) -> SparseVoxelTensor:
        if x.channels != self.num_channels:
            raise ValueError(f"expected {self.num_channels} channels, got {x.channels}")
        n, g = x.num_voxels, self.num_groups
        f = x.feats.reshape(n, g, -1)  # (N, G, C/G)
        b = x.batch
        cnt = (index_counts(b, x.batch_size, f.dtype) * f.shape[2]).clamp(min=1)[:, None]  # (B, 1)
        mean = f.new_zeros((x.batch_size, g)).index_add(0, b, f.sum(dim=2)) / cnt  # (B, G)
        cen = f - mean[b][..., None]
        var = f.new_zeros((x.batch_size, g)).index_add(0, b, (cen * cen).sum(dim=2)) / cnt
        out = (cen * torch.rsqrt(var[b] + self.eps)[..., None]).reshape(n, -1)
        if self.weight is not None:
            out = out * self.weight + self.bias
        return x.replace(out)
