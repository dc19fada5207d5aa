"""Grid-scale sharp-edge F1: do the output's sharp edges lie where the input's are, to a fraction of a voxel?

The paper's F1-Sharp (``mesh_metrics.sharp_f1``) asks whether surface samples near the GT's sharp
edges are close to the other surface, at the global tau (1 % of the frame): an edge displaced by a
voxel, or rounded off, still passes at fine resolutions. This metric compares the *sharp edges
themselves*, with a tolerance given in voxels of the remeshing grid:

* Sharp edges of a mesh: edges whose two faces' normals differ by >= ``angle`` degrees after welding
  (``sampling.edge_angles``; non-manifold edges count as sharp, boundary edges do not).
* Samples: each sharp edge cut into pieces no longer than ``spacing_vox`` voxels, with both ends and
  every cut point kept (deterministic, so identical meshes score exactly 1).
* precision = fraction of the pred's samples within ``tau_vox`` voxels of a GT sample; recall = the
  fraction of GT samples within ``tau_vox`` of a pred sample; F1 = 2PR / (P + R).

NaN when the GT has no sharp edge (undefined); 0 when the pred has none but the GT has.
"""

from __future__ import annotations

import math

import torch

from topomesh.metrics.knn import nearest
from topomesh.metrics.sampling import DEFAULT_SHARP_ANGLE, check_mesh, edge_angles

DEFAULT_TAU_VOX = 0.5
DEFAULT_SPACING_VOX = 0.25


def sharp_edge_points(verts: torch.Tensor, faces: torch.Tensor, spacing: float,
                      angle: float = DEFAULT_SHARP_ANGLE) -> torch.Tensor:
    """(S, 3) points along the sharp edges of a mesh (V, 3) / (F, 3), at most ``spacing`` apart along each
    edge (its ends included), in verts' dtype and device; (0, 3) when it has no sharp edge."""
    if not spacing > 0:
        raise ValueError(f"spacing must be > 0, got {spacing}")
    if not 0.0 < angle <= 180.0:
        raise ValueError(f"sharp angle must be in (0, 180] degrees, got {angle}")
    check_mesh(verts, faces)
    ea = edge_angles(verts, faces)
    e = ea.edges[ea.angles >= angle]  # NaN (boundary) compares False
    if e.shape[0] == 0:
        return torch.zeros(0, 3, dtype=verts.dtype, device=verts.device)
    v = ea.verts.double()
    a, b = v[e[:, 0]], v[e[:, 1]]
    pieces = torch.ceil((b - a).norm(dim=1) / spacing).clamp(min=1).long()  # (E,)
    edge = torch.repeat_interleave(torch.arange(e.shape[0], device=v.device), pieces + 1)
    start = torch.cumsum(pieces + 1, 0) - (pieces + 1)
    k = torch.arange(edge.shape[0], device=v.device) - start[edge]
    t = (k.double() / pieces[edge].double())[:, None]
    return (a[edge] + t * (b[edge] - a[edge])).to(verts.dtype)


def grid_sharp_f1(pred_verts: torch.Tensor, pred_faces: torch.Tensor, gt_verts: torch.Tensor,
                  gt_faces: torch.Tensor, voxel_size: float, tau_vox: float = DEFAULT_TAU_VOX,
                  angle: float = DEFAULT_SHARP_ANGLE, spacing_vox: float = DEFAULT_SPACING_VOX,
                  backend: str = "auto") -> dict:
    """Sharp-edge precision, recall and F1 at ``tau_vox`` voxels (see the module docstring).

    Args:
        pred_verts, pred_faces, gt_verts, gt_faces: meshes (V, 3) / (F, 3) in the same coordinates.
        voxel_size: one voxel in those coordinates (e.g. ``DMCGrid.voxel_size`` for world meshes).
        tau_vox: tolerance in voxels.  angle: sharpness threshold in degrees.
        spacing_vox: the samples' spacing along an edge, in voxels (discretisation error <= half of it).
    Returns:
        dict of floats ``precision_sharp_vox``, ``recall_sharp_vox``, ``f1_sharp_vox`` and the sample
        counts ``pred_sharp_samples``, ``gt_sharp_samples``.
    """
    if not (voxel_size > 0 and math.isfinite(voxel_size)):
        raise ValueError(f"voxel_size must be a positive finite number, got {voxel_size}")
    if not tau_vox > 0:
        raise ValueError(f"tau_vox must be > 0, got {tau_vox}")
    if not spacing_vox > 0:
        raise ValueError(f"spacing_vox must be > 0, got {spacing_vox}")
    spacing, tau = spacing_vox * voxel_size, tau_vox * voxel_size
    gt = sharp_edge_points(gt_verts, gt_faces, spacing, angle)
    pred = sharp_edge_points(pred_verts, pred_faces, spacing, angle)
    out = {"pred_sharp_samples": float(pred.shape[0]), "gt_sharp_samples": float(gt.shape[0])}
    if gt.shape[0] == 0:
        return {"precision_sharp_vox": math.nan, "recall_sharp_vox": math.nan, "f1_sharp_vox": math.nan, **out}
    if pred.shape[0] == 0:
        return {"precision_sharp_vox": 0.0, "recall_sharp_vox": 0.0, "f1_sharp_vox": 0.0, **out}
    d_pg, _ = nearest(pred, gt, backend)
    d_gp, _ = nearest(gt, pred, backend)
    p = float((d_pg <= tau).double().mean())
    r = float((d_gp <= tau).double().mean())
    f1 = 2 * p * r / (p + r) if p + r > 0 else 0.0
    return {"precision_sharp_vox": p, "recall_sharp_vox": r, "f1_sharp_vox": f1, **out}
