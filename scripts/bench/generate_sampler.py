"""Time sampling and decoding with the shipped generator for two stage-1 ODE solvers: Euler with
``--steps`` steps (the baseline) against Heun with ``--structure-steps`` (two velocity calls a step, so
13 Heun steps cost about what 25 Euler steps do). Stage 2 uses ``--steps`` Euler steps in both.

    python scripts/bench/generate_sampler.py --num 4                         # CPU, a few shapes
    python scripts/bench/generate_sampler.py --device cuda --num 64 --res 64 # the issue's 10 s target

Both run once untimed first (CUDA's start, warp's kernel builds), then ``--repeats`` times each,
alternating; prints the median seconds of each and the ratio Heun / Euler, and writes them with the
watertight counts as JSON (``--out``). Nothing is written to disk but the JSON (``topomesh-generate``
also spends tens of seconds writing OBJ text, which is not generation).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import torch

from topomesh.generation.decode import decode_latents
from topomesh.generation.metrics import is_watertight
from topomesh.generation.weights import check_vae, load_generator, shipped_generator
from topomesh.pretrained.weights import load_autoencoder, resolve_device

REPO = Path(__file__).resolve().parents[2]


def run_once(gen, vae, dev, a, sampler: str, structure_steps: int) -> dict:
    """Sample and decode ``a.num`` shapes with stage 1's ``sampler``; seconds of each part, watertight count."""
    def sync():
        if dev.type == "cuda":
            torch.cuda.synchronize(dev)

    sync()
    t0 = time.perf_counter()
    latents = gen.sample(a.num, None, steps=a.steps, cfg=a.cfg, seed=a.seed, batch_size=a.num,
                         structure_sampler=sampler, structure_steps=structure_steps)
    sync()
    t1 = time.perf_counter()
    meshes = decode_latents(vae, latents, batch_size=a.num)
    sync()
    t2 = time.perf_counter()
    return {"sample": t1 - t0, "decode": t2 - t1, "total": t2 - t0,
            "watertight": sum(is_watertight(m.faces) for m in meshes if not m.is_empty), "num": len(meshes)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--res", type=int, default=64, help="the shipped generator of this resolution (32 or 64)")
    ap.add_argument("--num", type=int, default=64)
    ap.add_argument("--steps", type=int, default=25, help="Euler steps of stage 2, and of stage 1 in the baseline")
    ap.add_argument("--structure-steps", type=int, default=13, help="Heun steps of stage 1")
    ap.add_argument("--cfg", type=float, default=3.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args(argv)
    if a.threads is not None:
        torch.set_num_threads(a.threads)
    dev = resolve_device(a.device)
    gen, info = load_generator(shipped_generator(a.res), dev)
    vae, vinfo = load_autoencoder(None, dev)
    check_vae(info, vae, vinfo.path)
    arms = {"euler": ("euler", a.steps), "heun": ("heun", a.structure_steps)}
    for sampler, steps in arms.values():  # warm-up
        run_once(gen, vae, dev, a, sampler, steps)
    runs: dict[str, list[dict]] = {k: [] for k in arms}
    for _ in range(a.repeats):
        for k, (sampler, steps) in arms.items():
            runs[k].append(run_once(gen, vae, dev, a, sampler, steps))
    med = {k: {part: statistics.median(r[part] for r in rs) for part in ("sample", "decode", "total")}
           for k, rs in runs.items()}
    name = torch.cuda.get_device_name(dev) if dev.type == "cuda" else "cpu"
    for k, (sampler, steps) in arms.items():
        m = med[k]
        tight = min(r["watertight"] for r in runs[k])
        print(f"stage 1 {sampler} {steps} steps: sample {m['sample']:.2f} s, decode {m['decode']:.2f} s, "
              f"total {m['total']:.2f} s ({tight}/{a.num} watertight, median of {a.repeats}, {name})")
    ratio = med["heun"]["total"] / med["euler"]["total"]
    print(f"ratio heun / euler (total): {ratio:.3f}")
    if a.out is not None:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(json.dumps({"device": name, "res": info.res, "num": a.num, "steps": a.steps,
                                     "structure_steps_heun": a.structure_steps, "cfg": a.cfg, "seed": a.seed,
                                     "median_seconds": med, "runs": runs, "ratio_total_heun_over_euler": ratio},
                                    indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
