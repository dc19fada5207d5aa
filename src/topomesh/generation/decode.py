"""Generated latents -> watertight meshes through the Topo-VAE decoder.

Decoding is ``pretrained.reconstruct``'s (the latent as given, the decoder's own pruning and
topology, 2 triangles per quad, then ``closing`` adds the cells of crossing edges that the pruning
dropped, so every mesh is watertight), run for a batch of latents at once through the decoder's
trunk. Meshes come back in the grid frame mapped to [-1, 1]³ (the frame of the training items'
``to_unit_cube``), where the reference shapes of the metrics live too.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch

from topomesh.generation.generator import GeneratedLatent
from topomesh.geometry.flexicubes import to_unit_cube
from topomesh.models.autoencoder import MeshAutoencoder
from topomesh.models.sparse.tensor import SparseVoxelTensor
from topomesh.pretrained.reconstruct import decoded_record


@dataclass
class GeneratedMesh:
    """verts (V, 3) float32 in [-1, 1]³, faces (F, 3) int64 (CPU); label; the latent's voxel count;
    the decoder's open edges before closing and the voxels closing added."""

    verts: torch.Tensor
    faces: torch.Tensor
    label: str | None
    latent_voxels: int
    open_edges: int = 0
    added_voxels: int = 0

    @property
    def is_empty(self) -> bool:
        return self.faces.shape[0] == 0


def check_compatible(vae: MeshAutoencoder, latent_channels: int, latent_res: int) -> int:
    """The VAE grid resolution that decodes latents of ``latent_channels`` at ``latent_res``;
    ValueError when the VAE's latent has another width."""
    width = vae.decoder.trunk.latent_channels
    if width != latent_channels:
        raise ValueError(f"the VAE decodes {width}-channel latents, the generator samples {latent_channels} "
                         f"channels: they were not trained together")
    return vae.decoder.output_res(latent_res)


@torch.no_grad()
def decode_latents(vae: MeshAutoencoder, latents: Sequence[GeneratedLatent], batch_size: int = 16,
                   close: bool = True) -> list[GeneratedMesh]:
    """Decode latents (all at one latent resolution) in batches of ``batch_size`` on the VAE's device."""
    if not latents:
        return []
    ress = {z.latent_res for z in latents}
    if len(ress) != 1:
        raise ValueError(f"latents of one resolution expected, got {sorted(ress)}")
    r = ress.pop()
    res = check_compatible(vae, latents[0].feats.shape[1], r)
    dev = next(vae.parameters()).device
    was_training = vae.training
    vae.eval()
    out: list[GeneratedMesh] = []
    try:
        for start in range(0, len(latents), batch_size):
            chunk = latents[start:start + batch_size]
            # an empty structure has nothing to decode; the others go through as one batch
            full = [k for k, z in enumerate(chunk) if z.num_voxels]
            meshes: dict[int, GeneratedMesh] = {}
            if full:
                coords = torch.cat([torch.cat((torch.full_like(chunk[k].coords[:, :1], i), chunk[k].coords), dim=1)
                                    for i, k in enumerate(full)]).to(dev)
                feats = torch.cat([chunk[k].feats for k in full]).to(dev, torch.float32)
                z = SparseVoxelTensor(coords, feats, r, len(full))
                shapes = vae.decoder(z, training_mesh=False).shapes
                for i, k in enumerate(full):
                    record, open_edges, added = decoded_record(shapes[i], close)
                    mesh = record.to("cpu").to_mesh()
                    verts = to_unit_cube(mesh.verts.double(), res).float()
                    meshes[k] = GeneratedMesh(verts, mesh.faces.long(), chunk[k].label, chunk[k].num_voxels,
                                              open_edges, added)
            for k, zk in enumerate(chunk):
                out.append(meshes.get(k) or GeneratedMesh(torch.zeros(0, 3), torch.zeros(0, 3, dtype=torch.long),
                                                          zk.label, 0))
    finally:
        vae.train(was_training)
    return out
