"""Pure tensor helpers on triangle meshes: normals, areas, volume, edges and topology checks."""

from __future__ import annotations

from dataclasses import dataclass

import torch


def face_normals(verts: torch.Tensor, faces: torch.Tensor, normalize: bool = True) -> torch.Tensor:
    """(F, 3) face normals (unit, or area-weighted x2 when normalize=False). verts (V, 3), faces (F, 3)."""
    v = verts[faces]  # (F, 3, 3)
    n = torch.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0], dim=1)
    return torch.nn.functional.normalize(n, dim=1, eps=1e-20) if normalize else n


def face_areas(verts: torch.Tensor, faces: torch.Tensor) -> torch.Tensor:
    """(F,) triangle areas."""
    return face_normals(verts, faces, normalize=False).norm(dim=1) / 2


def surface_area(verts: torch.Tensor, faces: torch.Tensor) -> torch.Tensor:
    return face_areas(verts, faces).sum()


def signed_volume(verts: torch.Tensor, faces: torch.Tensor) -> torch.Tensor:
    """Enclosed volume (positive for outward-oriented closed meshes)."""
    v = verts[faces]
    return (v[:, 0] * torch.cross(v[:, 1], v[:, 2], dim=1)).sum() / 6


@dataclass(frozen=True)
class EdgeStats:
    """Undirected edges of a mesh and how many faces use each, and whether directed edges pair up."""

    edges: torch.Tensor  # (E, 2) sorted vertex pairs
    counts: torch.Tensor  # (E,) faces per edge
    consistent: bool  # each directed edge occurs at most once (consistent orientation)

    @property
    def watertight(self) -> bool:
        return bool((self.counts == 2).all())

    @property
    def edge_manifold(self) -> bool:
        return bool((self.counts <= 2).all())


def edge_stats(faces: torch.Tensor) -> EdgeStats:
    """Edge statistics of a triangle mesh, faces (F, 3). Vertex pairs are sorted as int64 keys
    ``a * V + b`` (a 1-D sort, the same order as ``torch.unique(pairs, dim=0)``, whose row-wise sort is
    about 60x slower on a CPU: 12.5 s against 0.2 s for 1.3 M faces; ``scripts/bench/edge_stats.py``)."""
    directed = torch.cat((faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]])).long()  # (3F, 2)
    n = int(directed.max()) + 1 if directed.numel() else 1
    lo, hi = directed.min(dim=1).values, directed.max(dim=1).values
    keys, counts = torch.unique(lo * n + hi, return_counts=True)
    n_directed = torch.unique(directed[:, 0] * n + directed[:, 1]).numel()
    edges = torch.stack((keys // n, keys % n), dim=1).to(faces.dtype)
    return EdgeStats(edges, counts, n_directed == directed.shape[0])


def euler_characteristic(num_verts: int, faces: torch.Tensor) -> int:
    """V - E + F counting only vertices used by faces."""
    used = torch.unique(faces).numel()
    return used - edge_stats(faces).edges.shape[0] + faces.shape[0]


def connected_components(num_verts: int, faces: torch.Tensor) -> torch.Tensor:
    """(V,) component label per vertex (label propagation over edges; unused vertices get their own)."""
    lab = torch.arange(num_verts, device=faces.device)
    if faces.numel() == 0:
        return lab
    e = torch.cat((faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]))
    while True:
        m = torch.minimum(lab[e[:, 0]], lab[e[:, 1]])
        new = lab.clone()
        new.scatter_reduce_(0, e[:, 0], m, reduce="amin")
        new.scatter_reduce_(0, e[:, 1], m, reduce="amin")
        new = new[new]  # pointer jumping
        if torch.equal(new, lab):
            return lab
        lab = new
