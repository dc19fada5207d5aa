"""Benchmark the hole closing of decoded meshes (``topomesh.pretrained.closing``): the shipped Topo-VAE
decodes each mesh once, and three meshes are scored against the remeshed input (the ground truth that
``eval.py`` uses): the decoder's own mesh (open where its pruning dropped a cell of a crossing edge), the
mesh closed by the earlier flood-fill rule (the baseline), by the six-ray vote with the added vertices
at FlexiCubes' default placement (``vote_midpoints``), and by the vote with them relaxed (``vote``, the
default of ``close_decoded``).

    python scripts/bench/closing.py                            # the shared meshes at 128^3, one CPU thread
    python scripts/bench/closing.py --res 64 --meshes fandisk.obj spot.obj

Per mesh and variant: F1, F1-Sharp, ANC, CD, the area against the ground truth's, watertightness and
the closing time. Prints the means and the ratios of the vote's to the baseline's; writes
``bench/results/<name>.csv`` (one row per mesh and variant) and ``<name>_summary.json``, and with
``--renders`` a picture of GT and every variant for each mesh.
"""

from __future__ import annotations

import argparse
import csv
import json
import platform
import statistics
import time
from pathlib import Path

import torch
import trimesh
from tqdm import tqdm

from topomesh.data.collate import collate_meshes
from topomesh.metrics import MetricSettings, evaluate
from topomesh.pretrained.closing import close_decoded
from topomesh.pretrained.reconstruct import prepare_input
from topomesh.pretrained.weights import load_autoencoder
from topomesh.remesh.io import MESH_SUFFIXES

ROOT = Path(__file__).resolve().parents[2]
CLOSINGS = {"flood": {"rule": "flood", "relax": 0}, "vote_midpoints": {"rule": "vote", "relax": 0},
            "vote": {"rule": "vote"}}  # the last: the defaults
VARIANTS = ("decoder", *CLOSINGS)
METRICS = ("f1", "f1_sharp", "anc", "cd")


def area(verts: torch.Tensor, faces: torch.Tensor) -> float:
    return float(trimesh.Trimesh(verts.numpy(), faces.numpy(), process=False).area)


def scored(verts: torch.Tensor, faces: torch.Tensor, gt, gt_area: float, settings: MetricSettings) -> dict:
    m = evaluate(verts.double(), faces, gt.verts.double(), gt.faces, settings)
    mesh = trimesh.Trimesh(verts.numpy(), faces.numpy(), process=False)
    return {**{k: float(m[k]) for k in METRICS}, "area_ratio": mesh.area / gt_area, "watertight": mesh.is_watertight}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mesh-dir", default=str(ROOT.parent / "shared" / "meshes"))
    ap.add_argument("--meshes", nargs="*", default=None, help="file names in --mesh-dir (default: every mesh)")
    ap.add_argument("--res", type=int, default=128)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--name", default=None, help="results name (default closing_<device>_<res>)")
    ap.add_argument("--renders", default=None, help="write renders of GT and every variant here (PNG)")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    folder = Path(a.mesh_dir)
    if not folder.is_dir():
        raise SystemExit(f"closing bench: mesh folder not found: {folder} (pass --mesh-dir)")
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in MESH_SUFFIXES) if not a.meshes else \
        [folder / m for m in a.meshes]
    missing = [str(p) for p in files if not p.is_file()]
    if missing or not files:
        raise SystemExit(f"closing bench: no such mesh: {missing or folder}")
    model, info = load_autoencoder(None, a.device)
    model.eval()
    settings = MetricSettings(**info.metrics)
    rows, pictures = [], []
    for path in tqdm(files, desc=f"closing at {a.res}^3", unit="mesh"):
        sample, _ = prepare_input(path, info, a.res, a.device)
        batch = collate_meshes([sample]).to(a.device)
        with torch.no_grad():
            out = model(batch.points, batch.normals, batch.batch, sample=False, training_mesh=False, res=a.res)
        shape = out.decoded.shapes[0]
        gt = sample.gt.to_mesh()  # grid units, as eval.py scores
        gt_area = area(gt.verts, gt.faces)
        meshes = {"decoder": (shape.mesh.verts.detach().cpu(), shape.mesh.faces.cpu())}
        seconds = {"decoder": 0.0}
        for v, kw in CLOSINGS.items():
            t0 = time.perf_counter()
            record, _ = close_decoded(shape.grid, shape.occ, shape.mesh, **kw)
            seconds[v] = time.perf_counter() - t0
            m = record.to("cpu").to_mesh()
            meshes[v] = (m.verts, m.faces)
        for v in VARIANTS:
            rows.append({"mesh": path.name, "variant": v, "open_edges": int(shape.mesh.topology.num_open_edges),
                         "seconds": seconds[v], **scored(*meshes[v], gt, gt_area, settings)})
        if a.renders:
            pictures.append((gt.verts, gt.faces, *(meshes[v] for v in VARIANTS)))
    name = a.name or f"closing_{a.device.split(':')[0]}_{a.res}"
    out_dir = ROOT / "bench" / "results"
    out_dir.mkdir(parents=True, exist_ok=True)
    with open(out_dir / f"{name}.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    keys = (*METRICS, "area_ratio", "seconds")
    means = {v: {k: statistics.mean(r[k] for r in rows if r["variant"] == v) for k in keys} for v in VARIANTS}
    for v in VARIANTS:
        means[v]["watertight"] = sum(r["watertight"] for r in rows if r["variant"] == v)
    ratio = {k: means["vote"][k] / means["flood"][k] for k in keys if means["flood"][k]}
    summary = {"res": a.res, "device": a.device, "meshes": len(files), "means": means, "vote_over_flood": ratio,
               "host": platform.node(), "torch": torch.__version__}
    (out_dir / f"{name}_summary.json").write_text(json.dumps(summary, indent=2))
    print(f"{len(files)} meshes at {a.res}^3 on {a.device}: mean F1 / F1-Sharp / ANC / CD, area vs GT, watertight")
    for v in VARIANTS:
        m = means[v]
        print(f"  {v:14s} {m['f1']:.3f} / {m['f1_sharp']:.3f} / {m['anc']:.3f} / {m['cd']:.4f}  "
              f"area {m['area_ratio']:.2f}  watertight {m['watertight']}/{len(files)}  closing {m['seconds']:.2f} s")
    print("  vote / flood: " + ", ".join(f"{k} {v:.3f}" for k, v in ratio.items()))
    if a.renders:
        write_renders(pictures, Path(a.renders))
        print(f"wrote {a.renders}")


def write_renders(pictures: list, out: Path, size: int = 160) -> None:
    """One row per mesh: GT, then every variant (back faces blue-tinted, as in every report)."""
    from topomesh.render import png_bytes
    from topomesh.render.camera import frame_mesh
    from topomesh.render.image import render_mesh, side_by_side

    rows = []
    for gv, gf, *preds in pictures:
        cam = frame_mesh(gv, width=size, height=size)
        rows.append(side_by_side([render_mesh(v, f, cam).image for v, f in ((gv, gf), *preds)]))
    grid = torch.cat(rows)  # every row: the same number of square images
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_bytes(png_bytes(grid))


if __name__ == "__main__":
    main()
