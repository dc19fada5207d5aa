"""How much a Topo-VAE's reconstruction depends on the pose of its input: each mesh is reconstructed as it
lies and turned by a fixed rotation (default 17, 23 and 11 degrees about x, y and z), and both are scored
as ``eval.py`` scores them (the decoder's own mesh against the remeshed input, at ``--res``).

    python scripts/pose_sensitivity.py                                   # shipped weights, shared meshes, 128^3
    python scripts/pose_sensitivity.py --weights a.pt b.pt --procedural 12 --res 64

Most real CAD files have their flat faces on the axis planes. A model trained only on turned parts (the
corpus' procedural parts are turned by up to 30 degrees) scores them much lower as they lie than turned.
``--procedural N`` adds N procedural parts as built (axis-aligned; seed ``--seed``, not the corpus'
seeds). Prints per-mesh F1 and the means for every weights file and pose; ``--out`` writes the rows and
means as JSON.
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
from pathlib import Path

import torch
from tqdm import tqdm

from topomesh.metrics import MetricSettings, evaluate
from topomesh.pretrained.reconstruct import reconstruct
from topomesh.pretrained.weights import load_autoencoder
from topomesh.remesh.io import MESH_SUFFIXES

ROOT = Path(__file__).resolve().parents[1]
KEYS = ("f1", "f1_sharp", "anc", "cd")


def score(path: Path, model, info, res: int, turn=None) -> dict:
    """``eval.py``'s scores of one reconstruction (turned by ``turn`` degrees, as ``topomesh-reconstruct
    --turn`` does): the decoder's open mesh against the remeshed input, both on the (turned) grid."""
    r = reconstruct(path, model, info, res=res, close=False, turn=turn)
    pred, gt = r.dmc.to_mesh(world=True), r.remeshed.to_mesh(world=True)
    m = evaluate(pred.verts.double().cpu(), pred.faces.cpu(), gt.verts.double().cpu(), gt.faces.cpu(),
                 MetricSettings(**info.metrics))
    return {k: float(m[k]) for k in KEYS}


def mean(rows: list[dict], key: str) -> float:
    vals = [r[key] for r in rows if not math.isnan(r[key])]
    return sum(vals) / len(vals) if vals else math.nan


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--weights", nargs="+", default=[None], help="weights files (default: the shipped one)")
    ap.add_argument("--mesh-dir", default=str(ROOT.parent / "shared" / "meshes"))
    ap.add_argument("--meshes", nargs="*", default=None, help="file names in --mesh-dir (default: every mesh)")
    ap.add_argument("--procedural", type=int, default=0, help="also N procedural parts as built (axis-aligned)")
    ap.add_argument("--seed", type=int, default=99, help="the procedural parts' seed")
    ap.add_argument("--res", type=int, default=128)
    ap.add_argument("--turn", type=float, nargs=3, default=(17.0, 23.0, 11.0), metavar=("X", "Y", "Z"))
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", default=None, help="write the rows and means here (JSON)")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    folder = Path(a.mesh_dir)
    if a.meshes is None and a.procedural == 0 and not folder.is_dir():
        raise SystemExit(f"pose_sensitivity: mesh folder not found: {folder} (pass --mesh-dir or --procedural)")
    files = [folder / m for m in a.meshes] if a.meshes else \
        sorted(p for p in folder.iterdir() if p.suffix.lower() in MESH_SUFFIXES) if folder.is_dir() else []
    missing = [str(p) for p in files if not p.is_file()]
    if missing:
        raise SystemExit(f"pose_sensitivity: no such mesh: {missing}")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        if a.procedural:
            from topomesh.data.procedural import cad_shape, write_obj

            for i in range(a.procedural):
                name, v, f = cad_shape(i, seed=a.seed, rotation=0.0)
                write_obj(tmp / f"{name}.obj", v, f)
                files.append(tmp / f"{name}.obj")
        if not files:
            raise SystemExit("pose_sensitivity: no meshes to score")
        results = []
        for w in a.weights:
            model, info = load_autoencoder(w)
            rows = []
            for p in tqdm(files, desc=f"{Path(w).name if w else 'shipped'} at {a.res}^3", unit="mesh"):
                rows.append({"mesh": p.name, "as_lying": score(p, model, info, a.res),
                             "turned": score(p, model, info, a.res, a.turn)})
            means = {pose: {k: mean([r[pose] for r in rows], k) for k in KEYS} for pose in ("as_lying", "turned")}
            results.append({"weights": str(w or "shipped"), "rows": rows, "means": means})
    print(f"\nF1 at {a.res}^3 as the mesh lies / turned by {tuple(a.turn)} degrees")
    print(f"{'mesh':28s}" + "".join(f"{Path(r['weights']).name[:22]:>24s}" for r in results))
    for i, p in enumerate(files):
        print(f"{p.name[:28]:28s}" + "".join(
            f"{r['rows'][i]['as_lying']['f1']:>12.3f}{r['rows'][i]['turned']['f1']:>12.3f}" for r in results))
    for k in KEYS:
        print(f"{'mean ' + k:28s}" + "".join(
            f"{r['means']['as_lying'][k]:>12.3f}{r['means']['turned'][k]:>12.3f}" for r in results))
    if a.out:
        Path(a.out).write_text(json.dumps({"res": a.res, "turn_degrees": list(a.turn), "results": results}, indent=1))


if __name__ == "__main__":
    main()
