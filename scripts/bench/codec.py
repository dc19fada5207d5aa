"""Benchmark of the .dmc codec against Draco (DracoPy), in one run.

    python scripts/bench/codec.py [--res 256 512] [--shapes torus] [--meshes spot.obj] [--out bench/results/codec]
                                  [--cache /tmp/dmc_grids] [--device cuda]

For each DMC grid (a band of an analytic shape through FlexiCubes, and real meshes from
../shared/meshes remeshed by topomesh.remesh when it is available) it measures, on the grid's mesh
(V vertices, F faces; raw = 12 V + 12 F bytes of float32 vertices and int32 faces, the paper's
baseline):

* ours: ``encode`` / ``decode`` at several offset bit depths, packed layout and lossless stage (zstd at
  level 3, the default, and at 1 and 19; the lossless stage with the warp kernels, the default
  engine, and with the numpy reference, ``engine="numpy"``, to show what the kernels gain; with
  ``--device cuda`` also dmc-zstd-cuda and dmc-zstd1-cuda: the torch engine with the grid on the GPU,
  decoding onto it, zstd on the host, against Draco on the same host's CPU), plus,
  for each Draco setting, the offset levels that match its max error (``offset_levels =
  ceil(sqrt(3) / (2 * draco_max_err))``: our Euclidean max error is ``sqrt(3) / (2 * levels)``
  voxels);
* Draco: ``DracoPy.encode(points, faces, quantization_bits=q, compression_level=cl)`` for q in {11, 14},
  cl in {7, 10}, and ``DracoPy.decode``;

with size, reduction ``1 - bytes / raw``, encode + decode time (best of ``--repeat``) and the vertex
error in voxels (Euclidean; Draco's decoded points are matched to the originals by nearest neighbour,
since Draco reorders vertices). The summary pairs each Draco setting with our smallest lossless file
whose max error is no larger, and prints the size and speed ratios, our encode and decode times
against Draco's, the numpy reference's time for the same file, and the floor that zstd alone sets
(compressing and decompressing the same raw streams at the same level). ``decode`` gives a DMCGrid;
the time to turn it into a mesh (``to_mesh``, DMC connectivity) is reported separately. The warp
kernels are compiled (or loaded from warp's cache) by a warm-up run before any timing.
Writes ``<out>.csv`` and ``<out>.md``.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import time
from pathlib import Path

import numpy as np
import torch
from scipy.spatial import cKDTree

from topomesh.codec import container, decode, encode
from topomesh.geometry import shapes
from topomesh.geometry.dmc_grid import DMCGrid, dmc_grid_from_mesh
from topomesh.geometry.flexicubes import flexicubes
from topomesh.geometry.grid import SparseGrid

REPO = Path(__file__).resolve().parents[2]
MESHES = Path(os.environ.get("TOPOMESH_MESHES", REPO.parent / "shared" / "meshes"))
BITS = (2, 4, 6, 8, 10)
DRACO = ((11, 7), (11, 10), (14, 7), (14, 10))


def shape_grid(name: str, res: int) -> DMCGrid:
    sdf = shapes.SHAPES[name]
    g = SparseGrid.from_coords(shapes.band_coords(sdf, res), res)
    return dmc_grid_from_mesh(flexicubes(g, shapes.sample_corners(g, sdf)), origin=(-1.0,) * 3, voxel_size=2.0 / res)


def remeshed_grid(path: Path, res: int, device: str = "cpu") -> DMCGrid | None:
    try:
        from topomesh.remesh.io import load_mesh
        from topomesh.remesh.pipeline import remesh
    except ImportError as exc:
        print(f"skipping {path.name}: topomesh.remesh not available ({exc})")
        return None
    verts, faces = load_mesh(path)
    g = remesh(verts, faces, res, device=device).dmc
    return DMCGrid(g.res, g.coords.cpu(), g.corner_occ.cpu(), g.verts.cpu(), g.split_bits.cpu(), g.origin, g.voxel_size)


def cached(make, path: Path | None) -> DMCGrid | None:
    """``make()``, stored to / loaded from ``path`` (.npz) when given (remeshing at 1024 on a CPU takes minutes)."""
    if path is not None and not path.exists() and path.with_suffix(".dmc").exists():
        return decode(path.with_suffix(".dmc").read_bytes())  # a grid carried as a file (16 offset bits: 1.5e-5 voxel)
    if path is not None and path.exists():
        z = np.load(path)
        fields = (torch.from_numpy(z[k]) for k in ("coords", "corner_occ", "verts", "split_bits"))
        return DMCGrid(int(z["res"]), *fields, tuple(float(x) for x in z["origin"]), float(z["voxel_size"]))
    grid = make()
    if path is not None and grid is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(path, res=grid.res, coords=grid.coords.numpy(), corner_occ=grid.corner_occ.numpy(),
                 verts=grid.verts.numpy(), split_bits=grid.split_bits.numpy(), origin=np.array(grid.origin),
                 voxel_size=grid.voxel_size)
    return grid


def zstd_floor(data: bytes, level: int | None, repeat: int) -> float:
    """Seconds that zstd alone takes to compress and decompress the raw streams of ``data``."""
    header, streams, pos = container.read_header(data)
    raw = []
    for st in streams:
        raw.append(container.decompress(bytes(data[pos:pos + st.stored_size]), st.raw_size, header.compressor,
                                        st.name))
        pos += st.stored_size
    jobs = [(r, header.compressor, level) for r in raw]
    comp, stored = best_time(lambda: container.map_streams(container.compress, jobs, sum(map(len, raw))), repeat)
    back = [(b, len(r), header.compressor, "") for b, r in zip(stored, raw, strict=True)]
    dec, _ = best_time(lambda: container.map_streams(container.decompress, back, sum(map(len, raw))), repeat)
    return comp + dec


def best_time(fn, repeat: int):
    best, out = float("inf"), None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def errors(ref: np.ndarray, got: np.ndarray) -> tuple[float, float]:
    d = np.linalg.norm(ref - got, axis=1)
    return float(d.max()), float(d.mean())


CODECS = (  # name, lossless_stage, zstd level, engine
    ("packed", False, None, "numpy"),
    ("zstd", True, None, "warp"),
    ("zstd-numpy", True, None, "numpy"),
    ("zstd1", True, 1, "warp"),
    ("zstd19", True, 19, "warp"),
)
CUDA_CODECS = (  # the torch engine with the grid on the GPU and decoding onto it; zstd on the host
    ("zstd-cuda", True, None, "torch"),
    ("zstd1-cuda", True, 1, "torch"),
)


def codecs(device: str, only: list[str] | None = None) -> tuple:
    """What runs here: the CPU codecs (the warp ones where warp can compile CPU kernels), and with a
    CUDA device the GPU ones; ``only``: those names alone."""
    from topomesh.utils.warp_setup import warp_cpu_available

    cpu = tuple(c for c in CODECS if c[3] != "warp" or warp_cpu_available())
    return tuple(c for c in cpu + (CUDA_CODECS if device == "cuda" else ()) if not only or c[0] in only)


def on_device(grid: DMCGrid, device: str) -> DMCGrid:
    return DMCGrid(grid.res, grid.coords.to(device), grid.corner_occ.to(device), grid.verts.to(device),
                   grid.split_bits.to(device), grid.origin, grid.voxel_size)


def synced(fn):
    """``fn`` timed to the end of its GPU work."""
    def run():
        out = fn()
        if torch.cuda.is_available():
            torch.cuda.synchronize()
        return out
    return run


def bench_grid(label: str, grid: DMCGrid, repeat: int, bits_list, device: str = "cpu",
               only: list[str] | None = None) -> list[dict]:
    import DracoPy

    mesh = grid.to_mesh()  # grid units: errors come out in voxels
    verts = mesh.verts.double().numpy()
    faces = mesh.faces.numpy()
    nv, nf = verts.shape[0], faces.shape[0]
    raw = 12 * nv + 12 * nf
    base = dict(dataset=label, res=grid.res, voxels=grid.num_voxels, V=nv, F=nf, raw_bytes=raw)
    rows = []

    def add(codec, config, size, enc, dec, max_err, mean_err, extra=None, floor=None):
        rows.append(dict(base, codec=codec, config=config, bytes=size, reduction=1 - size / raw, enc_s=enc, dec_s=dec,
                         total_s=enc + dec, max_err_vox=max_err, mean_err_vox=mean_err, to_mesh_s=extra,
                         zstd_floor_s=floor))

    t_mesh, _ = best_time(grid.to_mesh, 1)
    pts, fcs = verts.astype(np.float32), faces.astype(np.int32)
    draco_err = []
    for q, cl in DRACO:
        enc, data = best_time(lambda q=q, cl=cl: DracoPy.encode(pts, fcs, quantization_bits=q, compression_level=cl),
                              repeat)
        dec, out = best_time(lambda d=data: DracoPy.decode(d), repeat)
        dist, _ = cKDTree(np.asarray(out.points, dtype=np.float64)).query(verts)
        add("draco", f"q={q},cl={cl}", len(data), enc, dec, float(dist.max()), float(dist.mean()))
        draco_err.append(float(dist.max()))
    configs = [(f"bits={b}", {"offset_bits": b}) for b in bits_list]
    for e in sorted(set(draco_err)):
        levels = min(1 << 16, max(2, math.ceil(math.sqrt(3) / (2 * e))))
        configs.append((f"levels={levels}", {"offset_levels": levels}))
    for name, stage, level, engine in codecs(device, only):
        dev = "cuda" if name.endswith("-cuda") else "cpu"
        src = on_device(grid, dev)
        for config, kw in configs:
            enc, data = best_time(synced(lambda g=src, kw=kw, s=stage, lv=level, e=engine: encode(
                g, lossless_stage=s, level=lv, engine=e, **kw)), repeat)
            dec, back = best_time(synced(lambda d=data, e=engine, dv=dev: decode(d, device=dv, engine=e)), repeat)
            got = back.to_mesh().verts.double().cpu().numpy()  # same vertex order (voxel-key order)
            floor = zstd_floor(data, level, repeat) if stage else None
            add(f"dmc-{name}", config, len(data), enc, dec, *errors(verts, got), t_mesh, floor)
    return rows


def matched(rows: list[dict]) -> list[dict]:
    """Each Draco row with our smallest lossless file at no larger max error (warp kernels, zstd at
    levels 3 and 1, and the packed layout), with the numpy reference's time for the same file."""
    out = []
    for d in (r for r in rows if r["codec"] == "draco"):
        for codec in ("dmc-zstd", "dmc-zstd1", "dmc-zstd-cuda", "dmc-zstd1-cuda", "dmc-packed"):
            ours = [r for r in rows if r["dataset"] == d["dataset"] and r["res"] == d["res"] and r["codec"] == codec
                    and r["max_err_vox"] <= d["max_err_vox"]]
            if not ours:
                continue
            o = min(ours, key=lambda r: r["bytes"])
            ref = [r for r in rows if r["dataset"] == d["dataset"] and r["res"] == d["res"]
                   and r["codec"] == "dmc-zstd-numpy" and r["config"] == o["config"]]
            out.append(dict(dataset=d["dataset"], res=d["res"], voxels=d["voxels"], draco=d["config"],
                            draco_bytes=d["bytes"], draco_max_err=d["max_err_vox"], draco_enc_ms=1e3 * d["enc_s"],
                            draco_dec_ms=1e3 * d["dec_s"], draco_ms=1e3 * d["total_s"], ours=f"{codec} {o['config']}",
                            ours_bytes=o["bytes"], ours_max_err=o["max_err_vox"], ours_enc_ms=1e3 * o["enc_s"],
                            ours_dec_ms=1e3 * o["dec_s"], ours_ms=1e3 * o["total_s"],
                            size_ratio=d["bytes"] / o["bytes"], speed_ratio=d["total_s"] / o["total_s"],
                            numpy_ms=1e3 * ref[0]["total_s"] if ref and codec == "dmc-zstd" else None,
                            zstd_floor_ms=1e3 * o["zstd_floor_s"] if o["zstd_floor_s"] is not None else None))
    return out


def fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return "" if v is None else str(v)


def table(rows: list[dict], cols: list[str]) -> str:
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(fmt(r[c]) for c in cols) + " |" for r in rows]
    return "\n".join(lines)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--res", type=int, nargs="+", default=[256, 512])
    ap.add_argument("--shapes", nargs="*", default=["torus"], choices=sorted(shapes.SHAPES))
    ap.add_argument("--meshes", nargs="*", default=["spot.obj"], help="files in ../shared/meshes to remesh")
    ap.add_argument("--bits", type=int, nargs="+", default=list(BITS))
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", default=str(REPO / "bench" / "results" / "codec"))
    ap.add_argument("--note", default="", help="context for the .md (machine, load)")
    ap.add_argument("--cache", default=None, help="folder to keep the built grids in (.npz), for reruns")
    ap.add_argument("--device", default="cpu", choices=["cpu", "cuda"],
                    help="cuda: also time the torch engine on the GPU (grid there, decoded onto it), and remesh there")
    ap.add_argument("--codecs", nargs="*", default=None,
                    help=f"only these of ours: {[c[0] for c in CODECS + CUDA_CODECS]} (default: all that run here)")
    args = ap.parse_args(argv)
    torch.set_num_threads(max(1, torch.get_num_threads()))
    cache = Path(args.cache) if args.cache else None
    t = time.perf_counter()
    warm = shape_grid("torus", 16)
    decode(encode(warm, 4))  # compiles (or loads) the warp kernels before anything is timed
    if args.device == "cuda":
        decode(encode(on_device(warm, "cuda"), 4), device="cuda")  # CUDA context and kernels
    print(f"warm-up (warp kernel compile / load): {time.perf_counter() - t:.1f} s", flush=True)
    rows = []
    for res in args.res:
        jobs = [(f"{s} (band)", f"{s}_{res}", lambda s=s, r=res: shape_grid(s, r)) for s in args.shapes]
        jobs += [(f"{m} (remeshed)", f"{Path(m).stem}_{res}",
                  lambda m=m, r=res: remeshed_grid(MESHES / m, r, args.device))
                 for m in args.meshes if (MESHES / m).exists()
                 or (cache and any((cache / f"{Path(m).stem}_{res}{x}").exists() for x in (".npz", ".dmc")))]
        for label, key, make in jobs:
            t = time.perf_counter()
            grid = cached(make, cache / f"{key}.npz" if cache else None)
            if grid is None:
                continue
            print(f"{label} @ {res}: {grid.num_voxels} voxels (built in {time.perf_counter() - t:.1f} s)", flush=True)
            rows += bench_grid(label, grid, args.repeat, args.bits, args.device, args.codecs)
    cols = ["dataset", "res", "V", "codec", "config", "bytes", "reduction", "total_s", "enc_s", "dec_s", "max_err_vox",
            "mean_err_vox"]
    pairs = matched(rows)
    pcols = ["dataset", "res", "voxels", "draco", "draco_bytes", "draco_max_err", "draco_enc_ms", "draco_dec_ms",
             "draco_ms", "ours", "ours_bytes", "ours_max_err", "ours_enc_ms", "ours_dec_ms", "ours_ms", "size_ratio",
             "speed_ratio", "numpy_ms", "zstd_floor_ms"]
    print(table(rows, cols))
    print("\nMatched error (Draco vs our smallest lossless-stage file with max error <= Draco's):")
    print(table(pairs, pcols))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out.with_suffix(".csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    note = ("Times in ms (matched error) or seconds (all runs) on this machine's CPU, best of "
            f"{args.repeat} runs; errors in voxels; raw = 12 V + 12 F bytes. dec_s decodes to a DMCGrid; to_mesh_s "
            "(CSV) is the extra DMC connectivity step to a mesh. dmc-zstd, dmc-zstd1, dmc-zstd19: the warp kernels "
            "(compiled before timing by a warm-up run, so compile time is excluded) and zstd at level 3, 1, 19; "
            "dmc-zstd-numpy: the numpy reference writing the same bytes; numpy_ms in the matched-error table is "
            "its time for the chosen file; zstd_floor_ms: zstd alone compressing and decompressing the same "
            "streams (what no layout work can go below). " + args.note)
    out.with_suffix(".md").write_text(f"# DMC codec vs Draco\n\n{note}\n\n## Matched error\n\n{table(pairs, pcols)}\n\n"
                                      f"## All runs\n\n{table(rows, cols)}\n")
    print(f"\nwrote {out.with_suffix('.csv')} and {out.with_suffix('.md')}")


if __name__ == "__main__":
    main()
