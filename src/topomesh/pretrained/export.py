"""A Lightning checkpoint of ``TopoVAE`` + the plain config of its run -> a shipped weights file,
with reference metrics measured on the written file.

    result = export_checkpoint("run/checkpoints/last.ckpt", config, "topovae.pt", fp16=True,
                               provenance={"training": {...}}, references=["fandisk.obj"])

The references are reconstructed with the weights as stored (after the float16 rounding, loaded back
with ``load_autoencoder``), and their metrics against the input meshes go into the file's
``provenance["reference"]``: one entry per mesh ``{"mesh", "sha256", "res", "device", "faces", "open_edges",
"added_voxels", "metrics", "metrics_remeshed"}`` (against the input, and against the remeshed input:
see ``Reconstruction``).
Regression tests recompute them and compare; nobody types them in.
"""

from __future__ import annotations

import platform
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import torch

from topomesh.pretrained.reconstruct import REPORTED_METRICS, reconstruct
from topomesh.pretrained.spec import SpecError, check_config
from topomesh.pretrained.weights import (
    WeightsError,
    WeightsInfo,
    checkpoint_meta,
    checkpoint_state,
    load_autoencoder,
    network_from_state,
    save_weights,
    torch_load_safe,
    update_provenance,
)
from topomesh.utils.files import sha256_file


@dataclass
class ExportResult:
    """path: the file written.  bytes: its size.  info: its ``WeightsInfo`` (as loaded back).
    references: the reference entries stored in its provenance."""

    path: Path
    bytes: int
    info: WeightsInfo
    references: list[dict] = field(default_factory=list)


def measure_references(path, meshes: Sequence, res: int | None = None, device="cpu") -> list[dict]:
    """Reconstruct each mesh with the weights file ``path`` at ``res`` (default: its default) and
    return the provenance entries (module docstring)."""
    model, info = load_autoencoder(path, device)
    out = []
    for mesh in meshes:
        mesh = Path(mesh)
        rec = reconstruct(mesh, model, info, res=res, metrics=True)
        out.append({"mesh": mesh.name, "sha256": sha256_file(mesh), "res": rec.res, "device": str(device),
                    "faces": int(rec.faces.shape[0]), "open_edges": rec.open_edges, "added_voxels": rec.added_voxels,
                    "metrics": {k: rec.metrics[k] for k in REPORTED_METRICS if k in rec.metrics},
                    "metrics_remeshed": {k: rec.metrics_remeshed[k] for k in REPORTED_METRICS
                                         if k in rec.metrics_remeshed}})
    return out


def export_checkpoint(ckpt, config: Mapping, out, *, fp16: bool = False, provenance: Mapping | None = None,
                      references: Sequence = (), reference_res: int | None = None,
                      device="cpu") -> ExportResult:
    """Write the weights file ``out`` from the Lightning checkpoint ``ckpt`` (read with
    ``weights_only=True``) and its run's config (``spec.check_config``), then measure ``references``.

    Provenance gets ``checkpoint`` (file name, sha256, steps, epoch, Lightning version), ``export``
    (date, torch, python, dtype) and whatever ``provenance`` adds (e.g. ``training``, ``status``).
    """
    ckpt = Path(ckpt)
    obj = torch_load_safe(ckpt)
    if not isinstance(obj, dict) or "pytorch-lightning_version" not in obj:
        raise WeightsError(f"{ckpt}: not a Lightning checkpoint")
    try:
        config = check_config(config)
    except SpecError as exc:
        raise WeightsError(f"{ckpt}: {exc}") from exc
    model = network_from_state(checkpoint_state(obj, ckpt), config, ckpt)
    prov = {
        "checkpoint": {"file": ckpt.name, "sha256": sha256_file(ckpt), **checkpoint_meta(obj)},
        "export": {"date": time.strftime("%Y-%m-%d %H:%M:%S %Z"), "torch": str(torch.__version__),
                   "python": platform.python_version(), "dtype": "float16" if fp16 else "float32"},
        **dict(provenance or {}),
    }
    size = save_weights(out, model, config, prov, fp16=fp16)
    refs: list[dict] = []
    if references:
        refs = measure_references(out, references, reference_res, device)
        size = update_provenance(out, {"reference": refs})
    _, info = load_autoencoder(out, "cpu")
    return ExportResult(path=Path(out), bytes=size, info=info, references=refs)
