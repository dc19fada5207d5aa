"""load_mesh errors and repairs, and the topomesh-remesh command line."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest
import trimesh

from tests.helpers import box_mesh
from topomesh.cli.remesh import main
from topomesh.remesh.io import MeshInputError, load_mesh

TRI = "v 0 0 0\nv 1 0 0\nv 0 1 0\n"


def _write(path, text: str):
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("name", "content", "match"),
    [
        ("empty.obj", "", "empty file"),
        ("junk.stl", "this is not a mesh\x00\x01", "no triangles"),
        ("points.obj", TRI, "no triangles"),
        ("nan.obj", "v 0 0 nan\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "NaN or infinite"),
        ("inf.obj", "v 0 0 inf\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "NaN or infinite"),
        ("index.obj", TRI + "f 1 2 9\n", "out of range"),
        ("zero.obj", "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n", "zero area"),
        ("mesh.xyz123", TRI + "f 1 2 3\n", "cannot read mesh"),
    ],
)
def test_bad_files_name_file_and_reason(tmp_path, name, content, match):
    path = _write(tmp_path / name, content)
    with pytest.raises(MeshInputError, match=match) as info:
        load_mesh(path)
    assert str(path) in str(info.value)


def test_ply_index_out_of_range(tmp_path):
    header = ("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
              "element face 1\nproperty list uchar int vertex_indices\nend_header\n")
    path = _write(tmp_path / "bad.ply", header + "0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n")
    with pytest.raises(MeshInputError, match="face indices must lie in"):
        load_mesh(path)


def test_missing_file(tmp_path):
    with pytest.raises(MeshInputError, match="file not found"):
        load_mesh(tmp_path / "nope.obj")


def test_polygons_are_triangulated(tmp_path):
    path = _write(tmp_path / "quad.obj", TRI + "v 1 1 0\nf 1 2 4 3\n")
    v, f = load_mesh(path)
    assert f.shape == (2, 3) and v.shape == (4, 3)
    area = np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1).sum() / 2
    assert area == pytest.approx(1.0)


def test_cli_writes_closed_mesh_in_input_coordinates(tmp_path, capsys):
    v, f = box_mesh((5.0, 5.0, 5.0), (7.0, 6.0, 8.0))
    src = tmp_path / "box.stl"
    trimesh.Trimesh(v, f).export(src)
    out = tmp_path / "out.ply"
    assert main([str(src), str(out), "--res", "24", "--verbose"]) == 0
    text = capsys.readouterr().out
    assert "flood_fill" in text and "wrote" in text
    m = trimesh.load(out, process=False)
    assert m.is_watertight
    assert np.all(m.bounds[0] > 4.8) and np.all(m.bounds[1] < 8.2)


def test_cli_bad_input_is_one_line_and_nonzero(tmp_path, capsys):
    src = _write(tmp_path / "nan.obj", "v 0 0 nan\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    assert main([str(src), str(tmp_path / "o.obj"), "--res", "16"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nan.obj" in err[0] and "NaN" in err[0]


def test_cli_rejects_unknown_output_format(tmp_path, capsys):
    assert main([str(tmp_path / "in.obj"), str(tmp_path / "out.xyz")]) == 2
    assert "unsupported output format" in capsys.readouterr().err


@pytest.mark.skipif(importlib.util.find_spec("topomesh.codec") is None, reason="topomesh.codec not installed")
def test_cli_writes_dmc_container(tmp_path):
    from topomesh.codec import decode

    v, f = box_mesh()
    src = tmp_path / "box.obj"
    trimesh.Trimesh(v, f).export(src)
    out = tmp_path / "box.dmc"
    assert main([str(src), str(out), "--res", "16", "--distance", "l2"]) == 0
    grid = decode(out.read_bytes())
    assert grid.res == 16 and grid.num_voxels > 0
    mesh = grid.to_mesh()
    assert trimesh.Trimesh(mesh.verts.numpy(), mesh.faces.numpy(), process=False).is_watertight
