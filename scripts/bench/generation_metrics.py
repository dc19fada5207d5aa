"""Time the generation metrics' Chamfer matrices (``generation.metrics.distribution_metrics``: S-R, S-S
and R-R) with the torch backend (exact float64 distance matrices on the device) against the k-d trees
(the baseline, on the CPU), for one class of the size the 64^3 generator's test scores.

    python scripts/bench/generation_metrics.py                       # 24 vs 24 clouds, CPU
    python scripts/bench/generation_metrics.py --device cuda --num 80

Prints both times and their ratio, checks that both give the same COV, MMD and 1-NNA, and writes
``bench/results/generation_metrics_<device>.json``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch

from topomesh.generation import metrics

REPO = Path(__file__).resolve().parents[2]


def cloud_sets(num: int, points: int, seed: int = 0) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
    """Two sets of ``num`` clouds of ``points`` points: boxes of random sizes, the second set a little larger."""
    g = torch.Generator().manual_seed(seed)

    def box(scale: float) -> torch.Tensor:
        p = torch.rand(points, 3, generator=g, dtype=torch.float64) * 2 - 1
        axis = torch.randint(0, 3, (points,), generator=g)
        p[torch.arange(points), axis] = torch.sign(p[torch.arange(points), axis])  # on a face of the cube
        return p * (torch.rand(3, generator=g, dtype=torch.float64) * 0.5 + 0.4) * scale

    return [box(1.0) for _ in range(num)], [box(1.05) for _ in range(num)]


def timed(fn) -> tuple[float, dict]:
    t0 = time.perf_counter()
    out = fn()
    if torch.cuda.is_available():
        torch.cuda.synchronize()
    return time.perf_counter() - t0, out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--num", type=int, default=24, help="clouds per set (the 64^3 test: 54-82 a class)")
    ap.add_argument("--points", type=int, default=2048)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--out", type=Path, default=REPO / "bench" / "results")
    args = ap.parse_args(argv)
    samples, refs = cloud_sets(args.num, args.points)
    t_kd, kd = timed(lambda: metrics.distribution_metrics(samples, refs, backend="kdtree"))
    dev_samples = [c.to(args.device) for c in samples]
    metrics.distribution_metrics(dev_samples[:2], refs[:2], backend="torch")  # warm-up (CUDA's start)
    t_torch, th = timed(lambda: metrics.distribution_metrics(dev_samples, refs, backend="torch"))
    same = all(abs(kd[k] - th[k]) <= 1e-9 * max(1.0, abs(kd[k])) for k in kd)
    row = {"device": args.device, "num": args.num, "points": args.points, "kdtree_s": t_kd, "torch_s": t_torch,
           "speedup": t_kd / t_torch, "same_metrics": same, "metrics": kd}
    print(f"{args.num} vs {args.num} clouds of {args.points} points: k-d trees (CPU) {t_kd:.2f} s, torch on "
          f"{args.device} {t_torch:.2f} s, {t_kd / t_torch:.2f}x; same metrics: {same}")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / f"generation_metrics_{args.device.split(':')[0]}.json").write_text(json.dumps(row, indent=2) + "\n")
    if not same:
        raise SystemExit(f"the backends disagree: {kd} vs {th}")


if __name__ == "__main__":
    main()
