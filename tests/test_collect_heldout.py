"""scripts/collect_heldout.py on a synthetic evaluation folder: the Table-2 rows per source, the train /
held-out gap, the targets' verdict and the provenance block that the model card reads."""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "scripts"))
import collect_heldout  # noqa: E402


def _metrics(folder: Path, rows: list[dict]) -> None:
    p = folder / "test" / "report" / "metrics.csv"
    p.parent.mkdir(parents=True)
    with p.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["mesh", *collect_heldout.KEYS])
        w.writeheader()
        w.writerows(rows)


def _row(mesh, f1):
    return {"mesh": mesh, "cd": 0.02, "cd_l2": 1e-3, "f1": f1, "f1_sharp": f1 / 2, "anc": 0.9}


def test_tables_and_provenance(tmp_path):
    ev = tmp_path / "eval"
    _metrics(ev / "heldout_32", [_row("cad__0001_box", 0.6), _row("cad__0002_gear", 0.4),
                                 _row("shared__fandisk", 0.5), _row("pybullet__007__007", 0.7)])
    _metrics(ev / "train_32", [_row("cad__0003_box", 0.8), _row("pybullet__001__001", 0.6)])
    out = tmp_path / "docs"
    assert collect_heldout.main([str(ev), "--out", str(out), "--note", "budget line",
                                 "--provenance", str(tmp_path / "p.json")]) == 0
    md = (out / "heldout.md").read_text()
    assert "budget line" in md
    assert "| ours (2 items) | procedural CAD, held-out split | 32³ | 0.020 | 100.000 | 0.500 | 0.250 | 0.900 |" in md
    assert "f1 0.500 vs >= 0.95: missed by 0.450" in md
    assert "| 32³ | training items | 2 |" in md and "| 32³ | held-out items | 3 |" in md  # shared left out
    held = json.loads((tmp_path / "p.json").read_text())["heldout"]
    assert set(held) == {"32", "32_shared_meshes", "32_training_items"}
    shared = held["32_shared_meshes"]
    assert shared["means"]["f1"] == pytest.approx(0.5) and shared["meshes"] == ["shared__fandisk"]
    assert held["32"]["means"]["f1"] == pytest.approx(0.55) and len(held["32"]["meshes"]) == 4
    assert held["32"]["split"] == "corpus test split (cad + pybullet + shared)"
    assert held["32_training_items"]["means"]["f1"] == pytest.approx(0.7)


def test_checkpoint_curve_table_and_plot(tmp_path):
    ev = tmp_path / "eval"
    _metrics(ev / "heldout_64", [_row("shared__fandisk", 0.5)])
    specs = []
    for shapes, f1 in ((1600, 0.6), (0, 0.4)):
        d = tmp_path / f"ck{shapes}"
        d.mkdir()
        (d / "metrics.json").write_text(json.dumps({"test/cd": 0.02, "test/f1": f1, "test/f1_sharp": f1 - 0.1,
                                                    "test/anc": 0.8}))
        specs.append(f"{shapes}={d}")
    out = tmp_path / "docs"
    assert collect_heldout.main([str(ev), "--out", str(out), "--checkpoints", *specs,
                                 "--checkpoints-label", "shared at 128"]) == 0
    md = (out / "heldout.md").read_text()
    assert "| 0 | 0.020 | 0.400 | 0.300 | 0.800 |\n| 1600 | 0.020 | 0.600 | 0.500 | 0.800 |" in md
    assert (out / "heldout_curve.png").stat().st_size > 0
    with pytest.raises(SystemExit, match="is not SHAPES=DIR"):
        collect_heldout.main([str(ev), "--out", str(out), "--checkpoints", str(tmp_path)])
    with pytest.raises(SystemExit, match=r"metrics\.json is missing"):
        collect_heldout.main([str(ev), "--out", str(out), "--checkpoints", f"5={tmp_path / 'nowhere'}"])
