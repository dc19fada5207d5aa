"""Sparse voxel-point encoder (TopoMesh §3.1).

Each input point (a mesh vertex with its normal, or a surface sample) lies in exactly one voxel of
the grid at resolution ``res``. Its coordinates are made local to that voxel ([-1, 1] inside it)
and Fourier-encoded, so that every voxel can share one learnable query token: voxel i gets

    O_i = sum_{j in voxel i} softmax_j(q . k_j / sqrt(d)) v_j

with the softmax taken over the points of that voxel only. The map has one entry per point (O(P)
memory; never an N x P matrix) and is computed with scatter operations. Voxel features then pass
residual sparse convolutions and ×2 mean pooling down to the latent resolution and a window
transformer there.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import pairwise

import torch
from torch import nn

from topomesh.models.fourier import FourierFeatures
from topomesh.models.sparse.sampling import sparse_downsample
from topomesh.models.sparse.tensor import SparseVoxelTensor, voxel_keys
from topomesh.models.sparse.transformer import SparseResBlock, SparseTransformer


def voxel_point_attention(scores: torch.Tensor, values: torch.Tensor, voxel: torch.Tensor,
                          num_voxels: int) -> torch.Tensor:
    """Softmax-weighted sum of point values within each voxel.

    Args:
        scores: (P, H) attention logits of each point (per head).
        values: (P, H, D) value vectors.
        voxel: (P,) voxel index of each point in [0, num_voxels).
        num_voxels: N.
    Returns:
        (N, H, D) in float32 at least (the scatter sums are not done in bfloat16 under autocast);
        voxels without points get zeros.
    """
    dt = torch.promote_types(scores.dtype, torch.promote_types(values.dtype, torch.float32))
    scores, values = scores.to(dt), values.to(dt)
    h = scores.shape[1]
    idx = voxel[:, None].expand(-1, h)
    # per-voxel max for a stable exp; it cancels in the ratio, so it needs no gradient
    vmax = scores.new_full((num_voxels, h), -torch.inf).scatter_reduce(0, idx, scores.detach(), "amax",
                                                                      include_self=False)
    e = torch.exp(scores - vmax[voxel])  # (P, H)
    den = scores.new_zeros((num_voxels, h)).index_add(0, voxel, e)
    w = e / den[voxel]
    return values.new_zeros((num_voxels, *values.shape[1:])).index_add(0, voxel, w[..., None] * values)


def points_to_voxels(points: torch.Tensor, batch: torch.Tensor, res: int):
    """Voxel of each point of [-1, 1]^3 at ``res``.

    Returns:
        coords: (N, 4) unique voxels (batch, x, y, z) in key order.  voxel: (P,) row of each point.
        local: (P, 3) point position inside its voxel, in [-1, 1].
    """
    g = (points + 1) * (res / 2)  # grid units
    cell = g.floor().long().clamp(0, res - 1)
    local = (g - cell.to(g.dtype)) * 2 - 1
    c4 = torch.cat((batch[:, None].long(), cell), dim=1)
    keys, voxel = torch.unique(voxel_keys(c4, res), return_inverse=True)
    coords = torch.empty((keys.numel(), 4), dtype=torch.long, device=points.device)
    coords[voxel] = c4
    return coords, voxel, local


class VoxelPointEncoder(nn.Module):
    """Points + normals -> sparse voxel features at ``res >> (len(channels) - 1)``.

    Nothing in the network depends on the resolution (point coordinates are local to their voxel,
    the transformer's positions are normalised to [-1, 1]), so ``forward(..., res=r)`` runs the same
    weights at another resolution: the progressive-resolution schedule of TopoMesh §3.3.

    Args:
        res: default input grid resolution (a power of two).
        channels: widths at ``res`` and after each ×2 downsampling, e.g. (32, 64, 128) gives two
            downsamplings, latent resolution res / 4.
        out_channels: width of the output (fed to the latent head).
        num_freqs: Fourier octaves for the local point coordinates.
        attn_heads: heads of the voxel-point attention (one shared query per head).
        depth, num_heads, window_size: the window transformer at the latent resolution.
        use_normals: append the point normals to the point features.
    """

    def __init__(self, res: int, channels: Sequence[int] = (32, 64, 128), out_channels: int = 128,
                 num_freqs: int = 8, attn_heads: int = 4, depth: int = 2, num_heads: int = 4,
                 window_size: int = 64, use_normals: bool = True):
        super().__init__()
        channels = list(channels)
        if not channels:
            raise ValueError("channels must name at least the width at the input resolution")
        self.num_down = len(channels) - 1
        self.check_res(res)
        if channels[0] % attn_heads:
            raise ValueError(f"attn_heads ({attn_heads}) must divide channels[0] ({channels[0]})")
        self.res, self.latent_res, self.use_normals = res, res >> self.num_down, use_normals
        self.out_channels, self.attn_heads = out_channels, attn_heads
        c0 = channels[0]
        self.fourier = FourierFeatures(3, num_freqs)
        in_dim = self.fourier.out_dim + (3 if use_normals else 0)
        self.point_mlp = nn.Sequential(nn.Linear(in_dim, c0), nn.GELU(), nn.Linear(c0, c0))
        self.key = nn.Linear(c0, c0)
        self.value = nn.Linear(c0, c0)
        self.query = nn.Parameter(torch.randn(attn_heads, c0 // attn_heads) * 0.02)  # shared by all voxels
        self.attn_out = nn.Linear(c0, c0)
        self.down_blocks = nn.ModuleList(SparseResBlock(c) for c in channels[:-1])
        self.down_proj = nn.ModuleList(nn.Linear(a, b) for a, b in pairwise(channels))
        self.transformer = SparseTransformer(channels[-1], depth, num_heads, window_size)
        self.out = nn.Linear(channels[-1], out_channels)

    def check_res(self, res: int) -> int:
        """``res`` if it is a power of two that survives every downsampling, else ValueError."""
        if not isinstance(res, int) or res < 1 or res & (res - 1) or res >> self.num_down < 1:
            raise ValueError(f"res must be a power of two >= 2**{self.num_down} (one per downsampling), got {res}")
        return res

    def _check(self, points, normals, batch, batch_size):
        if not isinstance(points, torch.Tensor) or points.dim() != 2 or points.shape[1] != 3:
            raise ValueError(f"points must have shape (P, 3), got {getattr(points, 'shape', type(points))}")
        p = points.shape[0]
        if p == 0:
            raise ValueError("points is empty; the encoder needs at least one point")
        if self.use_normals and (normals is None or tuple(normals.shape) != (p, 3)):
            raise ValueError(f"normals must have shape ({p}, 3), got {getattr(normals, 'shape', None)}")
        if batch is not None and (tuple(batch.shape) != (p,) or batch.dtype.is_floating_point):
            raise ValueError(f"batch must be an integer tensor of shape ({p},), got {tuple(batch.shape)}")
        # the value checks in one read from the device (each read waits for the GPU to catch up)
        stats = [torch.isfinite(points).all().to(points.dtype), points.min(), points.max()]
        if batch is not None:
            stats.append(batch.max().to(points.dtype))
        finite, lo, hi, *top = torch.stack(stats).tolist()
        if top and batch_size is not None and int(top[0]) >= batch_size:
            raise ValueError(f"batch index {int(top[0])} is out of range for batch_size {batch_size}")
        if not finite:
            raise ValueError("points contain NaN or infinite values")
        if lo < -1 - 1e-4 or hi > 1 + 1e-4:
            raise ValueError(f"points must lie in [-1, 1]^3, got values in [{lo:.4f}, {hi:.4f}]")

    def voxel_features(self, points: torch.Tensor, normals: torch.Tensor | None,
                       batch: torch.Tensor | None = None, batch_size: int | None = None,
                       res: int | None = None) -> SparseVoxelTensor:
        """(N, channels[0]) features of the occupied voxels at ``res`` (default ``self.res``) by
        voxel-point attention."""
        res = self.res if res is None else self.check_res(res)
        self._check(points, normals, batch, batch_size)
        if batch is None:
            batch = torch.zeros(points.shape[0], dtype=torch.long, device=points.device)
        coords, voxel, local = points_to_voxels(points, batch, res)
        f = self.fourier(local)
        if self.use_normals:
            f = torch.cat((f, normals.to(f.dtype)), dim=1)
        h = self.point_mlp(f)  # (P, C)
        p, c, nh = h.shape[0], h.shape[1], self.attn_heads
        k = self.key(h).reshape(p, nh, -1)
        v = self.value(h).reshape(p, nh, -1)
        scores = (k * self.query[None]).sum(-1) / (c // nh) ** 0.5  # (P, H)
        o = voxel_point_attention(scores, v, voxel, coords.shape[0]).reshape(-1, c)
        return SparseVoxelTensor(coords, self.attn_out(o), res, batch_size, validate=False)

    def forward(self, points: torch.Tensor, normals: torch.Tensor | None, batch: torch.Tensor | None = None,
                batch_size: int | None = None, res: int | None = None) -> SparseVoxelTensor:
        """points: (P, 3) in [-1, 1]; normals: (P, 3) (or None when ``use_normals`` is off); batch:
        (P,) grid index of each point (all 0 if None); res: input resolution (default ``self.res``).
        Returns (N, out_channels) at ``res >> len(channels) - 1``."""
        x = self.voxel_features(points, normals, batch, batch_size, res)
        for block, proj in zip(self.down_blocks, self.down_proj, strict=True):
            x = sparse_downsample(block(x), "mean")
            x = x.replace(proj(x.feats))
        x = self.transformer(x)
        return x.replace(self.out(x.feats))
