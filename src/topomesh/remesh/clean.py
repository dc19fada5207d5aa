"""Input checks, cleaning and the adjacency the L∞ distance needs (pure torch, on the caller's device).

``clean_mesh`` turns user arrays into a ``CleanMesh``: vertices welded (exact duplicates merged,
so triangle soups and split seams get shared edges), faces that are degenerate after welding
(repeated index or zero area) dropped, and CSR tables from every vertex and every undirected edge
to the faces through it. Bad input raises ``MeshInputError`` naming the problem.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from topomesh.remesh.errors import MeshInputError


@dataclass(frozen=True)
class CleanMesh:
    """A welded triangle mesh with its incidence tables.

    Attributes:
        verts: (V, 3) float64 positions (input coordinates).
        faces: (F, 3) int64 triangles, none degenerate.
        face_edge: (F, 3) int64 undirected edge id of the edge opposite each face corner.
        edge_offsets: (E + 1,) int64 CSR offsets into ``edge_faces``.
        edge_faces: (3F,) int64 faces through each edge.
        vert_offsets: (V + 1,) int64 CSR offsets into ``vert_faces``.
        vert_faces: (3F,) int64 faces through each vertex.
        num_dropped: faces dropped as degenerate.
    """

    verts: torch.Tensor
    faces: torch.Tensor
    face_edge: torch.Tensor
    edge_offsets: torch.Tensor
    edge_faces: torch.Tensor
    vert_offsets: torch.Tensor
    vert_faces: torch.Tensor
    num_dropped: int


def as_tensor(x, name: str, device: torch.device) -> torch.Tensor:
    if isinstance(x, torch.Tensor):
        return x.detach().to(device)
    try:
        return torch.as_tensor(np.asarray(x), device=device)
    except (TypeError, ValueError) as exc:
        raise MeshInputError(f"{name} cannot be converted to an array: {exc}") from exc


def check_arrays(verts, faces, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
    """Validated (V, 3) float64 verts and (F, 3) int64 faces, or MeshInputError."""
    v = as_tensor(verts, "verts", device)
    f = as_tensor(faces, "faces", device)
    if v.dim() != 2 or v.shape[1] != 3:
        raise MeshInputError(f"verts must have shape (V, 3), got {tuple(v.shape)}")
    if f.dim() != 2 or f.shape[1] != 3:
        raise MeshInputError(f"faces must have shape (F, 3) (triangles), got {tuple(f.shape)}")
    if v.shape[0] == 0 or f.shape[0] == 0:
        raise MeshInputError(f"mesh is empty ({v.shape[0]} vertices, {f.shape[0]} faces)")
    if not (v.dtype.is_floating_point or v.dtype in (torch.int32, torch.int64, torch.int16, torch.uint8)):
        raise MeshInputError(f"verts must be numeric, got dtype {v.dtype}")
    if f.dtype == torch.bool or f.is_complex() or (f.dtype.is_floating_point and not bool((f == f.round()).all())):
        raise MeshInputError(f"faces must hold integer indices, got dtype {f.dtype}")
    v = v.to(torch.float64)
    f = f.to(torch.int64)
    bad = ~torch.isfinite(v).all(dim=1)
    if bool(bad.any()):
        raise MeshInputError(f"{int(bad.sum())} vertex(es) have NaN or infinite coordinates "
                             f"(first: vertex {int(torch.nonzero(bad)[0])})")
    lo, hi = int(f.min()), int(f.max())
    if lo < 0 or hi >= v.shape[0]:
        raise MeshInputError(f"face indices must lie in [0, {v.shape[0] - 1}] for {v.shape[0]} vertices, "
                             f"got values in [{lo}, {hi}]")
    return v, f


def _csr(keys: torch.Tensor, values: torch.Tensor, n: int) -> tuple[torch.Tensor, torch.Tensor]:
    order = torch.argsort(keys, stable=True)
    counts = torch.bincount(keys, minlength=n)
    offsets = torch.zeros(n + 1, dtype=torch.int64, device=keys.device)
    offsets[1:] = torch.cumsum(counts, 0)
    return offsets, values[order]


def clean_mesh(verts, faces, device: torch.device | str = "cpu") -> CleanMesh:
    """Check, weld and clean a triangle mesh; see the module docstring.

    Args:
        verts: (V, 3) float array or tensor.  faces: (F, 3) int array or tensor.
        device: where the tables are built (the remesher's device).
    """
    device = torch.device(device)
    v, f = check_arrays(verts, faces, device)
    # weld exact duplicates (STL soups store every triangle's corners separately)
    uv, inv = torch.unique(v, dim=0, return_inverse=True)
    f = inv[f]
    p = uv[f]  # (F, 3, 3)
    area2 = torch.linalg.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], dim=1).norm(dim=1)
    scale = float((uv.max(0).values - uv.min(0).values).max())
    distinct = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
    keep = distinct & (area2 > scale * scale * 1e-14)
    nf0 = f.shape[0]
    f = f[keep]
    if f.shape[0] == 0:
        raise MeshInputError(f"all {nf0} faces have zero area (degenerate); there is no surface to remesh")
    used, f_compact = torch.unique(f, return_inverse=True)
    uv, f = uv[used], f_compact
    nv, nf = uv.shape[0], f.shape[0]

    # edge opposite corner i of each face: (f[(i+1)%3], f[(i+2)%3])
    a = f[:, [1, 2, 0]].reshape(-1)
    b = f[:, [2, 0, 1]].reshape(-1)
    ekey = torch.minimum(a, b) * nv + torch.maximum(a, b)
    _, edge_id = torch.unique(ekey, return_inverse=True)
    ne = int(edge_id.max()) + 1
    face_of = torch.arange(nf, device=device).repeat_interleave(3)
    edge_offsets, edge_faces = _csr(edge_id, face_of, ne)
    vert_offsets, vert_faces = _csr(f.reshape(-1), face_of, nv)
    return CleanMesh(verts=uv, faces=f, face_edge=edge_id.reshape(nf, 3), edge_offsets=edge_offsets,
                     edge_faces=edge_faces, vert_offsets=vert_offsets, vert_faces=vert_faces,
                     num_dropped=nf0 - nf)
