"""Pretrained Topo-VAE: the shipped weights, their format, and mesh reconstruction with them.

    from topomesh.pretrained import load_autoencoder, reconstruct, write_mesh
    model, info = load_autoencoder()                  # weights/topovae.pt, CPU, no network access
    rec = reconstruct("part.stl", model, info, res=64, metrics=True)
    write_mesh("part_rec.obj", rec)

Modules: ``spec`` (plain-dict network specs, built from ``topomesh.`` classes only), ``weights``
(the file format; loads only with ``torch.load(weights_only=True)``), ``reconstruct`` (mesh ->
remesh -> encode -> decode -> mesh, as training items are prepared), ``export`` (Lightning
checkpoint -> weights file, with reference metrics), ``model_card`` (the card from a file's provenance).
Replacing the shipped model is replacing ``weights/topovae.pt`` (``topomesh-export-weights``) and
regenerating ``MODEL_CARD.md`` from it (``--card``).
"""

from topomesh.pretrained.reconstruct import (
    Reconstruction,
    decode_latent,
    load_latent,
    reconstruct,
    save_latent,
    write_mesh,
)
from topomesh.pretrained.spec import SpecError, build_autoencoder
from topomesh.pretrained.weights import (
    DEFAULT_WEIGHTS,
    WeightsError,
    WeightsInfo,
    load_autoencoder,
    read_weights,
    save_weights,
    update_provenance,
)

__all__ = [
    "DEFAULT_WEIGHTS", "Reconstruction", "SpecError", "WeightsError", "WeightsInfo",
    "build_autoencoder", "decode_latent", "load_autoencoder", "load_latent", "read_weights", "reconstruct",
    "save_latent", "save_weights", "update_provenance", "write_mesh",
]
