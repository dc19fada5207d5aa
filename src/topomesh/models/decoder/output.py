"""What the decoders return, and the averaging of per-voxel corner values onto unique corners."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch

from topomesh.geometry.dmc_grid import DMCGrid
from topomesh.geometry.flexicubes import DMCMesh
from topomesh.geometry.grid import SparseGrid
from topomesh.models.sparse.tensor import SparseVoxelTensor, index_counts
from topomesh.models.tiling import GridTiling


def corner_mean(grid: SparseGrid, values: torch.Tensor) -> torch.Tensor:
    """Average per-voxel corner values (N, 8, K) onto the grid's unique corners: (C, K)."""
    n, k = values.shape[0], values.shape[2]
    idx = grid.voxel_corners.reshape(-1)
    cnt = index_counts(idx, grid.num_corners, values.dtype).clamp(min=1)[:, None]
    return values.new_zeros((grid.num_corners, k)).index_add(0, idx, values.reshape(n * 8, k)) / cnt


@dataclass
class DecodedShape:
    """One decoded grid of the batch.

    Attributes:
        grid: the predicted sparse grid (N voxels, C corners) at the output resolution.
        mesh: the FlexiCubes mesh (grid units; 4 triangles per quad when decoded in training mode).
        occ: (C,) bool occupancy that set the topology (predicted, or GT under teacher forcing).
        corner_logits: (C,) occupancy logits (> 0 inside); the coupled decoder's are ``-s``.
        corner_values: unique-corner fields after averaging, e.g. ``u`` (C,) or ``s`` (C,), ``delta`` (C, 3).
        voxel_corner_values: the same fields per voxel corner before averaging, (N, 8, K) each (what
            the consistency loss reads).
        alpha: (N, 8), beta: (N, 12), gamma: (N,) FlexiCubes weights after their activations.
        voxel_batch: (N,) batch item of each voxel when this is a tiled batch (``DecoderOutput.tiled``;
            positions then sit in the tiled grid's frame), None for a single grid.
        num_items: the batch size of a tiled batch (1 for a single grid).
    """

    grid: SparseGrid
    mesh: DMCMesh
    occ: torch.Tensor
    corner_logits: torch.Tensor
    corner_values: dict[str, torch.Tensor]
    voxel_corner_values: dict[str, torch.Tensor]
    alpha: torch.Tensor
    beta: torch.Tensor
    gamma: torch.Tensor
    voxel_batch: torch.Tensor | None = None
    num_items: int = 1


def _same(a: Sequence, b: Sequence) -> bool:
    return len(a) == len(b) and all(x is y for x, y in zip(a, b, strict=True))


class DecoderOutput:
    """Decoded batch.

    Attributes:
        shapes: one ``DecodedShape`` per grid of the batch. Given, or (batched extraction) extracted
            per grid on first access, as the per-grid path does.
        voxels: the final sparse features at the output resolution.
        prune_logits: per upsampling level, (M_l,) keep logits of all 8 children of the level's input.
        prune_coords: per level, (M_l, 4) coordinates ``(batch, x, y, z)`` of those children.
        prune_res: per level, the children's resolution.
        tiled: batched extraction: the whole batch as one ``DecodedShape`` of the tiled grid
            (``models.tiling``), what the losses read; None on the per-grid path.
        tiling: the ``GridTiling`` of ``tiled``.
        gt_voxel_keys: ``(gts, keys)``: the GT voxel keys per level (``targets.gt_voxel_key_pyramid``
            of those GT records, no band) when the caller built them for GT pruning, else None; the
            pruning loss reuses them (``gt_voxel_keys_for``).
    """

    def __init__(self, shapes: Sequence[DecodedShape] | None, voxels: SparseVoxelTensor,
                 prune_logits: Sequence[torch.Tensor] = (), prune_coords: Sequence[torch.Tensor] = (),
                 prune_res: Sequence[int] = (), *, tiled: DecodedShape | None = None,
                 tiling: GridTiling | None = None, tiled_gt: DMCGrid | None = None,
                 tiled_gt_of: Sequence[DMCGrid] | None = None,
                 extract_shapes: Callable[[], list[DecodedShape]] | None = None):
        if shapes is None and extract_shapes is None:
            raise ValueError("DecoderOutput needs the shapes or a way to extract them")
        if (tiled is None) != (tiling is None):
            raise ValueError("tiled and tiling come together")
        self._shapes = None if shapes is None else list(shapes)
        self._extract_shapes = extract_shapes
        self.voxels = voxels
        self.prune_logits, self.prune_coords, self.prune_res = list(prune_logits), list(prune_coords), list(prune_res)
        self.tiled, self.tiling = tiled, tiling
        self._tiled_gt, self._tiled_gt_of = tiled_gt, None if tiled_gt_of is None else list(tiled_gt_of)
        self.gt_voxel_keys: tuple[list[DMCGrid], list[torch.Tensor]] | None = None

    @property
    def num_items(self) -> int:
        """Grids in the batch."""
        return self.tiled.num_items if self.tiled is not None else len(self.shapes)

    @property
    def shapes(self) -> list[DecodedShape]:
        if self._shapes is None:
            self._shapes = self._extract_shapes()
        return self._shapes

    def gt_voxel_keys_for(self, gts: Sequence[DMCGrid]) -> list[torch.Tensor] | None:
        """``gt_voxel_keys`` when they were built from these very GT records, else None."""
        if self.gt_voxel_keys is None or not _same(self.gt_voxel_keys[0], gts):
            return None
        return self.gt_voxel_keys[1]

    def tiled_gt(self, gts: Sequence[DMCGrid]) -> DMCGrid:
        """The GT records ``gts`` tiled like ``tiled`` (the one teacher forcing built when it was
        built from these very records, so that its grid and mesh are computed once a step)."""
        if self.tiling is None:
            raise ValueError("tiled_gt needs a batched extraction (DecoderOutput.tiled)")
        if self._tiled_gt_of is None or not _same(self._tiled_gt_of, gts):
            self._tiled_gt = self.tiling.tile_gts(gts, self.tiled.grid.device)
            self._tiled_gt_of = list(gts)
        return self._tiled_gt
