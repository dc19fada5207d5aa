"""Mesh-level losses on DMC meshes matched to the GT through their correspondence keys.

Both meshes come from DMC on grids at the same resolution, so a dual vertex is named by
``topology.vert_keys`` (voxel key, group) and a quad by ``topology.quad_keys`` (its grid edge).
Positions are in grid units (1 = one voxel), which keeps the weights comparable across the
progressive-resolution schedule.

Normal loss and the 4-triangle split (paper Fig. 4). In training FlexiCubes splits quad q into the
fan triangles ``(q_k, q_{k+1}, centre)``, k = 0..3, each over one quad side; the GT quad has two
triangles split along a diagonal. Quad corners are compared by their *slot* around the grid edge
(the cell they come from), which does not depend on either quad's orientation flip. Each fan
triangle is supervised by the GT triangle that contains its quad side: for the GT diagonal 0-2,
sides 0-1 and 1-2 map to the GT triangle through slot 1 and sides 2-3 and 3-0 to the one through
slot 3; for the diagonal 1-3, sides 3-0 and 0-1 map to the triangle through slot 0 and sides 1-2 and
2-3 to the one through slot 2. So every GT triangle supervises exactly two predicted triangles (it
is "duplicated"). A 2-triangle prediction maps each triangle to the GT triangle sharing most slots
(the same triangle when the diagonals agree).
"""

from __future__ import annotations

import torch

from topomesh.geometry import dmc_tables as T
from topomesh.geometry.dmc import DMCTopology
from topomesh.geometry.flexicubes import DMCMesh
from topomesh.geometry.grid import device_const
from topomesh.geometry.mesh_ops import face_normals
from topomesh.losses.items import item_mean, voxel_items
from topomesh.models.targets import match_keys

_POPCOUNT4 = [bin(i).count("1") for i in range(16)]


def _vert_items(mesh: DMCMesh, voxel_batch: torch.Tensor | None) -> torch.Tensor:
    topo = mesh.topology
    return voxel_items(topo.grid, voxel_batch)[topo.vert_voxel]


def vertex_l1_per_item(mesh: DMCMesh, gt_mesh: DMCMesh, voxel_batch: torch.Tensor | None = None,
                       num_items: int = 1) -> torch.Tensor:
    """(num_items,) ``vertex_l1`` of each grid of a tiled batch (``voxel_batch`` (N,) the item of each
    predicted voxel; None for a single grid)."""
    pt, gtt = mesh.topology, gt_mesh.topology
    if gtt.num_verts == 0:
        return mesh.verts.new_zeros(num_items) + mesh.verts.sum() * 0
    idx = match_keys(pt.vert_keys, gtt.vert_keys)
    err = (mesh.verts[: pt.num_verts] - gt_mesh.verts[idx.clamp(min=0)].to(mesh.verts.dtype)).abs()
    # unmatched vertices go to an extra item that is dropped (no mask, so no wait on the device)
    items = torch.where(idx >= 0, _vert_items(mesh, voxel_batch), torch.full_like(idx, num_items))
    return item_mean(err, items, num_items + 1)[:num_items]


def vertex_l1(mesh: DMCMesh, gt_mesh: DMCMesh) -> torch.Tensor:
    """Mean absolute coordinate error (grid units) over the dual vertices whose key both meshes share
    (without teacher forcing, cells whose predicted case differs from the GT's keep only the
    (voxel, group) names they have in common); 0 when none match."""
    return vertex_l1_per_item(mesh, gt_mesh)[0]


def quad_slots(topo: DMCTopology) -> torch.Tensor:
    """(Q, 4) slot (around the quad's grid edge, ``dmc_tables.EDGE_SLOT_OFFSETS``) of each quad corner,
    found by matching the quad's cells against the edge's cells by slot."""
    cells = topo.grid.edge_voxels[topo.quad_edge]  # (Q, 4) by slot
    return (topo.quad_voxels[:, :, None] == cells[:, None, :]).long().argmax(dim=2)


def _triangle_positions(mesh: DMCMesh) -> torch.Tensor:
    """(Q, T_q, P) quad-corner positions used by each triangle of each quad (P = 2 for the fan
    triangles, whose third vertex is the centre; P = 3 for the 2-triangle split)."""
    dev = mesh.faces.device
    q = mesh.topology.quads.shape[0]
    if mesh.split_02 is None:
        fan = device_const([[0, 1], [1, 2], [2, 3], [3, 0]], dev)
        return fan[None].expand(q, -1, -1)
    d02 = device_const(T.QUAD_TRIS_02, dev)
    d13 = device_const(T.QUAD_TRIS_13, dev)
    return torch.where(mesh.split_02[:, None, None], d02[None], d13[None])


def _slot_masks(mesh: DMCMesh) -> torch.Tensor:
    """(Q, T_q) 4-bit mask of the slots each triangle touches."""
    slots = quad_slots(mesh.topology)  # (Q, 4)
    pos = _triangle_positions(mesh)  # (Q, T_q, P)
    s = torch.gather(slots[:, None, :].expand(-1, pos.shape[1], -1), 2, pos)  # (Q, T_q, P)
    return (1 << s).sum(dim=2)


def match_triangles(mesh: DMCMesh, gt_mesh: DMCMesh) -> tuple[torch.Tensor, torch.Tensor]:
    """Pairs (predicted triangle, GT triangle) that supervise each other (see module docstring).

    Returns (pred_faces (M,), gt_faces (M,)) indices into ``mesh.faces`` and ``gt_mesh.faces``, over
    the quads both meshes share. The GT must use the 2-triangle split.
    """
    if gt_mesh.split_02 is None:
        raise ValueError("the GT mesh must use the 2-triangle (inference) split")
    dev = mesh.faces.device
    gq = match_keys(mesh.topology.quad_keys, gt_mesh.topology.quad_keys)  # (Qp,)
    pq = torch.nonzero(gq >= 0).squeeze(1)
    gq = gq[pq]
    pmask = _slot_masks(mesh)[pq]  # (M, T_q)
    gmask = _slot_masks(gt_mesh)[gq]  # (M, 2)
    pop = device_const(_POPCOUNT4, dev)
    overlap = pop[pmask[:, :, None] & gmask[:, None, :]]  # (M, T_q, 2)
    j = overlap.argmax(dim=2)  # ties (2-triangle split on the other diagonal) take the first
    per = pmask.shape[1]
    pred_faces = (pq[:, None] * per + torch.arange(per, device=dev)[None]).reshape(-1)
    gt_faces = (gq[:, None] * 2 + j).reshape(-1)
    return pred_faces, gt_faces


def normal_l1_per_item(mesh: DMCMesh, gt_mesh: DMCMesh, voxel_batch: torch.Tensor | None = None,
                       num_items: int = 1) -> torch.Tensor:
    """(num_items,) ``normal_l1`` of each grid of a tiled batch (arguments as ``vertex_l1_per_item``)."""
    pf, gf = match_triangles(mesh, gt_mesh)
    n_pred = face_normals(mesh.verts, mesh.faces[pf])
    n_gt = face_normals(gt_mesh.verts.to(mesh.verts.dtype), gt_mesh.faces[gf])
    quad = mesh.face_quad[pf]
    items = voxel_items(mesh.topology.grid, voxel_batch)[mesh.topology.quad_voxels[quad, 0]]
    return item_mean((n_pred - n_gt).abs(), items, num_items)


def normal_l1(mesh: DMCMesh, gt_mesh: DMCMesh) -> torch.Tensor:
    """Mean absolute error of unit face normals between matched triangles (``match_triangles``);
    0 when the meshes share no quad."""
    return normal_l1_per_item(mesh, gt_mesh)[0]
