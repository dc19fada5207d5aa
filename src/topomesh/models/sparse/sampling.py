"""Resampling of sparse voxel tensors by a factor of 2.

Downsampling maps voxel ``(b, x, y, z)`` to its parent ``(b, x // 2, y // 2, z // 2)`` and pools the
children's features (mean or max, by scatter). Upsampling gives every voxel its 8 children
``2 (x, y, z) + (i, j, k)``, child ``c = i + 2 j + 4 k`` (the cube-corner numbering of
``dmc_tables``), with features from a learned linear split (one C_out slice per child) or a plain
copy (to be mixed by a following convolution). Children come parent-major: row ``8 p + c``.
"""

from __future__ import annotations

import torch
from torch import nn

from topomesh.geometry import dmc_tables as T
from topomesh.geometry.grid import device_const
from topomesh.models.sparse.tensor import SparseVoxelTensor, index_counts, voxel_keys


def parent_index(x: SparseVoxelTensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Parents of the voxels of ``x``: unique parent coords (M, 4) in key order and the parent row
    (N,) of every voxel. Cached on ``x``."""
    if "parents" not in x._cache:
        pc = torch.cat((x.coords[:, :1], x.coords[:, 1:] // 2), dim=1)
        keys, inv = torch.unique(voxel_keys(pc, x.res // 2), return_inverse=True)
        parents = torch.empty((keys.numel(), 4), dtype=torch.long, device=x.device)
        parents[inv] = pc
        x._cache["parents"] = (parents, inv)
    return x._cache["parents"]


def sparse_downsample(x: SparseVoxelTensor, mode: str = "mean") -> SparseVoxelTensor:
    """Pool ``x`` onto the parent voxels at ``res // 2``. mode: 'mean' or 'max'."""
    if x.res % 2:
        raise ValueError(f"cannot downsample an odd resolution ({x.res})")
    if mode not in ("mean", "max"):
        raise ValueError(f"mode must be 'mean' or 'max', got {mode!r}")
    parents, inv = parent_index(x)
    m = parents.shape[0]
    if mode == "mean":
        cnt = index_counts(inv, m, x.feats.dtype).clamp(min=1)[:, None]
        feats = x.feats.new_zeros((m, x.channels)).index_add(0, inv, x.feats) / cnt
    else:
        idx = inv[:, None].expand(-1, x.channels)
        feats = x.feats.new_zeros((m, x.channels)).scatter_reduce(0, idx, x.feats, "amax", include_self=False)
    return SparseVoxelTensor(parents, feats, x.res // 2, x.batch_size, validate=False)


def child_coords(coords: torch.Tensor) -> torch.Tensor:
    """(8N, 4) children of voxels (N, 4), parent-major, child c = i + 2 j + 4 k."""
    off = device_const(T.CUBE_CORNERS, coords.device)  # (8, 3)
    xyz = coords[:, None, 1:] * 2 + off[None]
    b = coords[:, None, :1].expand(-1, 8, -1)
    return torch.cat((b, xyz), dim=-1).reshape(-1, 4)


class SparseDownsample(nn.Module):
    """Parameter-free ×2 pooling (see ``sparse_downsample``)."""

    def __init__(self, mode: str = "mean"):
        super().__init__()
        if mode not in ("mean", "max"):
            raise ValueError(f"mode must be 'mean' or 'max', got {mode!r}")
        self.mode = mode

    def forward(self, x: SparseVoxelTensor) -> SparseVoxelTensor:
        return sparse_downsample(x, self.mode)


class SparseUpsample(nn.Module):
    """Every voxel -> its 8 children at ``2 res``.

    Args:
        in_channels: C_in.  out_channels: C_out per child.
        mode: 'linear' (a learned Linear(C_in, 8 C_out) whose slice c feeds child c) or 'repeat'
            (children copy the parent's features; requires C_in == C_out).
    """

    def __init__(self, in_channels: int, out_channels: int, mode: str = "linear"):
        super().__init__()
        if mode not in ("linear", "repeat"):
            raise ValueError(f"mode must be 'linear' or 'repeat', got {mode!r}")
        if mode == "repeat" and in_channels != out_channels:
            raise ValueError("mode 'repeat' needs in_channels == out_channels")
        self.in_channels, self.out_channels, self.mode = in_channels, out_channels, mode
        self.split = nn.Linear(in_channels, 8 * out_channels) if mode == "linear" else None

    def forward(self, x: SparseVoxelTensor) -> SparseVoxelTensor:
        if x.channels != self.in_channels:
            raise ValueError(f"expected {self.in_channels} input channels, got {x.channels}")
        if self.split is not None:
            feats = self.split(x.feats).reshape(-1, self.out_channels)  # (8N, C_out), parent-major
        else:
            feats = x.feats.repeat_interleave(8, dim=0)
        return SparseVoxelTensor(child_coords(x.coords), feats, x.res * 2, x.batch_size, validate=False)
