"""Serialised window attention over sparse voxels (the point-transformer-v3 / TRELLIS-swin idea in
pure torch).

Voxels are sorted by (batch, Morton code), which keeps spatial neighbours close in the order, and
the order is cut into windows of ``window_size`` consecutive voxels within each grid; windows never
span two grids. ``shift`` (0 <= shift < window_size) offsets the cuts so that alternating blocks see
different groupings, as shifted windows do. Each window attends with
``scaled_dot_product_attention``; the last window of a grid is padded and the padding masked out.
"""

from __future__ import annotations

import functools

import torch
import torch.nn.functional as F
from torch import nn

from topomesh.models.sparse.tensor import SparseVoxelTensor


@functools.lru_cache(maxsize=32)
def _spread_table(bits: int, device: torch.device) -> torch.Tensor:
    """(2**bits,) int64: the bits of i moved to positions 3 k (k-th bit -> bit 3 k)."""
    i = torch.arange(1 << bits, dtype=torch.long)
    out = torch.zeros_like(i)
    for k in range(bits):
        out |= ((i >> k) & 1) << (3 * k)
    return out.to(device)


def morton_code(xyz: torch.Tensor, bits: int) -> torch.Tensor:
    """(N,) Z-order code of non-negative integer points (N, 3) < 2**bits (x in the lowest bit)."""
    xyz = xyz.long()
    if bits > 20:
        raise ValueError(f"at most 20 bits per axis fit a 64-bit code (got {bits})")
    t = _spread_table(bits, xyz.device)  # a lookup per axis instead of 3 * bits shift-and-mask passes
    return t[xyz[:, 0]] | (t[xyz[:, 1]] << 1) | (t[xyz[:, 2]] << 2)


def serialization_order(x: SparseVoxelTensor) -> torch.Tensor:
    """(N,) voxel rows sorted by (batch, Morton code). Cached on ``x`` (every window shift uses it)."""
    if "morton_order" not in x._cache:
        bits = max(1, (x.res - 1).bit_length())
        x._cache["morton_order"] = torch.argsort((x.batch << (3 * bits)) | morton_code(x.coords[:, 1:], bits))
    return x._cache["morton_order"]


def serialized_windows(x: SparseVoxelTensor, window_size: int, shift: int = 0):
    """Window partition of the voxels of ``x``.

    Returns:
        window: (N,) window id of each voxel.  pos: (N,) slot within its window.
        num_windows: total number of windows. Cached on ``x`` per (window_size, shift).
    """
    if window_size < 1 or not (0 <= shift < window_size):
        raise ValueError(f"need window_size >= 1 and 0 <= shift < window_size, got {window_size}, {shift}")
    key = ("windows", window_size, shift)
    if key in x._cache:
        return x._cache[key]
    dev = x.device
    order = serialization_order(x)
    counts = x.batch_counts()  # (B,)
    start = torch.cumsum(counts, 0) - counts
    b_sorted = x.batch[order]
    rank = torch.arange(x.num_voxels, device=dev) - start[b_sorted] + shift
    per_batch = torch.where(counts > 0, (counts + shift + window_size - 1) // window_size, torch.zeros_like(counts))
    first = torch.cumsum(per_batch, 0) - per_batch
    window = torch.empty_like(order)
    pos = torch.empty_like(order)
    window[order] = first[b_sorted] + rank // window_size
    pos[order] = rank % window_size
    out = (window, pos, int(per_batch.sum()))
    x._cache[key] = out
    return out


def windowed_attention(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, window: torch.Tensor, pos: torch.Tensor,
                       num_windows: int, window_size: int) -> torch.Tensor:
    """Attention of each voxel over the voxels of its window. q, k, v: (N, H, D); window, pos: (N,).
    Returns (N, H, D)."""
    _, h, d = q.shape

    def pack(t):
        buf = t.new_zeros((num_windows, window_size, h, d))
        buf[window, pos] = t
        return buf.transpose(1, 2)  # (W, H, S, D)

    valid = torch.zeros((num_windows, window_size), dtype=torch.bool, device=q.device)
    valid[window, pos] = True
    # padded query rows still see >= 1 real key, so the softmax stays finite; their output is dropped
    out = F.scaled_dot_product_attention(pack(q), pack(k), pack(v), attn_mask=valid[:, None, None, :])
    return out.transpose(1, 2)[window, pos]


class SparseWindowAttention(nn.Module):
    """Multi-head self-attention within serialised windows (see module docstring).

    Args:
        channels: C (divisible by num_heads).  num_heads: H.  window_size: voxels per window.
        shift: window offset in the serialised order (use window_size // 2 on every other block).
    """

    def __init__(self, channels: int, num_heads: int, window_size: int = 64, shift: int = 0, qkv_bias: bool = True):
        super().__init__()
        if channels % num_heads:
            raise ValueError(f"num_heads ({num_heads}) must divide channels ({channels})")
        if window_size < 1 or not (0 <= shift < window_size):
            raise ValueError(f"need window_size >= 1 and 0 <= shift < window_size, got {window_size}, {shift}")
        self.channels, self.num_heads, self.window_size, self.shift = channels, num_heads, window_size, shift
        self.qkv = nn.Linear(channels, 3 * channels, bias=qkv_bias)
        self.proj = nn.Linear(channels, channels)

    def forward(self, x: SparseVoxelTensor) -> SparseVoxelTensor:
        if x.channels != self.channels:
            raise ValueError(f"expected {self.channels} channels, got {x.channels}")
        if x.num_voxels == 0:
            return x.replace(self.proj(x.feats))
        window, pos, nw = serialized_windows(x, self.window_size, self.shift)
        q, k, v = self.qkv(x.feats).reshape(x.num_voxels, 3, self.num_heads, -1).unbind(dim=1)
        out = windowed_attention(q, k, v, window, pos, nw, self.window_size)
        return x.replace(self.proj(out.reshape(x.num_voxels, self.channels)))

    def extra_repr(self) -> str:
        return f"{self.channels}, heads={self.num_heads}, window={self.window_size}, shift={self.shift}"
