"""The weighted Topo-VAE loss (TopoMesh §3.2):

    L = λ_topo L_topo + λ_vert L_vert + λ_normal L_normal + λ_occ L_occ + λ_con L_con + λ_reg L_reg + λ_KL L_KL
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from topomesh.geometry.dmc_grid import DMCGrid
from topomesh.geometry.flexicubes import DMCMesh
from topomesh.losses.mesh import normal_l1, normal_l1_per_item, vertex_l1, vertex_l1_per_item
from topomesh.losses.pruning import prune_bce
from topomesh.losses.regularizers import (
    corner_consistency,
    corner_consistency_per_item,
    flexicubes_dev,
    flexicubes_dev_per_item,
)
from topomesh.losses.topology import occupancy_bce, occupancy_bce_per_item
from topomesh.models.decoder.output import DecoderOutput
from topomesh.models.targets import on_device

TERMS = ("topo", "vert", "normal", "occ", "con", "reg", "kl")


class TopoMeshLoss(nn.Module):
    """Weighted sum of the named terms; weights come from plain keyword arguments.

    Args:
        topo: corner occupancy BCE.  vert: vertex L1.  normal: face-normal L1 (4-to-2 triangle
            duplication).  occ: pruning BCE over the upsampling levels.  con: corner consistency.
            reg: FlexiCubes L_dev.  kl: KL of the latent. A weight of 0 drops the term from the total
            (it is still reported).

    ``forward(decoded, gts, kl=None)`` returns ``(total, terms)``: ``terms[name]`` is the unweighted,
    batch-averaged value of each term (still attached to the graph; detach it to log), ``total`` their
    weighted sum. ``occ`` is present when the decoder has upsampling levels, ``kl`` when ``kl`` is given.
    """

    def __init__(self, topo: float = 1.0, vert: float = 1.0, normal: float = 1.0, occ: float = 1.0,
                 con: float = 0.1, reg: float = 0.5, kl: float = 1e-6):
        super().__init__()
        self.weights = {"topo": topo, "vert": vert, "normal": normal, "occ": occ, "con": con, "reg": reg, "kl": kl}
        for name, w in self.weights.items():
            if w < 0:
                raise ValueError(f"loss weight {name} must be >= 0, got {w}")

    terms_order = TERMS  # the order of the returned terms (and of their log keys)

    def shape_terms(self, shape, gt: DMCGrid, gt_mesh: DMCMesh) -> dict[str, torch.Tensor]:
        """The per-shape terms (averaged over the batch by ``forward``); subclasses swap them."""
        return {"topo": occupancy_bce(shape.grid, shape.corner_logits, gt),
                "vert": vertex_l1(shape.mesh, gt_mesh),
                "normal": normal_l1(shape.mesh, gt_mesh),
                "con": corner_consistency(shape.grid, shape.voxel_corner_values),
                "reg": flexicubes_dev(shape.mesh)}

    def tiled_terms(self, tiled, gt: DMCGrid, gt_mesh: DMCMesh) -> dict[str, torch.Tensor]:
        """``shape_terms`` of every grid of a tiled batch at once: name -> (B,) per-grid values.
        ``tiled`` is ``DecoderOutput.tiled``, ``gt`` the tiled GT and ``gt_mesh`` its mesh."""
        vb, b = tiled.voxel_batch, tiled.num_items
        return {"topo": occupancy_bce_per_item(tiled.grid, tiled.corner_logits, gt, vb, b),
                "vert": vertex_l1_per_item(tiled.mesh, gt_mesh, vb, b),
                "normal": normal_l1_per_item(tiled.mesh, gt_mesh, vb, b),
                "con": corner_consistency_per_item(tiled.grid, tiled.voxel_corner_values, vb, b),
                "reg": flexicubes_dev_per_item(tiled.mesh, vb, b)}

    @property
    def supports_tiled(self) -> bool:
        """Whether the terms have a tiled form (a subclass that swaps ``shape_terms`` without giving
        ``tiled_terms`` is scored per shape)."""
        cls = type(self)
        return cls.shape_terms is TopoMeshLoss.shape_terms or cls.tiled_terms is not TopoMeshLoss.tiled_terms

    def forward(self, decoded: DecoderOutput, gts: Sequence[DMCGrid], kl: torch.Tensor | None = None,
                gt_meshes: Sequence[DMCMesh] | None = None) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """gts: one GT record per decoded grid; kl: the latent's KL (omitted when None); gt_meshes:
        the GTs' ``to_mesh()``, when the caller keeps them (else they are extracted here).
        Returns ``(total, terms)`` with the unweighted batch means in ``terms``.

        A batched extraction (``decoded.tiled``) is scored in one pass on the tiled batch (the same
        per-grid values); given ``gt_meshes``, or for terms without a tiled form, each grid alone."""
        if len(gts) != decoded.num_items:
            raise ValueError(f"need one GT per decoded grid ({decoded.num_items}), got {len(gts)}")
        if gt_meshes is not None and len(gt_meshes) != len(gts):
            raise ValueError(f"need one GT mesh per GT ({len(gts)}), got {len(gt_meshes)}")
        # the mesh terms are geometry: float32, whatever autocast the caller runs under
        with torch.autocast(decoded.voxels.device.type, enabled=False):
            if decoded.tiled is not None and gt_meshes is None and self.supports_tiled:
                bad = sorted({g.res for g in gts if g.res != decoded.tiling.res})
                if bad:
                    raise ValueError(f"GT res {bad[0]} differs from the decoded res {decoded.tiling.res}")
                tgt = decoded.tiled_gt(gts)
                terms = {k: v.mean() for k, v in self.tiled_terms(decoded.tiled, tgt, tgt.to_mesh()).items()}
            else:
                per: dict[str, list[torch.Tensor]] = {}
                for i, (shape, gt) in enumerate(zip(decoded.shapes, gts, strict=True)):
                    if gt.res != shape.grid.res:
                        raise ValueError(f"GT res {gt.res} differs from the decoded res {shape.grid.res}")
                    gt = on_device(gt, shape.grid.device)
                    gt_mesh = gt.to_mesh() if gt_meshes is None else gt_meshes[i]
                    for k, v in self.shape_terms(shape, gt, gt_mesh).items():
                        per.setdefault(k, []).append(v)
                terms = {k: torch.stack(v).mean() for k, v in per.items()}
            if decoded.prune_logits:
                terms["occ"] = prune_bce(decoded.prune_logits, decoded.prune_coords, decoded.prune_res, gts,
                                         decoded.gt_voxel_keys_for(gts))
        if kl is not None:
            terms["kl"] = kl
        total = sum(self.weights[k] * v for k, v in terms.items() if self.weights[k] > 0)
        if not isinstance(total, torch.Tensor):  # every weight is 0
            total = torch.stack(list(terms.values())).sum() * 0
        return total, {k: terms[k] for k in self.terms_order if k in terms}
