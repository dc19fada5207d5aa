"""Tiny synthetic GT records for the model and loss tests: analytic SDFs extracted by FlexiCubes."""

from __future__ import annotations

import torch

from topomesh.geometry import shapes
from topomesh.geometry.dmc_grid import DMCGrid, dmc_grid_from_mesh
from topomesh.geometry.flexicubes import flexicubes, to_unit_cube
from topomesh.geometry.grid import SparseGrid
from topomesh.models.autoencoder import MeshAutoencoder
from topomesh.models.decoder import FlexiDecoupledDecoder
from topomesh.models.encoder import VoxelPointEncoder
from topomesh.models.latent import DiagonalGaussianLatent


def sdf_gt(sdf=shapes.sphere, res: int = 16, dtype=torch.float32,
           device="cpu") -> tuple[DMCGrid, SparseGrid, torch.Tensor]:
    """GT record of ``sdf`` at ``res`` (narrow band, plain FlexiCubes) and the band grid with its
    corner SDF values (C,), from which the record was extracted."""
    grid = SparseGrid.from_coords(shapes.band_coords(sdf, res, 1.0, device=device), res)
    s = shapes.sample_corners(grid, sdf, dtype)
    return dmc_grid_from_mesh(flexicubes(grid, s)), grid, s


def vertex_normals(verts: torch.Tensor, faces: torch.Tensor) -> torch.Tensor:
    """(V, 3) area-weighted unit vertex normals."""
    fn = torch.cross(verts[faces[:, 1]] - verts[faces[:, 0]], verts[faces[:, 2]] - verts[faces[:, 0]], dim=1)
    vn = torch.zeros_like(verts).index_add(0, faces.reshape(-1), fn.repeat_interleave(3, dim=0))
    return torch.nn.functional.normalize(vn, dim=1)


def encoder_points(gt: DMCGrid) -> tuple[torch.Tensor, torch.Tensor]:
    """The GT mesh's vertices in [-1, 1] and their normals, the encoder's input as in the paper."""
    mesh = gt.to_mesh()
    return to_unit_cube(mesh.verts, gt.res), vertex_normals(mesh.verts, mesh.faces)


def tiny_model():
    torch.manual_seed(0)
    enc = VoxelPointEncoder(16, channels=(8, 16, 16), out_channels=16, num_freqs=4, attn_heads=2, depth=1,
                            num_heads=2, window_size=16)
    dec = FlexiDecoupledDecoder(8, (16, 16, 8), depth=1, num_heads=2, window_size=16)
    return MeshAutoencoder(enc, DiagonalGaussianLatent(16, 8), dec)


def batch_of(gts):
    pts, nrm, batch = [], [], []
    for b, gt in enumerate(gts):
        p, n = encoder_points(gt)
        pts.append(p.float())
        nrm.append(n.float())
        batch.append(torch.full((p.shape[0],), b))
    return torch.cat(pts), torch.cat(nrm), torch.cat(batch)
