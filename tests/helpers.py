"""Invariant checks shared by the tests."""

from __future__ import annotations

import os
from pathlib import Path

import torch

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
