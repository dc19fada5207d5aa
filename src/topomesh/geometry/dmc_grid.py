"""The DMC core: the per-voxel record that the remesher writes, the codec stores and the losses read.

A ``DMCGrid`` holds the surface voxels of a DMC mesh (those whose corners are not all equal; every
voxel around a crossing edge is one of them, so they are all the mesh needs) with, per voxel:

    coords      (N, 3) int64   voxel coordinates in [0, res)
    corner_occ  (N, 8) bool    occupancy of the voxel's 8 corners (True = inside), see dmc_tables
    verts       (N, 4, 3) float dual vertices per group, in grid units (absolute, not offsets);
                               rows beyond the voxel's group count are ignored (conventionally 0)
    split_bits  (N, 3) bool    triangulation of the quads of the 3 edges at the voxel's corner 0
                               (see ``dmc.quad_split_from_bits``)

and a world transform ``world = origin + grid_units * voxel_size`` that maps the mesh back into the
input's coordinates. Shared corners must agree between voxels; ``validate`` checks it.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, replace

import torch

from topomesh.geometry import dmc_tables as T
from topomesh.geometry.dmc import DMCTopology, dmc_topology, split_bits_from_quads
from topomesh.geometry.flexicubes import DMCMesh, mesh_from_vertex_table
from topomesh.geometry.grid import SparseGrid, validate_coords


def corner_occupancy(grid: SparseGrid, corner_occ: torch.Tensor) -> torch.Tensor:
    """(C,) grid-corner occupancy from per-voxel corner bits (N, 8); ValueError if they disagree."""
    idx, bits = grid.voxel_corners.reshape(-1), corner_occ.reshape(-1).to(torch.uint8)
    occ_any = torch.zeros(grid.num_corners, dtype=torch.uint8, device=grid.device).scatter_reduce(0, idx, bits, "amax")
    occ_all = torch.ones(grid.num_corners, dtype=torch.uint8, device=grid.device).scatter_reduce(0, idx, bits, "amin")
    bad = int((occ_any != occ_all).sum())
    if bad:
        raise ValueError(f"corner occupancy disagrees between neighbouring voxels at {bad} shared corner(s)")
    return occ_any.bool()


@dataclass(frozen=True)
class DMCGrid:
    """Sparse DMC record of a mesh (see module docstring)."""

    res: int
    coords: torch.Tensor
    corner_occ: torch.Tensor
    verts: torch.Tensor
    split_bits: torch.Tensor
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    voxel_size: float = 1.0

    @property
    def num_voxels(self) -> int:
        return self.coords.shape[0]

    @property
    def device(self) -> torch.device:
        return self.coords.device

    def validate(self) -> None:
        """ValueError describing the first inconsistency found."""
        validate_coords(self.coords, self.res)
        n = self.num_voxels
        for name, t, shape in (("corner_occ", self.corner_occ, (n, 8)), ("verts", self.verts, (n, T.MAX_GROUPS, 3)),
                               ("split_bits", self.split_bits, (n, 3))):
            if tuple(t.shape) != shape:
                raise ValueError(f"{name} must have shape {shape}, got {tuple(t.shape)}")
        if self.corner_occ.dtype != torch.bool or self.split_bits.dtype != torch.bool:
            raise ValueError("corner_occ and split_bits must be bool tensors")
        if not bool(torch.isfinite(self.verts).all()):
            raise ValueError("verts contains NaN or infinite values")
        self.sparse_grid()  # builds the grid and corner occupancy once; raises if shared corners disagree

    # A record is immutable, so its grid and corner occupancy are built once, on first use (the data
    # module and the losses ask for them every step).
    @functools.cached_property
    def _grid_and_occupancy(self) -> tuple[SparseGrid, torch.Tensor]:
        grid = SparseGrid.from_coords(self.coords, self.res, validate=False)
        return grid, corner_occupancy(grid, self.corner_occ)

    def sparse_grid(self) -> SparseGrid:
        return self._grid_and_occupancy[0]

    def grid_occupancy(self) -> torch.Tensor:
        """(C,) bool occupancy at the corners of ``sparse_grid()`` (built once, with the grid)."""
        return self._grid_and_occupancy[1]

    def topology(self) -> DMCTopology:
        return dmc_topology(*self._grid_and_occupancy)

    def to_mesh(self, world: bool = False) -> DMCMesh:
        """The mesh (grid units, or world units when ``world``), triangulated by ``split_bits``."""
        grid, occ = self._grid_and_occupancy
        mesh = mesh_from_vertex_table(grid, occ, self.verts, split_bits=self.split_bits)
        return replace(mesh, verts=self.to_world(mesh.verts)) if world else mesh

    def to_world(self, points: torch.Tensor) -> torch.Tensor:
        """Points (..., 3) in this grid's units mapped to world units (``origin + p * voxel_size``)."""
        return torch.as_tensor(self.origin, dtype=points.dtype, device=points.device) + points * self.voxel_size

    def to(self, device) -> DMCGrid:
        return replace(self, coords=self.coords.to(device), corner_occ=self.corner_occ.to(device),
                       verts=self.verts.to(device), split_bits=self.split_bits.to(device))


def dmc_grid_from_mesh(mesh: DMCMesh, origin=(0.0, 0.0, 0.0), voxel_size: float = 1.0) -> DMCGrid:
    """Record of an extracted mesh (inference triangulation): keeps its surface voxels only."""
    if mesh.split_02 is None:
        raise ValueError("dmc_grid_from_mesh needs a 2-triangle (inference) mesh, got a training mesh")
    topo = mesh.topology
    grid = topo.grid
    keep = topo.num_groups > 0
    table = torch.zeros((grid.num_voxels, T.MAX_GROUPS, 3), dtype=mesh.verts.dtype, device=grid.device)
    nv = topo.num_verts
    table[topo.vert_voxel, topo.vert_group] = mesh.verts[:nv]
    bits = split_bits_from_quads(topo, mesh.split_02)
    occ8 = topo.occ[grid.voxel_corners]
    return DMCGrid(res=grid.res, coords=grid.coords[keep], corner_occ=occ8[keep], verts=table[keep],
                   split_bits=bits[keep], origin=tuple(float(x) for x in origin), voxel_size=float(voxel_size))
