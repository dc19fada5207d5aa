"""The model card of a weights file, generated from what the file says about itself.

``model_card(info, size)`` renders Markdown from ``WeightsInfo``: the status line, the network, the
inputs it expects, training (data, licences, steps, hardware and time), the reference metrics the
export measured, held-out metrics when the provenance has them, and the full provenance as JSON.
Known provenance keys (all optional, plain values):

    status          one paragraph: what this model is (e.g. a placeholder) and what replaces it
    training        {"data": {...}, "data_licences": str, "steps", "epochs", "hardware", "gpu_minutes",
                     "wall_minutes", "shapes_seen", "curriculum": {...}, "optimizer": {...}, ...}
    reference       [{"mesh", "sha256", "res", "device", "metrics": {...}, "metrics_remeshed": {...}}]
                    (written by the export)
    heldout         {"<res>": {"meshes": [...], "means": {...}, "per_mesh": {id: {...}}, "samples": n}}
                    (the lead's evaluation)
"""

from __future__ import annotations

import json
from pathlib import Path

from topomesh.pretrained.weights import WeightsInfo, load_autoencoder

METRIC_COLUMNS = ("cd", "cd_l2", "f1", "f1_sharp", "anc")


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if v is None:
        return "—"
    return str(v)


def _table(rows: list[dict], columns: tuple[str, ...]) -> list[str]:
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(_fmt(r.get(c)) for c in columns) + " |" for r in rows]
    return lines


def _network_lines(info: WeightsInfo) -> list[str]:
    lines = []
    for part, spec in info.config["network"].items():
        args = ", ".join(f"{k}={v}" for k, v in spec.items() if k != "_target_")
        lines.append(f"- {part}: `{spec['_target_']}` ({args})")
    return lines


def model_card(info: WeightsInfo, size: int | None = None) -> str:
    """Markdown model card of the weights ``info`` describes (``size``: the file's bytes)."""
    p, cfg = info.provenance, info.config
    train = dict(p.get("training", {}))
    out = [f"# Model card: {info.path.name}", ""]
    out += [f"**Status.** {p['status']}", ""] if p.get("status") else []
    out += ["## Network", "",
            f"Topo-VAE (`topomesh.models.autoencoder.MeshAutoencoder`), {info.num_params:,} parameters stored as "
            f"{info.dtype}" + (f", {size / 1e6:.2f} MB" if size else "") + ".", "", *_network_lines(info), ""]
    data, rem = cfg["data"], cfg["remesher"]
    out += ["## Input", "",
            f"Any triangle mesh, remeshed by Topo-Remesh ({', '.join(f'{k}={v}' for k, v in rem.items())}) at one "
            f"of the resolutions {info.resolutions} (default {info.default_res}); the encoder reads "
            + (f"{data['samples']} surface samples of the remeshed mesh" if data["points"] == "samples"
               else "the remeshed mesh's vertices") + " with their normals"
            + (f" ({data['samples']} x (res / {data['samples_res']})^2 on grids finer than {data['samples_res']}^3,"
               " the same samples per surface voxel)" if data["points"] == "samples" and data.get("samples_res")
               else "")
            + (f" (subsampled to {data['num_points']})" if data.get("num_points") else "")
            + f". Trained at res {', '.join(str(r) for r in train.get('resolutions', [data['res']]))}.", ""]
    out += ["## Training", ""]
    if train.get("data"):
        out.append(f"- data: {json.dumps(train['data'], sort_keys=True)}")
    out.append(f"- data licences: {train.get('data_licences', 'not recorded')}")
    ck = p.get("checkpoint", {})
    for key, label in (("steps", "optimisation steps"), ("epochs", "epochs"), ("shapes_seen", "shapes seen"),
                       ("stages", "stages"), ("hardware", "hardware"), ("gpu_minutes", "GPU minutes"),
                       ("wall_minutes", "wall minutes"),
                       ("curriculum", "curriculum"), ("optimizer", "optimizer")):
        fallback = {"steps": ck.get("global_step"), "epochs": ck.get("epoch")}.get(key)
        value = train.get(key, fallback)
        if value is not None:
            out.append(f"- {label}: {json.dumps(value, sort_keys=True) if isinstance(value, dict) else value}")
    if ck:
        out.append(f"- checkpoint: {ck.get('file')} (sha256 {str(ck.get('sha256', ''))[:12]}…), "
                   f"Lightning {ck.get('lightning_version')}")
    out.append("")
    refs = p.get("reference") or []
    out += ["## Reference reconstructions", ""]
    if refs:
        # an envelope ground truth sits eps voxels outside the input; a true-surface one lies on it
        offset = ("the remesher's envelope offset of eps voxels" if info.remesher.get("surface") == "envelope"
                  else "the remesher's grid-scale error")
        out += ["Measured by the export on the weights as stored, against the input mesh and against the "
                f"remeshed input (the network's own error; the first also holds {offset}). `tests/pretrained` "
                "recomputes them and fails more than 0.05 F1 (against the input) below.", ""]
        rows = [{"mesh": r["mesh"], "res": r["res"], "against": against, **(r.get(key) or {})}
                for r in refs for against, key in (("input", "metrics"), ("remeshed", "metrics_remeshed"))]
        out += [*_table(rows, ("mesh", "res", "against", *METRIC_COLUMNS)), ""]
    else:
        out += ["None measured.", ""]
    out += ["## Held-out evaluation", ""]
    held = p.get("heldout")
    if held:
        for res, block in sorted(held.items(), key=lambda kv: str(kv[0])):
            means = block.get("means", {})
            # keys are "<res>" (held-out meshes) or "<res>_<what>", e.g. "32_training_items" (the gap)
            res_, _, what = str(res).partition("_")
            n = len(block.get('meshes', block.get('per_mesh', {})))
            samples = f" with {block['samples']:,} surface samples" if block.get("samples") else ""
            # a block may name its meshes ("label") and how they were scored ("scored", e.g. "holes closed")
            label = block.get("label") or what.replace("_", " ") or "held-out meshes"
            scored = f", {block['scored']}" if block.get("scored") else ""
            out += [f"At {res_}³{samples} on {n} {label}{scored}:", "",
                    *_table([{"": "mean", **means}], ("", *METRIC_COLUMNS)), ""]
    else:
        out += ["Not measured for this file yet.", ""]
    out += ["## Use", "", "```bash",
            f"topomesh-reconstruct part.stl part_rec.obj --res {info.default_res} --metrics",
            "```", "", "```python", "from topomesh.pretrained import load_autoencoder, reconstruct",
            "model, info = load_autoencoder()  # the shipped file, CPU", "rec = reconstruct(\"part.stl\", model, info)",
            "```", "", "## Provenance", "", "```json", json.dumps(p, indent=2, sort_keys=True), "```", ""]
    return "\n".join(out)


def write_model_card(weights, out) -> Path:
    """Generate the card of the weights file ``weights`` into ``out``."""
    _, info = load_autoencoder(weights, "cpu")
    out = Path(out)
    out.write_text(model_card(info, Path(weights).stat().st_size))
    return out
