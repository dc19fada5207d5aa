"""What ``topomesh-reconstruct --poses K`` gains: each mesh is reconstructed under the first K poses of
``pretrained.reconstruct.POSE_TURNS`` (as it lies, then fixed turns), every pose is scored against the input
(the closed output, as ``--metrics`` scores it; ``reconstruct_poses``), and the pose that ``--poses`` keeps
(the smallest ``input_chamfer``) is compared with the input as it lies and with the first turn (``--turn 17 23 11``).

    python scripts/pose_search.py --poses 4 --res 128 --out docs/heldout/pose_search_128.json

The choice uses only the input, as ``--poses`` does; the "best F1" row (the pose with the highest F1
against the input, known only to the scorer) is the ceiling of any such choice.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import torch
from tqdm import tqdm

from topomesh.pretrained.reconstruct import POSE_TURNS, reconstruct_poses
from topomesh.pretrained.weights import load_autoencoder
from topomesh.remesh.io import MESH_SUFFIXES

ROOT = Path(__file__).resolve().parents[1]
KEYS = ("f1", "f1_sharp", "anc", "cd")


def mean(rows: list[dict], key: str) -> float:
    vals = [r[key] for r in rows if not math.isnan(r[key])]
    return sum(vals) / len(vals) if vals else math.nan


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--weights", default=None, help="weights file (default: the shipped one)")
    ap.add_argument("--mesh-dir", default=str(ROOT.parent / "shared" / "meshes"))
    ap.add_argument("--meshes", nargs="*", default=None, help="file names in --mesh-dir (default: every mesh)")
    ap.add_argument("--res", type=int, default=128)
    ap.add_argument("--poses", type=int, default=4)
    ap.add_argument("--keep-logit", type=float, default=None,
                    help="the decoder's pruning threshold (default: the weights' own; lower keeps more)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", default=None, help="write the rows and means here (JSON)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    model, info = load_autoencoder(args.weights)
    root = Path(args.mesh_dir)
    names = args.meshes or sorted(p.name for p in root.iterdir() if p.suffix.lower() in MESH_SUFFIXES)
    turns = POSE_TURNS[:args.poses]
    rows = []
    for name in tqdm(names, desc=f"meshes x {len(turns)} poses"):
        cands = reconstruct_poses(root / name, model, info, args.poses, res=args.res, metrics=True,
                                  keep_logit=args.keep_logit)
        poses = [{"turn": r.turn, "chamfer": cd, **{k: r.metrics[k] for k in KEYS}} for r, cd in cands]
        chosen = min(range(len(poses)), key=lambda i: poses[i]["chamfer"])
        ceiling = max(range(len(poses)), key=lambda i: poses[i]["f1"])
        rows.append({"mesh": name, "chosen": chosen, "best_f1": ceiling, "poses": poses})
    picks = {"as it lies": lambda r: r["poses"][0], "first turn": lambda r: r["poses"][min(1, len(turns) - 1)],
             f"--poses {len(turns)} (smallest Chamfer)": lambda r: r["poses"][r["chosen"]],
             "best F1 (ceiling)": lambda r: r["poses"][r["best_f1"]]}
    means = {label: {k: mean([pick(r) for r in rows], k) for k in KEYS} for label, pick in picks.items()}
    print(f"{len(rows)} meshes at {args.res}^3, weights {info.path.name}, keep_logit {args.keep_logit}, "
          "against the input:")
    for label, m in means.items():
        print(f"  {label:<32s} " + "  ".join(f"{k} {m[k]:.4f}" for k in KEYS))
    agree = sum(r["chosen"] == r["best_f1"] for r in rows)
    print(f"  the Chamfer choice is the best-F1 pose for {agree} of {len(rows)} meshes")
    if args.out:
        out = {"res": args.res, "weights": str(info.path), "keep_logit": args.keep_logit,
               "turns": [list(t) if t else None for t in turns],
               "rows": rows, "means": means, "chosen_is_best_f1": agree}
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
