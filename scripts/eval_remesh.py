"""The paper's remeshing table (Tab. 1): CD, F1, ANC against the input, time and size, per method.

    python scripts/eval_remesh.py MESH_DIR --out docs/eval_remesh --res 128 [--methods linf l2 mesh2sdf]

Methods: ``linf`` and ``l2`` are Topo-Remesh (topomesh.remesh.pipeline.remesh) with the L-infinity
(sharp) and L2 (rounded) envelopes, as in the paper (``surface="envelope"``); ``linf_true`` and
``l2_true`` its true-surface output (``surface="true"``, the remesher's default; docs/remesh.md);
``mesh2sdf`` is ``mesh2sdf.compute(v, f, size=res, fix=True,
level=2/res, return_mesh=True)`` on the mesh scaled into [-0.9, 0.9]^3 (its documented recipe; pip
install mesh2sdf). All run on the CPU here; the time is wall clock per mesh (remesh + extraction to a
triangle mesh), after one warm-up remesh so that warp's kernel compilation is not counted.

Metrics: topomesh.metrics.evaluate of the output against the input mesh (GT bounding box in [-1, 1],
defaults of docs/metrics.md). Sizes: the output as binary PLY (every method), and the ``.dmc`` file of
topomesh.codec for linf / l2 when the codec is importable. Writes OUT/remesh_table.md, OUT/remesh.csv,
OUT/bars.png, OUT/dihedral.png and OUT/renders/<mesh>.png (input | linf | l2 | mesh2sdf).
"""

from __future__ import annotations

import argparse
import csv
import io
import math
import sys
import time
import traceback
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from topomesh.metrics import MetricSettings, edge_angles, evaluate, gt_bbox_transform
from topomesh.remesh.io import MESH_SUFFIXES
from topomesh.render import png_bytes
from topomesh.report import bar_chart, dihedral_histograms, fmt, load_mesh, markdown_table, nanmean, render_pair

METHODS = ("linf", "l2", "linf_true", "l2_true", "mesh2sdf")
DEVICE = {"linf": "CPU (warp)", "l2": "CPU (warp)", "linf_true": "CPU (warp)", "l2_true": "CPU (warp)",
          "mesh2sdf": "CPU"}


def remesh_topomesh(v: torch.Tensor, f: torch.Tensor, res: int, distance: str, surface: str = "envelope"):
    """(verts, faces, .dmc bytes or None) of Topo-Remesh, in the input's coordinates."""
    from topomesh.remesh.pipeline import remesh

    r = remesh(v, f, res=res, distance=distance, device="cpu", surface=surface)
    m = r.dmc.to_mesh(world=True)
    try:
        from topomesh.codec.dmc_file import encode
    except ImportError:
        blob = None
    else:
        blob = encode(r.dmc)
    return m.verts, m.faces, blob


def remesh_mesh2sdf(v: torch.Tensor, f: torch.Tensor, res: int):
    """(verts, faces, None) of mesh2sdf's fixed mesh, mapped back to the input's coordinates."""
    import mesh2sdf

    c, k = gt_bbox_transform(v, f)
    k = 0.9 * k  # into [-0.9, 0.9]: room for the level-2/res shell inside mesh2sdf's [-1, 1] grid
    vn = ((v - c) * k).numpy().astype(np.float64)
    _, mesh = mesh2sdf.compute(vn, f.numpy(), size=res, fix=True, level=2.0 / res, return_mesh=True)
    ov = torch.as_tensor(np.asarray(mesh.vertices), dtype=torch.float64) / k + c
    return ov, torch.as_tensor(np.asarray(mesh.faces), dtype=torch.long), None


def git_commit() -> str:
    import subprocess

    here = Path(__file__).resolve().parent
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True,
                              cwd=here).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "src"], capture_output=True, text=True,
                               check=True, cwd=here).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return f"{head} + uncommitted changes under src/" if dirty else head


def ply_size(v: torch.Tensor, f: torch.Tensor) -> int:
    """Bytes of the mesh as binary PLY (float32 xyz, uint8 count + int32 indices per face)."""
    import trimesh

    buf = io.BytesIO()
    trimesh.Trimesh(v.numpy(), f.numpy(), process=False).export(buf, file_type="ply")
    return len(buf.getvalue())


def run(mesh_dir: Path, out: Path, res: int, methods: list[str], settings: MetricSettings, render_size: int,
        limit: int | None) -> None:
    files = sorted(p for p in mesh_dir.iterdir() if p.suffix.lower() in MESH_SUFFIXES)[:limit]
    if not files:
        raise SystemExit(f"no mesh ({', '.join(MESH_SUFFIXES)}) in {mesh_dir}")
    out.mkdir(parents=True, exist_ok=True)
    (out / "renders").mkdir(exist_ok=True)
    fns = {"linf": lambda v, f: remesh_topomesh(v, f, res, "linf"),
           "l2": lambda v, f: remesh_topomesh(v, f, res, "l2"),
           "linf_true": lambda v, f: remesh_topomesh(v, f, res, "linf", "true"),
           "l2_true": lambda v, f: remesh_topomesh(v, f, res, "l2", "true"),
           "mesh2sdf": lambda v, f: remesh_mesh2sdf(v, f, res)}
    # warm-up: compile warp kernels once, outside the timings
    import trimesh

    box = trimesh.creation.box()
    for m in methods:
        fns[m](torch.tensor(box.vertices), torch.tensor(box.faces))

    rows: list[dict] = []
    per_mesh: dict[str, dict[str, dict]] = {}
    angles, names = [], []
    for path in tqdm(files, desc=f"remesh res {res}", unit="mesh"):
        v, f = load_mesh(path)
        stem = path.stem
        names.append(stem)
        ang = {"input": edge_angles(v, f).angles.numpy()}
        outs = []
        per_mesh[stem] = {}
        for m in methods:
            row = {"mesh": stem, "method": m, "res": res, "faces_in": int(f.shape[0])}
            try:
                t0 = time.perf_counter()
                ov, of, blob = fns[m](v, f)
                row["seconds"] = time.perf_counter() - t0
                met = evaluate(ov.double(), of.long(), v, f, settings)
                row.update({k: met[k] for k in ("cd", "cd_l2", "f1", "anc", "f1_sharp")})
                row.update(faces_out=int(of.shape[0]), ply_kb=ply_size(ov.double(), of) / 1024,
                           dmc_kb=(len(blob) / 1024) if blob is not None else math.nan, error="")
                ang[m] = edge_angles(ov, of).angles.numpy()
                outs.append((ov, of))
            except Exception as e:  # a failed method on one mesh is a table entry, not the end of the run
                row.update(seconds=math.nan, cd=math.nan, cd_l2=math.nan, f1=math.nan, anc=math.nan,
                           f1_sharp=math.nan, faces_out=0, ply_kb=math.nan, dmc_kb=math.nan,
                           error=f"{type(e).__name__}: {e}".splitlines()[0][:200])
                traceback.print_exc(limit=2, file=sys.stderr)
                outs.append(None)
            rows.append(row)
            per_mesh[stem][m] = row
        angles.append(ang)
        c, k = gt_bbox_transform(v, f)
        shown = [((o[0].double() - c) * k, o[1]) if o is not None else (v[:0], f[:0]) for o in outs]
        img = render_pair(((v - c) * k, f), shown, render_size)
        (out / "renders" / f"{stem}.png").write_bytes(png_bytes(img))

    keys = list(rows[0])
    with (out / "remesh.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if isinstance(x, float) and math.isnan(x) else x) for k, x in r.items()})

    series = {m: [per_mesh[n][m] for n in names] for m in methods}
    bar_chart(out / "bars.png", names, {m: [{k: (None if isinstance(x, float) and math.isnan(x) else x)
                                              for k, x in r.items()} for r in rs] for m, rs in series.items()},
              keys=(("cd", "CD"), ("f1", "F1"), ("anc", "ANC"), ("seconds", "time (s)")),
              title=f"Remeshing at res {res} vs the input")
    dihedral_histograms(out / "dihedral.png", names, angles, settings.sharp_angle,
                        title="Angle between adjacent face normals: input vs remeshed")

    def mean(m, k):
        return nanmean(r[k] for r in series[m])

    summary = [[m, DEVICE[m], f"{sum(not r['error'] for r in series[m])}/{len(names)}", mean(m, "cd"),
                mean(m, "cd_l2") * 1e5, mean(m, "f1"), mean(m, "anc"), mean(m, "f1_sharp"), mean(m, "seconds"),
                mean(m, "ply_kb"), mean(m, "dmc_kb")] for m in methods]
    s = settings.to_dict()
    low = [r["mesh"] for r in series[methods[0]] if not r["f1"] >= 0.9]
    md = [
        f"# Remeshing table at res {res} (paper Tab. 1 protocol, small scale)", "",
        f"Meshes: the {len(names)} files of `{mesh_dir.name}/` (defects and licences: its MANIFEST.md). "
        f"Generated by `python scripts/eval_remesh.py {mesh_dir} --out {out} --res {res}` "
        f"on {torch.get_num_threads()} CPU thread(s) (shared machine), topomesh commit {git_commit()}.", "",
        f"Metrics against the input mesh (docs/metrics.md): GT bbox to [-1, 1]; {s['points']} samples per surface; "
        f"CD = 0.5 (acc + comp), unsquared; CD-L2 = 0.5 (acc^2 + comp^2), shown x1e5 as in the paper; F1 at "
        f"tau = {s['tau']}; ANC = absolute normal consistency; F1-Sharp on input edges >= {s['sharp_angle']} deg. "
        "Means over the meshes a method handled (column ok). Time: wall clock per mesh, CPU, after warm-up. "
        "Size: binary PLY of the output (KB) and, for Topo-Remesh, the `.dmc` file (KB).", "",
        "The paper's table is at res 1024 on a GPU over 1k meshes; at res "
        f"{res} a voxel is about {2 / (res - 8):.4f} of the [-1, 1] box, so thin parts and detail "
        "below a voxel are lost and every number here is worse than at 1024.", "",
        "## Reading the numbers", "",
        f"* All three methods dilate the surface before extracting it: Topo-Remesh by eps = 0.75 voxel, where its "
        f"voxel is 2 / (res - 2 pad) of the frame (pad 4 for linf, 3 for l2), i.e. {1.5 / (res - 8):.4f} (linf) and "
        f"{1.5 / (res - 6):.4f} (l2) here; mesh2sdf by its level 2/res on a mesh scaled by 0.9, "
        f"{2 / res / 0.9:.4f}. That offset is the floor of CD at this resolution, and F1 at tau = {s['tau']} "
        "only passes where the offset is below tau.",
        "* At equal eps the L2 envelope is exactly eps from the input everywhere, while the L-infinity envelope's "
        "convex edges and corners lie up to 2 eps away (its bound kappa = 2), so distances to the input cannot "
        "favour linf over l2; linf's gain is the shape (edges and corners kept sharp: dihedral histograms, "
        "renders). With tau much larger than eps the sharp samples of both pass, so F1-Sharp does not separate "
        "them here either; the paper's Tab. 1 has no F1-Sharp.",
        "* F1 well below 1 means input surface the output does not reproduce: internal parts, intersecting "
        "components and the insides of soups and open shells are removed by the flood fill by design "
        f"(F1 < 0.9 for {methods[0]}: {', '.join(low) if low else 'none'}).",
        "* Times are wall clock on a 2-core machine shared with other jobs: compare orders of magnitude only.", "",
        "## Means", "",
        markdown_table(["method", "device", "ok", "CD", "CD-L2 x1e5", "F1", "ANC", "F1-Sharp", "time (s)",
                        "PLY (KB)", ".dmc (KB)"], summary), "",
        "## Per mesh", "",
        markdown_table(["mesh", "method", "input faces", "output faces", "CD", "CD-L2 x1e5", "F1", "ANC",
                        "F1-Sharp", "time (s)", "PLY (KB)", ".dmc (KB)", "error"],
                       [[r["mesh"], r["method"], r["faces_in"], r["faces_out"], r["cd"], r["cd_l2"] * 1e5, r["f1"],
                         r["anc"], r["f1_sharp"], r["seconds"], r["ply_kb"], r["dmc_kb"], r["error"] or ""]
                        for r in rows]), "",
        "## Per-mesh metrics", "", "![bars](bars.png)", "",
        "## Dihedral angles (paper Fig. 7 style)", "",
        "Density of the angle between adjacent face normals, log scale; dotted: 30 degrees. L-infinity should keep "
        "the input's peaks at sharp angles (e.g. 90 degrees), L2 and mesh2sdf smear them towards 0.", "",
        "![dihedral](dihedral.png)", "",
        "## Renders", "", f"Left to right: input, {', '.join(methods)} (same camera, key-light shading).", "",
        *[f"**{n}**\n\n![{n}](renders/{n}.png)\n" for n in names],
    ]
    (out / "remesh_table.md").write_text("\n".join(md))
    print(f"wrote {out / 'remesh_table.md'}")
    for line in summary:
        print("  ".join(fmt(x) for x in line))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("mesh_dir", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--res", type=int, default=128)
    ap.add_argument("--methods", nargs="+", default=["linf", "l2", "mesh2sdf"], choices=METHODS)
    ap.add_argument("--points", type=int, default=MetricSettings().points)
    ap.add_argument("--tau", type=float, default=MetricSettings().tau)
    ap.add_argument("--render-size", type=int, default=192)
    ap.add_argument("--limit", type=int, default=None, help="first N meshes only")
    a = ap.parse_args(argv)
    if not a.mesh_dir.is_dir():
        print(f"eval_remesh: error: mesh directory not found: {a.mesh_dir}", file=sys.stderr)
        return 2
    run(a.mesh_dir, a.out, a.res, a.methods, MetricSettings(points=a.points, tau=a.tau), a.render_size, a.limit)
    return 0


if __name__ == "__main__":
    sys.exit(main())
