"""Stage 2, the latent features: a sparse DiT over the occupied latent voxels.

Each voxel is a token: its noisy latent (C channels) projected to the width, plus Fourier features
of its centre in [-1, 1]. Blocks are adaLN-zero transformer blocks whose attention runs within
serialised windows of each grid (``models.sparse.attention``; a window at least as long as a grid's
voxel count is full attention over that shape), shifted by half a window on every other block.
The output is the rectified-flow velocity of every voxel's latent. Optionally (``conv_blocks``) residual
submanifold-convolution blocks mix each voxel with its 3³ neighbours before and after the
transformer (TRELLIS' SLat flow model has such blocks around its transformer).
"""

from __future__ import annotations

import torch
from torch import nn

from topomesh.generation.layers import AdaLNBlock, Conditioning, FinalLayer
from topomesh.models.fourier import FourierFeatures
from topomesh.models.sparse.attention import SparseWindowAttention
from topomesh.models.sparse.tensor import SparseVoxelTensor
from topomesh.models.sparse.transformer import SparseResBlock


class SparseLatentDiT(nn.Module):
    """Velocity of sparse latents (N, latent_channels) on given voxels.

    Args:
        num_classes: class labels (label ``num_classes`` = unconditional).
        latent_channels: C of the VAE latent.
        channels, depth, num_heads, mlp_ratio: the transformer.
        window_size: voxels per attention window (serialised order within each grid).
        pos_freqs: Fourier octaves of the voxel positions.
        conv_blocks: residual sparse 3³ convolution blocks before and after the transformer (each side).
        image_dim: width of the image features it may be conditioned on (0: none; ``Conditioning``).
    """

    def __init__(self, num_classes: int, latent_channels: int = 8, channels: int = 256, depth: int = 8,
                 num_heads: int = 8, window_size: int = 1024, mlp_ratio: float = 4.0, pos_freqs: int = 8,
                 conv_blocks: int = 0, image_dim: int = 0):
        super().__init__()
        self._spec = {"num_classes": int(num_classes), "latent_channels": int(latent_channels),
                      "channels": int(channels), "depth": int(depth), "num_heads": int(num_heads),
                      "window_size": int(window_size), "mlp_ratio": float(mlp_ratio), "pos_freqs": int(pos_freqs),
                      "conv_blocks": int(conv_blocks), **({"image_dim": int(image_dim)} if image_dim else {})}
        self.latent_channels = latent_channels
        self.embed = nn.Linear(latent_channels, channels)
        self.pos = FourierFeatures(3, pos_freqs)
        self.pos_proj = nn.Linear(self.pos.out_dim, channels)
        self.cond = Conditioning(channels, num_classes, image_dim=image_dim)
        shifts = [0 if i % 2 == 0 or window_size < 2 else window_size // 2 for i in range(depth)]
        self.attn = nn.ModuleList(SparseWindowAttention(channels, num_heads, window_size, s) for s in shifts)
        self.blocks = nn.ModuleList(AdaLNBlock(channels, channels, mlp_ratio) for _ in range(depth))
        self.convs_in = nn.ModuleList(SparseResBlock(channels) for _ in range(conv_blocks))
        self.convs_out = nn.ModuleList(SparseResBlock(channels) for _ in range(conv_blocks))
        self.final = FinalLayer(channels, channels, latent_channels)

    def spec(self) -> dict:
        """The constructor arguments (plain values): ``SparseLatentDiT(**spec)`` rebuilds the network."""
        return dict(self._spec)

    @property
    def null_label(self) -> int:
        return self.cond.null_label

    def forward(self, x: SparseVoxelTensor, t: torch.Tensor, labels: torch.Tensor,
                image: torch.Tensor | None = None) -> torch.Tensor:
        """x: noisy latents (N, C) on their voxels (batch size B); t (B,), labels (B,), image features
        (B, image_dim) or None -> velocity (N, C)."""
        if x.channels != self.latent_channels:
            raise ValueError(f"expected {self.latent_channels} latent channels, got {x.channels}")
        if t.shape[0] != x.batch_size:
            raise ValueError(f"need one time per grid ({x.batch_size}), got {t.shape[0]}")
        centre = (x.coords[:, 1:].float() + 0.5) * (2.0 / x.res) - 1.0
        h = self.embed(x.feats) + self.pos_proj(self.pos(centre))
        c = self.cond(t, labels, image)
        index = x.batch
        for conv in self.convs_in:
            h = conv(x.replace(h)).feats
        for attn, blk in zip(self.attn, self.blocks, strict=True):
            h = blk(h, c, lambda f, attn=attn: attn(x.replace(f)).feats, index)
        for conv in self.convs_out:
            h = conv(x.replace(h)).feats
        return self.final(h, c, index)
