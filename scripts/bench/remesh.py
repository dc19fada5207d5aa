"""Benchmark Topo-Remesh against mesh2sdf: time per mesh and per stage, CD / ANC against the input.

    python scripts/bench/remesh.py                                  # CPU, res 256, 3 shared meshes
    python scripts/bench/remesh.py --device cuda --res 512 1024     # GPU (mesh2sdf still on CPU)
    python scripts/bench/remesh.py --meshes fandisk.obj spot.obj --mesh2sdf-max-res 512

mesh2sdf (PyPI ``mesh2sdf``, an optional bench dependency) runs in the same process at the same
resolution: ``mesh2sdf.compute(v, f, size=res, fix=True, level=2/res, return_mesh=True)`` on the
mesh scaled into the same fraction of the [-1, 1] cube as ours (so both have the same voxel size),
i.e. a 1-voxel dilation against our eps. It is skipped above ``--mesh2sdf-max-res`` (default 256:
at 1024 it takes many minutes per mesh). Warp kernels are compiled / loaded by a warm-up run at
res 32 first, so the times are steady-state. Writes ``bench/results/remesh_<device>.csv`` (one row per
mesh, method and resolution) and ``bench/results/remesh_<device>_summary.json`` and prints ratios
(``--name`` changes the file stem; ``--meshes all`` takes every mesh of the folder).
"""

from __future__ import annotations

import argparse
import csv
import json
import platform
import time
from pathlib import Path

import numpy as np
import torch
import trimesh
from tqdm import tqdm

from topomesh.metrics.fidelity import fidelity, sharp_fraction
from topomesh.remesh.distance import KAPPA
from topomesh.remesh.io import load_mesh
from topomesh.remesh.normalize import padding_voxels
from topomesh.remesh.pipeline import DEFAULT_EPS, remesh

REPO = Path(__file__).resolve().parents[2]
DEFAULT_MESHES = ["fandisk.obj", "spot.obj", "featuretype.stl"]
STAGES = ["prepare", "normalise", "bvh", "voxelise", "band", "distance", "flood_fill", "cells", "crossings", "qef",
          "split"]


def run_ours(v, f, res, distance, eps, device):
    r = remesh(v, f, res=res, distance=distance, eps=eps, device=device)
    t0 = time.perf_counter()
    mesh = r.dmc.to_mesh(world=True)
    extract = time.perf_counter() - t0
    return (mesh.verts.double().cpu().numpy(), mesh.faces.cpu().numpy(), r.timings["total"],
            dict(r.timings, extract_mesh=extract))


def run_mesh2sdf(v, f, res, pad):
    import mesh2sdf

    lo, hi = v.min(0), v.max(0)
    center = (lo + hi) / 2
    scale = 2.0 * (res - 2 * pad) / res / float((hi - lo).max())  # same voxel size as ours
    t0 = time.perf_counter()
    _, mesh = mesh2sdf.compute((v - center) * scale, f, size=res, fix=True, level=2.0 / res, return_mesh=True)
    dt = time.perf_counter() - t0
    return np.asarray(mesh.vertices) / scale + center, np.asarray(mesh.faces), dt


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--meshes", nargs="+", default=DEFAULT_MESHES, help="file names in --mesh-dir, or 'all'")
    ap.add_argument("--mesh-dir", type=Path, default=REPO.parent / "shared" / "meshes")
    ap.add_argument("--res", type=int, nargs="+", default=None, help="default: 256 (cpu), 512 1024 (cuda)")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--eps", type=float, default=DEFAULT_EPS)
    ap.add_argument("--l2", action="store_true", help="also time the L2 ablation")
    ap.add_argument("--mesh2sdf-max-res", type=int, default=256, help="skip mesh2sdf above this resolution")
    ap.add_argument("--no-mesh2sdf", action="store_true")
    ap.add_argument("--samples", type=int, default=50000, help="surface samples per mesh for CD / ANC")
    ap.add_argument("--out", type=Path, default=REPO / "bench" / "results")
    ap.add_argument("--name", default=None, help="output file stem (default remesh_<device>)")
    args = ap.parse_args(argv)
    if args.meshes == ["all"]:
        args.meshes = sorted(p.name for p in args.mesh_dir.iterdir() if p.suffix.lower() in {".stl", ".obj", ".ply"})
    resolutions = args.res or ([512, 1024] if args.device.startswith("cuda") else [256])
    dev_name = torch.cuda.get_device_name(args.device) if args.device.startswith("cuda") else platform.processor()

    w0 = load_mesh(args.mesh_dir / args.meshes[0])
    remesh(*w0, res=32, device=args.device)  # warm-up: load / compile the warp modules
    remesh(*w0, res=32, device=args.device, distance="l2")

    rows = []
    methods = ["linf"] + (["l2"] if args.l2 else [])
    for name in tqdm(args.meshes, desc="meshes"):
        v, f = load_mesh(args.mesh_dir / name)
        for res in resolutions:
            for method in methods:
                ov, of, dt, times = run_ours(v, f, res, method, args.eps, args.device)
                fd = fidelity(v, f, ov, of, n=args.samples)
                wt = trimesh.Trimesh(ov, of, process=False).is_watertight
                rows.append(dict(mesh=name, method=f"topomesh_{method}", device=args.device, res=res, time_s=dt,
                                 faces=len(of), watertight=wt, cd=fd.chamfer, accuracy=fd.accuracy, anc=fd.anc,
                                 f1=fd.fscore,
                                 sharp60=sharp_fraction(ov, of), **{f"t_{k}": times.get(k, 0.0) for k in
                                                                   [*STAGES, "extract_mesh"]}))
                tqdm.write(f"{name} res {res} {method}: {dt:.3f} s, CD {fd.chamfer:.3e}, ANC {fd.anc:.4f}")
            if not args.no_mesh2sdf and res <= args.mesh2sdf_max_res:
                mv, mf, dt = run_mesh2sdf(v, f, res, padding_voxels(KAPPA * args.eps))
                fd = fidelity(v, f, mv, mf, n=args.samples)
                wt = trimesh.Trimesh(mv, mf, process=False).is_watertight
                rows.append(dict(mesh=name, method="mesh2sdf", device="cpu", res=res, time_s=dt, faces=len(mf),
                                 watertight=wt, cd=fd.chamfer, accuracy=fd.accuracy, anc=fd.anc, f1=fd.fscore,
                                 sharp60=sharp_fraction(mv, mf)))
                tqdm.write(f"{name} res {res} mesh2sdf: {dt:.3f} s, CD {fd.chamfer:.3e}, ANC {fd.anc:.4f}")

    args.out.mkdir(parents=True, exist_ok=True)
    stem = args.name or f"remesh_{args.device.replace(':', '')}"
    csv_path = args.out / f"{stem}.csv"
    fields = sorted({k for r in rows for k in r}, key=lambda k: list(rows[0]).index(k) if k in rows[0] else 99)
    with csv_path.open("w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=fields)
        wr.writeheader()
        wr.writerows(rows)

    summary = {"device": args.device, "device_name": dev_name, "eps": args.eps, "per_mesh": []}
    print(f"\n{'mesh':<20s} {'res':>5s} {'ours s':>8s} {'m2s s':>8s} {'speedup':>8s} {'CD ours':>10s} {'CD m2s':>10s}"
          f" {'ANC ours':>9s} {'ANC m2s':>8s}")
    for name in args.meshes:
        for res in resolutions:
            ours = next(r for r in rows if r["mesh"] == name and r["res"] == res and r["method"] == "topomesh_linf")
            m2s = next((r for r in rows if r["mesh"] == name and r["res"] == res and r["method"] == "mesh2sdf"), None)
            entry = {"mesh": name, "res": res, "ours_s": ours["time_s"], "ours_cd": ours["cd"], "ours_anc": ours["anc"]}
            if m2s:
                entry.update(mesh2sdf_s=m2s["time_s"], mesh2sdf_cd=m2s["cd"], mesh2sdf_anc=m2s["anc"],
                             speedup=m2s["time_s"] / ours["time_s"], cd_ratio=ours["cd"] / m2s["cd"])
            summary["per_mesh"].append(entry)
            print(f"{name:<20s} {res:>5d} {ours['time_s']:>8.3f} "
                  + (f"{m2s['time_s']:>8.2f} {m2s['time_s'] / ours['time_s']:>7.1f}x {ours['cd']:>10.3e} "
                     f"{m2s['cd']:>10.3e} {ours['anc']:>9.4f} {m2s['anc']:>8.4f}" if m2s else
                     f"{'-':>8s} {'-':>8s} {ours['cd']:>10.3e} {'-':>10s} {ours['anc']:>9.4f}"))
    sp = [e["speedup"] for e in summary["per_mesh"] if "speedup" in e]
    if sp:
        summary["geomean_speedup"] = float(np.exp(np.mean(np.log(sp))))
        print(f"geometric-mean speedup over mesh2sdf: {summary['geomean_speedup']:.1f}x")
    (args.out / f"{stem}_summary.json").write_text(json.dumps(summary, indent=2))
    print(f"wrote {csv_path}")


if __name__ == "__main__":
    main()
