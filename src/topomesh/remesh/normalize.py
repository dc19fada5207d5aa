"""Map a mesh into the remeshing grid: a uniform scale and shift into ``[pad, res - pad]^3``.

The grid transform is recorded as ``world = origin + grid_units * voxel_size`` (the convention of
``geometry.dmc_grid.DMCGrid``), so the remeshed output maps back onto the input's coordinates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class GridFrame:
    """Placement of the input in the grid. origin: world position of lattice point (0, 0, 0)."""

    res: int
    origin: tuple[float, float, float]
    voxel_size: float

    def to_grid(self, verts: torch.Tensor) -> torch.Tensor:
        """(V, 3) world -> grid units (same dtype and device)."""
        o = torch.as_tensor(self.origin, dtype=verts.dtype, device=verts.device)
        return (verts - o) / self.voxel_size

    def to_world(self, verts: torch.Tensor) -> torch.Tensor:
        o = torch.as_tensor(self.origin, dtype=verts.dtype, device=verts.device)
        return o + verts * self.voxel_size


def padding_voxels(bound: float) -> int:
    """Empty voxels kept around the mesh: the envelope's reach ``bound`` (voxels) plus 2, so that
    the lattice boundary stays outside it and every crossing edge has its 4 cells in the grid."""
    return int(math.ceil(bound)) + 2


# voxels: how far ``fit_frame(..., offset=True)`` moves the input off the lattice per axis (no simple
# fraction, so that faces at round distances from the bounding box do not land on lattice planes)
LATTICE_OFFSET = (0.2371, 0.3119, 0.4127)


def fit_frame(verts: torch.Tensor, res: int, pad: int, offset: bool = False) -> GridFrame:
    """Centre the bounding box of verts (V, 3) in the grid and scale its longest side to
    ``res - 2 pad`` voxels. A flat or point-like input gets a unit extent. ``offset`` moves the
    input by ``LATTICE_OFFSET`` voxels (less than half a voxel, within the padding's spare 2 voxels),
    so that its bounding box's faces (and the CAD faces at round distances from them) do not lie on
    lattice planes, where corners sit exactly on the surface."""
    if res - 2 * pad < 2:
        raise ValueError(f"res={res} is too small for a padding of {pad} voxels per side (need res >= {2 * pad + 2})")
    lo = verts.min(dim=0).values.double()
    hi = verts.max(dim=0).values.double()
    extent = float((hi - lo).max())
    if not extent > 0:
        extent = 1.0
    voxel = extent / (res - 2 * pad)
    center = (lo + hi) / 2
    origin = center - voxel * res / 2
    if offset:
        origin = origin - voxel * torch.tensor(LATTICE_OFFSET, dtype=origin.dtype, device=origin.device)
    return GridFrame(res=res, origin=tuple(float(x) for x in origin.cpu()), voxel_size=voxel)
