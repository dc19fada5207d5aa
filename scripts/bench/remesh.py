"""Benchmark Topo-Remesh (envelope and true surface, L∞ and L2) against mesh2sdf: the paper's Table 1 metrics
plus grid-scale sharp-edge F1, self-intersecting faces and time, per mesh and per stage.

    python scripts/bench/remesh.py                                  # CPU, res 256, 3 shared meshes, L∞ only
    python scripts/bench/remesh.py --meshes all --methods all --table docs/eval_remesh/true_surface_256.md \\
        --dihedral docs/eval_remesh/true_surface_dihedral_256.png --name remesh_true_surface_cpu_256
    python scripts/bench/remesh.py --device cuda --res 512 1024 --no-mesh2sdf    # GPU (mesh2sdf is CPU only)

Methods: ``envelope_linf`` (today's default), ``true_linf``, ``envelope_l2``, ``true_l2`` (``remesh(...,
surface=, distance=)``) and ``mesh2sdf`` (PyPI ``mesh2sdf``, an optional bench dependency:
``mesh2sdf.compute(v, f, size=res, fix=True, level=2/res, return_mesh=True)`` on the mesh scaled into the
same fraction of the [-1, 1] cube as ours, so both have the same voxel size; skipped above
``--mesh2sdf-max-res``). Times are wall clock of remeshing plus extraction to a triangle mesh, the best of
``--repeats`` runs for ours (the machine is shared), after a warm-up at res 32 that compiles the warp
kernels; torch runs single-threaded (``--threads``).

Metrics against the input (``topomesh.metrics``, GT bounding box into [-1, 1]): CD (Chamfer-L1), CD-L2,
F1 at tau, ANC, the paper's F1-Sharp, the grid-scale sharp-edge F1 at ``--tau-vox`` voxels of the
remeshing grid (``grid_sharp_f1``, edges >= 30 degrees), the fraction of self-intersecting faces, and
watertightness / edge-manifoldness of the output. Writes ``bench/results/<name>.csv`` (one row per mesh and
method), ``<name>_summary.json`` (means, and the issue's targets checked), and optionally a Markdown table
(``--table``) and length-weighted dihedral-angle histograms of input vs outputs (``--dihedral``).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import platform
import time
from pathlib import Path

import numpy as np
import torch
import trimesh
from tqdm import tqdm

from topomesh.geometry import mesh_ops
from topomesh.metrics import (
    MetricSettings,
    edge_angles,
    evaluate,
    grid_sharp_f1,
    self_intersection_fraction,
)
from topomesh.remesh.distance import KAPPA
from topomesh.remesh.io import load_mesh
from topomesh.remesh.normalize import padding_voxels
from topomesh.remesh.pipeline import DEFAULT_EPS, RemeshMemoryError, remesh

REPO = Path(__file__).resolve().parents[2]
DEFAULT_MESHES = ["fandisk.obj", "spot.obj", "featuretype.stl"]
METHODS = ("envelope_linf", "true_linf", "envelope_l2", "true_l2", "mesh2sdf")
LABEL = {"envelope_linf": "Topo-Remesh L∞, envelope (today)", "true_linf": "Topo-Remesh L∞, true surface",
         "envelope_l2": "Topo-Remesh L2, envelope", "true_l2": "Topo-Remesh L2, true surface",
         "mesh2sdf": "Mesh2SDF"}
STAGES = ["prepare", "normalise", "bvh", "voxelise", "band", "distance", "flood_fill", "solid", "true_surface", "cells",
          "crossings", "qef", "split"]
SHARP_MESHES = ("fandisk.obj", "featuretype.stl", "plate_holes.stl")  # the issue's sharp-F1 targets


def run_ours(v, f, res, method, eps, device, repeats):
    """(verts, faces (world), best wall time, stage times of the best run, voxel size, stats)."""
    surface, distance = method.split("_")
    best = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        r = remesh(v, f, res=res, distance=distance, eps=eps, device=device, surface=surface)
        mesh = r.dmc.to_mesh(world=True)
        if device.startswith("cuda"):
            torch.cuda.synchronize()
        dt = time.perf_counter() - t0
        if best is None or dt < best[0]:
            best = (dt, r, mesh)
    dt, r, mesh = best
    return (mesh.verts.double().cpu(), mesh.faces.cpu(), dt, dict(r.timings), r.dmc.voxel_size, r.stats)


def run_mesh2sdf(v, f, res, pad):
    """mesh2sdf's fixed mesh at the same voxel size as ours: (verts, faces, time, voxel size)."""
    import mesh2sdf

    v = np.asarray(v, dtype=np.float64)
    lo, hi = v.min(0), v.max(0)
    center = (lo + hi) / 2
    scale = 2.0 * (res - 2 * pad) / res / float((hi - lo).max())  # same voxel size as ours
    t0 = time.perf_counter()
    _, mesh = mesh2sdf.compute((v - center) * scale, np.asarray(f), size=res, fix=True, level=2.0 / res,
                               return_mesh=True)
    dt = time.perf_counter() - t0
    ov = torch.as_tensor(np.asarray(mesh.vertices) / scale + center, dtype=torch.float64)
    return ov, torch.as_tensor(np.asarray(mesh.faces), dtype=torch.long), dt, 2.0 / res / scale


def mesh_checks(v: torch.Tensor, f: torch.Tensor) -> dict:
    st = mesh_ops.edge_stats(f)
    return {"watertight": bool(st.watertight), "edge_manifold": bool(st.edge_manifold), "faces": int(f.shape[0])}


def measure(name, method, v_in, f_in, ov, of, dt, voxel, settings, tau_vox, device="cpu") -> dict:
    """The metrics of one output, computed on ``device`` (at 1024^3 the CPU takes minutes per mesh, and a GPU
    machine may have no warp CPU compiler for the self-intersection kernel)."""
    v_in, f_in, ov, of = (t.to(device) for t in (v_in, f_in, ov, of))
    m = evaluate(ov, of, v_in, f_in, settings)
    g = grid_sharp_f1(ov, of, v_in, f_in, voxel, tau_vox=tau_vox)
    return {"mesh": name, "method": method, "time_s": dt, **mesh_checks(ov, of),
            "cd": m["cd"], "cd_l2": m["cd_l2"], "f1": m["f1"], "anc": m["anc"], "f1_sharp": m["f1_sharp"],
            "f1_sharp_vox": g["f1_sharp_vox"], "precision_sharp_vox": g["precision_sharp_vox"],
            "recall_sharp_vox": g["recall_sharp_vox"],
            "selfint_frac": self_intersection_fraction(ov, of),
            "voxel": voxel}


def append_row(path: Path, row: dict) -> None:
    """Append one row to the CSV at ``path``, with the header first if the file is new."""
    new = not path.exists()
    with path.open("a", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=list(row))
        if new:
            wr.writeheader()
        wr.writerow(row)


def length_weighted_angles(v: torch.Tensor, f: torch.Tensor, device="cpu") -> tuple[np.ndarray, np.ndarray]:
    """(E,) dihedral angles of the interior edges and (E,) their lengths, computed on ``device``."""
    ea = edge_angles(v.to(device, torch.float64), f.to(device, torch.long))
    two = ea.face_count == 2
    e = ea.edges[two]
    return ea.angles[two].cpu().numpy(), (ea.verts[e[:, 0]] - ea.verts[e[:, 1]]).norm(dim=1).cpu().numpy()


def dihedral_plot(path: Path, per_mesh: dict[str, dict[str, tuple]], res: int) -> None:
    """One panel per mesh: length-weighted density of dihedral angles, input vs every method (paper Fig. 8)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(per_mesh)
    fig, axes = plt.subplots(1, len(names), figsize=(5.2 * len(names), 4.0), squeeze=False)
    bins = np.linspace(0, 180, 73)
    styles = {"input": ("black", 2.2, "-"), "envelope_linf": ("tab:blue", 1.3, "--"),
              "true_linf": ("tab:red", 1.6, "-"), "envelope_l2": ("tab:green", 1.3, "--"),
              "true_l2": ("tab:orange", 1.3, "-"), "mesh2sdf": ("tab:gray", 1.3, ":")}
    for ax, name in zip(axes[0], names, strict=True):
        for method, (a, w) in per_mesh[name].items():
            h, _ = np.histogram(a, bins=bins, weights=w)
            h = h / max(w.sum(), 1e-30)
            c, lw, ls = styles[method]
            ax.step(bins[:-1], np.maximum(h, 1e-7), where="post", color=c, lw=lw, ls=ls,
                    label="input" if method == "input" else LABEL[method])
        ax.set_yscale("log")
        ax.set_ylim(1e-5, 1.5)
        ax.axvline(30, color="k", lw=0.6, ls=":")
        ax.set(title=name, xlabel="angle between adjacent face normals (deg)", xlim=(0, 180))
    axes[0][0].set_ylabel("fraction of edge length")
    axes[0][-1].legend(fontsize=7, loc="upper right")
    fig.suptitle(f"Dihedral angles, input vs remeshed at res {res} (length-weighted; dotted: 30 deg)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fmt(x, nd=3) -> str:
    if isinstance(x, str):
        return x
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "–"
    if isinstance(x, bool):
        return "yes" if x else "**no**"
    if isinstance(x, int):
        return str(x)
    return f"{x:.{nd}f}" if abs(x) >= 10 ** -nd or x == 0 else f"{x:.2e}"


def nanmean(xs) -> float:
    a = np.array([x for x in xs if x is not None], dtype=float)
    a = a[~np.isnan(a)]
    return float(a.mean()) if a.size else math.nan


def summarize(rows: list[dict], methods: list[str], closed: set[str]) -> dict:
    """Means per method over all meshes and over the closed ones, and the issue's targets."""
    out = {"methods": {}}
    for m in methods:
        rs = [r for r in rows if r["method"] == m]
        rc = [r for r in rs if r["mesh"] in closed]
        agg = {}
        for tag, sub in (("all", rs), ("closed", rc)):
            agg[tag] = {k: nanmean(r[k] for r in sub) for k in ("cd", "cd_l2", "f1", "anc", "f1_sharp",
                                                                 "f1_sharp_vox", "selfint_frac", "time_s")}
            agg[tag]["watertight"] = sum(r["watertight"] and r["edge_manifold"] for r in sub)
            agg[tag]["meshes"] = len(sub)
        out["methods"][m] = agg
    by = {(r["mesh"], r["method"]): r for r in rows}
    targets = {}
    if "true_linf" in methods and "mesh2sdf" in methods:
        for k in ("cd", "cd_l2"):
            ratios = [by[(n, "true_linf")][k] / by[(n, "mesh2sdf")][k] for n in sorted(closed)
                      if (n, "mesh2sdf") in by and (n, "true_linf") in by]
            targets[f"{k}_true_over_mesh2sdf_closed"] = {"per_mesh_max": max(ratios) if ratios else math.nan,
                                                         "mean": nanmean(ratios), "target": 1 / 3}
    if "true_linf" in methods:
        sharp = {n: by[(n, "true_linf")]["f1_sharp_vox"] for n in SHARP_MESHES if (n, "true_linf") in by}
        targets["sharp_f1_vox_true_linf"] = {"per_mesh": sharp, "target": 0.9,
                                             "met": all(x >= 0.9 for x in sharp.values())}
        if "true_l2" in methods:
            targets["linf_ge_l2"] = {n: by[(n, "true_linf")]["f1_sharp_vox"] >= by[(n, "true_l2")]["f1_sharp_vox"]
                                     for n in SHARP_MESHES if (n, "true_l2") in by and (n, "true_linf") in by}
        tl = [r for r in rows if r["method"] == "true_linf"]
        targets["watertight_true_linf"] = {"count": sum(r["watertight"] and r["edge_manifold"] for r in tl),
                                           "of": len(tl)}
        targets["selfint_true_linf_over_1e-4"] = sorted(r["mesh"] for r in tl if r["selfint_frac"] > 1e-4)
        if "envelope_linf" in methods:
            ratio = {r["mesh"]: r["time_s"] / by[(r["mesh"], "envelope_linf")]["time_s"] for r in tl
                     if (r["mesh"], "envelope_linf") in by}
            targets["time_true_over_envelope_linf"] = {
                "per_mesh": ratio, "geomean": float(np.exp(np.mean(np.log(list(ratio.values()))))) if ratio else 0,
                "max": max(ratio.values()) if ratio else math.nan, "target": 1.3}
    out["targets"] = targets
    return out


def write_table(path: Path, rows, summary, methods, closed, args, device_name) -> None:
    head = ["Method", "Device", "ok", "CD", "CD-L2 ×1e5", "F1", "ANC", "F1-Sharp", "sharp F1 (τ=0.5 vox)",
            "self-int. faces", "Time (s)"]
    dev = {m: ("CPU" if m == "mesh2sdf" else args.device.upper()) for m in methods}

    def line(m, tag):
        a = summary["methods"][m][tag]
        return [LABEL[m], dev[m], f"{a['watertight']}/{a['meshes']}", fmt(a["cd"], 5), fmt(a["cd_l2"] * 1e5, 3),
                fmt(a["f1"]), fmt(a["anc"]), fmt(a["f1_sharp"]), fmt(a["f1_sharp_vox"]),
                f"{a['selfint_frac'] * 100:.4f} %", fmt(a["time_s"], 2)]

    def table(h, body):
        return "\n".join(["| " + " | ".join(h) + " |", "|" + "---|" * len(h)] + ["| " + " | ".join(b) + " |"
                                                                               for b in body])

    per = ["mesh", "method", "watertight", "faces", "CD", "CD-L2 ×1e5", "F1", "ANC", "F1-Sharp", "sharp F1 vox",
           "P / R vox", "self-int.", "time (s)"]
    body = [[r["mesh"], r["method"], fmt(r["watertight"] and r["edge_manifold"]), str(r["faces"]), fmt(r["cd"], 5),
             fmt(r["cd_l2"] * 1e5), fmt(r["f1"]), fmt(r["anc"]), fmt(r["f1_sharp"]), fmt(r["f1_sharp_vox"]),
             f"{fmt(r['precision_sharp_vox'])} / {fmt(r['recall_sharp_vox'])}", f"{r['selfint_frac'] * 100:.4f} %",
             fmt(r["time_s"], 2)] for r in rows]
    res = args.res[0] if isinstance(args.res, list) else args.res
    md = [f"# Remeshing at res {res}: envelope vs true surface (paper Tab. 1 form)", "",
          f"`python scripts/bench/remesh.py --meshes {' '.join(args.meshes)} --res {res} --methods "
          f"{' '.join(methods)} --points {args.points} --repeats {args.repeats}` on {device_name} "
          f"({args.threads} torch thread(s), a shared 2-core machine). Metrics: `topomesh.metrics` against the "
          f"input, GT bbox to [-1, 1], {args.points} samples per surface, F1 at τ = {args.tau}; sharp F1 "
          f"(τ = {args.tau_vox} voxel): `grid_sharp_f1` on edges ≥ 30°; self-int.: faces crossing another face "
          "(`self_intersection_fraction`). Time: best of the runs, remesh + extraction.", "",
          f"## All {len(set(r['mesh'] for r in rows))} shared meshes", "",
          table(head, [line(m, "all") for m in methods]), "",
          f"## The {len(closed)} closed (watertight) inputs: {', '.join(sorted(closed))}", "",
          table(head, [line(m, "closed") for m in methods]), "",
          "## Per mesh", "", table(per, body), ""]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(md))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--meshes", nargs="+", default=DEFAULT_MESHES, help="file names in --mesh-dir, or 'all'")
    ap.add_argument("--mesh-dir", type=Path, default=REPO.parent / "shared" / "meshes")
    ap.add_argument("--res", type=int, nargs="+", default=None, help="default: 256 (cpu), 512 1024 (cuda)")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--eps", type=float, default=DEFAULT_EPS)
    ap.add_argument("--methods", nargs="+", default=["envelope_linf", "true_linf", "mesh2sdf"],
                    help=f"any of {', '.join(METHODS)}, or 'all'")
    ap.add_argument("--l2", action="store_true", help="also run envelope_l2 and true_l2")
    ap.add_argument("--mesh2sdf-max-res", type=int, default=256, help="skip mesh2sdf above this resolution")
    ap.add_argument("--no-mesh2sdf", action="store_true")
    ap.add_argument("--points", type=int, default=100_000, help="surface samples per mesh for the metrics")
    ap.add_argument("--tau", type=float, default=MetricSettings().tau)
    ap.add_argument("--tau-vox", type=float, default=0.5, help="grid-scale sharp F1 tolerance in voxels")
    ap.add_argument("--repeats", type=int, default=1, help="runs of each of our methods (best time kept)")
    ap.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    ap.add_argument("--metrics-device", default=None, help="where the metrics run (default: --device)")
    ap.add_argument("--out", type=Path, default=REPO / "bench" / "results")
    ap.add_argument("--name", default=None, help="output file stem (default remesh_<device>)")
    ap.add_argument("--table", type=Path, default=None, help="write the Markdown table here")
    ap.add_argument("--dihedral", type=Path, default=None, help="write dihedral histograms of the sharp meshes here")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    if args.meshes == ["all"]:
        args.meshes = sorted(p.name for p in args.mesh_dir.iterdir() if p.suffix.lower() in {".stl", ".obj", ".ply"})
    methods = list(METHODS) if args.methods == ["all"] else list(args.methods)
    if args.l2:
        methods += [m for m in ("envelope_l2", "true_l2") if m not in methods]
    if args.no_mesh2sdf and "mesh2sdf" in methods:
        methods.remove("mesh2sdf")
    bad = [m for m in methods if m not in METHODS]
    if bad:
        ap.error(f"unknown methods {bad}; choose from {', '.join(METHODS)}")
    resolutions = args.res or ([512, 1024] if args.device.startswith("cuda") else [256])
    dev_name = torch.cuda.get_device_name(args.device) if args.device.startswith("cuda") else (
        platform.processor() or platform.machine())
    settings = MetricSettings(points=args.points, tau=args.tau)
    metrics_device = args.metrics_device or args.device
    args.out.mkdir(parents=True, exist_ok=True)
    stem = args.name or f"remesh_{args.device.replace(':', '')}"
    csv_path = args.out / f"{stem}.csv"
    csv_path.unlink(missing_ok=True)

    w0 = load_mesh(args.mesh_dir / args.meshes[0])
    for m in methods:  # warm-up: load / compile the warp modules
        if m != "mesh2sdf":
            run_ours(*w0, 32, m, args.eps, args.device, 1)

    rows, angles, closed, skipped = [], {}, set(), []
    for name in tqdm(args.meshes, desc="meshes"):
        v, f = load_mesh(args.mesh_dir / name)
        vt = torch.as_tensor(v, dtype=torch.float64, device=metrics_device)
        ft = torch.as_tensor(f, dtype=torch.long, device=metrics_device)
        if trimesh.Trimesh(v, f).is_watertight:
            closed.add(name)
        if name in SHARP_MESHES:
            angles[name] = {"input": length_weighted_angles(vt, ft, metrics_device)}
        for res in resolutions:
            for method in methods:
                if method == "mesh2sdf":
                    if res > args.mesh2sdf_max_res:
                        continue
                    ov, of, dt, voxel = run_mesh2sdf(v, f, res, padding_voxels(KAPPA * args.eps))
                    times, stats = {}, {}
                else:
                    try:
                        ov, of, dt, times, voxel, stats = run_ours(v, f, res, method, args.eps, args.device,
                                                                   args.repeats)
                    except RemeshMemoryError as exc:  # refused up front: record it, go on with the others
                        skipped.append({"mesh": name, "res": res, "method": method, "reason": str(exc)})
                        tqdm.write(f"{name} res {res} {method}: skipped: {exc}")
                        continue
                ov, of = ov.to(metrics_device), of.to(metrics_device)  # once, for the metrics and the angles
                row = {"res": res, "device": "cpu" if method == "mesh2sdf" else args.device,
                       **measure(name, method, vt, ft, ov, of, dt, voxel, settings, args.tau_vox, metrics_device),
                       **{f"t_{k}": times.get(k, 0.0) for k in STAGES},
                       "flipped": stats.get("flipped", 0), "crossings_midpoint": stats.get("crossings_midpoint", 0)}
                rows.append(row)
                append_row(csv_path, row)  # each row as it comes: a run cut short keeps what it measured
                if name in SHARP_MESHES and res == resolutions[0]:
                    angles[name][method] = length_weighted_angles(ov, of, metrics_device)
                tqdm.write(f"{name} res {res} {method}: {dt:.2f} s, CD-L2 {row['cd_l2'] * 1e5:.3f}e-5, "
                           f"sharp F1 {row['f1_sharp_vox']:.3f}, self-int {row['selfint_frac'] * 100:.4f} %, "
                           f"watertight {row['watertight']}")

    summary = {"device": args.device, "device_name": dev_name, "eps": args.eps, "res": resolutions,
               "points": args.points, "tau": args.tau, "tau_vox": args.tau_vox, "closed_meshes": sorted(closed),
               "skipped": skipped, **summarize([r for r in rows if r["res"] == resolutions[0]], methods, closed)}
    (args.out / f"{stem}_summary.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps(summary["targets"], indent=2))
    if args.table is not None:
        write_table(args.table, [r for r in rows if r["res"] == resolutions[0]], summary, methods, closed, args,
                    dev_name)
        print(f"wrote {args.table}")
    if args.dihedral is not None and angles:
        dihedral_plot(args.dihedral, angles, resolutions[0])
        print(f"wrote {args.dihedral}")
    print(f"wrote {csv_path}")


if __name__ == "__main__":
    main()
