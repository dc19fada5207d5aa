"""Topo-Bench-mini: the held-out tables, learning curve and pictures of a corpus_vae run.

    python scripts/collect_heldout.py EVAL --curves RUN_CSV... --out docs/heldout

EVAL holds the folders of ``scripts/gpu/heldout_eval.sh``: ``heldout_<res>/`` (the corpus' test split:
each source's hash-held-out items and the shared meshes) and ``train_<res>/`` (a sample of training
items), each with ``test/report/metrics.csv`` (one row per item; ids ``<source>__<item>``) and
``test/{pred,gt}/*.obj``. ``--curves`` are the run's CSV logs (one per training job; ``val/*`` rows are
held-out validation items). ``--checkpoints SHAPES=DIR...`` are ``eval.py`` folders of successive
checkpoints on one fixed held-out set (``--checkpoints-label`` names it), each with its shapes seen:
the learning curve on that set (``heldout_curve.png`` and a table). Writes ``heldout.md`` (the
paper's Table 2 form with its rows quoted, the train / held-out gap and the per-mesh table of the
shared meshes), ``learning_curve.png``, ``renders_<res>.png`` (GT | reconstruction of every shared
mesh) and ``dihedral_<res>.png``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from pathlib import Path

KEYS = ("cd", "cd_l2", "f1", "f1_sharp", "anc")
# paper Table 2 (VAE, 1024³ outputs; CD x 1e5) and Table 3's resolution rows (Dora-Bench, per resolution)
PAPER = [("TopoMesh (paper)", "Topo-Bench", "1024³", 1.882, 0.917, 0.932, 0.993),
         ("TopoMesh (paper)", "Dora-Bench", "1024³", 1.126, 0.973, 0.915, 0.995),
         ("SparseFlex (paper)", "Topo-Bench", "1024³", 1.840, 0.920, 0.873, 0.992),
         ("TopoMesh (paper)", "Dora-Bench", "64³", 1.693, 0.940, 0.869, 0.983),
         ("TopoMesh (paper)", "Dora-Bench", "128³", 1.126, 0.973, 0.915, 0.995)]
TARGETS = {"f1": 0.95, "f1_sharp": 0.90, "anc": 0.98}  # issue 18, held-out shared meshes at 128³
GROUPS = {"shared": "shared meshes (Topo-Bench-mini, 17 real meshes)", "cad": "procedural CAD, held-out split",
          "cad_aligned": "axis-aligned CAD parts, held-out split", "cad_flat_aligned": "thin plates, held-out split",
          "pybullet": "pybullet objects, held-out split"}


def read_rows(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return [{k: (v if k == "mesh" else float(v) if v not in ("", "nan") else math.nan) for k, v in r.items()}
                for r in csv.DictReader(fh)]


def mean(rows: list[dict], key: str) -> float:
    vals = [r[key] for r in rows if not math.isnan(r[key])]
    return sum(vals) / len(vals) if vals else math.nan


def group_of(mesh: str) -> str:
    """The corpus source of a row (``cad__0012_x`` -> ``cad``); a row without one comes from an
    evaluation of the shared folder itself (``data=mesh_folder``) and counts as shared."""
    return mesh.split("__", 1)[0] if "__" in mesh else "shared"


def fmt(x: float, scale: float = 1.0) -> str:
    return "n/a" if math.isnan(x) else f"{x * scale:.3f}"


def metric_cells(rows: list[dict]) -> list[str]:
    return [fmt(mean(rows, "cd")), fmt(mean(rows, "cd_l2"), 1e5), fmt(mean(rows, "f1")),
            fmt(mean(rows, "f1_sharp")), fmt(mean(rows, "anc"))]


def table(header: list[str], rows: list[list[str]]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(out + ["| " + " | ".join(map(str, r)) + " |" for r in rows])


def curve_points(paths: list[Path], batch: int) -> dict[str, list[tuple[float, float]]]:
    """val/f1, val/f1_sharp, train/loss against shapes seen (step x batch), over every job's CSV."""
    pts: dict[str, dict[int, float]] = {"val/f1": {}, "val/f1_sharp": {}, "train/loss": {}}
    for p in paths:
        with open(p, newline="") as fh:
            for r in csv.DictReader(fh):
                for k in pts:
                    if r.get(k) not in (None, ""):
                        pts[k][int(r["step"])] = float(r[k])
    return {k: sorted((s * batch, v) for s, v in d.items()) for k, d in pts.items()}


def plot_curve(out: Path, pts: dict, batch: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 3.6))
    for k in ("val/f1", "val/f1_sharp"):
        if pts[k]:
            ax[0].plot(*zip(*pts[k], strict=True), marker="o", ms=3, label=k)
    ax[0].set_xlabel(f"shapes seen (steps x {batch})")
    ax[0].set_ylabel("held-out validation metric")
    ax[0].set_ylim(0, 1)
    if pts["val/f1"] or pts["val/f1_sharp"]:
        ax[0].legend()
    ax[0].grid(alpha=0.3)
    if pts["train/loss"]:
        ax[1].plot(*zip(*pts["train/loss"], strict=True), lw=0.8)
        ax[1].set_yscale("log")
    ax[1].set_xlabel("shapes seen")
    ax[1].set_ylabel("training loss")
    ax[1].grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


CURVE_KEYS = ("f1", "f1_sharp", "anc")


def checkpoint_points(specs: list[str]) -> list[tuple[int, dict[str, float]]]:
    """``SHAPES=DIR`` pairs -> [(shapes seen, {cd, f1, f1_sharp, anc})] by shapes seen, from each
    ``eval.py`` folder's ``metrics.json`` (``test/<key>``)."""
    pts = []
    for spec in specs:
        shapes, sep, folder = spec.partition("=")
        if not sep or not shapes.strip().isdigit():
            raise SystemExit(f"--checkpoints: {spec!r} is not SHAPES=DIR (shapes seen, an eval.py folder)")
        p = Path(folder) / "metrics.json"
        if not p.is_file():
            raise SystemExit(f"--checkpoints: {p} is missing (run eval.py with hydra.run.dir={folder})")
        m = json.loads(p.read_text())
        missing = [k for k in ("cd", *CURVE_KEYS) if f"test/{k}" not in m]
        if missing:
            raise SystemExit(f"--checkpoints: {p} has no test/{missing[0]}")
        pts.append((int(shapes), {k: float(m[f"test/{k}"]) for k in ("cd", *CURVE_KEYS)}))
    return sorted(pts, key=lambda t: t[0])


def plot_checkpoints(out: Path, pts: list[tuple[int, dict[str, float]]], label: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    xs = [s for s, _ in pts]
    for k in CURVE_KEYS:
        ax.plot(xs, [m[k] for _, m in pts], marker="o", ms=4, label=k)
    for want in TARGETS.values():
        ax.axhline(want, color="grey", lw=0.6, ls=":")
    ax.set_xlabel("shapes seen")
    ax.set_ylabel(label)
    ax.set_ylim(0, 1)
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def render_grid(folder: Path, out: Path, stems: list[str], size: int = 192) -> None:
    """GT | reconstruction of each stem (test/{gt,pred}/<stem>.obj), 4 pairs a row."""
    import numpy as np
    from PIL import Image

    from topomesh.lit.artifacts import render_comparison
    from topomesh.report.inputs import load_mesh

    tiles = []
    for s in stems:
        gt = load_mesh(folder / "gt" / f"{s}.obj")
        pred = load_mesh(folder / "pred" / f"{s}.obj", allow_empty=True)
        tiles.append(render_comparison(gt, pred, size).numpy())
    if not tiles:
        return
    h, w = tiles[0].shape[:2]
    cols = 4
    rows = -(-len(tiles) // cols)
    grid = np.full((rows * h, cols * w, 3), 255, np.uint8)
    for i, t in enumerate(tiles):
        r, c = divmod(i, cols)
        grid[r * h:(r + 1) * h, c * w:(c + 1) * w] = t[..., :3]
    Image.fromarray(grid).save(out, optimize=True)


def provenance_block(heldout: dict[int, list[dict]], train: dict[int, list[dict]]) -> dict:
    """The model card's held-out entries: ``"<res>"`` (the test split), ``"<res>_shared_meshes"``
    (Topo-Bench-mini, where the split has them) and ``"<res>_training_items"`` (the gap), each with
    the metric means and the item ids."""
    out = {}
    for res, rows in heldout.items():
        blocks = [(str(res), rows, "corpus test split (" + " + ".join(sorted({group_of(r["mesh"]) for r in rows}))
                   + ")")]
        shared = [r for r in rows if group_of(r["mesh"]) == "shared"]
        if shared and len(shared) < len(rows):
            blocks.append((f"{res}_shared_meshes", shared, "the shared meshes (Topo-Bench-mini)"))
        if train.get(res):
            blocks.append((f"{res}_training_items", train[res], "a sample of the training split"))
        for key, items, split in blocks:
            out[key] = {"means": {k: mean(items, k) for k in KEYS}, "meshes": sorted(r["mesh"] for r in items),
                        "split": split}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("eval", type=Path)
    ap.add_argument("--curves", type=Path, nargs="*", default=[])
    ap.add_argument("--batch", type=int, default=8, help="training batch size (shapes per step)")
    ap.add_argument("--out", type=Path, default=Path("docs/heldout"))
    ap.add_argument("--note", default="", help="a line on the training budget, quoted in the report")
    ap.add_argument("--checkpoints", nargs="*", default=[], metavar="SHAPES=DIR",
                    help="eval.py folders of successive checkpoints on one held-out set, with shapes seen")
    ap.add_argument("--checkpoints-label", default="held-out metric", help="what the --checkpoints scored")
    ap.add_argument("--provenance", type=Path, default=None,
                    help="also write the means as a JSON {'heldout': ...} for topomesh-export-weights --extra")
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    ress = sorted(int(p.name.split("_")[1]) for p in a.eval.glob("heldout_*") if p.name.split("_")[1].isdigit())
    if not ress:
        raise SystemExit(f"{a.eval}: no heldout_<res> folder")
    lines = ["# Topo-Bench-mini: the Topo-VAE on shapes it never saw", ""]
    if a.note:
        lines += [a.note, ""]
    lines += ["CD is the mean of both directions' mean nearest-neighbour distances in the GT frame (longest side",
              "[-1, 1]); CD-L2 x 1e5 is the paper's squared form. F1 at tau = 0.02, F1-Sharp on GT edges >= 30°",
              "(docs/metrics.md). Ours: reconstruction of the DMC ground truth at the stated resolution; the",
              "paper's rows are quoted from its Tables 2 and 3 (other data, 1024³ outputs for Table 2).", "",
              "## Held-out reconstruction (the paper's Table 2 form)", ""]
    body = []
    heldout: dict[int, list[dict]] = {}
    train: dict[int, list[dict]] = {}
    for res in ress:
        heldout[res] = read_rows(a.eval / f"heldout_{res}" / "test" / "report" / "metrics.csv")
        tp = a.eval / f"train_{res}" / "test" / "report" / "metrics.csv"
        train[res] = read_rows(tp) if tp.is_file() else []
        for g, label in GROUPS.items():
            rows = [r for r in heldout[res] if group_of(r["mesh"]) == g]
            if rows:
                body.append([f"ours ({len(rows)} items)", label, f"{res}³", *metric_cells(rows)])
    for name, data, res, cd, f1, f1s, anc in PAPER:
        body.append([name, data, res, "-", f"{cd:.3f}", f"{f1:.3f}", f"{f1s:.3f}", f"{anc:.3f}"])
    lines += [table(["method", "data", "res", "CD", "CD-L2 x1e5", "F1", "F1-Sharp", "ANC"], body), ""]
    top = max(ress)
    shared = [r for r in heldout[top] if group_of(r["mesh"]) == "shared"]
    if shared:
        verdicts = []
        for k, want in TARGETS.items():
            got = mean(shared, k)
            verdict = "met" if got >= want else f"missed by {fmt(want - got)}"
            verdicts.append(f"{k} {fmt(got)} vs >= {want}: {verdict}")
        lines += [f"Targets (issue 18, held-out shared meshes at {top}³): " + "; ".join(verdicts), ""]
    gap = []
    for res in ress:
        for split, rows in (("training items", train[res]), ("held-out items", heldout[res])):
            rows = [r for r in rows if group_of(r["mesh"]) != "shared"]  # the same sources on both sides
            if rows:
                gap.append([f"{res}³", split, len(rows), *metric_cells(rows)])
    lines += ["## Train / held-out gap (procedural CAD + pybullet)", "",
              table(["res", "split", "items", "CD", "CD-L2 x1e5", "F1", "F1-Sharp", "ANC"], gap), ""]
    if shared:
        lines += [f"## Shared meshes, per mesh ({top}³)", "",
                  table(["mesh", "CD", "CD-L2 x1e5", "F1", "F1-Sharp", "ANC"],
                        [[r["mesh"].split("__", 1)[-1], *metric_cells([r])] for r in shared]), ""]
    if a.curves:
        pts = curve_points(a.curves, a.batch)
        plot_curve(a.out / "learning_curve.png", pts, a.batch)
        lines += ["## Learning curve", "", "Held-out validation items (the corpus' val split) against shapes seen:",
                  "", "![learning curve](learning_curve.png)", ""]
    if a.checkpoints:
        pts = checkpoint_points(a.checkpoints)
        plot_checkpoints(a.out / "heldout_curve.png", pts, a.checkpoints_label)
        lines += ["## Held-out learning curve", "", f"{a.checkpoints_label}, checkpoint by checkpoint "
                  "(dotted: the targets):", "",
                  table(["shapes seen", "CD", "F1", "F1-Sharp", "ANC"],
                        [[s, fmt(m["cd"]), *(fmt(m[k]) for k in CURVE_KEYS)] for s, m in pts]), "",
                  "![held-out learning curve](heldout_curve.png)", ""]
    for res in ress:
        folder = a.eval / f"heldout_{res}" / "test"
        stems = sorted(p.stem for p in (folder / "gt").glob("*.obj") if group_of(p.stem) == "shared")
        if stems:
            render_grid(folder, a.out / f"renders_{res}.png", stems)
            lines += [f"## Shared meshes at {res}³: GT | reconstruction", "",
                      f"![renders {res}](renders_{res}.png)", ""]
        dihedral = folder / "report" / "dihedral.png"
        if dihedral.is_file():
            (a.out / f"dihedral_{res}.png").write_bytes(dihedral.read_bytes())
            lines += [f"Dihedral angles, GT vs reconstruction, held-out items at {res}³:", "",
                      f"![dihedral {res}](dihedral_{res}.png)", ""]
    (a.out / "heldout.md").write_text("\n".join(lines))
    if a.provenance:
        a.provenance.write_text(json.dumps({"heldout": provenance_block(heldout, train)}, indent=2, sort_keys=True))
    print(a.out / "heldout.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
