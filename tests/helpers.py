"""Checks and small meshes shared by the tests: mesh invariants, the remesher's output checks, the
shared real meshes' folder."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch
import trimesh

from topomesh.geometry import mesh_ops

REPO = Path(__file__).resolve().parents[1]


def meshes_dir() -> Path:
    """Folder of the shared real test meshes: $TOPOMESH_MESHES, else ../shared/meshes beside the repo."""
    return Path(os.environ.get("TOPOMESH_MESHES", REPO.parent / "shared" / "meshes"))


def assert_valid_mesh(verts: torch.Tensor, faces: torch.Tensor, *, watertight: bool = False,
                      manifold: bool = True, oriented: bool = True) -> None:
    """Indices in range, no repeated vertex in a face, finite values, every vertex used; and, where
    claimed, edge manifoldness, consistent orientation and watertightness."""
    assert verts.dim() == 2 and verts.shape[1] == 3, verts.shape
    assert faces.dim() == 2 and faces.shape[1] == 3, faces.shape
    assert bool(torch.isfinite(verts).all()), "non-finite vertex"
    if faces.numel() == 0:
        return
    assert int(faces.min()) >= 0 and int(faces.max()) < verts.shape[0], "face index out of range"
    f = faces
    assert bool(((f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])).all()), "repeated vertex"
    assert torch.unique(faces).numel() == verts.shape[0], "unused vertices"
    stats = mesh_ops.edge_stats(faces)
    if manifold:
        assert stats.edge_manifold, f"{int((stats.counts > 2).sum())} non-manifold edges"
    if oriented:
        assert stats.consistent, "inconsistent face orientation"
    if watertight:
        assert stats.watertight, f"{int((stats.counts == 1).sum())} boundary edges"


def box_mesh(lo=(-1.0, -1.0, -1.0), hi=(1.0, 1.0, 1.0)) -> tuple[np.ndarray, np.ndarray]:
    """(8, 3) verts and (12, 3) outward faces of an axis-aligned box."""
    m = trimesh.creation.box(bounds=np.array([lo, hi], dtype=np.float64))
    return np.asarray(m.vertices), np.asarray(m.faces)


def check_closed(result, min_area: float = 1e-10):
    """Assert the remeshed output is watertight, edge-manifold, consistently oriented, outward
    (positive volume) and free of degenerate faces; returns the world-space mesh (verts, faces)."""
    result.dmc.validate()
    mesh = result.dmc.to_mesh(world=False)
    v, f = mesh.verts.double().cpu(), mesh.faces.cpu()
    assert mesh.topology.num_open_edges == 0
    assert_valid_mesh(v, f, watertight=True, manifold=True, oriented=True)
    areas = mesh_ops.face_areas(v, f)
    assert float(areas.min()) > min_area, f"degenerate face: min area {float(areas.min()):.3g} voxel^2"
    assert float(mesh_ops.signed_volume(v, f)) > 0, "output is not outward oriented"
    origin = torch.as_tensor(result.dmc.origin, dtype=torch.float64)
    return origin + v * result.dmc.voxel_size, f


def num_components(verts: torch.Tensor, faces: torch.Tensor) -> int:
    return int(torch.unique(mesh_ops.connected_components(verts.shape[0], faces)).numel())
