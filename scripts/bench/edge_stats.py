"""Time the mesh checks of a remeshed mesh: ``mesh_ops.edge_stats`` (int64 edge keys, one 1-D sort) against
the row-wise ``torch.unique(pairs, dim=0)`` it replaced, on the true-surface remesh of a shared mesh.

    python scripts/bench/edge_stats.py                        # fandisk at 256^3 and 512^3, CPU
    python scripts/bench/edge_stats.py --res 1024 --device cuda

Prints faces, the best of ``--repeats`` times of both and their ratio, checks that both give the same
edges, counts and orientation flag, and writes ``bench/results/edge_stats_<device>.json``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch

from topomesh.geometry import mesh_ops
from topomesh.remesh.io import load_mesh
from topomesh.remesh.pipeline import remesh

REPO = Path(__file__).resolve().parents[2]


def rowwise_edge_stats(faces: torch.Tensor) -> mesh_ops.EdgeStats:
    """The baseline: ``edge_stats`` as it was, with two row-wise uniques."""
    directed = torch.cat((faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]))
    und, counts = torch.unique(directed.sort(dim=1).values, dim=0, return_counts=True)
    n_directed = torch.unique(directed, dim=0).shape[0]
    return mesh_ops.EdgeStats(und, counts, n_directed == directed.shape[0])


def best_time(fn, faces: torch.Tensor, repeats: int) -> tuple[float, mesh_ops.EdgeStats]:
    best, out = float("inf"), None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn(faces)
        if faces.is_cuda:
            torch.cuda.synchronize()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mesh", type=Path, default=REPO.parent / "shared" / "meshes" / "fandisk.obj")
    ap.add_argument("--res", type=int, nargs="+", default=[256, 512])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", type=Path, default=REPO / "bench" / "results")
    args = ap.parse_args(argv)
    v, f = load_mesh(args.mesh)
    rows = []
    for res in args.res:
        faces = remesh(v, f, res=res, device=args.device).dmc.to_mesh().faces.to(args.device)
        t_new, new = best_time(mesh_ops.edge_stats, faces, args.repeats)
        t_old, old = best_time(rowwise_edge_stats, faces, args.repeats)
        same = (torch.equal(new.edges, old.edges) and torch.equal(new.counts, old.counts)
                and new.consistent == old.consistent)
        if not same:
            raise SystemExit(f"res {res}: edge_stats disagrees with the row-wise baseline")
        rows.append({"mesh": args.mesh.name, "res": res, "faces": int(faces.shape[0]), "device": args.device,
                     "keyed_s": t_new, "rowwise_s": t_old, "speedup": t_old / t_new})
        print(f"{args.mesh.name} res {res}: {faces.shape[0]:,} faces, keyed {t_new:.3f} s, row-wise "
              f"{t_old:.3f} s, {t_old / t_new:.1f}x faster, same result")
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / f"edge_stats_{args.device.replace(':', '')}.json"
    path.write_text(json.dumps(rows, indent=2))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
