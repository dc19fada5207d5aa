"""The Topo-VAE network: encoder -> diagonal Gaussian latent -> FlexiCubes decoder, with the
training-time switches of TopoMesh §3.3 (teacher forcing and GT-guided pruning) as arguments."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import nn

from topomesh.geometry.dmc_grid import DMCGrid
from topomesh.models.decoder.base import FlexiDecoderBase
from topomesh.models.decoder.output import DecoderOutput
from topomesh.models.encoder.voxel_point import VoxelPointEncoder
from topomesh.models.latent.gaussian import DiagonalGaussianLatent, LatentSample
from topomesh.models.targets import decode_voxel_keys, gt_voxel_key_pyramid


@dataclass
class AutoencoderOutput:
    """decoded: the decoder's output.  latent: the latent sample (``latent.kl()`` for the KL term)."""

    decoded: DecoderOutput
    latent: LatentSample


class MeshAutoencoder(nn.Module):
    """Encoder, latent head and decoder built elsewhere (plain modules, e.g. by a Hydra layer).

    Args:
        encoder: a ``VoxelPointEncoder`` (its ``out_channels`` feed the latent head).
        latent: a ``DiagonalGaussianLatent``.
        decoder: a ``FlexiDecoupledDecoder`` or ``FlexiDecoder`` whose latent width is the latent's
            and whose output resolution is the encoder's input resolution.
    """

    def __init__(self, encoder: VoxelPointEncoder, latent: DiagonalGaussianLatent, decoder: FlexiDecoderBase):
        super().__init__()
        if latent.proj.in_features != encoder.out_channels:
            raise ValueError(f"the latent head takes {latent.proj.in_features} channels but the encoder gives "
                             f"{encoder.out_channels}")
        if decoder.trunk.latent_channels != latent.latent_channels:
            raise ValueError(f"the decoder takes {decoder.trunk.latent_channels} latent channels, the latent has "
                             f"{latent.latent_channels}")
        if decoder.num_levels != encoder.num_down:
            raise ValueError(f"the decoder upsamples {decoder.num_levels} times but the encoder downsamples "
                             f"{encoder.num_down} times; the output would not be at the input resolution")
        self.encoder, self.latent, self.decoder = encoder, latent, decoder

    @property
    def res(self) -> int:
        return self.encoder.res

    def forward(self, points: torch.Tensor, normals: torch.Tensor | None, batch: torch.Tensor | None = None, *,
                gts: Sequence[DMCGrid] | None = None, teacher_forcing: bool = False, gt_pruning: bool = False,
                gt_band: int = 0, sample: bool | None = None, training_mesh: bool | None = None,
                res: int | None = None) -> AutoencoderOutput:
        """Encode points (P, 3) in [-1, 1] with normals (P, 3) and batch index (P,), and decode.

        Args:
            res: resolution of the input and output grids; default: the GTs' if given, else the
                encoder's (the same weights run at every resolution of a progressive schedule).
            gts: one GT record per batch grid; needed by ``teacher_forcing`` (GT topology) and
                ``gt_pruning`` (keep the GT voxels, widened by ``gt_band`` voxels, at every level).
            sample: sample the latent (default: in training mode).
            training_mesh: 4 triangles per quad (default: in training mode).
        """
        if (teacher_forcing or gt_pruning) and gts is None:
            raise ValueError("teacher_forcing and gt_pruning need the GT records (gts)")
        if res is None:
            res = gts[0].res if gts else self.encoder.res
        if gts is not None and any(g.res != res for g in gts):
            raise ValueError(f"every GT must have res {res}, got {sorted({g.res for g in gts})}")
        batch_size = len(gts) if gts is not None else None
        lat = self.latent(self.encoder(points, normals, batch, batch_size, res), sample)
        keep = keys = None
        if gt_pruning:
            levels = self.decoder.level_resolutions(lat.z.res)
            keys = gt_voxel_key_pyramid(gts, levels, gt_band)
            keep = [decode_voxel_keys(k, r) for k, r in zip(keys, levels, strict=True)]
        out = self.decoder(lat.z, keep_coords=keep, teacher=gts if teacher_forcing else None,
                           training_mesh=training_mesh, validate_keep=False)  # keep: built just above
        if keys is not None and gt_band == 0:  # the pruning loss's targets, built once
            out.gt_voxel_keys = (list(gts), keys)
        return AutoencoderOutput(out, lat)
