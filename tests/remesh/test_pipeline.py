"""End-to-end remeshing of synthetic inputs: closedness, topology, the L∞ vs L2 envelope; a band too
large for the free memory is refused with a clear error."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import trimesh

from tests.helpers import box_mesh, check_closed, num_components
from topomesh.cli.remesh import main as remesh_main
from topomesh.geometry.mesh_ops import face_areas
from topomesh.remesh import pipeline
from topomesh.remesh.errors import MeshInputError
from topomesh.remesh.pipeline import Remesher, RemeshMemoryError, remesh
from topomesh.utils.memory import available_memory

RES = 32


def test_single_triangle_becomes_a_closed_thin_shell():
    v = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    r = remesh(v, np.array([[0, 1, 2]]), res=RES)
    wv, wf = check_closed(r)
    assert num_components(wv, wf) == 1
    # a thin shell around the triangle: both sides (2 x 0.5) grown by at most kappa * eps past the
    # edges (perimeter 2 + sqrt 2), plus the rim; the planes are offset by eps exactly
    vox = r.dmc.voxel_size
    grow = 2.0 * 0.75 * vox
    area = float(face_areas(wv, wf).sum())
    assert 1.0 < area < 1.1 * (2 * (0.5 + 3.42 * grow + math.pi * grow**2) + 3.42 * 2 * 0.75 * vox)
    assert float(wv[:, 2].abs().max()) < (0.75 + 0.02) * vox


def test_box_inside_box_leaves_no_internal_shell():
    v1, f1 = box_mesh((-1, -1, -1), (1, 1, 1))
    v2, f2 = box_mesh((-0.4, -0.4, -0.4), (0.4, 0.4, 0.4))
    v = np.concatenate((v1, v2))
    f = np.concatenate((f1, f2 + len(v1)))
    wv, wf = check_closed(remesh(v, f, res=RES))
    assert num_components(wv, wf) == 1
    assert float(wv.abs().max()) > 0.99  # the outer box, not the inner one


def test_separate_boxes_stay_separate():
    v1, f1 = box_mesh((-1, -1, -1), (-0.2, 1, 1))
    v2, f2 = box_mesh((0.2, -1, -1), (1, 1, 1))
    wv, wf = check_closed(remesh(np.concatenate((v1, v2)), np.concatenate((f1, f2 + 8)), res=RES))
    assert num_components(wv, wf) == 2


def test_open_box_closes_around_its_walls():
    v, f = box_mesh()
    top = v[f].mean(axis=1)[:, 2] > 0.99
    r = remesh(v, f[~top], res=RES)
    wv, wf = check_closed(r)
    # an open box is a cup: the thin shell around its walls is one closed surface (genus 0)
    assert num_components(wv, wf) == 1
    from topomesh.geometry.mesh_ops import euler_characteristic

    assert euler_characteristic(wv.shape[0], wf) == 2


@pytest.mark.parametrize("distance", ["linf", "l2"])
def test_cube_envelope_volume(distance):
    """The L∞ envelope of a cube is the cube grown by eps (sharp corners); the L2 one is rounded:
    volume (L + 2e)^3 - (8 - 4 pi / 3) e^3 - 3 (4 - pi) L e^2."""
    v, f = box_mesh()
    eps = 1.0
    r = remesh(v, f, res=RES, distance=distance, eps=eps, surface="envelope")
    wv, wf = check_closed(r)
    from topomesh.geometry.mesh_ops import signed_volume

    vol = float(signed_volume(wv, wf))
    e = eps * r.dmc.voxel_size
    sharp = (2 + 2 * e) ** 3
    rounded = sharp - (8 - 4 * math.pi / 3) * e**3 - 3 * (4 - math.pi) * 2 * e**2
    expected = sharp if distance == "linf" else rounded
    assert vol == pytest.approx(expected, rel=5e-3)
    # the L∞ cube keeps its corners: some vertex lies within 0.05 voxel of the grown corner
    if distance == "linf":
        corner = torch.full((3,), 1 + e, dtype=wv.dtype)
        assert float((wv - corner).norm(dim=1).min()) < 0.05 * r.dmc.voxel_size


@pytest.mark.parametrize("surface", ["envelope", "true"])
def test_output_maps_back_to_input_coordinates(surface):
    """The envelope is eps outside the box; the true surface is on it."""
    v, f = box_mesh((10.0, 20.0, 30.0), (12.0, 21.0, 35.0))
    r = remesh(v, f, res=RES, eps=0.75, surface=surface)
    wv, _ = check_closed(r)
    e = 0.75 * r.dmc.voxel_size if surface == "envelope" else 0.0
    np.testing.assert_allclose(wv.min(0).values.numpy(), np.array([10, 20, 30]) - e, atol=0.05 * r.dmc.voxel_size)
    np.testing.assert_allclose(wv.max(0).values.numpy(), np.array([12, 21, 35]) + e, atol=0.05 * r.dmc.voxel_size)


def test_accepts_torch_input_and_reports_stage_times():
    v, f = box_mesh()
    r = Remesher(res=16, distance="l2")(torch.as_tensor(v, dtype=torch.float32), torch.as_tensor(f))
    check_closed(r)
    for stage in ("prepare", "voxelise", "distance", "flood_fill", "crossings", "qef", "split", "total"):
        assert r.timings[stage] >= 0
    assert r.timings["total"] == pytest.approx(sum(t for k, t in r.timings.items() if k != "total"))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"res": 4}, "res must be"), ({"res": 32.0}, "res must be"), ({"distance": "l1"}, "distance must be"),
     ({"eps": 0.5}, "eps must be"), ({"eps": float("nan")}, "eps must be"),
     ({"crossing_iters": 0}, "crossing_iters"), ({"device": "meta"}, "device must be")],
)
def test_bad_parameters(kwargs, match):
    v, f = box_mesh()
    with pytest.raises(ValueError, match=match):
        remesh(v, f, **kwargs)


def test_a_band_too_large_for_the_free_memory_is_refused_before_the_heavy_stages(monkeypatch, tmp_path, capsys):
    v, f = box_mesh()
    monkeypatch.setattr(pipeline, "available_memory", lambda: 1000)  # bytes
    msg = r"remeshing at res 16 needs about .* GiB of memory \(\d[\d,]* band corners\)"
    with pytest.raises(RemeshMemoryError, match=msg):
        remesh(v, f, res=16)
    monkeypatch.setenv(pipeline.MEMORY_CHECK_ENV, "0")  # the escape hatch
    assert remesh(v, f, res=16).dmc.num_voxels > 0
    monkeypatch.delenv(pipeline.MEMORY_CHECK_ENV)
    mesh_path = tmp_path / "box.obj"
    trimesh.Trimesh(v, f).export(mesh_path)
    assert remesh_main([str(mesh_path), str(tmp_path / "out.obj"), "--res", "16"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "needs about" in err[0] and "GiB is available" in err[0]


def test_check_memory_passes_what_fits_and_ignores_cuda():
    pipeline.check_memory(1000, 16, "cpu", available=1000 * pipeline.PEAK_BYTES_PER_BAND_CORNER)
    with pytest.raises(RemeshMemoryError):
        pipeline.check_memory(1001, 16, "cpu", available=1000 * pipeline.PEAK_BYTES_PER_BAND_CORNER)
    pipeline.check_memory(10**12, 16, "cuda", available=0)  # torch raises its own error there


def test_available_memory_is_positive_where_it_can_be_read():
    avail = available_memory()
    assert avail is None or avail > 0


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the error without a GPU")
def test_cuda_without_gpu_is_a_clear_error():
    v, f = box_mesh()
    with pytest.raises(ValueError, match="CUDA is not available"):
        remesh(v, f, res=16, device="cuda")


@pytest.mark.parametrize(
    ("verts", "faces", "match"),
    [
        (np.zeros((0, 3)), np.zeros((0, 3), dtype=int), "empty"),
        (np.array([[0, 0, np.nan], [1, 0, 0], [0, 1, 0]]), np.array([[0, 1, 2]]), "NaN or infinite"),
        (np.array([[0, 0, np.inf], [1, 0, 0], [0, 1, 0]]), np.array([[0, 1, 2]]), "NaN or infinite"),
        (np.eye(3), np.array([[0, 1, 3]]), "face indices must lie in"),
        (np.eye(3), np.array([[0, -1, 2]]), "face indices must lie in"),
        (np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0]]), np.array([[0, 1, 2]]), "zero area"),
        (np.eye(3), np.array([[0, 1, 1]]), "zero area"),
        (np.eye(3), np.array([[0, 1, 2, 0]]), r"shape \(F, 3\)"),
        (np.eye(4)[:, :2], np.array([[0, 1, 2]]), r"shape \(V, 3\)"),
        (np.eye(3), np.array([[0.5, 1, 2]]), "integer indices"),
    ],
)
def test_bad_arrays(verts, faces, match):
    with pytest.raises(MeshInputError, match=match):
        remesh(verts, faces, res=16)


@pytest.mark.parametrize("name", ["linf", "l2"])
def test_remesher_configs_instantiate(name):
    from pathlib import Path

    from hydra.utils import instantiate
    from omegaconf import OmegaConf

    cfg = OmegaConf.load(Path(__file__).resolve().parents[2] / "conf" / "remesher" / f"{name}.yaml")
    remesher = instantiate(cfg, res=16)
    assert isinstance(remesher, Remesher) and remesher.distance == name and remesher.res == 16
    v, f = box_mesh()
    check_closed(remesher(v, f))
