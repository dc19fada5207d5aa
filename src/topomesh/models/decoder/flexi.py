"""Coupled FlexiCubes decoder (the TRELLIS / SparseFlex baseline): one signed field s per corner
whose sign sets the topology (s < 0 inside) and whose magnitude places the vertices.

Same trunk and weight heads as ``FlexiDecoupledDecoder``; only the corner field differs. Its
occupancy logits are ``-s``, so the occupancy BCE and the mesh losses both pull on s, the coupling
that the paper's decoupling removes.
"""

from __future__ import annotations

import torch

from topomesh.geometry.dmc_grid import DMCGrid
from topomesh.geometry.flexicubes import flexicubes
from topomesh.geometry.grid import SparseGrid
from topomesh.models.decoder.base import FlexiDecoderBase
from topomesh.models.decoder.output import DecodedShape, corner_mean
from topomesh.models.targets import gt_corner_occupancy


class FlexiDecoder(FlexiDecoderBase):
    """Sparse latent -> DMC mesh from a coupled signed field (arguments as ``FlexiDecoderBase``)."""

    field_channels = 8  # s (8)

    def extract(self, grid: SparseGrid, raw: torch.Tensor, teacher: DMCGrid | None, training: bool) -> DecodedShape:
        s8 = raw[:, :8, None]  # (N, 8, 1)
        alpha, beta, gamma, delta8 = self._weights(raw)
        cm = corner_mean(grid, torch.cat((s8, delta8), dim=2))  # (C, 4) = s, delta
        s, delta = cm[:, 0], cm[:, 1:]
        occ = s < 0
        if teacher is not None:
            gt_occ, known = gt_corner_occupancy(grid, teacher)
            occ = torch.where(known, gt_occ, occ)
        # with occ given, flexicubes takes the topology from it and forces the signs of s to match
        mesh = flexicubes(grid, s, occ=occ if teacher is not None else None, alpha=alpha, beta=beta,
                          gamma=gamma, delta=delta, training=training)
        return DecodedShape(grid=grid, mesh=mesh, occ=occ, corner_logits=-s,
                            corner_values={"s": s, "delta": delta},
                            voxel_corner_values={"s": s8, "delta": delta8},
                            alpha=alpha, beta=beta, gamma=gamma)
