"""Voxel pruning loss (SparseFlex): BCE of every upsampling level's keep logits against the GT voxel
set at that level (GT voxels downsampled)."""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F

from topomesh.geometry.dmc_grid import DMCGrid
from topomesh.models.sparse.tensor import voxel_keys
from topomesh.models.targets import gt_voxel_key_pyramid, match_keys


def prune_bce(logits: Sequence[torch.Tensor], coords: Sequence[torch.Tensor], resolutions: Sequence[int],
              gts: Sequence[DMCGrid], gt_keys: Sequence[torch.Tensor] | None = None) -> torch.Tensor:
    """Mean over levels of the mean BCE of the keep logits.

    Args:
        logits: per level, (M_l,) keep logits of the candidate children.
        coords: per level, (M_l, 4) their coordinates (batch, x, y, z).
        resolutions: per level, the children's resolution.
        gts: one GT record per batch grid; a child is a positive when it is (an ancestor of) a GT voxel.
        gt_keys: ``targets.gt_voxel_key_pyramid(gts, resolutions)`` when the caller has it.
    """
    if not (len(logits) == len(coords) == len(resolutions)):
        raise ValueError("logits, coords and resolutions need one entry per level")
    if not logits:
        raise ValueError("no pruning levels to supervise")
    if gt_keys is None:
        gt_keys = gt_voxel_key_pyramid(list(gts), list(resolutions))
    elif len(gt_keys) != len(resolutions):
        raise ValueError(f"gt_keys needs one key set per level ({len(resolutions)}), got {len(gt_keys)}")
    terms = []
    for lg, cc, r, gk in zip(logits, coords, resolutions, gt_keys, strict=True):
        if lg.shape != (cc.shape[0],):
            raise ValueError(f"logits {tuple(lg.shape)} and coords {tuple(cc.shape)} disagree")
        if lg.numel() == 0:
            terms.append(lg.sum() * 0)
            continue
        target = match_keys(voxel_keys(cc, r), gk.to(cc.device), ref_sorted=True) >= 0
        terms.append(F.binary_cross_entropy_with_logits(lg, target.to(lg.dtype)))
    return torch.stack(terms).mean()
