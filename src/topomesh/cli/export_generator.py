"""``python -m topomesh.cli.export_generator SRC OUT.pt``: a generator weights file (with its model
card) from a training run of ``model=latent_flow``.

SRC is a run folder (its ``checkpoints/last.ckpt``), a Lightning checkpoint, or a generator weights
file (re-exported, e.g. to float16 or with a new status). ``--evaluation`` adds a test report's
``metrics.json`` (``<run>/test/generation/metrics.json``) to the provenance, ``--status`` the card's
status line, ``--fp16`` stores float16 tensors; the card is written beside OUT
(``weights.card_path``: ``MODEL_CARD64.md`` for ``generator64.pt``, ``MODEL_CARD.md`` for most names) or
to ``--card``. Shipping a new generator:

    python -m topomesh.cli.export_generator <run> src/topomesh/generation/weights/generator.pt \\
        --evaluation <run>/test/generation/metrics.json --status "..."

Bad input exits with status 2 and one line on stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

PROG = "topomesh-export-generator"


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.splitlines()[0])
    ap.add_argument("src", help="run folder, Lightning checkpoint (.ckpt) or generator weights file (.pt)")
    ap.add_argument("out", help="the generator weights file to write (.pt)")
    ap.add_argument("--card", default=None,
                    help="model card (default beside OUT: MODEL_CARD<x>.md for generator<x>.pt, else MODEL_CARD.md)")
    ap.add_argument("--evaluation", default=None, help="a generation test's metrics.json to record")
    ap.add_argument("--status", default=None, help="the card's status paragraph")
    ap.add_argument("--fp16", action="store_true", help="store float16 tensors")
    return ap.parse_args(argv)


def same_state(stored: dict, gen) -> bool:
    """Whether a generator file's tensors (``read_generator``) are ``gen``'s, at the file's precision.

    A run restored after its last step to re-test the generator through a decoder-only fine-tune of
    its VAE writes no new checkpoint, but exports ``generator.pt`` with that VAE's identity."""
    import torch

    state, ours = stored["state_dict"], gen.state_dict()
    return state.keys() == ours.keys() and all(
        torch.equal(v, ours[k].detach().cpu().to(v.dtype)) for k, v in state.items())


def _fail(msg: str) -> int:
    print(f"{PROG}: error: {msg}", file=sys.stderr)
    return 2


def main(argv=None) -> int:
    args = parse_args(argv)
    from topomesh.generation.model_card import write_card
    from topomesh.generation.weights import (
        card_path,
        checkpoint_generator,
        generator_from_state,
        read_generator,
        save_generator,
    )
    from topomesh.pretrained.weights import WeightsError, torch_load_safe
    from topomesh.utils.files import sha256_file

    src = Path(args.src)
    if src.is_dir():
        src = src / "checkpoints" / "last.ckpt"
    if not src.is_file():
        return _fail(f"{src}: not found (a run folder with checkpoints/last.ckpt, a .ckpt or a generator .pt)")
    if Path(args.out).suffix != ".pt":
        return _fail(f"OUT must end in .pt, got {args.out}")
    try:
        obj = torch_load_safe(src)
        if isinstance(obj, dict) and "pytorch-lightning_version" in obj:
            gen, config, meta = checkpoint_generator(src)
            provenance = {"checkpoint": {**meta, "file": src.name, "sha256": sha256_file(src)}}
            run_export = src.parent.parent / "generator.pt"  # <run>/checkpoints/x.ckpt: the run's own export
            if run_export.is_file():
                own = read_generator(run_export)
                training = own.get("provenance", {}).get("training")
                if training:
                    provenance["training"] = training
                if same_state(own, gen):  # written at the run's last fit end: its VAE is the one tested last
                    config = {**config, "vae": own["config"]["vae"]}
        else:
            stored = read_generator(src)
            gen = generator_from_state(stored["config"]["generator"], stored["state_dict"], src)
            config, provenance = stored["config"], dict(stored.get("provenance", {}))
        if args.evaluation:
            ev = Path(args.evaluation)
            if not ev.is_file():
                return _fail(f"--evaluation: file not found: {ev}")
            provenance["evaluation"] = json.loads(ev.read_text())
        if args.status:
            provenance["status"] = args.status
        size = save_generator(args.out, gen, config["vae"], provenance, fp16=args.fp16)
        card = Path(args.card) if args.card else card_path(args.out)
        write_card(args.out, card)
    except (WeightsError, ValueError, json.JSONDecodeError) as exc:
        return _fail(str(exc))
    print(f"wrote {args.out} ({size / 1e6:.2f} MB, {len(gen.classes)} classes) and {card}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
