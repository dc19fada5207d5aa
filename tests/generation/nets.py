"""A tiny generator for the weights tests (4³ latents of 8 channels, decoded at 16³; built in code),
and the VAE identity it is saved against."""

from __future__ import annotations

import torch

from topomesh.generation.generator import LatentGenerator
from topomesh.generation.sparse_dit import SparseLatentDiT
from topomesh.generation.structure import StructureFlow

VAE_ID = {"state_sha256": "ab" * 32, "file": "vae.pt"}


def small_generator() -> LatentGenerator:
    """Classes "a" and "b", random weights (seed 0)."""
    torch.manual_seed(0)
    gen = LatentGenerator(StructureFlow(2, 16, 1, 2, 2, 2.0, 2), SparseLatentDiT(2, 8, 16, 1, 2, 64, 2.0, 2),
                          ["a", "b"], [0.1] * 8, [1.5] * 8, 4, 16)
    with torch.no_grad():
        for p in gen.parameters():
            p.normal_(0, 0.1)
    return gen
