"""The folder report: every (prediction, ground truth) pair of two folders evaluated, written as
``metrics.csv`` (one row per mesh), ``report.md`` (settings, means, per-mesh table, pictures), ``bars.png``
(per-mesh CD / F1 / F1-Sharp / ANC), ``dihedral.png`` (angle histograms, pred vs GT) and
``renders/<stem>.png`` (GT | pred, same camera) for the K worst meshes by F1."""

from __future__ import annotations

import time
from pathlib import Path

import torch
from tqdm import tqdm

from topomesh.metrics import MetricSettings, edge_angles, evaluate
from topomesh.render import png_bytes
from topomesh.report.inputs import load_mesh, pair_files
from topomesh.report.plots import bar_chart, dihedral_histograms, normalised, render_pair
from topomesh.report.tables import fmt, markdown_table, nanmean, write_csv

TABLE_KEYS = ("cd", "cd_l2", "f1", "f1_sharp", "anc", "precision", "recall", "precision_sharp", "recall_sharp",
              "accuracy", "completeness")


def evaluate_pairs(pairs: list[tuple[str, Path, Path]], settings: MetricSettings, device: torch.device,
                   progress: bool = True) -> tuple[list[dict], list[dict]]:
    """Per (stem, pred file, GT file): a metrics row (the ``TABLE_KEYS``, face counts, seconds) and the
    dihedral angles {"GT": ..., "pred": ...} (numpy, degrees)."""
    rows, angles = [], []
    for stem, pp, gp in tqdm(pairs, desc="evaluating", unit="mesh", disable=not progress):
        pv, pf = load_mesh(pp, allow_empty=True)
        gv, gf = load_mesh(gp)
        t0 = time.perf_counter()
        m = evaluate(pv.to(device), pf.to(device), gv.to(device), gf.to(device), settings)
        sec = time.perf_counter() - t0
        rows.append({"mesh": stem, **{k: m[k] for k in TABLE_KEYS}, "gt_sharp_edges": m["num_gt_sharp_edges"],
                     "pred_faces": int(pf.shape[0]), "gt_faces": int(gf.shape[0]), "seconds": round(sec, 3)})
        angles.append({"GT": edge_angles(gv, gf).angles.cpu().numpy(),
                       "pred": edge_angles(pv, pf).angles.cpu().numpy()})
    return rows, angles


def build_report(pred_dir: Path, gt_dir: Path, out: Path, settings: MetricSettings, *, worst: int = 4,
                 device: str = "cpu", skip_unmatched: bool = False, render_size: int = 256,
                 progress: bool = True) -> Path:
    """Evaluate every pair of the two folders (paired by file stem) and write the CSV, the Markdown report
    and its pictures into ``out`` (created); returns ``out/report.md``. ReportError on unusable folders."""
    pairs = pair_files(pred_dir, gt_dir, skip_unmatched)
    dev = torch.device(device)
    out.mkdir(parents=True, exist_ok=True)
    rows, angles = evaluate_pairs(pairs, settings, dev, progress)
    write_csv(out / "metrics.csv", rows)
    names = [r["mesh"] for r in rows]
    bar_chart(out / "bars.png", names, {"pred": rows}, title=f"{pred_dir.name} vs {gt_dir.name}")
    dihedral_histograms(out / "dihedral.png", names, angles, settings.sharp_angle)
    order = sorted(range(len(rows)), key=lambda i: (rows[i]["f1"], -rows[i]["cd"]))[:worst]
    (out / "renders").mkdir(exist_ok=True)
    render_lines = []
    for i in order:
        stem, pp, gp = pairs[i]
        gv, gf = load_mesh(gp)
        pv, pf = load_mesh(pp, allow_empty=True)
        img = render_pair((normalised(gv, gv, gf), gf), [(normalised(pv, gv, gf), pf)], render_size)
        (out / "renders" / f"{stem}.png").write_bytes(png_bytes(img))
        render_lines.append(f"**{stem}** (F1 {fmt(rows[i]['f1'])}, CD {fmt(rows[i]['cd'])}): GT left, prediction "
                            f"right\n\n![{stem}](renders/{stem}.png)\n")
    means = [[k, nanmean(r[k] for r in rows)] for k in TABLE_KEYS]
    s = settings.to_dict()
    md = [
        f"# Evaluation report: `{pred_dir}` vs `{gt_dir}`", "",
        f"{len(rows)} mesh pairs. Definitions and conventions: docs/metrics.md. Frame: {s['normalize']} "
        f"(GT bounding box centred, longest side [-1, 1]); {s['points']} surface samples per mesh, seed {s['seed']}; "
        f"F1 at tau = {s['tau']}; F1-Sharp on GT edges with normals >= {s['sharp_angle']} degrees apart "
        f"({s['sharp_points']} sharp samples, radius {s['sharp_radius']}); CD = 0.5 (acc + comp), unsquared; "
        "CD-L2 = 0.5 (acc^2 + comp^2) (the paper's tables: CD-L2 x 1e5). F1-Sharp n/a: GT without sharp edges "
        "(left out of its mean).", "",
        "## Means", "", markdown_table(["metric", "mean"], means), "",
        "## Per mesh", "",
        markdown_table(["mesh", "CD", "CD-L2 x1e5", "F1", "F1-Sharp", "ANC", "GT sharp edges", "pred faces",
                        "GT faces", "s"],
                       [[r["mesh"], r["cd"], r["cd_l2"] * 1e5, r["f1"], r["f1_sharp"], r["anc"], r["gt_sharp_edges"],
                         r["pred_faces"], r["gt_faces"], r["seconds"]] for r in rows]), "",
        "## Metrics per mesh", "", "![bars](bars.png)", "",
        "## Dihedral angles", "",
        "Density of the angle between adjacent face normals (0 = flat), log scale; dotted: the sharp threshold.", "",
        "![dihedral](dihedral.png)", "",
        f"## Worst {len(order)} by F1", "", *render_lines,
    ]
    (out / "report.md").write_text("\n".join(md))
    return out / "report.md"
