"""Fidelity of a remeshed surface against its input, and the dihedral-angle statistics used to judge
sharpness: a thin layer over ``topomesh.metrics`` (one sampler, one nearest-neighbour search and one
set of conventions in the project; an evaluation helper, not a pipeline stage).

Both meshes are measured in the input's frame scaled so that its bounding box's longest side is 2
(``MetricSettings.normalize = "gt_bbox"``, the [-1, 1] cube of the paper's CD x 1e5 figures).
``chamfer`` is the sum of both directions' mean squared nearest-neighbour distances (2 x ``cd_l2``);
ANC and F1 are the metrics' own. Internal surfaces of the input (parts inside parts, the inner sides
of intersecting soups) are removed by remeshing by design, so they count in the input -> output
half of ``chamfer``; ``accuracy``, the mean output -> input distance, shows how close the output itself
stays to the input.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from topomesh.metrics import MetricSettings, edge_angles, evaluate


@dataclass(frozen=True)
class Fidelity:
    chamfer: float  # sum of both directions' mean squared distance, in the [-1, 1] frame
    accuracy: float  # mean output -> input distance (large only if the output strays from the input)
    anc: float  # absolute normal consistency in [0, 1]
    fscore: float  # F1 at ``threshold``
    threshold: float


def _mesh(verts, faces) -> tuple[torch.Tensor, torch.Tensor]:
    return torch.as_tensor(np.asarray(verts), dtype=torch.float64), torch.as_tensor(np.asarray(faces), dtype=torch.long)


def fidelity(ref_verts, ref_faces, verts, faces, n: int = 50000, threshold: float = 0.01, seed: int = 0) -> Fidelity:
    """Compare mesh (verts, faces) against the reference (ref_verts, ref_faces) with ``n`` samples on each
    surface; see the module docstring."""
    m = evaluate(*_mesh(verts, faces), *_mesh(ref_verts, ref_faces),
                 MetricSettings(points=n, tau=threshold, seed=seed, sharp_points=min(n, 4096)))
    return Fidelity(chamfer=2.0 * float(m["cd_l2"]), accuracy=float(m["accuracy"]), anc=float(m["anc"]),
                    fscore=float(m["f1"]), threshold=threshold)


def dihedral_angles(verts, faces) -> np.ndarray:
    """(E,) dihedral angles in degrees (0 = flat) at the edges shared by exactly two faces, after
    welding coincident vertices (``topomesh.metrics.edge_angles``)."""
    ea = edge_angles(*_mesh(verts, faces))
    return ea.angles[ea.face_count == 2].numpy()


def sharp_fraction(verts, faces, min_angle: float = 60.0) -> float:
    """Fraction of interior edges whose dihedral angle is at least ``min_angle`` degrees."""
    a = dihedral_angles(verts, faces)
    return float((a >= min_angle).mean()) if a.size else 0.0
