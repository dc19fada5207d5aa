"""``topomesh-reconstruct``: bad input exits 2 with one clear line on stderr; a good run writes a
watertight mesh (or a .dmc record), the metrics as JSON and a latent that loads."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import torch
import trimesh

from tests.helpers import assert_valid_mesh
from tests.pretrained.unsafe import RAN, Payload
from topomesh import codec
from topomesh.cli import reconstruct as cli
from topomesh.pretrained import load_autoencoder, load_latent
from topomesh.pretrained.weights import DEFAULT_WEIGHTS


@pytest.fixture(scope="module")
def box(tmp_path_factory):
    path = tmp_path_factory.mktemp("in") / "box.obj"
    trimesh.creation.box(extents=(1.0, 0.7, 0.5)).export(path)
    return path


@pytest.fixture(scope="module")
def shipped_info():
    return load_autoencoder()[1]


def _fails(capsys, argv, *words) -> str:
    assert cli.main([str(a) for a in argv]) == 2, argv
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("topomesh-reconstruct: "), err
    for w in words:
        assert w in err, (w, err)
    return err


def test_bad_mesh_inputs(tmp_path, capsys, box):
    out = tmp_path / "out.obj"
    _fails(capsys, [tmp_path / "missing.obj", out], "bad input", "missing.obj", "file not found")
    (tmp_path / "empty.obj").write_bytes(b"")
    _fails(capsys, [tmp_path / "empty.obj", out], "bad input", "empty file")
    (tmp_path / "points.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    _fails(capsys, [tmp_path / "points.obj", out], "bad input", "no triangles")
    (tmp_path / "junk.stl").write_bytes(bytes(range(256)) * 3)
    _fails(capsys, [tmp_path / "junk.stl", out], "bad input", "junk.stl")
    (tmp_path / "mesh.xyz").write_text("1 2 3\n")
    _fails(capsys, [tmp_path / "mesh.xyz", out], "unsupported mesh format", ".xyz")
    _fails(capsys, [box, tmp_path / "out.txt"], "unsupported output format", ".txt")
    assert not out.exists()


def test_bad_resolutions_and_devices(tmp_path, capsys, box, shipped_info):
    out = tmp_path / "out.obj"
    _fails(capsys, [box, out, "--res", "48"], "power of two")
    too_big = 2 * max(shipped_info.resolutions)
    _fails(capsys, [box, out, "--res", too_big], f"res {too_big} is not supported", str(shipped_info.resolutions))
    _fails(capsys, [box, out, "--device", "tpu"], "device")
    _fails(capsys, [box, out, "--samples", "0"], "--samples must be a positive integer, got 0")
    if not torch.cuda.is_available():
        _fails(capsys, [box, out, "--device", "cuda"], "no CUDA device")


def test_samples_sets_the_encoder_input_size(box, shipped_info):
    from topomesh.pretrained.reconstruct import default_samples, prepare_input

    default, _ = prepare_input(box, shipped_info, 32)
    more, _ = prepare_input(box, shipped_info, 32, samples=3000)
    assert default.points.shape == (int(shipped_info.data["samples"]), 3) and more.points.shape == (3000, 3)
    # finer than the shipped weights' samples_res (32, where the encoder first trained), the default
    # grows as res^2: 4x at 64, 16x at 128
    assert shipped_info.data["samples_res"] == 32
    assert default_samples(shipped_info, 64) == 4 * shipped_info.data["samples"]
    assert default_samples(shipped_info, 128) == 16 * shipped_info.data["samples"]
    assert bool(torch.isfinite(more.points).all()) and bool((more.points.abs() <= 1).all())
    with pytest.raises(ValueError, match="samples must be a positive integer"):
        prepare_input(box, shipped_info, 32, samples=2.5)


def test_bad_weights(tmp_path, capsys, box):
    out = tmp_path / "out.obj"
    cut = tmp_path / "cut.pt"
    cut.write_bytes(DEFAULT_WEIGHTS.read_bytes()[:50_000])
    _fails(capsys, [box, out, "--ckpt", cut], "bad weights", "not a readable weights file")
    _fails(capsys, [box, out, "--ckpt", tmp_path / "none.pt"], "bad weights", "not found")
    evil = tmp_path / "evil.pt"
    obj = torch.load(DEFAULT_WEIGHTS, weights_only=True)
    obj["provenance"]["payload"] = Payload()
    torch.save(obj, evil)
    _fails(capsys, [box, out, "--ckpt", evil], "bad weights", "refused", "weights_only=True")
    assert RAN == []
    lone = tmp_path / "lone.ckpt"
    torch.save({"pytorch-lightning_version": "2.6", "state_dict": {}}, lone)
    _fails(capsys, [box, out, "--ckpt", lone], "bad weights", "no config.yaml of its run")
    assert not out.exists()


def test_exit_status_2_from_the_command_line(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "topomesh.cli.reconstruct", str(tmp_path / "none.stl"),
                           str(tmp_path / "out.obj")], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.strip().splitlines()[-1].startswith("topomesh-reconstruct: bad input:")


def test_good_run_writes_a_watertight_mesh_metrics_and_latent(tmp_path, capsys, box, shipped_info):
    res = min(shipped_info.resolutions)
    out, lat = tmp_path / "box_rec.ply", tmp_path / "box.latent.pt"
    assert cli.main([str(box), str(out), "--res", str(res), "--json", "--latent", str(lat)]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["res"] == res and report["faces"] > 0
    for key in ("metrics", "metrics_remeshed"):
        assert {"cd", "f1", "f1_sharp", "anc"} <= set(report[key])
        assert 0.0 <= report[key]["f1"] <= 1.0
    mesh = trimesh.load(out, process=False)
    assert_valid_mesh(torch.from_numpy(np.asarray(mesh.vertices)), torch.from_numpy(np.asarray(mesh.faces)),
                      watertight=True)
    assert len(mesh.faces) == report["faces"]
    latent = load_latent(lat)
    assert latent["coords"].shape[0] == report["latent_voxels"] and latent["res"] == res
    # the .dmc output holds the same surface
    assert cli.main([str(box), str(tmp_path / "box_rec.dmc"), "--res", str(res)]) == 0
    assert "triangles" in capsys.readouterr().out
    decoded = codec.decode((tmp_path / "box_rec.dmc").read_bytes()).to_mesh(world=True)
    assert decoded.faces.shape[0] == report["faces"]


def test_turn_matrix_is_the_rotation_about_x_then_y_then_z():
    from topomesh.pretrained.reconstruct import turn_matrix

    r = turn_matrix([17.0, 23.0, 11.0])
    assert np.allclose(r @ r.T, np.eye(3)) and np.isclose(np.linalg.det(r), 1.0)
    assert np.allclose(r, trimesh.transformations.euler_matrix(*np.radians([17.0, 23.0, 11.0]), "sxyz")[:3, :3])
    with pytest.raises(ValueError, match="three finite angles"):
        turn_matrix([1.0, 2.0])


def test_turn_reconstructs_in_the_turned_pose_and_writes_the_mesh_back_in_the_input_frame(box, shipped_info):
    from topomesh.pretrained.reconstruct import reconstruct, turn_matrix

    model = load_autoencoder()[0]
    res = min(shipped_info.resolutions)
    rec = reconstruct(box, model, shipped_info, res=res, metrics=True, turn=(30.0, 0.0, 0.0))
    assert_valid_mesh(rec.verts, rec.faces, watertight=True)
    # turned back: the output fits the box's own extents (1, 0.7, 0.5) about its centre, not the turned ones
    ext = (rec.verts.max(0).values - rec.verts.min(0).values).double().numpy()
    turned = np.abs(turn_matrix((30.0, 0.0, 0.0))) @ np.array([1.0, 0.7, 0.5])  # the turned box's extents
    assert np.abs(ext - [1.0, 0.7, 0.5]).max() < 0.15 < np.abs(turned - [1.0, 0.7, 0.5]).max()
    # the grid record and the remeshed input stay in the turned frame, where metrics_remeshed is measured
    grid = rec.dmc.to_mesh(world=True).verts.double()
    assert np.abs((grid.max(0).values - grid.min(0).values).numpy() - turned).max() < 0.15
    # against the input (turned back) as close as against the remeshed input (turned): a wrong way back
    # would put the box 30 degrees off its input
    assert abs(rec.metrics["cd"] - rec.metrics_remeshed["cd"]) < 0.005 and rec.metrics["cd"] < 0.05


def test_turn_refuses_a_dmc_output(tmp_path, capsys, box):
    _fails(capsys, [box, tmp_path / "out.dmc", "--turn", "17", "23", "11"], "--turn", "mesh output")


def test_input_chamfer_is_zero_for_the_same_mesh_and_grows_with_a_shift():
    from topomesh.pretrained.reconstruct import input_chamfer

    m = trimesh.creation.box(extents=(1.0, 0.7, 0.5))
    v, f = torch.from_numpy(m.vertices), torch.from_numpy(m.faces)
    assert input_chamfer(v, f, v, f) == 0.0  # the same sample stream on both: exactly 0
    near = input_chamfer(v + torch.tensor([0.05, 0.0, 0.0], dtype=v.dtype), f, v, f)
    far = input_chamfer(v + torch.tensor([0.2, 0.0, 0.0], dtype=v.dtype), f, v, f)
    assert 0.0 < near < far
    assert input_chamfer(v[:0], f[:0], v, f) == float("inf")


def test_best_pose_keeps_the_pose_closest_to_the_input(box, shipped_info):
    from topomesh.pretrained.reconstruct import POSE_TURNS, input_chamfer, reconstruct, reconstruct_best_pose
    from topomesh.remesh.io import load_mesh

    model = load_autoencoder()[0]
    res = min(shipped_info.resolutions)
    best = reconstruct_best_pose(box, model, shipped_info, 3, res=res, metrics=True)
    assert [s["turn"] for s in best.pose_scores] == [None if t is None else list(t) for t in POSE_TURNS[:3]]
    scores = [s["chamfer"] for s in best.pose_scores]
    chosen = POSE_TURNS[scores.index(min(scores))]
    assert best.turn == (None if chosen is None else list(chosen))
    assert_valid_mesh(best.verts, best.faces, watertight=True)
    # the kept mesh is that pose's reconstruction, turned back into the input frame, and its score is its own
    again = reconstruct(box, model, shipped_info, res=res, turn=chosen)
    assert torch.equal(again.faces, best.faces) and torch.allclose(again.verts, best.verts, atol=1e-6)
    v, f = load_mesh(box)
    assert input_chamfer(best.verts, best.faces, torch.from_numpy(v), torch.from_numpy(f)) == pytest.approx(min(scores))
    assert best.metrics["cd"] < 0.05 and best.metrics_remeshed is not None
    with pytest.raises(ValueError, match="poses must be"):
        reconstruct_best_pose(box, model, shipped_info, len(POSE_TURNS) + 1, res=res)
    with pytest.raises(ValueError, match="chooses the turn"):
        reconstruct_best_pose(box, model, shipped_info, 2, res=res, turn=(1.0, 2.0, 3.0))


def test_poses_on_the_command_line(tmp_path, capsys, box, shipped_info):
    res = str(min(shipped_info.resolutions))
    _fails(capsys, [box, tmp_path / "out.obj", "--poses", "0"], "--poses", "from 1")
    _fails(capsys, [box, tmp_path / "out.obj", "--poses", "2", "--turn", "1", "2", "3"], "--poses", "not both")
    _fails(capsys, [box, tmp_path / "out.dmc", "--poses", "2"], "--poses", "mesh output")
    assert cli.main([str(box), str(tmp_path / "out.obj"), "--res", res, "--poses", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["poses"]) == 2 and out["poses"][0]["turn"] is None
    assert out["turn"] in (None, out["poses"][1]["turn"]) and 0.0 <= out["metrics"]["f1"] <= 1.0
