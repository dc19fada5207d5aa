"""The decoders' shared trunk: a window transformer at the latent resolution, then ×2 upsampling
blocks that each predict which children to keep (SparseFlex-style pruning).

A block splits every voxel into its 8 children (learned linear split), scores each child with a
keep logit, keeps those with logit > 0 — or, for GT-guided pruning (TopoMesh §3.3), exactly those
in a given voxel set — and refines the kept children with a residual sparse convolution. The logits
of all children are returned for the pruning loss.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import pairwise

import torch
from torch import nn

from topomesh.models.sparse.sampling import SparseUpsample
from topomesh.models.sparse.tensor import SparseVoxelTensor, validate_voxel_coords, voxel_keys
from topomesh.models.sparse.transformer import SparseResBlock, SparseTransformer
from topomesh.models.targets import match_keys


class PrunedUpsampleBlock(nn.Module):
    """Voxels at res -> kept children at 2 res.

    Args:
        in_channels, out_channels: widths before and after.
    """

    def __init__(self, in_channels: int, out_channels: int):
        super().__init__()
        self.up = SparseUpsample(in_channels, out_channels, mode="linear")
        self.prune_head = nn.Sequential(nn.LayerNorm(out_channels), nn.Linear(out_channels, 1))
        self.refine = SparseResBlock(out_channels)

    def forward(self, x: SparseVoxelTensor, keep_coords: torch.Tensor | None = None, validate: bool = True,
                keep_logit: float = 0.0):
        """keep_coords: (K, 4) voxels to keep at 2 res (GT-guided), or None to keep logit > ``keep_logit``;
        ``validate`` checks them (a device sync and a sort; skip it for sets built by ``gt_voxel_pyramid``).

        Returns:
            y: the kept, refined children.  logits: (8N,) keep logits of all children.
            children: (8N, 4) their coordinates.
        """
        ch = self.up(x)
        logits = self.prune_head(ch.feats).squeeze(1).float()  # float32 for the loss under autocast
        if keep_coords is None:
            keep = logits > keep_logit
        else:
            if validate:
                validate_voxel_coords(keep_coords, ch.res)
            keep = match_keys(voxel_keys(ch.coords, ch.res), voxel_keys(keep_coords.to(ch.device), ch.res)) >= 0
        return self.refine(ch.select(keep)), logits, ch.coords


class SparseUpsamplingTrunk(nn.Module):
    """Latent (N, latent_channels) at res_l -> features (M, channels[-1]) at res_l * 2^(len(channels) - 1).

    Args:
        latent_channels: width of z.  channels: width at the latent resolution, then after each ×2
            upsampling, e.g. (128, 64, 32) upsamples twice.  depth, num_heads, window_size: the window
            transformer at the latent resolution.
    """

    def __init__(self, latent_channels: int = 8, channels: Sequence[int] = (128, 64, 32), depth: int = 2,
                 num_heads: int = 4, window_size: int = 64):
        super().__init__()
        channels = list(channels)
        if not channels:
            raise ValueError("channels must name at least the width at the latent resolution")
        self.num_levels = len(channels) - 1
        self.out_channels = channels[-1]
        self.latent_channels = latent_channels
        self.inp = nn.Linear(latent_channels, channels[0])
        self.transformer = SparseTransformer(channels[0], depth, num_heads, window_size)
        self.blocks = nn.ModuleList(PrunedUpsampleBlock(a, b) for a, b in pairwise(channels))

    def forward(self, z: SparseVoxelTensor, keep_coords: Sequence[torch.Tensor] | None = None,
                validate_keep: bool = True, keep_logit: float = 0.0):
        """keep_coords: None, or one (K_l, 4) voxel set per upsampling level (coarse to fine);
        validate_keep: check them (``PrunedUpsampleBlock``); keep_logit: without keep_coords, the keep
        logit a child must exceed.

        Returns (features at the output res, per-level logits, per-level child coords, per-level res)."""
        if z.channels != self.latent_channels:
            raise ValueError(f"expected a latent with {self.latent_channels} channels, got {z.channels}")
        if keep_coords is not None and len(keep_coords) != self.num_levels:
            raise ValueError(f"keep_coords needs one voxel set per upsampling level ({self.num_levels}), "
                             f"got {len(keep_coords)}")
        x = self.transformer(z.replace(self.inp(z.feats)))
        logits, coords, ress = [], [], []
        for i, block in enumerate(self.blocks):
            x, lg, cc = block(x, None if keep_coords is None else keep_coords[i], validate_keep, keep_logit)
            logits.append(lg)
            coords.append(cc)
            ress.append(x.res)
        return x, logits, coords, ress
