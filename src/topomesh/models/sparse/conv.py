"""Submanifold sparse 3D convolution by neighbour gather (output voxels = input voxels).

Two implementations of the same operator (``SparseConv3d.impl``):

- ``gather_gemm`` (default): one gather of every voxel's K^3 neighbours into an (N, K^3 C) block,
  absent neighbours reading an appended zero row, and one GEMM with the (K^3 C, C_out) weight. A
  custom backward keeps it at two gathers and two GEMMs: the input gradient is the same gather on
  the output gradient with the kernel reversed (voxel j is the neighbour at offset k of voxel i
  exactly when i is the neighbour at offset -k of j), and the weight gradient re-gathers the input
  instead of keeping the block alive between forward and backward. Rows are processed in chunks of
  at most ``chunk_elements`` gathered values (by default large on a GPU, cache-sized on a CPU),
  which bounds the extra memory.
- ``per_offset``: one gather, matmul and scatter per kernel offset over the neighbour pairs that
  exist (3 K^3 kernels forward, about twice that backward); the reference, and the path of the
  first GPU measurements.
"""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.autograd.function import once_differentiable

from topomesh.models.sparse.tensor import SparseVoxelTensor

CONV_IMPLS = ("gather_gemm", "per_offset")
# gathered values per chunk: on a GPU 1 GiB in float32 (few, large GEMMs); on a CPU 2 MiB, a block that
# stays in cache between its gather and its GEMM and that the allocator reuses without page faults
# (2x faster than one large block at 32^3, batch 8)
DEFAULT_CHUNK_ELEMENTS = {"cuda": 1 << 28}
CPU_CHUNK_ELEMENTS = 1 << 19


def _row_chunks(rows: int, width: int, chunk_elements: int) -> list[tuple[int, int]]:
    step = max(1, chunk_elements // max(1, width))
    return [(a, min(a + step, rows)) for a in range(0, rows, step)] or [(0, 0)]


def _gather(padded: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """(M, K^3 C) rows of padded (N + 1, C) at index (M, K^3)."""
    return padded.index_select(0, index.reshape(-1)).reshape(index.shape[0], index.shape[1] * padded.shape[1])


def _padded(t: torch.Tensor) -> torch.Tensor:
    return torch.cat((t, t.new_zeros((1, t.shape[1]))))


class _GatherGemm(torch.autograd.Function):
    """out = gather(feats, index) @ weight + bias; feats (N, C), weight (K^3 C, C_out), index (N, K^3)
    rows into feats with N for an absent neighbour. The input gradient needs the kernel offsets
    ordered so that offset ``K^3 - 1 - k`` is the negation of offset k (``kernel_offsets`` is)."""

    @staticmethod
    def forward(ctx, feats, weight, bias, index, chunk_elements):
        n, c = feats.shape
        k3 = index.shape[1]
        padded = _padded(feats)
        chunks = _row_chunks(n, k3 * c, chunk_elements)
        if len(chunks) == 1:
            g = _gather(padded, index)
            out = g @ weight if bias is None else torch.addmm(bias, g, weight)
        else:
            out = feats.new_empty((n, weight.shape[1]))
            for a, b in chunks:
                g = _gather(padded, index[a:b])
                if bias is None:
                    torch.mm(g, weight, out=out[a:b])
                else:
                    torch.addmm(bias, g, weight, out=out[a:b])
        ctx.save_for_backward(feats, weight, index)
        ctx.has_bias, ctx.chunk_elements = bias is not None, chunk_elements
        return out

    @staticmethod
    @once_differentiable
    def backward(ctx, grad_out):
        feats, weight, index = ctx.saved_tensors
        n, c = feats.shape
        k3, c_out = index.shape[1], weight.shape[1]
        grad_out = grad_out.contiguous()
        grad_feats = grad_weight = grad_bias = None
        if ctx.needs_input_grad[0]:
            # dX_j = sum_k dY_{n(j, -k)} W_k^T: the forward gather on dY with the kernel reversed
            w_rev = weight.reshape(k3, c, c_out).flip(0).transpose(1, 2).reshape(k3 * c_out, c)
            padded = _padded(grad_out)
            chunks = _row_chunks(n, k3 * c_out, ctx.chunk_elements)
            if len(chunks) == 1:
                grad_feats = _gather(padded, index) @ w_rev
            else:
                grad_feats = feats.new_empty((n, c))
                for a, b in chunks:
                    torch.mm(_gather(padded, index[a:b]), w_rev, out=grad_feats[a:b])
        if ctx.needs_input_grad[1]:
            padded = _padded(feats)
            chunks = _row_chunks(n, k3 * c, ctx.chunk_elements)
            if len(chunks) == 1:
                # (dY^T G)^T rather than G^T dY: the same product, twice as fast on CPU BLAS
                grad_weight = (grad_out.t() @ _gather(padded, index)).t()
            else:  # chunk products summed in float32 at least
                acc = torch.zeros(weight.shape, dtype=torch.promote_types(weight.dtype, torch.float32),
                                  device=weight.device)
                for a, b in chunks:
                    acc += (grad_out[a:b].t() @ _gather(padded, index[a:b])).t().to(acc.dtype)
                grad_weight = acc.to(weight.dtype)
        if ctx.has_bias and ctx.needs_input_grad[2]:
            grad_bias = grad_out.sum(dim=0)
        return grad_feats, grad_weight, grad_bias, None, None


def _compute_dtype(t: torch.Tensor, weight: torch.Tensor) -> torch.dtype:
    """The dtype the convolution runs in: autocast's where it is on for the device, else the weight's."""
    dev = t.device.type
    if torch.is_autocast_enabled(dev):
        return torch.get_autocast_dtype(dev)
    return weight.dtype


class SparseConv3d(nn.Module):
    """Submanifold convolution: out_i = b + sum_k W_k x_{n(i, k)} over the kernel offsets k whose
    neighbour n(i, k) exists (absent neighbours contribute zero, as a dense ``conv3d`` with zero
    padding sees them). Equal to ``conv3d(padding=K // 2)`` restricted to the input voxels.

    Args:
        in_channels, out_channels: feature widths.
        kernel_size: odd cube side (3 by default).
        bias: add a learnable bias.
        impl: 'gather_gemm' or 'per_offset' (module docstring); an attribute that may change later
            (``set_sparse_conv_impl``).

    Weight layout: (K^3, C_in, C_out), offsets in ``tensor.kernel_offsets`` order, i.e. conv3d's
    ``weight[:, :, i, j, l]`` transposed sits at row ``(i * K + j) * K + l``. Under autocast the
    convolution runs in autocast's dtype (the GEMMs are what autocast is for).
    """

    chunk_elements: int | None = None  # None: by device (DEFAULT_CHUNK_ELEMENTS, else CPU_CHUNK_ELEMENTS)

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int = 3, bias: bool = True,
                 impl: str = "gather_gemm"):
        super().__init__()
        if kernel_size % 2 != 1 or kernel_size < 1:
            raise ValueError(f"kernel_size must be a positive odd integer, got {kernel_size}")
        self.in_channels, self.out_channels, self.kernel_size = in_channels, out_channels, kernel_size
        self.impl = impl
        k3 = kernel_size**3
        self.weight = nn.Parameter(torch.empty(k3, in_channels, out_channels))
        self.bias = nn.Parameter(torch.zeros(out_channels)) if bias else None
        bound = 1.0 / math.sqrt(in_channels * k3)  # conv3d's default fan-in scale
        nn.init.uniform_(self.weight, -bound, bound)

    @property
    def impl(self) -> str:
        return self._impl

    @impl.setter
    def impl(self, value: str) -> None:
        if value not in CONV_IMPLS:
            raise ValueError(f"sparse conv impl must be one of {CONV_IMPLS}, got {value!r}")
        self._impl = value

    def forward(self, x: SparseVoxelTensor) -> SparseVoxelTensor:
        if x.channels != self.in_channels:
            raise ValueError(f"expected {self.in_channels} input channels, got {x.channels}")
        dt = _compute_dtype(x.feats, self.weight)
        feats, weight = x.feats.to(dt), self.weight.to(dt)
        bias = None if self.bias is None else self.bias.to(dt)
        if self.impl == "gather_gemm":
            index = x.neighbour_gather_index(self.kernel_size)
            w2 = weight.reshape(-1, self.out_channels)
            chunk = self.chunk_elements or DEFAULT_CHUNK_ELEMENTS.get(x.device.type, CPU_CHUNK_ELEMENTS)
            return x.replace(_GatherGemm.apply(feats, w2, bias, index, chunk))
        out = feats.new_zeros((x.num_voxels, self.out_channels))
        # one matmul per offset over the pairs that exist keeps memory at O(N C) instead of an
        # (N, K^3, C) gather; index_select / index_add have atomic (fast) backward passes on CUDA,
        # unlike advanced indexing's sort-based one
        for k, (dst, src) in enumerate(x.neighbour_pairs(self.kernel_size)):
            if dst.numel():
                out = out.index_add(0, dst, (feats.index_select(0, src) @ weight[k]).to(dt))
        if bias is not None:
            out = out + bias
        return x.replace(out)

    def extra_repr(self) -> str:
        return f"{self.in_channels}, {self.out_channels}, kernel_size={self.kernel_size}, impl={self.impl}"


def set_sparse_conv_impl(module: nn.Module, impl: str) -> int:
    """Switch every ``SparseConv3d`` inside ``module`` to ``impl``; returns how many there are."""
    if impl not in CONV_IMPLS:
        raise ValueError(f"sparse conv impl must be one of {CONV_IMPLS}, got {impl!r}")
    convs = [m for m in module.modules() if isinstance(m, SparseConv3d)]
    for m in convs:
        m.impl = impl
    return len(convs)
