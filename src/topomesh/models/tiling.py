"""A batch of grids of one resolution as disjoint tiles of one larger grid, so that the per-grid
geometry (``SparseGrid``, DMC, FlexiCubes) and the mesh losses run once per batch instead of once per
grid, with the same number of kernel launches whatever the batch size.

Grid b of a batch of B grids at res r sits in tile ``t_b = (b // m^2, (b // m) % m, b % m)`` of an
m x m x m block of tiles (the smallest m with m^3 >= B), shifted by ``(r + 1) t_b``. Its corners span
``[0, r]^3 + (r + 1) t_b``, so no two grids share a corner, edge or face, and no cell of one grid is
next to a cell of another: the tiled grid at res ``m (r + 1)`` is the disjoint union of the grids.
DMC and FlexiCubes only look at a cell and the cells around its edges and faces, and the shift of a
tile is the same for all of its points (so keys keep their order inside a tile), hence extracting
the tiled grid gives every grid's own extraction: the same vertices, faces and weights, numbered in
the tiled grid's key order, at positions shifted by the tile offset (rounded to float32 at up to
``(m - 1)(r + 1)`` grid units, 258 for 8 grids at 128). The mesh losses match predictions and GT by
lattice keys, so they run on the tiled prediction against the tiled GT. A single grid is its own
tiling (same res, no shift), so its tiled extraction is its extraction.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass

import torch

from topomesh.geometry.dmc_grid import DMCGrid
from topomesh.models.targets import on_device


@functools.lru_cache(maxsize=64)
def _offsets(batch_size: int, side: int, stride: int, device: torch.device) -> torch.Tensor:
    b = torch.arange(batch_size, device=device)
    return torch.stack((b // (side * side), (b // side) % side, b % side), dim=1) * stride


@dataclass(frozen=True)
class GridTiling:
    """The tiling of ``batch_size`` grids at ``res`` (module docstring)."""

    batch_size: int
    res: int

    def __post_init__(self):
        if self.batch_size < 1 or self.res < 1:
            raise ValueError(f"need batch_size >= 1 and res >= 1, got {self.batch_size} and {self.res}")

    @property
    def side(self) -> int:
        """Tiles per axis: the smallest m with m^3 >= batch_size."""
        m = 1
        while m**3 < self.batch_size:
            m += 1
        return m

    @property
    def stride(self) -> int:
        """Shift between neighbouring tiles (res + 1: one empty layer of cells between grids)."""
        return self.res + 1

    @property
    def tiled_res(self) -> int:
        """The tiled grid's res: ``side * stride``; ``res`` for a single grid (which is its own tiling)."""
        return self.res if self.batch_size == 1 else self.side * self.stride

    def offsets(self, device: torch.device | str) -> torch.Tensor:
        """(B, 3) int64 shift of every grid, in grid units."""
        return _offsets(self.batch_size, self.side, self.stride, torch.device(device))

    def tile_coords(self, coords: torch.Tensor) -> torch.Tensor:
        """(N, 3) tiled coordinates of batched voxels (N, 4) = (b, x, y, z)."""
        return coords[:, 1:] + self.offsets(coords.device)[coords[:, 0]]

    def tile_of(self, points: torch.Tensor) -> torch.Tensor:
        """(...,) grid index of tiled lattice points (..., 3): voxels or corners of the tiled grids."""
        t = torch.div(points, self.stride, rounding_mode="floor")
        return (t[..., 0] * self.side + t[..., 1]) * self.side + t[..., 2]

    def tile_gts(self, gts: Sequence[DMCGrid], device: torch.device | str | None = None) -> DMCGrid:
        """One GT record of the tiled grid on ``device`` (default: the first GT's): every GT's voxels
        and vertices shifted into its tile."""
        if len(gts) != self.batch_size:
            raise ValueError(f"need one GT per grid ({self.batch_size}), got {len(gts)}")
        bad = sorted({g.res for g in gts if g.res != self.res})
        if bad:
            raise ValueError(f"every GT must have res {self.res} to be tiled, got {bad}")
        dev = gts[0].device if device is None else torch.device(device)
        if self.batch_size == 1:  # its own tiling: the record itself, with the grid and mesh it has built
            return on_device(gts[0], dev)
        off = self.offsets(dev)
        coords = torch.cat([g.coords.long().to(dev) + off[b] for b, g in enumerate(gts)])
        verts = torch.cat([g.verts.to(dev) + off[b].to(g.verts.dtype) for b, g in enumerate(gts)])
        return DMCGrid(res=self.tiled_res, coords=coords, corner_occ=torch.cat([g.corner_occ.to(dev) for g in gts]),
                       verts=verts, split_bits=torch.cat([g.split_bits.to(dev) for g in gts]))
