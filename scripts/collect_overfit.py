"""Collect single-shape overfit runs (``experiment=overfit``, ``scripts/gpu/overfit.sh``) into the paper's
Table 3 layout, with loss curves, renders and dihedral-angle histograms.

    python scripts/collect_overfit.py RUNS_DIR [RUNS_DIR ...] --out docs/overfit [--tau 0.02 0.005]

Each run folder is named ``<mesh>_<loss>_<res>`` (loss: ``default`` = mesh-level, ``render``) and holds
``csv/metrics.csv`` (the CSV logger) and ``test/{pred,gt}/<mesh>.obj`` (exported by ``trainer.test``).
Metrics are recomputed from the exported meshes with ``topomesh.metrics`` at each ``--tau`` (the default
0.02 is 1.3 voxels at 128³; a tighter one separates sub-voxel errors), plus the pred-to-GT distance
quantiles in voxels. Writes ``<out>/overfit.md``, ``overfit.csv``, ``loss_curves.png``,
``renders/<mesh>.png`` (GT | each run at the mesh's resolution) and ``dihedral.png``.
"""

from __future__ import annotations

import argparse
import csv
import re
from pathlib import Path

import numpy as np

from topomesh.metrics import MetricSettings, edge_angles, evaluate
from topomesh.report import dihedral_histograms, load_mesh, markdown_table, normalised, write_csv

# paper Table 3 (Dora-bench for the resolution rows; one shape for the loss rows): CD, F1, F1-S, ANC
PAPER = {("default", 128, "loss"): (0.150, 0.975, 0.991, 0.999), ("render", 128, "loss"): (1.731, 0.776, 0.711, 0.932),
         ("default", 32, "res"): (1.812, 0.933, 0.790, 0.968), ("default", 64, "res"): (1.693, 0.940, 0.869, 0.983),
         ("default", 128, "res"): (1.126, 0.973, 0.915, 0.995)}
LOSS_NAMES = {"default": "mesh-level", "render": "render"}
RUN_NAME = re.compile(r"^(?P<mesh>.+)_(?P<loss>default|render)_(?P<res>\d+)$")


def find_runs(roots: list[Path]) -> list[dict]:
    runs = []
    for root in roots:
        for d in sorted(p for p in root.iterdir() if p.is_dir()):
            m = RUN_NAME.match(d.name)
            if m and (d / "csv" / "metrics.csv").is_file():
                runs.append({"dir": d, "mesh": m["mesh"], "loss": m["loss"], "res": int(m["res"])})
    if not runs:
        raise SystemExit(f"no <mesh>_<loss>_<res> run folders with csv/metrics.csv under {[str(r) for r in roots]}")
    return runs


def read_curve(run: dict) -> tuple[np.ndarray, np.ndarray, int]:
    """(steps, train/loss) of a run's CSV log, and the last step logged (the test's: the steps trained)."""
    with open(run["dir"] / "csv" / "metrics.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    train = [r for r in rows if r.get("train/loss")]
    last = max(int(r["step"]) for r in rows if r.get("step"))
    return np.array([int(r["step"]) for r in train]), np.array([float(r["train/loss"]) for r in train]), last


def run_meshes(run: dict):
    pred = next((run["dir"] / "test" / "pred").glob("*.obj"), None)
    gt = next((run["dir"] / "test" / "gt").glob("*.obj"), None)
    if pred is None or gt is None:
        raise SystemExit(f"{run['dir']}: no test/pred and test/gt meshes (did trainer.test run?)")
    return load_mesh(pred, allow_empty=True), load_mesh(gt)


def vertex_error_voxels(pred, gt, res: int) -> dict[str, float]:
    """Quantiles of the distance from each pred vertex to the nearest GT vertex, in GT voxels."""
    from scipy.spatial import cKDTree

    if pred[0].shape[0] == 0:
        return {"vert_err_p50": float("nan"), "vert_err_p99": float("nan"), "vert_err_max": float("nan")}
    pv, gv = normalised(pred[0], *gt).numpy(), normalised(gt[0], *gt).numpy()
    d = cKDTree(gv).query(pv)[0] / (2.0 / res)
    return {"vert_err_p50": float(np.quantile(d, 0.5)), "vert_err_p99": float(np.quantile(d, 0.99)),
            "vert_err_max": float(d.max())}


def collect(runs: list[dict]) -> list[dict]:
    rows = []
    for run in runs:
        pred, gt = run_meshes(run)
        steps, loss, last = read_curve(run)
        row = {"mesh": run["mesh"], "loss": LOSS_NAMES[run["loss"]], "res": run["res"], "steps": last,
               "final_train_loss": float(loss[-1]), "pred_verts": int(pred[0].shape[0]),
               "gt_verts": int(gt[0].shape[0])}
        m = evaluate(*pred, *gt, MetricSettings())
        row |= {k: float(m[k]) for k in ("cd", "cd_l2", "f1", "f1_sharp", "anc")}
        row |= vertex_error_voxels(pred, gt, run["res"])
        rows.append(row)
        run["pred"], run["gt"], run["curve"] = pred, gt, (steps, loss)
    return rows


def loss_curves(path: Path, runs: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    meshes = sorted({r["mesh"] for r in runs})
    fig, axes = plt.subplots(1, len(meshes), figsize=(5.0 * len(meshes), 3.4), squeeze=False)
    for ax, mesh in zip(axes[0], meshes, strict=True):
        for r in sorted((r for r in runs if r["mesh"] == mesh), key=lambda r: (r["loss"], -r["res"])):
            steps, loss = r["curve"]
            ax.plot(steps, loss, label=f"{LOSS_NAMES[r['loss']]} {r['res']}³",
                    linestyle="--" if r["loss"] == "render" else "-")
        ax.set_yscale("log")
        ax.set_xlabel("step")
        ax.set_ylabel("train/loss (each run's own objective)")
        ax.set_title(mesh, fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def renders(folder: Path, runs: list[dict], size: int = 320) -> list[Path]:
    """Per mesh: the 128³ GT, then each run's prediction, all through the GT's camera."""
    from topomesh.render import frame_mesh, png_bytes, render_mesh, side_by_side

    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for mesh in sorted({r["mesh"] for r in runs}):
        rs = sorted((r for r in runs if r["mesh"] == mesh), key=lambda r: (r["loss"], -r["res"]))
        gt = max(rs, key=lambda r: r["res"])["gt"]
        cam = frame_mesh(gt[0].float(), width=size, height=size)
        imgs = [render_mesh(v.float(), f, cam).image for v, f in [gt, *(r["pred"] for r in rs)]]
        p = folder / f"{mesh}.png"
        p.write_bytes(png_bytes(side_by_side(imgs, gap=6)))
        out.append((p, ["GT (finest)", *(f"{LOSS_NAMES[r['loss']]} {r['res']}³" for r in rs)]))
    return out


def fmt(x) -> str:
    return f"{x:.4g}" if isinstance(x, float) else str(x)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", type=Path, help="folders holding <mesh>_<loss>_<res> run folders")
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    runs = find_runs(a.runs)
    rows = collect(runs)
    write_csv(a.out / "overfit.csv", rows)
    loss_curves(a.out / "loss_curves.png", runs)
    pics = renders(a.out / "renders", runs)
    names = [f"{r['mesh']} {LOSS_NAMES[r['loss']]} {r['res']}" for r in runs]
    dihedral_histograms(a.out / "dihedral.png", names,
                        [{"GT": edge_angles(*r["gt"]).angles.cpu().numpy(),
                          "pred": edge_angles(*r["pred"]).angles.cpu().numpy()} for r in runs], 30.0,
                        title="edge angles of the decoded meshes vs their GT")
    head = ["mesh", "loss", "res", "steps", "CD", "F1", "F1-Sharp", "ANC", "vertex error p50 / p99 / max (voxels)",
            "V pred / GT", "paper CD / F1 / F1-S / ANC"]
    body = []
    for r in rows:
        loss = "default" if r["loss"] == "mesh-level" else "render"
        paper = PAPER.get((loss, r["res"], "loss")) or PAPER.get((loss, r["res"], "res"))
        body.append([r["mesh"], r["loss"], r["res"], r["steps"], fmt(r["cd"]), fmt(r["f1"]), fmt(r["f1_sharp"]),
                     fmt(r["anc"]), " / ".join(f"{r[k]:.3f}" for k in ("vert_err_p50", "vert_err_p99", "vert_err_max")),
                     f"{r['pred_verts']} / {r['gt_verts']}", " / ".join(f"{x:g}" for x in paper) if paper else "—"])
    md = ["# Single-shape overfit (paper Table 3)", "",
          "Recomputed from the exported test meshes with `topomesh.metrics` (100k samples, frame: GT bbox to "
          "[-1, 1], F1 at τ = 0.02). Each run is compared with its own GT (the DMC remesh at its resolution). "
          "Vertex error: distance from each decoded vertex to the nearest GT vertex in GT voxels. Paper "
          "numbers: Table 3 (its CD scale is not stated).", "",
          markdown_table(head, body), "", "![loss curves](loss_curves.png)", "",
          "![dihedral angles](dihedral.png)", ""]
    for p, labels in pics:
        md += [f"**{p.stem}**: {' | '.join(labels)}", "", f"![{p.stem}](renders/{p.name})", ""]
    (a.out / "overfit.md").write_text("\n".join(md))
    print((a.out / "overfit.md").read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
