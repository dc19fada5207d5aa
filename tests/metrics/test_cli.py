"""topomesh-metrics JSON output and topomesh-report report files and errors."""

import csv
import json

import pytest
import trimesh

from topomesh import report as report_lib
from topomesh.cli import metrics, report


def _write(folder, name, mesh):
    folder.mkdir(parents=True, exist_ok=True)
    mesh.export(folder / name)
    return folder / name


def test_metrics_json_keys_and_values(tmp_path, capsys):
    gt = _write(tmp_path, "gt.obj", trimesh.creation.box())
    b = trimesh.creation.box()
    b.vertices *= 1.02
    pred = _write(tmp_path, "pred.ply", b)
    assert metrics.main([str(pred), str(gt), "--json", "--points", "5000", "--tau", "0.03", "--seed", "3"]) == 0
    out = json.loads(capsys.readouterr().out)
    for k in ("cd", "f1", "f1_sharp", "anc", "cd_l2", "settings"):
        assert k in out
    assert out["settings"]["points"] == 5000 and out["settings"]["tau"] == 0.03 and out["settings"]["seed"] == 3
    assert 0 < out["cd"] < 0.05 and out["f1"] > 0.5 and out["anc"] > 0.99


def test_metrics_json_null_f1_sharp_for_smooth_gt(tmp_path, capsys):
    gt = _write(tmp_path, "gt.obj", trimesh.creation.icosphere(2))
    assert metrics.main([str(gt), str(gt), "--json", "--points", "2000"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["f1_sharp"] is None and out["cd"] == 0.0 and out["f1"] == 1.0


def test_metrics_missing_file_is_a_clear_error(tmp_path, capsys):
    gt = _write(tmp_path, "gt.obj", trimesh.creation.box())
    assert metrics.main([str(tmp_path / "nope.obj"), str(gt)]) == 2
    assert "no such mesh file" in capsys.readouterr().err


def test_report_writes_csv_markdown_and_pictures(tmp_path):
    pred, gt = tmp_path / "pred", tmp_path / "gt"
    _write(gt, "cube.obj", trimesh.creation.box())
    _write(gt, "ball.obj", trimesh.creation.icosphere(2))
    shifted = trimesh.creation.box()
    shifted.vertices += 0.05
    _write(pred, "cube.stl", shifted)
    _write(pred, "ball.ply", trimesh.creation.icosphere(2))
    out = tmp_path / "report"
    assert report.main([str(pred), str(gt), "--out", str(out), "--points", "3000", "--sharp-points", "500",
                             "--worst", "1", "--render-size", "48"]) == 0
    rows = list(csv.DictReader((out / "metrics.csv").open()))
    assert {r["mesh"] for r in rows} == {"ball", "cube"}
    by = {r["mesh"]: r for r in rows}
    assert float(by["ball"]["cd"]) < 1e-6 and by["ball"]["f1_sharp"] == ""  # PLY: float32; no sharp edge: empty
    assert float(by["cube"]["cd"]) > 0.01
    md = (out / "report.md").read_text()
    assert "## Per mesh" in md and "renders/cube.png" in md and "renders/ball.png" not in md  # worst = cube
    for png in ("bars.png", "dihedral.png", "renders/cube.png"):
        assert (out / png).read_bytes()[:4] == b"\x89PNG"


def test_report_input_errors(tmp_path, capsys):
    pred, gt = tmp_path / "pred", tmp_path / "gt"
    assert report.main([str(pred), str(gt), "--out", str(tmp_path / "r")]) == 2
    assert "prediction directory not found" in capsys.readouterr().err
    _write(gt, "a.obj", trimesh.creation.box())
    _write(pred, "b.obj", trimesh.creation.box())
    assert report.main([str(pred), str(gt), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "predictions without ground truth: b" in err and "ground truths without prediction: a" in err
    _write(pred, "a.obj", trimesh.creation.box())
    pairs = report_lib.pair_files(pred, gt, skip_unmatched=True)
    assert [p[0] for p in pairs] == ["a"]
    _write(pred, "a.stl", trimesh.creation.box())
    with pytest.raises(report_lib.ReportError, match="share the stem"):
        report_lib.pair_files(pred, gt)


def test_empty_prediction_scores_worst_values_instead_of_failing(tmp_path, capsys):
    gt = _write(tmp_path / "gt", "a.obj", trimesh.creation.box())
    (tmp_path / "pred").mkdir()
    (tmp_path / "pred" / "a.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")  # a model that predicted nothing
    assert metrics.main([str(tmp_path / "pred" / "a.obj"), str(gt), "--json", "--points", "2000"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["f1"] == 0 and out["anc"] == 0 and out["cd"] > 1
    assert report.main([str(tmp_path / "pred"), str(tmp_path / "gt"), "--out", str(tmp_path / "rep"),
                             "--points", "2000"]) == 0
    assert (tmp_path / "rep" / "report.md").exists()
