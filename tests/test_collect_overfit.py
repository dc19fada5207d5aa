"""scripts/collect_overfit.py on synthetic run folders: the Table 3 layout, exact zeros for a perfect
fit, a measurable vertex error for a shifted one, and the pictures."""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import torch

from topomesh.geometry import shapes
from topomesh.geometry.flexicubes import flexicubes
from topomesh.geometry.grid import SparseGrid
from topomesh.lit.artifacts import save_obj

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "scripts"))
import collect_overfit  # noqa: E402


def _run(root: Path, name: str, gt, pred, steps: int) -> None:
    d = root / name
    save_obj(d / "test" / "gt" / "box.obj", *gt)
    save_obj(d / "test" / "pred" / "box.obj", *pred)
    (d / "csv").mkdir(parents=True)
    with open(d / "csv" / "metrics.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["step", "train/loss", "test/f1"])
        for s in range(0, steps, 10):
            w.writerow([s, 1.0 / (1 + s), ""])
        w.writerow([steps, "", 1.0])


def test_collect_overfit_tables_a_perfect_and_a_shifted_fit(tmp_path):
    res = 16
    def box(p):  # fills the grid like a remeshed mesh: longest side 1.7 of [-1, 1], 13.6 voxels
        return shapes.box(p, half=(0.85, 0.6, 0.5))

    g = SparseGrid.from_coords(shapes.band_coords(box, res), res)
    m = flexicubes(g, shapes.sample_corners(g, box))
    gt = (m.verts.double(), m.faces)
    shifted = (gt[0] + torch.tensor([0.25, 0.0, 0.0], dtype=torch.float64), gt[1])  # a quarter voxel
    _run(tmp_path / "runs", "box_default_16", gt, gt, 40)
    _run(tmp_path / "runs", "box_render_16", gt, shifted, 40)
    out = tmp_path / "out"
    assert collect_overfit.main([str(tmp_path / "runs"), "--out", str(out)]) == 0
    rows = {r["loss"]: r for r in csv.DictReader(open(out / "overfit.csv"))}
    assert float(rows["mesh-level"]["cd"]) == 0.0 and float(rows["mesh-level"]["f1"]) == 1.0
    assert float(rows["mesh-level"]["vert_err_max"]) == 0.0 and int(rows["mesh-level"]["steps"]) == 40
    # the script's voxel is 2 / res of the GT's bbox frame, so a shift of 0.25 voxel reads 0.25 x 16 / 13.6
    assert abs(float(rows["render"]["vert_err_p50"]) - 0.25 * 16 / 13.6) < 0.03
    md = (out / "overfit.md").read_text()
    assert "| box | mesh-level | 16 | 40 |" in md and "renders/box.png" in md
    for p in ("loss_curves.png", "dihedral.png", "renders/box.png"):
        assert (out / p).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
