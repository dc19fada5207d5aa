"""Latent generation (TopoMesh §4.4): a two-stage rectified-flow generator over the Topo-VAE's sparse
latents, TRELLIS-style: stage 1 samples which latent voxels exist (``StructureFlow``, a DiT over the
dense occupancy at the latent resolution), stage 2 their latent features (``SparseLatentDiT``, a
sparse DiT with adaLN conditioning on time and class); class-conditional with classifier-free
guidance, or unconditional. The VAE decoder turns the latents into watertight meshes.

    from topomesh.generation import load_generator, decode_latents
    from topomesh.pretrained import load_autoencoder
    gen, info = load_generator()                                   # weights/generator.pt, CPU
    vae, _ = load_autoencoder()
    meshes = decode_latents(vae, gen.sample(4, "box", steps=25, cfg=3.0, seed=0))

Modules: ``flow`` (rectified flow: loss, Euler and Heun samplers, guidance), ``layers`` / ``structure`` /
``sparse_dit`` (the networks), ``generator`` (both stages, training losses and sampling),
``latent_cache`` + ``datamodule`` (a data set encoded once by the VAE; the training data),
``latent_flow_module`` (the Lightning module), ``decode`` (latents -> meshes), ``metrics`` (COV, MMD,
1-NNA, watertight and sharp-edge fractions), ``evaluate`` (per-class evaluation and report),
``weights`` + ``model_card`` (the shipped file).
"""

from topomesh.generation.decode import GeneratedMesh, decode_latents
from topomesh.generation.generator import GeneratedLatent, LatentGenerator, UnknownClassError, build_generator
from topomesh.generation.metrics import (
    chamfer_distance,
    coverage,
    distribution_metrics,
    evaluate_sets,
    minimum_matching_distance,
    one_nna,
    pairwise_chamfer,
)
from topomesh.generation.sparse_dit import SparseLatentDiT
from topomesh.generation.structure import StructureFlow
from topomesh.generation.weights import (
    DEFAULT_GENERATOR,
    SHIPPED_GENERATORS,
    GeneratorInfo,
    load_generator,
    save_generator,
    shipped_generator,
)

__all__ = [
    "DEFAULT_GENERATOR", "SHIPPED_GENERATORS", "GeneratedLatent", "GeneratedMesh", "GeneratorInfo", "LatentGenerator",
    "SparseLatentDiT", "StructureFlow", "UnknownClassError", "build_generator", "chamfer_distance", "coverage",
    "decode_latents", "distribution_metrics", "evaluate_sets", "load_generator", "minimum_matching_distance",
    "one_nna", "pairwise_chamfer", "save_generator", "shipped_generator",
]
