"""A tiny network spec and input for the weights tests (res 16, built in code)."""

from __future__ import annotations

import torch

from topomesh.geometry import shapes
from topomesh.geometry.flexicubes import to_unit_cube
from topomesh.geometry.grid import SparseGrid
from topomesh.pretrained.spec import build_autoencoder

RES = 16

TINY_NETWORK = {
    "encoder": {"_target_": "topomesh.models.encoder.voxel_point.VoxelPointEncoder", "res": RES,
                "channels": [8, 8, 8], "out_channels": 8, "num_freqs": 2, "attn_heads": 1, "depth": 1,
                "num_heads": 1, "window_size": 16, "use_normals": True},
    "latent": {"_target_": "topomesh.models.latent.gaussian.DiagonalGaussianLatent", "in_channels": 8,
               "latent_channels": 4},
    "decoder": {"_target_": "topomesh.models.decoder.flexi_decoupled.FlexiDecoupledDecoder", "latent_channels": 4,
                "channels": [8, 8, 8], "depth": 1, "num_heads": 1, "window_size": 16, "delta_bound": 0.45},
}


def tiny_config(**changes) -> dict:
    cfg = {"network": TINY_NETWORK,
           "data": {"res": RES, "points": "samples", "num_points": None, "samples": 2048, "eval_points": 512,
                    "seed": 0},
           "remesher": {"distance": "linf", "eps": 0.75, "crossing_iters": 4},
           "metrics": {"points": 2000, "sharp_points": 500, "tau": 0.02, "seed": 0},
           "resolutions": [16, 32], "default_res": 16}
    cfg.update(changes)
    return cfg


def tiny_model(seed: int = 0):
    torch.manual_seed(seed)
    return build_autoencoder(TINY_NETWORK).eval()


def torus_input(res: int = RES) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Points (P, 3) in [-1, 1] on a torus's band voxels, unit normals (P, 3), batch index (P,)."""
    grid = SparseGrid.from_coords(shapes.band_coords(shapes.torus, res), res)
    centres = grid.coords.double() + 0.5
    pts = to_unit_cube(centres.float(), res)
    nrm = torch.nn.functional.normalize(pts + 1e-3, dim=1)
    return pts, nrm, torch.zeros(pts.shape[0], dtype=torch.long)


@torch.no_grad()
def outputs(model, res: int = RES) -> dict[str, torch.Tensor]:
    """What ``model`` computes on ``torus_input``: latent means, corner logits, mesh verts and faces."""
    pts, nrm, b = torus_input(res)
    out = model(pts, nrm, b, sample=False, training_mesh=False, res=res)
    shape = out.decoded.shapes[0]
    return {"latent": out.latent.mean, "logits": shape.corner_logits, "verts": shape.mesh.verts,
            "faces": shape.mesh.faces}
