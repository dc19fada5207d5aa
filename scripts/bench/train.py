"""Training throughput of the Topo-VAE: optimisation steps per second and peak memory per resolution.

    python scripts/bench/train.py                          # CPU, res 32 and 64, the default model
    python scripts/bench/train.py --device cuda            # GPU, res 128 and 256
    python scripts/bench/train.py --res 32 --steps 10 --override model.encoder.channels=[16,32,32] ...

Each resolution runs in a fresh process (so that peak RSS is its own): the model and data come from
the Hydra configs (``conf/train.yaml`` plus ``--override``s), procedural shapes are remeshed at the
resolution, and after ``--warmup`` steps ``--steps`` full training steps (forward with teacher forcing
and GT pruning, loss, backward, AdamW) are timed. Peak memory is the process's peak RSS on CPU and
``torch.cuda.max_memory_allocated`` on CUDA. Prints a table and writes JSON with ``--out``.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def worker(a) -> dict:
    import torch
    from hydra import compose, initialize_config_dir
    from hydra.utils import instantiate

    from topomesh.cli.common import CONF_DIR

    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    cache = Path(a.cache).resolve()
    overrides = [f"paths.root_dir={REPO}", f"paths.output_dir={cache / 'bench-run'}", f"paths.cache_dir={cache}",
                 f"data.res={a.res}", f"data.batch_size={a.batch_size}", f"data.limit={a.shapes}",
                 "data.holdout=false", "data.samples=4096", "data.progress=false", *a.override]
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose(config_name="train", overrides=overrides)
    dm = instantiate(cfg.data)
    model = instantiate(cfg.model)
    dev = torch.device(a.device)
    model = model.to(dev).train()
    opt = model.optimizer_factory(params=model.parameters())
    dm.setup("fit")
    batches = [b.to(dev) for b in dm.train_dataloader()]
    if dev.type == "cuda":
        torch.cuda.reset_peak_memory_stats(dev)

    def step(i):
        batch = batches[i % len(batches)]
        out = model(batch, teacher_forcing=True, gt_pruning=True)
        total, _ = model.loss(out.decoded, batch.gts, out.latent.kl())
        opt.zero_grad(set_to_none=True)
        total.backward()
        opt.step()
        return float(total.detach())

    for i in range(a.warmup):
        step(i)
    if dev.type == "cuda":
        torch.cuda.synchronize(dev)
    t0 = time.perf_counter()
    losses = [step(a.warmup + i) for i in range(a.steps)]
    if dev.type == "cuda":
        torch.cuda.synchronize(dev)
    sec = time.perf_counter() - t0
    if a.profile:
        from torch.profiler import ProfilerActivity, profile

        acts = [ProfilerActivity.CPU] + ([ProfilerActivity.CUDA] if dev.type == "cuda" else [])
        with profile(activities=acts) as prof:
            for i in range(3):
                step(i)
        key = "self_cuda_time_total" if dev.type == "cuda" else "self_cpu_time_total"
        print(f"--- profile of 3 steps, res {a.res} ---", file=sys.stderr)
        print(prof.key_averages().table(sort_by=key, row_limit=a.profile), file=sys.stderr)
    peak = (torch.cuda.max_memory_allocated(dev) if dev.type == "cuda"
            else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024)
    voxels = sum(g.num_voxels for b in batches for g in b.gts) / max(1, sum(len(b) for b in batches))
    return {"res": a.res, "device": str(dev), "batch_size": a.batch_size, "steps": a.steps,
            "steps_per_s": a.steps / sec, "s_per_step": sec / a.steps, "peak_mem_mb": peak / 2**20,
            "mean_gt_voxels": voxels, "params": sum(p.numel() for p in model.parameters()),
            "threads": a.threads, "final_loss": losses[-1]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--res", type=int, nargs="*", default=None, help="default: 32 64 on CPU, 128 256 on CUDA")
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--batch-size", type=int, default=1)
    ap.add_argument("--shapes", type=int, default=2, help="procedural shapes cycled through")
    ap.add_argument("--threads", type=int, default=1,
                    help="torch threads (more threads on shared cores are much slower)")
    ap.add_argument("--cache", default=str(REPO / "outputs" / "cache"))
    ap.add_argument("--override", nargs="*", default=[], help="Hydra overrides of conf/train.yaml")
    ap.add_argument("--profile", type=int, default=0, metavar="ROWS",
                    help="after timing, print the top ROWS profiler ops of 3 steps (torch.profiler)")
    ap.add_argument("--out", type=Path, default=None, help="write the results as JSON")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.worker:
        a.res = a.res[0]
        print("RESULT " + json.dumps(worker(a)))
        return 0
    ress = a.res or ([128, 256] if a.device.startswith("cuda") else [32, 64])
    rows = []
    for r in ress:
        cmd = [sys.executable, __file__, "--worker", "--device", a.device, "--res", str(r), "--steps", str(a.steps),
               "--warmup", str(a.warmup), "--batch-size", str(a.batch_size), "--shapes", str(a.shapes),
               "--threads", str(a.threads), "--cache", a.cache, "--profile", str(a.profile), "--override", *a.override]
        p = subprocess.run(cmd, capture_output=True, text=True)
        if a.profile:
            print(p.stderr[p.stderr.find("--- profile"):])
        line = next((ln for ln in p.stdout.splitlines() if ln.startswith("RESULT ")), None)
        if p.returncode or line is None:
            print(f"res {r}: failed\n{p.stderr[-3000:]}", file=sys.stderr)
            return 1
        rows.append(json.loads(line[7:]))
    print(f"{'res':>5} {'device':>7} {'batch':>5} {'voxels':>8} {'steps/s':>8} {'s/step':>7} {'peak MB':>9}")
    for r in rows:
        print(f"{r['res']:>5} {r['device']:>7} {r['batch_size']:>5} {r['mean_gt_voxels']:>8.0f} "
              f"{r['steps_per_s']:>8.3f} {r['s_per_step']:>7.2f} {r['peak_mem_mb']:>9.0f}")
    print(f"model: {rows[0]['params']:,} parameters; {rows[0]['threads']} threads")
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
