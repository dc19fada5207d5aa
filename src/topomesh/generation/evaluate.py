"""Per-class evaluation of a generator: sample, decode through the VAE, score against references,
render a grid per class and write a report.

    refs = {"box": [Reference(points, sharp_frac), ...], ...}      # held-out shapes per class
    result = evaluate_generator(gen, vae, refs, steps=25, cfg=3.0, out_dir="report")

For each class, ``num_samples`` shapes (default: as many as the class has references, the |S| = |R|
that 1-NNA wants) are sampled, decoded (watertight by closing) and compared with
``metrics.evaluate_sets``. ``baseline`` (optional): training latents of that class decoded by the
same VAE and scored the same way: the numbers a generator that reproduced the training shapes
exactly would get, the reference level for the VAE at hand. ``structures`` (optional): per class,
latents whose voxel sets stage 2 samples features on (``LatentGenerator.sample_on``; the training
shapes' own, say), scored the same way: stage 2 alone, without stage 1's errors, so that the gap
between samples and baseline splits into the two stages' shares. Files under ``out_dir``: ``<class>.png``
(a grid of sample renders), ``samples/<class>/<k>.obj``, ``metrics.json`` and ``report.md``.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from topomesh.generation.decode import GeneratedMesh, decode_latents
from topomesh.generation.generator import GeneratedLatent, LatentGenerator
from topomesh.generation.metrics import evaluate_sets, structure_stats
from topomesh.lit.artifacts import save_obj
from topomesh.models.autoencoder import MeshAutoencoder
from topomesh.utils.files import atomic_write

REPORTED = ("1nna", "cov", "mmd", "watertight", "sharp_frac", "sharp_frac_ref", "components", "closed",
            "num_samples", "num_empty", "num_refs")


@dataclass
class Reference:
    """A reference shape: its surface point cloud (P, 3) in [-1, 1]³ and its sharp-edge fraction."""

    points: torch.Tensor
    sharp_frac: float


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def render_grid(meshes: Sequence[tuple[torch.Tensor, torch.Tensor]], cols: int = 4, size: int = 128,
                gap: int = 4) -> torch.Tensor:
    """(H, W, 3) uint8 grid of renders of meshes in [-1, 1]³, one camera framing that cube for all
    (sizes compare across tiles); an empty mesh is a blank tile."""
    from topomesh.render import frame_mesh, render_mesh, side_by_side
    from topomesh.render.image import BACKGROUND

    if not meshes:
        raise ValueError("render_grid needs at least one mesh")
    cube = torch.tensor([[-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]])
    cam = frame_mesh(cube, width=size, height=size, margin=0.8)
    tiles = []
    for v, f in meshes:
        if f.shape[0] == 0:
            tiles.append(torch.full((size, size, 3), BACKGROUND, dtype=torch.uint8))
        else:
            tiles.append(render_mesh(v.detach().float().cpu(), f.detach().long().cpu(), cam).image.cpu())
    rows = [side_by_side(tiles[i:i + cols], gap=gap) for i in range(0, len(tiles), cols)]
    width = max(r.shape[1] for r in rows)
    out = torch.full((sum(r.shape[0] for r in rows) + gap * (len(rows) - 1), width, 3), BACKGROUND, dtype=torch.uint8)
    y = 0
    for r in rows:
        out[y:y + r.shape[0], : r.shape[1]] = r
        y += r.shape[0] + gap
    return out


def _structure_means(latents: Sequence[GeneratedLatent]) -> dict[str, float]:
    """Mean ``structure_stats`` of latents: components per voxel set, fraction of closed shells."""
    rows = [structure_stats(z.coords, z.latent_res) for z in latents]
    return {k: float(np.mean([r[k] for r in rows])) if rows else float("nan") for k in ("components", "closed")}


def _mean(rows: Sequence[dict], key: str) -> float:
    vals = [r[key] for r in rows if key in r and not math.isnan(r[key])]
    return float(np.mean(vals)) if vals else float("nan")


@torch.no_grad()
def evaluate_generator(generator: LatentGenerator, vae: MeshAutoencoder, references: Mapping[str, Sequence[Reference]],
                       *, num_samples: int | None = None, steps: int = 25, cfg: float = 3.0, shift: float = 1.0,
                       seed: int = 0, points: int = 2048, structure_cfg: float | None = None,
                       structure_steps: int | None = None, sampler: str = "euler",
                       structure_sampler: str | None = None,
                       baseline: Mapping[str, Sequence[GeneratedLatent]] | None = None,
                       structures: Mapping[str, Sequence[GeneratedLatent]] | None = None, out_dir=None,
                       render_size: int = 128, max_renders: int = 16, decode_batch_size: int = 16,
                       sample_batch_size: int = 64) -> dict:
    """Evaluate every class of ``references`` that the generator knows (module docstring).

    Returns:
        {"classes": {name: metrics}, "mean": metrics averaged over classes, "baseline" and "stage2":
        {name: metrics} with "baseline_mean" and "stage2_mean" (when given), "seconds": {"sample",
        "decode", "metrics"}, "settings": {...}}.
    """
    dev = generator.latent_mean.device
    per_class, base, stage2, timing = {}, {}, {}, {"sample": 0.0, "decode": 0.0, "metrics": 0.0}
    out = Path(out_dir) if out_dir is not None else None
    for k, (name, refs) in enumerate(references.items()):
        if name not in generator.classes or not refs:
            continue
        n = num_samples or len(refs)
        t0 = time.perf_counter()
        lat = generator.sample(n, name, steps=steps, cfg=cfg, shift=shift, seed=seed + 7919 * k,
                               batch_size=sample_batch_size, structure_cfg=structure_cfg,
                               structure_steps=structure_steps, sampler=sampler, structure_sampler=structure_sampler)
        _sync(dev)
        t1 = time.perf_counter()
        meshes = decode_latents(vae, lat, batch_size=decode_batch_size)
        t2 = time.perf_counter()
        clouds = [r.points for r in refs]
        sharp = [r.sharp_frac for r in refs]
        per_class[name] = {**evaluate_sets([(m.verts, m.faces) for m in meshes], clouds, sharp, points, seed),
                           **_structure_means(lat)}
        if baseline and baseline.get(name):
            recon = decode_latents(vae, list(baseline[name]), batch_size=decode_batch_size)
            base[name] = {**evaluate_sets([(m.verts, m.faces) for m in recon], clouds, sharp, points, seed),
                          **_structure_means(baseline[name])}
        if structures and structures.get(name):
            on = generator.sample_on([s.coords for s in structures[name]], name, steps=steps, cfg=cfg,
                                     shift=shift, seed=seed + 7919 * k, batch_size=sample_batch_size)
            fixed = decode_latents(vae, on, batch_size=decode_batch_size)
            stage2[name] = {**evaluate_sets([(m.verts, m.faces) for m in fixed], clouds, sharp, points, seed),
                            **_structure_means(on)}
        t3 = time.perf_counter()
        timing["sample"] += t1 - t0
        timing["decode"] += t2 - t1
        timing["metrics"] += t3 - t2
        if out is not None:
            _write_class(out, name, meshes, render_size, max_renders)
    result = {"classes": per_class, "mean": {key: _mean(list(per_class.values()), key) for key in REPORTED},
              "seconds": timing, "device": str(dev),
              "settings": {"steps": steps, "cfg": cfg, "shift": shift, "seed": seed, "points": points,
                           "num_samples": num_samples,
                           "structure_cfg": cfg if structure_cfg is None else structure_cfg,
                           "structure_steps": structure_steps or steps, "sampler": sampler,
                           "structure_sampler": structure_sampler or sampler}}
    for key, rows in (("baseline", base), ("stage2", stage2)):
        if rows:
            result[key] = rows
            result[f"{key}_mean"] = {k: _mean(list(rows.values()), k) for k in REPORTED}
    if out is not None:
        atomic_write(out / "metrics.json", json.dumps(result, indent=2, sort_keys=True).encode())
        atomic_write(out / "report.md", report_markdown(result).encode())
    return result


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in name)


def _write_class(out: Path, name: str, meshes: Sequence[GeneratedMesh], size: int, max_renders: int) -> None:
    from topomesh.render import png_bytes

    folder = out / "samples" / _safe(name)
    for i, m in enumerate(meshes):
        save_obj(folder / f"{i:03d}.obj", m.verts, m.faces)
    grid = render_grid([(m.verts, m.faces) for m in meshes[:max_renders]], size=size)
    atomic_write(out / f"{_safe(name)}.png", png_bytes(grid))


def report_markdown(result: dict) -> str:
    """The evaluation as Markdown: one row per class (and the baseline's, when measured), renders linked."""
    s = result["settings"]
    lines = ["# Generation report", "",
             f"Euler steps {s['steps']}, cfg {s['cfg']}, seed {s['seed']}, {s['points']} points per shape. "
             "1-NNA (Chamfer; 0.5 ideal, 1.0 failure), COV (higher better), MMD (Chamfer, squared distances "
             "in the [-1, 1] frame, lower better), watertight fraction, sharp-edge fraction of samples vs "
             "references (edges >= 30 degrees), and of the latent voxel sets: 6-connected components per set "
             "and the fraction that are closed shells (the data's: see the baseline).", ""]
    cols = REPORTED

    def table(rows: Mapping[str, dict], mean: dict) -> list[str]:
        t = ["| class | " + " | ".join(cols) + " |", "|---|" + "---|" * len(cols)]
        for name, m in rows.items():
            t.append(f"| {name} | " + " | ".join(_fmt(m.get(c)) for c in cols) + " |")
        t.append("| **mean** | " + " | ".join(_fmt(mean.get(c)) for c in cols) + " |")
        return t

    lines += ["## Samples", "", *table(result["classes"], result["mean"]), ""]
    if result.get("baseline"):
        lines += ["## Baseline: training shapes decoded by the same VAE", "",
                  *table(result["baseline"], result["baseline_mean"]), ""]
    if result.get("stage2"):
        lines += ["## Stage 2 alone: features sampled on the training shapes' voxel sets", "",
                  *table(result["stage2"], result["stage2_mean"]), ""]
    sec = result["seconds"]
    lines += [f"Seconds: sampling {sec['sample']:.2f}, decoding {sec['decode']:.2f}, metrics {sec['metrics']:.2f}.", ""]
    for name in result["classes"]:
        lines += [f"### {name}", "", f"![{name}]({_safe(name)}.png)", ""]
    return "\n".join(lines)


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        if math.isnan(v):
            return "-"
        return f"{v:.4g}"
    return str(v)
