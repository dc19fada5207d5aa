"""Held-out F1 of successive Topo-VAE weights files against the shapes each had seen: the learning curve
over training stages, read from the files' provenance (``training.shapes_seen`` and the ``heldout``
blocks that the model card shows), one panel per resolution.

    python scripts/plot_weights_stages.py stage3=a.pt stage4=b.pt \\
        stage5=src/topomesh/pretrained/weights/topovae.pt --out docs/heldout/stage5/stages.png

Writes the PNG and, beside it, the plotted points as JSON.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

BLOCKS = {"": "held-out items", "_shared_meshes": "shared meshes (Topo-Bench-mini)",
          "_training_items": "training items"}


def stage_points(path: Path) -> dict:
    """{"shapes_seen": int, "f1": {block key: mean F1}} from a weights file's provenance."""
    prov = torch.load(path, map_location="cpu", weights_only=True)["provenance"]
    held = prov.get("heldout") or {}
    if not held:
        raise SystemExit(f"{path}: its provenance has no held-out blocks to plot")
    return {"shapes_seen": int(prov["training"]["shapes_seen"]),
            "f1": {k: float(b["means"]["f1"]) for k, b in held.items()}}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("stages", nargs="+", help="LABEL=WEIGHTS.pt, in training order")
    ap.add_argument("--res", type=int, nargs="+", default=[64, 128])
    ap.add_argument("--out", type=Path, required=True, help="the PNG to write")
    args = ap.parse_args(argv)
    points = {}
    for spec in args.stages:
        label, sep, path = spec.partition("=")
        if not sep:
            ap.error(f"{spec!r}: give LABEL=WEIGHTS.pt")
        points[label] = stage_points(Path(path))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(args.res), figsize=(5.5 * len(args.res), 4.0), squeeze=False)
    for ax, res in zip(axes[0], args.res, strict=True):
        for suffix, name in BLOCKS.items():
            xs = [(p["shapes_seen"], p["f1"][f"{res}{suffix}"], lb) for lb, p in points.items()
                  if f"{res}{suffix}" in p["f1"]]
            if not xs:
                continue
            ax.plot([x for x, _, _ in xs], [y for _, y, _ in xs], marker="o", label=name)
            if suffix == "_shared_meshes":
                for x, y, lb in xs:
                    ax.annotate(lb, (x, y), textcoords="offset points", xytext=(4, -12), fontsize=8)
        ax.set(title=f"{res}³", xlabel="shapes seen in training", ylabel="F1 (τ = 0.02)")
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.suptitle("Held-out F1 of the shipped Topo-VAE, stage by stage")
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    args.out.with_suffix(".json").write_text(json.dumps(points, indent=1))
    print(f"wrote {args.out} and {args.out.with_suffix('.json')}")


if __name__ == "__main__":
    main()
