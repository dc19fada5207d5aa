"""DiT building blocks shared by both stages: the time and class conditioning and the adaLN-zero
transformer block (Peebles and Xie, "Scalable Diffusion Models with Transformers", as TRELLIS uses).

A block modulates its two pre-norms with a shift, scale and gate computed from the condition vector
(time embedding + class embedding); the gates start at zero, so every block starts as the identity
and the untrained network predicts zero velocity.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch
import torch.nn.functional as F
from torch import nn


def timestep_embedding(t: torch.Tensor, dim: int, max_period: float = 10000.0) -> torch.Tensor:
    """(B, dim) sinusoidal embedding of times t (B,) in [0, 1] (scaled by 1000, as DiT's integer steps)."""
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, device=t.device, dtype=torch.float32) / half)
    ang = 1000.0 * t.float()[:, None] * freqs[None]
    emb = torch.cat((torch.cos(ang), torch.sin(ang)), dim=1)
    return F.pad(emb, (0, dim % 2))


class Conditioning(nn.Module):
    """Condition vector (B, channels) of times (B,), class labels (B,) int64 and, with ``image_dim``,
    image features (B, image_dim) (``image_cond.ImageEncoder``).

    Label ``num_classes`` is the "no class" token: the unconditional model of classifier-free
    guidance, and the only label when ``num_classes`` is 0. Zero image features, and no image
    features at all, are the same "no image" condition. The image projection starts at zero, so
    adding it to a trained network leaves that network's outputs as they were until it trains.
    """

    def __init__(self, channels: int, num_classes: int, freq_dim: int = 256, image_dim: int = 0):
        super().__init__()
        if num_classes < 0 or image_dim < 0:
            raise ValueError(f"num_classes and image_dim must be >= 0, got {num_classes} and {image_dim}")
        self.num_classes, self.freq_dim, self.image_dim = num_classes, freq_dim, int(image_dim)
        self.time_mlp = nn.Sequential(nn.Linear(freq_dim, channels), nn.SiLU(), nn.Linear(channels, channels))
        self.class_embed = nn.Embedding(num_classes + 1, channels)
        self.image_proj = None
        if image_dim:
            self.image_proj = nn.Linear(image_dim, channels)
            nn.init.zeros_(self.image_proj.weight)
            nn.init.zeros_(self.image_proj.bias)

    @property
    def null_label(self) -> int:
        return self.num_classes

    def forward(self, t: torch.Tensor, labels: torch.Tensor, image: torch.Tensor | None = None) -> torch.Tensor:
        if labels.shape != t.shape:
            raise ValueError(f"need one label per time, got labels {tuple(labels.shape)} and t {tuple(t.shape)}")
        if labels.numel() and (int(labels.min()) < 0 or int(labels.max()) > self.num_classes):
            raise ValueError(f"labels must lie in [0, {self.num_classes}] ({self.num_classes} = no class)")
        emb = self.time_mlp(timestep_embedding(t, self.freq_dim).to(self.class_embed.weight.dtype))
        emb = emb + self.class_embed(labels)
        if image is None:
            # no image: zero features, the "no image" condition it trained with (the projection's bias)
            return emb if self.image_proj is None else emb + self.image_proj.bias
        if self.image_proj is None:
            raise ValueError("this network was built without image conditioning (image_dim 0)")
        if image.shape != (t.shape[0], self.image_dim):
            raise ValueError(f"need ({t.shape[0]}, {self.image_dim}) image features, got {tuple(image.shape)}")
        return emb + self.image_proj(image.to(emb.dtype))


class AdaLNBlock(nn.Module):
    """x + gate1 * attn(mod(norm(x))), then x + gate2 * mlp(mod(norm(x))), modulated by the condition.

    ``forward(x, cond, attend, index)``: x (..., C) rows; cond (B, cond_channels); ``attend`` maps
    normalised rows to attention outputs of the same shape (the stage decides what attends to what);
    ``index`` (N,) the item of each row of a ragged x (N, C), or None for x (B, T, C).
    """

    def __init__(self, channels: int, cond_channels: int, mlp_ratio: float = 4.0):
        super().__init__()
        self.norm1 = nn.LayerNorm(channels, elementwise_affine=False, eps=1e-6)
        self.norm2 = nn.LayerNorm(channels, elementwise_affine=False, eps=1e-6)
        hidden = int(channels * mlp_ratio)
        self.mlp = nn.Sequential(nn.Linear(channels, hidden), nn.GELU(approximate="tanh"), nn.Linear(hidden, channels))
        self.ada = nn.Sequential(nn.SiLU(), nn.Linear(cond_channels, 6 * channels))
        nn.init.zeros_(self.ada[1].weight)  # adaLN-zero: each block starts as the identity
        nn.init.zeros_(self.ada[1].bias)

    def forward(self, x: torch.Tensor, cond: torch.Tensor, attend: Callable[[torch.Tensor], torch.Tensor],
                index: torch.Tensor | None = None) -> torch.Tensor:
        m = self.ada(cond)  # (B, 6C), gathered per row below (cheaper than modulating every row's copy)
        m = m[index] if index is not None else m[:, None, :]
        shift1, scale1, gate1, shift2, scale2, gate2 = m.chunk(6, dim=-1)
        x = x + gate1 * attend(self.norm1(x) * (1 + scale1) + shift1)
        return x + gate2 * self.mlp(self.norm2(x) * (1 + scale2) + shift2)


class FinalLayer(nn.Module):
    """Modulated norm and a zero-initialised projection to the output channels."""

    def __init__(self, channels: int, cond_channels: int, out_channels: int):
        super().__init__()
        self.norm = nn.LayerNorm(channels, elementwise_affine=False, eps=1e-6)
        self.ada = nn.Sequential(nn.SiLU(), nn.Linear(cond_channels, 2 * channels))
        self.out = nn.Linear(channels, out_channels)
        for lin in (self.ada[1], self.out):
            nn.init.zeros_(lin.weight)
            nn.init.zeros_(lin.bias)

    def forward(self, x: torch.Tensor, cond: torch.Tensor, index: torch.Tensor | None = None) -> torch.Tensor:
        m = self.ada(cond)
        m = m[index] if index is not None else m[:, None, :]
        shift, scale = m.chunk(2, dim=-1)
        return self.out(self.norm(x) * (1 + scale) + shift)


class SelfAttention(nn.Module):
    """Full multi-head self-attention over dense tokens (B, T, C)."""

    def __init__(self, channels: int, num_heads: int):
        super().__init__()
        if channels % num_heads:
            raise ValueError(f"num_heads ({num_heads}) must divide channels ({channels})")
        self.num_heads = num_heads
        self.qkv = nn.Linear(channels, 3 * channels)
        self.proj = nn.Linear(channels, channels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, t, c = x.shape
        q, k, v = self.qkv(x).reshape(b, t, 3, self.num_heads, c // self.num_heads).permute(2, 0, 3, 1, 4)
        out = F.scaled_dot_product_attention(q, k, v)  # (B, H, T, D)
        return self.proj(out.transpose(1, 2).reshape(b, t, c))
