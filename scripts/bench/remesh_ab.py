"""Wall time of two remesher settings on the same meshes, interleaved (A B A B ...), best of N each.

    python scripts/bench/remesh_ab.py --meshes all --res 256 --repeats 3     # envelope vs true surface, L∞

On a shared machine the load changes from one minute to the next, so two settings timed one after
the other in separate runs can differ by 2x with identical work (an open input gives the same output
either way). Interleaving the runs and keeping each setting's best puts both under the same load.
Times are ``remesh`` plus extraction to a triangle mesh, after a warm-up at res 32; torch runs on
``--threads`` threads. Writes ``bench/results/<name>.csv`` and prints the per-mesh ratios B / A and
their geometric mean.
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import numpy as np
import torch

from topomesh.remesh.io import load_mesh
from topomesh.remesh.pipeline import remesh

REPO = Path(__file__).resolve().parents[2]


def one_run(v, f, res, device, surface, distance) -> float:
    t0 = time.perf_counter()
    r = remesh(v, f, res=res, device=device, surface=surface, distance=distance)
    r.dmc.to_mesh(world=True)
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    return time.perf_counter() - t0


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--meshes", nargs="+", default=["fandisk.obj"], help="file names in --mesh-dir, or 'all'")
    ap.add_argument("--mesh-dir", type=Path, default=REPO.parent / "shared" / "meshes")
    ap.add_argument("--res", type=int, default=256)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--distance", default="linf")
    ap.add_argument("--a", default="envelope", help="surface of setting A")
    ap.add_argument("--b", default="true", help="surface of setting B")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", type=Path, default=REPO / "bench" / "results")
    ap.add_argument("--name", default=None, help="output file stem (default remesh_ab_<device>_<res>)")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    if args.meshes == ["all"]:
        args.meshes = sorted(p.name for p in args.mesh_dir.iterdir() if p.suffix.lower() in {".stl", ".obj", ".ply"})
    w = load_mesh(args.mesh_dir / args.meshes[0])
    for s in (args.a, args.b):
        one_run(*w, 32, args.device, s, args.distance)
    rows = []
    for name in args.meshes:
        v, f = load_mesh(args.mesh_dir / name)
        ta, tb = [], []
        for _ in range(args.repeats):
            ta.append(one_run(v, f, args.res, args.device, args.a, args.distance))
            tb.append(one_run(v, f, args.res, args.device, args.b, args.distance))
        rows.append({"mesh": name, "res": args.res, "device": args.device, "distance": args.distance,
                     f"{args.a}_s": min(ta), f"{args.b}_s": min(tb), "ratio": min(tb) / min(ta),
                     f"{args.a}_all": " ".join(f"{t:.3f}" for t in ta),
                     f"{args.b}_all": " ".join(f"{t:.3f}" for t in tb)})
        print(f"{name}: {args.a} {min(ta):.2f} s, {args.b} {min(tb):.2f} s, ratio {min(tb) / min(ta):.3f}", flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    stem = args.name or f"remesh_ab_{args.device.replace(':', '')}_{args.res}"
    path = args.out / f"{stem}.csv"
    with path.open("w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=list(rows[0]))
        wr.writeheader()
        wr.writerows(rows)
    ratios = np.array([r["ratio"] for r in rows])
    print(f"geometric mean {args.b} / {args.a}: {float(np.exp(np.log(ratios).mean())):.3f}, max {ratios.max():.3f}")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
