"""The TopoMesh decoupled decoder (§3.1): topology from an occupancy o, geometry from a magnitude u.

Per voxel the head predicts, for its 8 corners, an occupancy logit o and a magnitude u = softplus(.)
>= 0, plus the FlexiCubes weights alpha (8), beta (12), gamma (1) and a deformation delta (8 x 3)
bounded by tanh to ``delta_bound`` < 0.5 voxel. Corner values that neighbouring voxels share are
averaged onto the unique corners. Faces come from DMC(o > 0) (or the GT occupancy under teacher
forcing), vertices from FlexiCubes on the field ``(1 - 2 o) u``, so gradients of the mesh losses
reach u, alpha, beta, gamma and delta but never o (o learns from the occupancy BCE alone).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from topomesh.geometry.dmc_grid import DMCGrid
from topomesh.geometry.flexicubes import flexicubes
from topomesh.geometry.grid import SparseGrid
from topomesh.models.decoder.base import FlexiDecoderBase
from topomesh.models.decoder.output import DecodedShape, corner_mean
from topomesh.models.targets import gt_corner_occupancy


class FlexiDecoupledDecoder(FlexiDecoderBase):
    """Sparse latent -> DMC mesh with decoupled occupancy and magnitude (see module docstring and
    ``FlexiDecoderBase`` for the arguments)."""

    field_channels = 16  # o (8) and u (8)

    def extract(self, grid: SparseGrid, raw: torch.Tensor, teacher: DMCGrid | None, training: bool) -> DecodedShape:
        o8 = raw[:, :8, None]  # (N, 8, 1) occupancy logits
        u8 = F.softplus(raw[:, 8:16])[..., None]  # (N, 8, 1) magnitude >= 0
        alpha, beta, gamma, delta8 = self._weights(raw)
        # one average for all three fields: (C, 5) = logit, u, delta
        cm = corner_mean(grid, torch.cat((o8, u8, delta8), dim=2))
        logits, u, delta = cm[:, 0], cm[:, 1], cm[:, 2:]  # (C,), (C,), (C, 3)
        occ = logits > 0
        if teacher is not None:
            gt_occ, known = gt_corner_occupancy(grid, teacher)
            occ = torch.where(known, gt_occ, occ)
        mesh = flexicubes(grid, occ=occ, u=u, alpha=alpha, beta=beta, gamma=gamma, delta=delta, training=training)
        return DecodedShape(grid=grid, mesh=mesh, occ=occ, corner_logits=logits,
                            corner_values={"u": u, "delta": delta},
                            voxel_corner_values={"o": o8, "u": u8, "delta": delta8},
                            alpha=alpha, beta=beta, gamma=gamma)
