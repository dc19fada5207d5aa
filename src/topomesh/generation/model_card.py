"""The model card of a generator weights file, generated from what the file says about itself.

Known provenance keys (all optional, plain values):

    status      one paragraph: what this generator is and what replaces it
    training    {"data": ..., "steps", "epochs", "classes", "res", "latent_res", "hardware", "wall_minutes", ...}
    evaluation  {"settings": {...}, "classes": {name: metrics}, "mean": {...}, "baseline_mean": {...},
                 "seconds": {...}}   (``generation.evaluate.evaluate_generator``'s result)
    sampling    {"structure_sampler", "structure_steps"}: stage 1's default solver (``weights.stage1_sampling``)
    evaluation_seeds  {"cfg", "structure_cfg", "steps", "structure_sampler", "structure_steps", "seeds": [...],
                 "classes": {name: {"1nna_mean", "1nna_sd", "1nna_min", "1nna_max", "cov_mean", "cov_sd", ...}}}
                 (the same test over sampling seeds: ``scripts/generation_seeds.py --record``)
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from topomesh.generation.weights import GeneratorInfo, load_generator
from topomesh.utils.files import atomic_write

COLUMNS = ("1nna", "cov", "mmd", "watertight", "sharp_frac", "sharp_frac_ref", "num_samples", "num_refs")


def _fmt(v) -> str:
    if isinstance(v, float):
        return "—" if math.isnan(v) else f"{v:.4g}"
    return "—" if v is None else str(v)


def _solvers(seeds: dict) -> str:
    """The ODE solvers of an ``evaluation_seeds`` entry (files before stage 1 had its own: Euler)."""
    sampler, steps = seeds.get("structure_sampler", "euler"), seeds.get("structure_steps", seeds["steps"])
    if (sampler, steps) == ("euler", seeds["steps"]):
        return f"Euler steps {seeds['steps']}"
    return f"stage 1 {sampler.capitalize()} steps {steps}, stage 2 Euler steps {seeds['steps']}"


def _vae_rule(info: GeneratorInfo) -> str:
    """The rest of the VAE sentence: the halves recorded and which VAEs ``check_vae`` accepts."""
    if not info.latent_sha256:
        return "; `topomesh-generate` refuses another VAE."
    latent = f", latent side (encoder and latent head) sha256 `{info.latent_sha256}`"
    if not info.decoder_sha256:
        return latent + ("; `topomesh-generate` accepts that VAE and decoder-only fine-tunes of it and refuses "
                         "any other.")
    return (latent + f", decoder sha256 `{info.decoder_sha256}`; `topomesh-generate` accepts a VAE with either "
            "half (that VAE, a decoder-only or an encoder-only fine-tune of it) and refuses any other.")


def model_card(info: GeneratorInfo, size: int | None = None) -> str:
    """Markdown model card of the generator ``info`` describes (``size``: the file's bytes)."""
    p, g = info.provenance, info.config["generator"]
    out = [f"# Model card: {info.path.name}", ""]
    out += [f"**Status.** {p['status']}", ""] if p.get("status") else []
    out += ["## Network", "",
            f"Two-stage latent generator (`topomesh.generation.LatentGenerator`), {info.num_params:,} parameters "
            f"stored as {info.dtype}" + (f", {size / 1e6:.2f} MB" if size else "") + ".", "",
            "- structure (stage 1, rectified flow over the dense latent occupancy): "
            + ", ".join(f"{k}={v}" for k, v in g["structure"].items()),
            "- latent DiT (stage 2, rectified flow over the occupied voxels' latents): "
            + ", ".join(f"{k}={v}" for k, v in g["dit"].items()),
            f"- latent grid {g['latent_res']}³, decoded by the VAE at {g['res']}³; occupancy threshold "
            f"{g['threshold']}" + ("; stage 1 models the solid (the shell with its cavity filled), and a sample's "
                                   "latent voxels are its boundary layer" if g.get("structure_target") == "solid"
                                   else ""),
            "- sampling (`topomesh-generate`'s default): "
            + (f"stage 1 {info.sampling['structure_sampler'].capitalize()}, {info.sampling['structure_steps']} steps; "
               "stage 2 Euler at `--steps` (25)" if info.sampling else "Euler at `--steps` (25) in both stages"),
            f"- classes ({len(g['classes'])}): {', '.join(g['classes']) or '(unconditional only)'}; classifier-free "
            "guidance through the extra 'no class' label",
            *([f"- image conditioning (`topomesh-generate --image`): depth images "
               f"{g['image']['size']}×{g['image']['size']} of one fixed view (`generation.image_cond`), a CNN "
               f"encoder to {g['image']['dim']} features (trained here, no pretrained weights); zero features "
               "are the 'no image' condition of the guidance"] if g.get("image") else []), "",
            "## VAE", "",
            f"Samples the latent space of the Topo-VAE with state sha256 `{info.vae_sha256}` "
            f"(file `{info.vae_file}`){_vae_rule(info)}", ""]
    train = dict(p.get("training", {}))
    if train:
        out += ["## Training", ""]
        out += [f"- {k}: {json.dumps(v, sort_keys=True) if isinstance(v, (dict, list)) else v}"
                for k, v in sorted(train.items())]
        out.append("")
    ev = p.get("evaluation")
    if ev:
        s = ev.get("settings", {})
        out += ["## Evaluation", "",
                f"Per class against its held-out shapes; {s.get('points')} points per shape, Euler steps "
                f"{s.get('steps')}, cfg {s.get('cfg')}, seed {s.get('seed')}. 1-NNA and MMD with the Chamfer "
                "distance (squared, in the [-1, 1] grid frame; `topomesh.generation.metrics`).", "",
                "| class | " + " | ".join(COLUMNS) + " |", "|---|" + "---|" * len(COLUMNS)]
        for name, m in ev.get("classes", {}).items():
            out.append(f"| {name} | " + " | ".join(_fmt(m.get(c)) for c in COLUMNS) + " |")
        if ev.get("mean"):
            out.append("| **mean** | " + " | ".join(_fmt(ev["mean"].get(c)) for c in COLUMNS) + " |")
        if ev.get("baseline_mean"):
            out.append("| *baseline: training shapes through the VAE* | "
                       + " | ".join(_fmt(ev["baseline_mean"].get(c)) for c in COLUMNS) + " |")
        sec = ev.get("seconds")
        if sec:
            out += ["", "Seconds: " + ", ".join(f"{k} {_fmt(float(v))}" for k, v in sec.items())
                    + (f", on {ev['device']}" if ev.get("device") else "") + "."]
        out.append("")
    seeds = p.get("evaluation_seeds")
    if seeds:
        out += ["## Over sampling seeds", "",
                f"The evaluation above repeated for sampling seeds {', '.join(map(str, seeds['seeds']))} (cfg "
                f"{seeds['cfg']}, stage 1's cfg {seeds['structure_cfg']}, {_solvers(seeds)}; "
                "`scripts/generation_seeds.py`): a class's 1-NNA moves from one draw of samples to the next.", "",
                "| class | 1-NNA mean | sd | min | max | COV mean | sd |", "|---|---|---|---|---|---|---|"]
        for name, m in seeds["classes"].items():
            out.append(f"| {name} | " + " | ".join(_fmt(m.get(k)) for k in ("1nna_mean", "1nna_sd", "1nna_min",
                                                                        "1nna_max", "cov_mean", "cov_sd")) + " |")
        out.append("")
    out += ["## Provenance", "", "```json", json.dumps(p, indent=2, sort_keys=True), "```", ""]
    return "\n".join(out)


def write_card(weights, card) -> Path:
    """Render the card of the generator file ``weights`` into ``card``; returns its path."""
    _, info = load_generator(weights)
    text = model_card(info, Path(weights).stat().st_size)
    atomic_write(Path(card), text.encode())
    return Path(card)
