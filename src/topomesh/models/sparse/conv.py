"""Submanifold sparse 3D convolution by neighbour gather (output voxels = input voxels)."""

from __future__ import annotations

import math

import torch
from torch import nn

from topomesh.models.sparse.tensor import SparseVoxelTensor


class SparseConv3d(nn.Module):
    """Submanifold convolution: out_i = b + sum_k W_k x_{n(i, k)} over the kernel offsets k whose
    neighbour n(i, k) exists (absent neighbours contribute zero, as a dense ``conv3d`` with zero
    padding sees them). Equal to ``conv3d(padding=K // 2)`` restricted to the input voxels.

    Args:
        in_channels, out_channels: feature widths.
        kernel_size: odd cube side (3 by default).
        bias: add a learnable bias.

    Weight layout: (K^3, C_in, C_out), offsets in ``tensor.kernel_offsets`` order, i.e. conv3d's
    ``weight[:, :, i, j, l]`` transposed sits at row ``(i * K + j) * K + l``.
    """

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int = 3, bias: bool = True):
        super().__init__()
        if kernel_size % 2 != 1 or kernel_size < 1:
            raise ValueError(f"kernel_size must be a positive odd integer, got {kernel_size}")
        self.in_channels, self.out_channels, self.kernel_size = in_channels, out_channels, kernel_size
        k3 = kernel_size**3
        self.weight = nn.Parameter(torch.empty(k3, in_channels, out_channels))
        self.bias = nn.Parameter(torch.zeros(out_channels)) if bias else None
        bound = 1.0 / math.sqrt(in_channels * k3)  # conv3d's default fan-in scale
        nn.init.uniform_(self.weight, -bound, bound)

    def forward(self, x: SparseVoxelTensor) -> SparseVoxelTensor:
        if x.channels != self.in_channels:
            raise ValueError(f"expected {self.in_channels} input channels, got {x.channels}")
        out = x.feats.new_zeros((x.num_voxels, self.out_channels))
        # one matmul per offset over the pairs that exist keeps memory at O(N C) instead of an
        # (N, K^3, C) gather; index_select / index_add have atomic (fast) backward passes on CUDA,
        # unlike advanced indexing's sort-based one
        for k, (dst, src) in enumerate(x.neighbour_pairs(self.kernel_size)):
            if dst.numel():
                out = out.index_add(0, dst, x.feats.index_select(0, src) @ self.weight[k])
        if self.bias is not None:
            out = out + self.bias
        return x.replace(out)

    def extra_repr(self) -> str:
        return f"{self.in_channels}, {self.out_channels}, kernel_size={self.kernel_size}"
