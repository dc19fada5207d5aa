"""Training-step throughput of the Topo-VAE: today's configuration and the new one in the same call.

    python scripts/bench/train.py                                   # CPU, res 32: today vs new
    python scripts/bench/train.py --device cuda --res 128           # one GPU: today, new (bf16), new_fp32
    python scripts/bench/train.py --device cuda --res 128 --configs today new new_compile --batch-size 16
    python scripts/bench/train.py --configs today today@8 new@1 new        # both paths at batch 1 and 8
    python scripts/bench/train.py --data hydra                      # the configured data module instead

Configurations (``--configs``, overrides of ``conf/train.yaml`` on top of ``--override``; ``name@B``
sets the batch size):

    baseline     batch 1, the code and configs of ``--baseline-src`` (a checkout of an earlier commit,
                 e.g. ``git worktree add /tmp/base <commit>``) as they are, float32
    today        batch 1, model.sparse_conv_impl=per_offset, model.batched_extraction=false, float32
    new          batch --batch-size (8), gather-GEMM convolution, batched extraction, and on CUDA
                 trainer.precision=bf16-mixed (autocast over the network; geometry and losses float32)
    new_fp32     the new one in float32
    new_compile  the new one with model.compile=true (torch.compile of the dense MLPs)

Each configuration runs in a fresh process (its own peak memory). A step is what Lightning does per
batch: move the batch to the device (``--preload`` moves all batches once beforehand, as earlier
versions of this benchmark did; every step then reuses the GT grids cached on the moved records),
reseed, forward with teacher forcing and GT pruning, loss, backward, gradient clipping
(trainer.gradient_clip_val) and the optimizer step. After ``--warmup`` steps, ``--steps`` steps are
timed; then the forward, loss and backward of one step are counted (tensor operations at the
dispatcher, about the kernel launches, and the operations that make the host wait for the GPU:
``OpCounter``; the optimizer is left out, its CPU path reads its step counters) and
``--profile-steps`` steps are profiled for the GPU's busy time (the union of its kernel and copy
intervals). ``cuda_fraction`` is that busy time per step over the timed (unprofiled) time per step.
Peak memory is ``torch.cuda.max_memory_allocated`` on CUDA and the process's peak RSS on CPU. On a
shared machine ``--repeat N`` runs the configurations N times, interleaved, and keeps the fastest.

Data: ``--data analytic`` (default) makes ``--shapes`` deterministic analytic solids (spheres,
boxes, tori, unions; ``geometry.shapes``), their GT extracted by FlexiCubes at the resolution and
``--samples`` area-weighted surface samples with normals as encoder input: torch alone, no remesher.
``--data hydra`` uses the configured data module (``data.limit=--shapes``: procedural CAD shapes
remeshed by the configured remesher) as the training run does. Needs hydra (the model comes from the
configs).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
if str(REPO / "src") not in sys.path:
    sys.path.insert(0, str(REPO / "src"))

TODAY = ["model.sparse_conv_impl=per_offset", "model.batched_extraction=false", "model.compile=false",
         "trainer.precision=32-true"]
NEW = ["model.sparse_conv_impl=gather_gemm", "model.batched_extraction=true", "model.compile=false"]
CONFIGS = {
    "baseline": (1, ["trainer.precision=32-true"]),  # the code and configs of --baseline-src, as they are
    "today": (1, TODAY),
    "new": (None, NEW),  # precision by device (see config_overrides)
    "new_fp32": (None, [*NEW, "trainer.precision=32-true"]),
    "new_compile": (None, [*NEW[:2], "model.compile=true"]),
}


def parse_config(spec: str) -> tuple[str, int | None]:
    """``name`` or ``name@B`` (B: the batch size, overriding the configuration's)."""
    name, _, bs = spec.partition("@")
    if name not in CONFIGS or (bs and not bs.isdigit()):
        raise argparse.ArgumentTypeError(f"unknown configuration {spec!r}: one of {sorted(CONFIGS)}, optionally @B")
    return name, int(bs) if bs else None


def config_overrides(spec: str, device: str, batch_size: int) -> tuple[int, list[str]]:
    name, forced = parse_config(spec)
    bs, ov = CONFIGS[name]
    ov = list(ov)
    if name in ("new", "new_compile"):
        ov.append("trainer.precision=" + ("bf16-mixed" if device.startswith("cuda") else "32-true"))
    return forced or bs or batch_size, ov


# --- data ---------------------------------------------------------------------------------------

def analytic_sdf(i: int):
    """The i-th benchmark solid: a signed distance function of [-1, 1]^3 (negative inside)."""
    import torch

    from topomesh.geometry import shapes

    g = torch.Generator().manual_seed(1000 + i)

    def u(lo, hi, n=None):
        return (lo + (hi - lo) * torch.rand(n or 1, generator=g, dtype=torch.float64)).tolist()

    kind = i % 4
    if kind == 0:
        r, c = u(0.45, 0.7)[0], u(-0.15, 0.15, 3)
        return lambda p: shapes.sphere(p, r, c)
    if kind == 1:
        h, c = u(0.25, 0.6, 3), u(-0.1, 0.1, 3)
        return lambda p: shapes.box(p, h, c)
    if kind == 2:
        a, b = u(0.4, 0.55)[0], u(0.12, 0.25)[0]
        return lambda p: shapes.torus(p, a, b)
    r, h = u(0.3, 0.45)[0], u(0.2, 0.4, 3)
    return lambda p: torch.minimum(shapes.sphere(p, r, (0.25, 0.0, 0.0)), shapes.box(p, h, (-0.2, 0.1, 0.0)))


def analytic_sample(i: int, res: int, samples: int):
    """A ``MeshSample`` of the i-th solid: FlexiCubes GT at ``res`` and surface samples."""
    import torch

    from topomesh.data.collate import MeshSample
    from topomesh.geometry import shapes
    from topomesh.geometry.dmc_grid import dmc_grid_from_mesh
    from topomesh.geometry.flexicubes import flexicubes, to_unit_cube
    from topomesh.geometry.grid import SparseGrid
    from topomesh.geometry.mesh_ops import face_normals

    sdf = analytic_sdf(i)
    grid = SparseGrid.from_coords(shapes.band_coords(sdf, res, 1.0), res)
    gt = dmc_grid_from_mesh(flexicubes(grid, shapes.sample_corners(grid, sdf)))
    mesh = gt.to_mesh()
    v = mesh.verts.double()
    fn = face_normals(v, mesh.faces, normalize=False)
    g = torch.Generator().manual_seed(i)
    f = torch.multinomial(fn.norm(dim=1), samples, replacement=True, generator=g)
    w = torch.rand(samples, 2, generator=g, dtype=torch.float64)
    w = torch.where(w.sum(1, keepdim=True) > 1, 1 - w, w)
    tri = v[mesh.faces[f]]
    pts = tri[:, 0] + w[:, :1] * (tri[:, 1] - tri[:, 0]) + w[:, 1:] * (tri[:, 2] - tri[:, 0])
    pts = to_unit_cube(pts, res).clamp(-1, 1).float()
    nrm = torch.nn.functional.normalize(fn[f], dim=1).float()
    return MeshSample(f"analytic_{i:03d}", res, pts, nrm, gt, pts[:1024], nrm[:1024])


def make_batches(a, cfg, batch_size: int) -> list:
    from topomesh.data.collate import collate_meshes

    if a.data == "hydra":
        from hydra.utils import instantiate

        dm = instantiate(cfg.data)
        dm.setup("fit")
        return list(dm.train_dataloader())
    items = [analytic_sample(i, a.res, a.samples) for i in range(a.shapes)]
    n = max(1, math.ceil(len(items) / batch_size))  # cycle the items into whole batches
    return [collate_meshes([items[(k * batch_size + j) % len(items)] for j in range(batch_size)]) for k in range(n)]


# --- worker -------------------------------------------------------------------------------------

def compose(a, batch_size: int, overrides: list[str]):
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    cache = Path(a.cache).resolve()
    root = code_root(a)
    ov = [f"paths.root_dir={root}", f"paths.output_dir={cache / 'bench-run'}", f"paths.cache_dir={cache}",
          f"data.res={a.res}", f"data.batch_size={batch_size}", f"data.limit={a.shapes}", "data.holdout=false",
          f"data.samples={a.samples}", "data.progress=false", *a.override, *overrides]
    with initialize_config_dir(config_dir=str(root / "conf"), version_base="1.3"):
        return hydra_compose(config_name="train", overrides=ov)


SKIP_OPS = frozenset({"view", "_unsafe_view", "as_strided", "select", "slice", "t", "transpose", "expand", "permute",
                      "unsqueeze", "squeeze", "alias", "detach", "empty", "empty_strided", "_reshape_alias", "split",
                      "split_with_sizes", "unbind", "narrow", "lift_fresh", "diagonal", "unfold",
                      "_local_scalar_dense"})
WAIT_OPS = frozenset({"_local_scalar_dense", "nonzero", "unique", "_unique2", "unique_dim", "unique_consecutive",
                      "masked_select", "bincount"})  # CUDA's bincount reads its range back


def waits_on_device(name: str, args, kwargs) -> bool:
    """Whether an operation would make the host wait for a GPU (read a value, or size its output by the data)."""
    import torch

    if name in WAIT_OPS:
        return True
    if name == "repeat_interleave":
        return len(args) == 1 and not (kwargs or {}).get("output_size")
    if name == "index":
        return any(isinstance(i, torch.Tensor) and i.dtype == torch.bool for i in args[1] if i is not None)
    return False


class OpCounter:
    """Tensor operations reaching the dispatcher (views and metadata left out: about the kernel
    launches), and those that make the host wait for a GPU (a value read, or an output whose size
    depends on the data). On CUDA the waits are counted exactly by ``torch.cuda.set_sync_debug_mode``."""

    def __init__(self, cuda: bool):
        self.cuda = cuda

    def __enter__(self):
        import warnings

        import torch
        from torch.utils._python_dispatch import TorchDispatchMode

        counter = self

        class Mode(TorchDispatchMode):
            def __torch_dispatch__(self, func, types, args=(), kwargs=None):
                name = func.overloadpacket.__name__
                if name not in SKIP_OPS:
                    counter.ops += 1
                if not counter.cuda and waits_on_device(name, args, kwargs):
                    counter.waits += 1
                return func(*args, **(kwargs or {}))

        self.ops = self.waits = 0
        self._mode = Mode()
        self._mode.__enter__()
        if self.cuda:
            self._warn = warnings.catch_warnings(record=True)
            self._caught = self._warn.__enter__()
            warnings.simplefilter("always")
            torch.cuda.set_sync_debug_mode("warn")
        return self

    def __exit__(self, *exc):
        self._mode.__exit__(*exc)
        if self.cuda:
            import torch

            torch.cuda.set_sync_debug_mode("default")
            self.waits = sum("synchroniz" in str(w.message) for w in self._caught)
            self._warn.__exit__(*exc)


def gpu_busy_us(prof) -> tuple[float, int]:
    """(union of the device intervals in microseconds, number of device events) of a profile."""
    from torch.autograd import DeviceType

    # kernels, copies and sets on the device timeline; user annotations (the optimizer's record_function
    # range is mirrored there) span the gaps between their kernels, so they are left out
    iv = sorted((e.time_range.start, e.time_range.end) for e in prof.events()
                if e.device_type == DeviceType.CUDA and not getattr(e, "is_user_annotation", False))
    busy, end = 0.0, -math.inf
    for s, e in iv:
        if e > end:
            busy += e - max(s, end)
            end = e
    return busy, len(iv)


def code_root(a) -> Path:
    """The checkout whose code and configs a configuration runs: --baseline-src for 'baseline'."""
    return Path(a.baseline_src).resolve() if parse_config(a.config)[0] == "baseline" else REPO


def worker(a) -> dict:
    sys.path.insert(0, str(code_root(a) / "src"))  # before the first topomesh import
    import torch

    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    batch_size, overrides = config_overrides(a.config, a.device, a.batch_size)
    cfg = compose(a, batch_size, overrides)
    from hydra.utils import instantiate

    dev = torch.device(a.device)
    model = instantiate(cfg.model).to(dev).train()
    opt = model.optimizer_factory(params=model.parameters())
    precision = str(cfg.trainer.precision)
    autocast = precision.startswith("bf16")
    clip = cfg.trainer.get("gradient_clip_val")
    batches = make_batches(a, cfg, batch_size)
    if a.preload:
        batches = [b.to(dev) for b in batches]
    elif dev.type == "cuda" and a.pin and hasattr(batches[0], "pin_memory"):  # a baseline checkout may predate it
        batches = [b.pin_memory() for b in batches]

    def step(i, counter=None):
        batch = batches[i % len(batches)].to(dev, non_blocking=True)
        torch.manual_seed(i)
        with counter or contextlib.nullcontext():
            with torch.autocast(dev.type, dtype=torch.bfloat16, enabled=autocast):
                out = model(batch, teacher_forcing=True, gt_pruning=True)
                total, _ = model.loss(out.decoded, batch.gts, out.latent.kl())
            opt.zero_grad(set_to_none=True)
            total.backward()
        if clip:
            torch.nn.utils.clip_grad_norm_(model.parameters(), float(clip))
        opt.step()
        return total.detach()

    def sync():
        if dev.type == "cuda":
            torch.cuda.synchronize(dev)

    t0 = time.perf_counter()
    for i in range(a.warmup):
        step(i)
    sync()
    warm_s = time.perf_counter() - t0
    if dev.type == "cuda":
        torch.cuda.reset_peak_memory_stats(dev)
    t0 = time.perf_counter()
    losses = [step(a.warmup + i) for i in range(a.steps)]
    sync()
    sec = (time.perf_counter() - t0) / a.steps
    oc = OpCounter(dev.type == "cuda")
    step(0, oc)
    sync()
    res = {}
    if a.profile_steps:
        from torch.profiler import ProfilerActivity, profile

        acts = [ProfilerActivity.CPU] + ([ProfilerActivity.CUDA] if dev.type == "cuda" else [])
        with profile(activities=acts) as prof:
            for i in range(a.profile_steps):
                step(i)
            sync()
        if dev.type == "cuda":
            busy, n_dev = gpu_busy_us(prof)
            res["cuda_ms_per_step"] = busy / 1e3 / a.profile_steps
            res["cuda_fraction"] = res["cuda_ms_per_step"] / (sec * 1e3)
            res["device_events_per_step"] = n_dev / a.profile_steps
        if a.profile:
            key = "self_cuda_time_total" if dev.type == "cuda" else "self_cpu_time_total"
            print(f"--- profile of {a.profile_steps} steps, {a.config}, res {a.res} ---", file=sys.stderr)
            print(prof.key_averages().table(sort_by=key, row_limit=a.profile), file=sys.stderr)
    peak = (torch.cuda.max_memory_allocated(dev) if dev.type == "cuda"
            else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024)
    voxels = sum(g.num_voxels for b in batches for g in b.gts) / max(1, sum(len(b) for b in batches))
    commit = subprocess.run(["git", "-C", str(code_root(a)), "describe", "--always", "--dirty"], capture_output=True,
                            text=True).stdout.strip()
    return {"config": a.config, "commit": commit, "res": a.res, "device": str(dev),
            "device_name": torch.cuda.get_device_name(dev) if dev.type == "cuda" else "cpu",
            "batch_size": batch_size, "precision": precision, "overrides": overrides, "data": a.data,
            "steps": a.steps, "warmup_s": warm_s, "s_per_step": sec, "steps_per_s": 1 / sec,
            "shapes_per_s": batch_size / sec, **res, "ops_per_step": oc.ops, "waits_per_step": oc.waits,
            "peak_mem_mb": peak / 2**20, "mean_gt_voxels": voxels,
            "params": sum(p.numel() for p in model.parameters()), "threads": a.threads,
            "final_loss": float(losses[-1]), "torch": torch.__version__}


# --- driver -------------------------------------------------------------------------------------

def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--res", type=int, default=None, help="default: 32 on CPU, 128 on CUDA")
    ap.add_argument("--configs", nargs="*", default=None,
                    help=f"of {sorted(CONFIGS)}, each optionally @B for batch B (e.g. today@8); "
                         "default: today new (CPU), today new new_fp32 (CUDA)")
    ap.add_argument("--batch-size", type=int, default=8, help="batch of the new configurations")
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--profile-steps", type=int, default=3, help="steps profiled for the GPU busy time (0: none)")
    ap.add_argument("--profile", type=int, default=0, metavar="ROWS", help="also print the top ROWS profiler ops")
    ap.add_argument("--data", choices=("analytic", "hydra"), default="analytic")
    ap.add_argument("--shapes", type=int, default=8, help="distinct shapes cycled through")
    ap.add_argument("--samples", type=int, default=4096, help="encoder surface samples per shape")
    ap.add_argument("--preload", action="store_true", help="move every batch to the device once, before timing")
    ap.add_argument("--no-pin", dest="pin", action="store_false", help="CUDA: batches in pageable memory")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (more on shared cores are slower)")
    ap.add_argument("--cache", default=str(REPO / "outputs" / "cache"), help="data cache (--data hydra)")
    ap.add_argument("--override", nargs="*", default=[], help="Hydra overrides of conf/train.yaml for every config")
    ap.add_argument("--baseline-src", default=None,
                    help="a checkout of an earlier commit: configuration 'baseline' runs its code and configs")
    ap.add_argument("--repeat", type=int, default=1,
                    help="run the configurations this many times, interleaved, and keep each one's fastest run")
    ap.add_argument("--out", type=Path, default=None, help="write the results as JSON")
    ap.add_argument("--config", help=argparse.SUPPRESS)
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    cuda = a.device.startswith("cuda")
    a.res = a.res or (128 if cuda else 32)
    if a.worker:
        print("RESULT " + json.dumps(worker(a)))
        return 0
    names = a.configs or (["today", "new", "new_fp32"] if cuda else ["today", "new"])
    for spec in names:
        if parse_config(spec)[0] == "baseline" and not a.baseline_src:
            ap.error("configuration 'baseline' needs --baseline-src")
    best: dict[str, dict] = {}
    runs: dict[str, list[float]] = {}
    for name in [n for _ in range(a.repeat) for n in names]:
        cmd = [sys.executable, __file__, "--worker", "--config", name, "--device", a.device, "--res", str(a.res),
               "--batch-size", str(a.batch_size), "--steps", str(a.steps), "--warmup", str(a.warmup),
               "--profile-steps", str(a.profile_steps), "--profile", str(a.profile), "--data", a.data,
               "--shapes", str(a.shapes), "--samples", str(a.samples), "--threads", str(a.threads),
               "--cache", a.cache, *(["--preload"] if a.preload else []), *([] if a.pin else ["--no-pin"]),
               *(["--baseline-src", a.baseline_src] if a.baseline_src else []),
               "--override", *a.override]
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO / "src"), os.environ.get("PYTHONPATH", "")]))
        p = subprocess.run(cmd, capture_output=True, text=True, env=env)
        if a.profile:
            print(p.stderr[p.stderr.find("--- profile"):])
        line = next((ln for ln in p.stdout.splitlines() if ln.startswith("RESULT ")), None)
        if p.returncode or line is None:
            print(f"{name}: failed\n{p.stderr[-4000:]}", file=sys.stderr)
            return 1
        r = json.loads(line[7:])
        runs.setdefault(name, []).append(r["shapes_per_s"])
        if name not in best or r["shapes_per_s"] > best[name]["shapes_per_s"]:
            best[name] = r
        print(f"{name}: {r['shapes_per_s']:.2f} shapes/s", file=sys.stderr)
    rows = [dict(best[n], runs_shapes_per_s=runs[n]) for n in dict.fromkeys(names)]
    head = (f"{'config':>12} {'res':>4} {'batch':>5} {'precision':>10} {'voxels':>7} {'steps/s':>8} {'shapes/s':>8} "
            f"{'cuda ms':>8} {'cuda %':>6} {'ops':>6} {'waits':>5} {'peak MB':>8}")
    print(head)
    for r in rows:
        cms = f"{r['cuda_ms_per_step']:8.1f}" if "cuda_ms_per_step" in r else f"{'-':>8}"
        cfr = f"{100 * r['cuda_fraction']:6.0f}" if "cuda_fraction" in r else f"{'-':>6}"
        print(f"{r['config']:>12} {r['res']:>4} {r['batch_size']:>5} {r['precision']:>10} {r['mean_gt_voxels']:>7.0f} "
              f"{r['steps_per_s']:>8.3f} {r['shapes_per_s']:>8.2f} {cms} {cfr} {r['ops_per_step']:>6} "
              f"{r['waits_per_step']:>5} {r['peak_mem_mb']:>8.0f}")
    base = next((r for r in rows if r["config"].startswith(("baseline", "today"))), None)
    if base:
        for r in rows:
            if r is not base:
                print(f"{r['config']} / {base['config']}: {r['shapes_per_s'] / base['shapes_per_s']:.2f}x shapes/s")
    print(f"device: {rows[0]['device_name']}; model {rows[0]['params']:,} parameters; {rows[0]['threads']} threads; "
          f"data {a.data}; best of {a.repeat} interleaved run(s) each")
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(json.dumps(rows, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
