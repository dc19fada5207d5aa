"""Grid-scale sharp-edge F1 (tolerance in voxels) and self-intersecting faces, on analytic shapes."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import trimesh

from tests.metrics.meshes import as_torch, cube, rounded_cube, sphere
from topomesh.metrics import grid_sharp_f1, self_intersecting_faces, self_intersection_fraction, sharp_edge_points


def test_sharp_edge_points_of_a_cube_are_on_its_edges_and_evenly_spaced():
    v, f = cube(subdiv=2)  # 0.5 long mesh edges along each cube edge
    pts = sharp_edge_points(v, f, spacing=0.1)
    on_edge = (pts.abs() > 1 - 1e-9).sum(dim=1) >= 2
    assert bool(on_edge.all())
    # 12 edges of length 2, each mesh edge (0.5) cut into 5 pieces with both ends kept: 12 * 4 * 6 points
    assert pts.shape[0] == 12 * 4 * 6
    assert sharp_edge_points(*sphere(1.0), spacing=0.1).shape[0] == 0


def test_identical_cubes_score_one_and_a_rounded_cube_scores_low():
    v, f = cube(subdiv=3)
    s = grid_sharp_f1(v, f, v, f, voxel_size=0.01)
    assert s["f1_sharp_vox"] == 1.0 and s["precision_sharp_vox"] == 1.0 and s["recall_sharp_vox"] == 1.0
    # rounded by 0.1 = 10 voxels: its faces meet at < 30 degrees, so no sharp edge stays near the cube's
    r = grid_sharp_f1(*rounded_cube(0.1), v, f, voxel_size=0.01, tau_vox=0.5)
    assert r["f1_sharp_vox"] < 0.1, r


def test_tolerance_is_in_voxels():
    v, f = cube(subdiv=2)
    shifted = v + torch.tensor([0.3, 0.0, 0.0], dtype=v.dtype) * 0.01  # 0.3 voxel of 0.01
    near = grid_sharp_f1(shifted, f, v, f, voxel_size=0.01, tau_vox=0.5)
    far = grid_sharp_f1(shifted, f, v, f, voxel_size=0.01, tau_vox=0.2)
    assert near["f1_sharp_vox"] == 1.0
    # edges along x move along themselves and still match; the 8 others are 0.3 voxel away
    assert far["f1_sharp_vox"] == pytest.approx(4 / 12, abs=0.03)


def test_no_sharp_edges_gives_nan_or_zero():
    v, f = cube(subdiv=2)
    assert math.isnan(grid_sharp_f1(v, f, *sphere(1.0), voxel_size=0.01)["f1_sharp_vox"])
    assert grid_sharp_f1(*sphere(1.0), v, f, voxel_size=0.01)["f1_sharp_vox"] == 0.0


def test_bad_arguments_raise():
    v, f = cube(subdiv=1)
    for kw in ({"voxel_size": 0.0}, {"voxel_size": float("nan")}, {"voxel_size": 0.1, "tau_vox": 0.0},
               {"voxel_size": 0.1, "spacing_vox": -1.0}, {"voxel_size": 0.1, "angle": 0.0}):
        with pytest.raises(ValueError):
            grid_sharp_f1(v, f, v, f, **kw)


def test_self_intersections():
    box = trimesh.creation.box()
    assert self_intersection_fraction(*as_torch(box)) == 0.0
    assert self_intersection_fraction(*as_torch(trimesh.creation.icosphere(3))) == 0.0
    # two unit boxes offset by (0.5, 0.3, 0.2): every face of one crosses the other except the 2 x 3
    # faces on the far sides (x, y, z max of the moved box and min of the fixed one)
    moved = box.copy()
    moved.apply_translation([0.5, 0.3, 0.2])
    both = trimesh.util.concatenate([box, moved])
    flags = self_intersecting_faces(*as_torch(both))
    n = both.faces.shape[0]
    normals = both.face_normals
    fixed_far = (np.arange(n) < 12) & (normals.sum(axis=1) < -0.5)
    moved_far = (np.arange(n) >= 12) & (normals.sum(axis=1) > 0.5)
    np.testing.assert_array_equal(flags.numpy(), ~(fixed_far | moved_far))
    # faces in different groups are not tested against each other
    groups = torch.arange(n) >= 12
    assert not bool(self_intersecting_faces(*as_torch(both), groups=groups.long()).any())


def test_faces_sharing_a_vertex_count_only_when_they_cross():
    v = torch.tensor([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.2, 0.2, -0.5], [0.3, 0.3, 0.5], [2, 2, 2],
                      [0.5, 0.2, -1], [0.2, 0.5, -1]], dtype=torch.float64)
    crossing = torch.tensor([[0, 1, 2], [5, 3, 4]])  # edge 3-4 pierces triangle 0-1-2
    touching = torch.tensor([[0, 1, 2], [0, 6, 7]])  # shares vertex 0, lies below the plane elsewhere
    assert bool(self_intersecting_faces(v, crossing).all())
    assert not bool(self_intersecting_faces(v, touching).any())
