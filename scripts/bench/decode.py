"""Decoding speed: a sparse latent to a mesh at full resolution (paper: within 5 s at 1024³; target ≤ 1 s).

    python scripts/bench/decode.py --device cuda --res 256 512 1024
    python scripts/bench/decode.py --device cpu --res 64 128 --profile      # top ops by self time

The decoder comes from the Hydra configs (``conf/train.yaml`` plus ``--override``s, e.g.
``decoder=flexi`` for the coupled variant), with random weights. Its input is a latent on the
surface band of an analytic shape at ``res / 4`` (the encoder's output resolution), and pruning keeps,
at every upsampling level, exactly the shape's band voxels: the voxel count a trained model's
pruning heads produce, without a trained model (random heads would keep random children). Timed:
decoder trunk + heads + DMC/FlexiCubes extraction of the inference mesh (2 triangles a quad), in
``torch.inference_mode``, best of ``--repeat`` after a warm-up. Peak memory: CUDA
``max_memory_allocated`` or the CPU process's peak RSS growth. ``--profile`` prints the operators
that take the most time (``torch.profiler``), which is where the time goes.
"""

from __future__ import annotations

import argparse
import json
import resource
import time
from pathlib import Path

import torch

REPO = Path(__file__).resolve().parents[2]


def build_decoder(overrides: list[str]):
    from hydra import compose, initialize_config_dir
    from hydra.utils import instantiate

    from topomesh.cli.common import CONF_DIR

    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose(config_name="train", overrides=[f"paths.root_dir={REPO}", *overrides])
    return instantiate(cfg.model.decoder), int(cfg.model.latent.latent_channels)


def latent_and_keep(shape: str, res: int, levels: int, channels: int, device: torch.device):
    """A latent (SparseVoxelTensor at res >> levels) and the keep set of each level, from the band of
    ``shape`` at ``res``."""
    from topomesh.geometry import shapes
    from topomesh.models.sparse.tensor import SparseVoxelTensor

    fine = shapes.band_coords(shapes.SHAPES[shape], res, device=device).long()
    keep = []
    for lv in range(levels, -1, -1):
        c = torch.unique(fine >> lv, dim=0)
        keep.append(torch.cat((torch.zeros_like(c[:, :1]), c), dim=1))
    z0 = keep.pop(0)
    g = torch.Generator(device="cpu").manual_seed(0)
    feats = torch.randn(z0.shape[0], channels, generator=g).to(device)
    return SparseVoxelTensor(z0, feats, res >> levels, 1), keep


def peak_bytes(dev: torch.device) -> int:
    if dev.type == "cuda":
        return torch.cuda.max_memory_allocated(dev)
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def bench_res(decoder, channels: int, res: int, a, dev: torch.device) -> dict:
    z, keep = latent_and_keep(a.shape, res, decoder.num_levels, channels, dev)

    def run():
        out = decoder(z, keep_coords=keep, training_mesh=False)
        mesh = out.shapes[0].mesh
        if dev.type == "cuda":
            torch.cuda.synchronize(dev)
        return mesh

    base = peak_bytes(dev)
    if dev.type == "cuda":
        torch.cuda.reset_peak_memory_stats(dev)
        base = torch.cuda.memory_allocated(dev)
    with torch.inference_mode():
        mesh = run()  # warm-up (allocator, kernels, cuDNN choices)
        best = float("inf")
        for _ in range(a.repeat):
            t = time.perf_counter()
            mesh = run()
            best = min(best, time.perf_counter() - t)
        if a.profile:
            from torch.profiler import ProfilerActivity, profile

            acts = [ProfilerActivity.CPU] + ([ProfilerActivity.CUDA] if dev.type == "cuda" else [])
            with profile(activities=acts) as prof:
                run()
            key = "self_cuda_time_total" if dev.type == "cuda" else "self_cpu_time_total"
            print(f"--- profile, res {res} ---")
            print(prof.key_averages().table(sort_by=key, row_limit=a.profile))
    return {"res": res, "device": str(dev), "shape": a.shape, "latent_voxels": int(z.coords.shape[0]),
            "out_voxels": int(keep[-1].shape[0]), "verts": int(mesh.verts.shape[0]),
            "faces": int(mesh.faces.shape[0]), "decode_s": best,
            "peak_mem_mb": (peak_bytes(dev) - (base if dev.type == "cuda" else 0)) / 2**20}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--res", type=int, nargs="*", default=None, help="default: 64 128 on CPU, 256 512 1024 on CUDA")
    ap.add_argument("--shape", default="sphere", help="analytic shape whose band is decoded (geometry.shapes)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--profile", type=int, default=0, metavar="ROWS", help="print the top ROWS profiler ops")
    ap.add_argument("--override", nargs="*", default=[], help="Hydra overrides of conf/train.yaml")
    ap.add_argument("--out", type=Path, default=None, help="write the results as JSON")
    a = ap.parse_args(argv)
    dev = torch.device(a.device)
    torch.manual_seed(0)  # the same random decoder weights, so the same mesh, in every run
    decoder, channels = build_decoder(a.override)
    decoder = decoder.to(dev).eval()
    rows = [bench_res(decoder, channels, r, a, dev)
            for r in (a.res or ([256, 512, 1024] if dev.type == "cuda" else [64, 128]))]
    print(f"{'res':>5} {'device':>7} {'latent vox':>10} {'out vox':>9} {'faces':>9} {'decode s':>9} {'peak MB':>8}")
    for r in rows:
        print(f"{r['res']:>5} {r['device']:>7} {r['latent_voxels']:>10} {r['out_voxels']:>9} {r['faces']:>9} "
              f"{r['decode_s']:>9.3f} {r['peak_mem_mb']:>8.0f}")
    top = rows[-1]
    print(f"res {top['res']}: {top['decode_s']:.3f} s; paper's figure 5 s ({5 / top['decode_s']:.1f}x), "
          f"target 1 s ({1 / top['decode_s']:.1f}x)")
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(json.dumps({"args": vars(a) | {"out": str(a.out)}, "rows": rows}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
