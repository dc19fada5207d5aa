"""Shared machinery of the FlexiCubes decoders: trunk, per-voxel head, mesh extraction.

Extraction runs either per grid of the batch or, with ``batched_extraction`` (the default), once on
all grids tiled into one (``models.tiling``): the same meshes, with a number of kernel launches that
does not grow with the batch. The mesh geometry always runs in float32, outside any autocast region
(autocast is for the network).
"""

from __future__ import annotations

import dataclasses
import math
from abc import ABC, abstractmethod
from collections.abc import Sequence

import torch
from torch import nn

from topomesh.geometry.dmc_grid import DMCGrid
from topomesh.geometry.flexicubes import normalize_weights
from topomesh.geometry.grid import SparseGrid
from topomesh.models.decoder.output import DecodedShape, DecoderOutput
from topomesh.models.decoder.trunk import SparseUpsamplingTrunk
from topomesh.models.sparse.tensor import SparseVoxelTensor
from topomesh.models.tiling import GridTiling


def _float32(device: torch.device):
    """A region without autocast, for the mesh geometry."""
    return torch.autocast(device.type, enabled=False)


# FlexiCubes weights shared by both decoders: alpha (8), beta (12), gamma (1), delta (8 x 3)
WEIGHT_CHANNELS = 8 + 12 + 1 + 24


def check_keep_logit(value) -> float:
    """``value`` as a float if it is a finite number (a ``keep_logit``), else ValueError."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"keep_logit must be a finite number, got {value!r}")
    return float(value)


class FlexiDecoderBase(nn.Module, ABC):
    """Trunk + a Linear head with ``field_channels + WEIGHT_CHANNELS`` outputs per voxel; subclasses
    turn the first ``field_channels`` into the corner field and extract the mesh.

    Args:
        latent_channels, channels, depth, num_heads, window_size: see ``SparseUpsamplingTrunk``.
        delta_bound: corner deformation bound in voxels (tanh-bounded, < 0.5 keeps corners apart).
        batched_extraction: extract all grids of a batch at once, tiled (module docstring); an
            attribute that may change later.
        keep_logit: where the decoder prunes by its own heads (no GT-guided ``keep_coords``), a child
            voxel is kept when its keep logit exceeds this (0: probability 1/2; lower keeps more, which
            closes holes where the heads were unsure). A decoding setting, not learnt; an attribute
            that may change later (``pretrained.reconstruct`` does).
    """

    field_channels = 0

    def __init__(self, latent_channels: int = 8, channels: Sequence[int] = (128, 64, 32), depth: int = 2,
                 num_heads: int = 4, window_size: int = 64, delta_bound: float = 0.45,
                 batched_extraction: bool = True, keep_logit: float = 0.0):
        super().__init__()
        if not 0 < delta_bound < 0.5:
            raise ValueError(f"delta_bound must lie in (0, 0.5) voxels, got {delta_bound}")
        self.delta_bound = delta_bound
        self.batched_extraction = bool(batched_extraction)
        self.keep_logit = check_keep_logit(keep_logit)
        self.trunk = SparseUpsamplingTrunk(latent_channels, channels, depth, num_heads, window_size)
        self.head = nn.Linear(self.trunk.out_channels, self.field_channels + WEIGHT_CHANNELS)

    @property
    def num_levels(self) -> int:
        return self.trunk.num_levels

    def output_res(self, latent_res: int) -> int:
        return latent_res << self.num_levels

    def level_resolutions(self, latent_res: int) -> list[int]:
        """Resolution after each upsampling level, coarse to fine."""
        return [latent_res << (i + 1) for i in range(self.num_levels)]

    def _weights(self, raw: torch.Tensor):
        n = raw.shape[0]
        w = raw[:, self.field_channels:]
        alpha, beta, gamma = normalize_weights(w[:, :8], w[:, 8:20], w[:, 20])
        delta = self.delta_bound * torch.tanh(w[:, 21:45]).reshape(n, 8, 3)
        return alpha, beta, gamma, delta

    @abstractmethod
    def extract(self, grid: SparseGrid, raw: torch.Tensor, teacher: DMCGrid | None, training: bool) -> DecodedShape:
        """Mesh of one grid from its voxels' raw head outputs (N, field_channels + WEIGHT_CHANNELS)."""

    def forward(self, z: SparseVoxelTensor, *, keep_coords: Sequence[torch.Tensor] | None = None,
                teacher: Sequence[DMCGrid] | None = None, training_mesh: bool | None = None,
                validate_keep: bool = True) -> DecoderOutput:
        """Decode a batch of sparse latents.

        Args:
            z: (N, latent_channels) latent at the latent resolution.
            keep_coords: GT-guided pruning: one (K_l, 4) voxel set per upsampling level (see
                ``models.targets.gt_voxel_pyramid``); None prunes by the heads.
            teacher: teacher forcing: one GT ``DMCGrid`` per batch grid; the topology then comes from
                the GT occupancy at every predicted corner the GT knows (the prediction elsewhere).
            training_mesh: 4 triangles per quad (the FlexiCubes training split); default: ``self.training``.
            validate_keep: check keep_coords (one device sync and a sort per level); off for sets that
                ``gt_voxel_pyramid`` built.
        """
        if teacher is not None and len(teacher) != z.batch_size:
            raise ValueError(f"teacher needs one DMCGrid per batch grid ({z.batch_size}), got {len(teacher)}")
        training = self.training if training_mesh is None else training_mesh
        x, logits, coords, ress = self.trunk(z, keep_coords, validate_keep=validate_keep,
                                             keep_logit=check_keep_logit(self.keep_logit))
        if teacher is not None:
            bad = [b for b, g in enumerate(teacher) if g.res != x.res]
            if bad:
                raise ValueError(f"teacher grid {bad[0]} has res {teacher[bad[0]].res}, "
                                 f"the decoder outputs res {x.res}")
        raw = self.head(x.feats).float()

        def per_grid() -> list[DecodedShape]:
            with _float32(x.device):
                shapes = []
                for b in range(z.batch_size):
                    m = x.batch == b
                    grid = SparseGrid.from_coords(x.coords[m, 1:], x.res, validate=False)
                    shapes.append(self.extract(grid, raw[m], None if teacher is None else teacher[b], training))
                return shapes

        if not self.batched_extraction:
            return DecoderOutput(per_grid(), x, logits, coords, ress)
        tiling = GridTiling(z.batch_size, x.res)
        with _float32(x.device):
            grid = SparseGrid.from_coords(tiling.tile_coords(x.coords), tiling.tiled_res, validate=False)
            tiled_teacher = None if teacher is None else tiling.tile_gts(teacher, x.device)
            tiled = self.extract(grid, raw, tiled_teacher, training)
        tiled = dataclasses.replace(tiled, voxel_batch=x.batch, num_items=z.batch_size)
        # a single grid is its own tiling: its shape is the tiled one, not extracted again
        shapes = [tiled] if z.batch_size == 1 else None
        return DecoderOutput(shapes, x, logits, coords, ress, tiled=tiled, tiling=tiling, tiled_gt=tiled_teacher,
                             tiled_gt_of=teacher, extract_shapes=per_grid)
