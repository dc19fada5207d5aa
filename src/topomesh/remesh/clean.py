"""Input checks, cleaning and the adjacency the L∞ distance needs (pure torch, on the caller's device).

``clean_mesh`` turns user arrays into a ``CleanMesh``: vertices welded (exact duplicates merged,
so triangle soups and split seams get shared edges), faces that are degenerate after welding
(repeated index or zero area) dropped, and CSR tables from every vertex and every undirected edge
to the faces through it. Each face is also marked *closed* when its connected component is a closed,
consistently oriented surface (every undirected edge used as often in one direction as in the
other, so the generalized winding number of the component is an integer off the surface): the
true-surface output classifies lattice corners by winding number only near such components.
Bad input raises ``MeshInputError`` naming the problem.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from topomesh.remesh.errors import MeshInputError

CLOSED_WELD = 1e-6  # of the bounding-box diagonal: vertices this close join one edge for the closedness test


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
        component: (F,) int64 connected component of each face (vertex-connected, labels in [0, C)).
        closed: (F,) bool the face's component is closed and consistently oriented (see module docstring).
        weld: (V,) int64 label per vertex that merges vertices within ``CLOSED_WELD`` of each other (the
            welding under which ``component`` and ``closed`` are computed).
    """

    verts: torch.Tensor
    faces: torch.Tensor
    face_edge: torch.Tensor
    edge_offsets: torch.Tensor
    edge_faces: torch.Tensor
    vert_offsets: torch.Tensor
    vert_faces: torch.Tensor
    num_dropped: int
    component: torch.Tensor
    closed: torch.Tensor
    weld: torch.Tensor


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


def _snap_labels(verts: torch.Tensor, tol: float) -> torch.Tensor:
    """(V,) labels that merge vertices on one cell of a grid of ``tol`` (<= 1e-6) times the bounding-box
    diagonal; one int64 key per vertex (21 bits per axis), so a 1-D unique does it."""
    lo = verts.min(dim=0).values
    cell = max(float((verts.max(dim=0).values - lo).norm()) * tol, 1e-300)
    q = torch.round((verts - lo) / cell).long().clamp_(0, (1 << 21) - 1)
    return torch.unique((q[:, 0] << 42) | (q[:, 1] << 21) | q[:, 2], return_inverse=True)[1]


def vertex_components(num_verts: int, faces: torch.Tensor) -> torch.Tensor:
    """(V,) label per vertex, the smallest vertex index of its connected component (unused vertices
    are their own): hook each edge's larger root onto the smaller one, then jump pointers to the
    roots, until every edge joins equal labels (O(log V) rounds; plain label propagation needs as
    many rounds as the mesh is long)."""
    lab = torch.arange(num_verts, device=faces.device)
    if faces.numel() == 0:
        return lab
    u = faces.reshape(-1)
    v = faces[:, [1, 2, 0]].reshape(-1)
    while True:
        lu, lv = lab[u], lab[v]
        diff = lu != lv
        if not bool(diff.any()):
            return lab
        lab.scatter_reduce_(0, torch.maximum(lu, lv)[diff], torch.minimum(lu, lv)[diff], reduce="amin")
        while True:
            nxt = lab[lab]
            if torch.equal(nxt, lab):
                break
            lab = nxt


def _closed_components(f: torch.Tensor, lab: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Per face of f (F, 3), with vertices welded by the labels lab (V,) (``_snap_labels``): its
    component label (F,) and whether that component is
    closed and consistently oriented (F,) bool: each undirected edge is traversed as often a -> b as
    b -> a by the component's faces (non-manifold edges may count, if balanced). Vertices closer
    than ``CLOSED_WELD`` of the diagonal count as one here (CAD exports often split a seam by 1e-16),
    so hairline cracks do not make a part open; its winding number is unaffected by them."""
    fw = lab[f]
    nv = int(lab.max()) + 1
    ok = (fw[:, 0] != fw[:, 1]) & (fw[:, 1] != fw[:, 2]) & (fw[:, 0] != fw[:, 2])
    a = fw[ok].reshape(-1)
    b = fw[ok][:, [1, 2, 0]].reshape(-1)
    key = torch.minimum(a, b) * nv + torch.maximum(a, b)
    uniq, inv = torch.unique(key, return_inverse=True)
    bal = torch.zeros(uniq.numel(), dtype=torch.int64, device=f.device).index_add_(
        0, inv, torch.where(a < b, 1, -1).to(torch.int64))
    comp_of_vert = vertex_components(nv, fw)
    _, comp = torch.unique(comp_of_vert[fw[:, 0]], return_inverse=True)
    open_comp = torch.zeros(int(comp.max()) + 1, dtype=torch.bool, device=f.device)
    bad_face = (bal[inv] != 0).reshape(-1, 3).any(dim=1)
    open_comp[comp[ok][bad_face]] = True
    return comp, ~open_comp[comp]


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
    # closedness before zero-area faces go: a sliver's edges balance its neighbours' (its removal
    # changes no winding number), while faces with a repeated index traverse no real edge
    if not bool(keep.any()):
        raise MeshInputError(f"all {nf0} faces have zero area (degenerate); there is no surface to remesh")
    weld = _snap_labels(uv, CLOSED_WELD)
    comp, closed = _closed_components(f[distinct], weld)
    comp, closed = comp[keep[distinct]], closed[keep[distinct]]
    f = f[keep]
    return _with_tables(uv, f, nf0 - f.shape[0], comp, closed, weld)


def _with_tables(verts: torch.Tensor, f: torch.Tensor, num_dropped: int, comp: torch.Tensor,
                 closed: torch.Tensor, weld: torch.Tensor) -> CleanMesh:
    """CleanMesh of the used vertices of verts (V, 3) and faces f (F, 3), with its incidence tables."""
    device = f.device
    used, f_compact = torch.unique(f, return_inverse=True)
    uv, f = verts[used], f_compact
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
                     num_dropped=num_dropped, component=torch.unique(comp, return_inverse=True)[1], closed=closed,
                     weld=torch.unique(weld[used], return_inverse=True)[1])


def submesh(mesh: CleanMesh, keep: torch.Tensor) -> CleanMesh:
    """The faces of ``mesh`` where keep (F,) bool is true, with their own tables (``num_dropped`` 0)."""
    if not bool(keep.any()):
        raise ValueError("submesh needs at least one face")
    return _with_tables(mesh.verts, mesh.faces[keep], 0, mesh.component[keep], mesh.closed[keep], mesh.weld)
