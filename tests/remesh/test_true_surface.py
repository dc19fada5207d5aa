"""The true-surface output: on closed inputs the output lies on the input's surface (faces, sharp edges and
corners where the input has them); open parts and parts thinner than a voxel keep the envelope."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh
from scipy.spatial.transform import Rotation

from tests.helpers import box_mesh, check_closed, num_components
from topomesh.geometry.mesh_ops import signed_volume
from topomesh.metrics import grid_sharp_f1
from topomesh.remesh.pipeline import remesh

RES = 32


def box_distance(p: np.ndarray, lo, hi) -> np.ndarray:
    """(N,) unsigned distance of points (N, 3) to the surface of the box [lo, hi]."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    outside = np.linalg.norm(np.maximum(np.maximum(lo - p, p - hi), 0.0), axis=1)
    inside = np.minimum(p - lo, hi - p).min(axis=1)
    return np.where(outside > 0, outside, np.abs(inside))


# a box flush with the lattice (its faces on lattice planes after normalising) and one that is not
BOXES = [((-1.0, -1.0, -1.0), (1.0, 1.0, 1.0)), ((-1.0, -0.63, -0.37), (1.0, 0.71, 0.4))]


@pytest.mark.parametrize(("lo", "hi"), BOXES)
def test_box_faces_lie_on_the_input_planes(lo, hi):
    v, f = box_mesh(lo, hi)
    gaps = {}
    for surface in ("envelope", "true"):
        r = remesh(v, f, res=RES, surface=surface)
        wv, _ = check_closed(r)
        gaps[surface] = box_distance(wv.numpy(), lo, hi) / r.dmc.voxel_size
    # the envelope is eps = 0.75 voxel out (eps sqrt 3 at the corners); the true surface is on the
    # planes up to the 1e-3 voxel that keeps vertices inside their cells
    assert gaps["envelope"].mean() > 0.7
    assert gaps["true"].max() < 0.01, gaps["true"].max()


@pytest.mark.parametrize(("lo", "hi"), BOXES)
def test_box_edges_and_corners_land_on_the_input_ones(lo, hi):
    v, f = box_mesh(lo, hi)
    tv, tf = torch.as_tensor(v), torch.as_tensor(f)
    scores = {}
    for surface in ("envelope", "true"):
        r = remesh(v, f, res=RES, surface=surface)
        wv, wf = check_closed(r)
        scores[surface] = grid_sharp_f1(wv, wf, tv, tf, r.dmc.voxel_size, tau_vox=0.5)["f1_sharp_vox"]
        if surface == "true":  # the 8 corners are output vertices
            corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
            d = np.linalg.norm(wv.numpy()[None] - corners[:, None], axis=2).min(axis=1) / r.dmc.voxel_size
            assert d.max() < 0.01, d
    # envelope edges sit eps sqrt 2 = 1.06 voxel off the cube's: none within half a voxel
    assert scores["envelope"] < 0.05
    assert scores["true"] > 0.99, scores


def test_rotated_cube_keeps_faces_and_edges():
    m = trimesh.creation.box()
    rot = Rotation.from_euler("xyz", [20, 35, 10], degrees=True).as_matrix()
    v = m.vertices @ rot.T
    r = remesh(v, m.faces, res=RES, surface="true")
    wv, wf = check_closed(r)
    local = wv.numpy() @ rot  # back into the cube's frame
    gap = box_distance(local, (-0.5,) * 3, (0.5,) * 3) / r.dmc.voxel_size
    # away from the edges every vertex is on a face; at an edge running across the grid a cell may
    # not hold the edge's QEF point, and its vertex stays at the cell's border (gap < 0.3 voxel)
    near_edge = (np.abs(np.abs(local) - 0.5) < r.dmc.voxel_size).sum(axis=1) >= 2
    assert gap[~near_edge].max() < 0.01, gap[~near_edge].max()
    assert gap.max() < 0.3 and (gap > 0.05).mean() < 0.02, (gap.max(), (gap > 0.05).mean())
    s = grid_sharp_f1(wv, wf, torch.as_tensor(v), torch.as_tensor(m.faces), r.dmc.voxel_size, tau_vox=0.5)
    assert s["f1_sharp_vox"] > 0.9, s
    vol = float(signed_volume(wv, wf))
    assert vol == pytest.approx(1.0, rel=0.01)


def l_prism(a: float, b: float, z0: float, z1: float) -> tuple[np.ndarray, np.ndarray]:
    """The square [-1, 1]^2 minus its corner x > b, y > a, extruded over [z0, z1]: one closed outward
    component with a concave edge at x = b, y = a."""
    ring = np.array([(-1, -1), (1, -1), (1, a), (b, a), (b, 1), (-1, 1)], dtype=np.float64)
    n = len(ring)
    v = np.concatenate((np.c_[ring, np.full(n, z0)], np.c_[ring, np.full(n, z1)]))
    fan = [(3, (3 + k) % n, (4 + k) % n) for k in range(1, n - 1)]  # from the concave corner
    top = [(i + n, j + n, k + n) for i, j, k in fan]
    bottom = [(i, k, j) for i, j, k in fan]
    sides = [q for i in range(n) for q in ((i, (i + 1) % n, (i + 1) % n + n), (i, (i + 1) % n + n, i + n))]
    return v, np.array(top + bottom + sides)


def test_concave_edges_are_true_as_well():
    v, f = l_prism(0.21, 0.13, 0.0, 1.0)
    assert trimesh.Trimesh(v, f).is_volume
    r = remesh(v, f, res=RES, surface="true")
    wv, wf = check_closed(r)
    # vertices lie on the concave edge x = 0.13, y = 0.21 (to the 1e-3 cell margin)
    line = np.linalg.norm(wv.numpy()[:, :2] - [0.13, 0.21], axis=1) / r.dmc.voxel_size
    assert line.min() < 0.01
    s = grid_sharp_f1(wv, wf, torch.as_tensor(v), torch.as_tensor(f), r.dmc.voxel_size)
    assert s["f1_sharp_vox"] > 0.95, s
    assert float(signed_volume(wv, wf)) == pytest.approx(4 - 0.87 * 0.79, rel=0.005)


def test_inverted_input_is_turned_outward():
    v, f = box_mesh((-1, -0.63, -0.37), (1, 0.71, 0.4))
    r = remesh(v, f[:, ::-1].copy(), res=RES, surface="true")
    wv, _ = check_closed(r)
    assert box_distance(wv.numpy(), (-1, -0.63, -0.37), (1, 0.71, 0.4)).max() / r.dmc.voxel_size < 0.01


def test_thin_plate_keeps_its_envelope_and_a_thick_one_its_planes():
    """A plate 0.3 voxel thick that holds no lattice corner keeps the envelope (instead of vanishing or
    being perforated); one 3 voxels thick is output at its true faces. Beside each, a cube that
    fixes the frame (res 32, pad 4: a voxel is 2 / 24, and z = 0 is a lattice plane)."""
    vox = 2 / 24
    cube_lo, cube_hi = (0.5, -1.0, -0.4), (1.0, -0.5, 0.4)
    for thickness_vox, thin in ((0.3, True), (3.0, False)):
        lo, hi = (-1.0, -0.77, 0.13 * vox), (0.3, 0.81, (0.13 + thickness_vox) * vox)
        pv, pf = box_mesh(lo, hi)
        cv, cf = box_mesh(cube_lo, cube_hi)
        r = remesh(np.concatenate((pv, cv)), np.concatenate((pf, cf + 8)), res=RES, surface="true")
        wv, wf = check_closed(r)
        p = wv.numpy()
        plate = p[:, 0] < 0.4
        gap = box_distance(p[plate], lo, hi) / vox
        assert num_components(wv, wf) == 2
        if thin:  # the plate's envelope: eps = 0.75 voxel above and below it
            top = p[plate][np.abs(p[plate, 0]) < 0.5]
            assert (top[:, 2] / vox).max() == pytest.approx(0.43 + 0.75, abs=0.02)
            assert (top[:, 2] / vox).min() == pytest.approx(0.13 - 0.75, abs=0.02)
        else:
            assert gap.max() < 0.01, gap.max()
        assert box_distance(p[~plate], cube_lo, cube_hi).max() / vox < 0.01


def test_open_parts_keep_the_envelope_beside_closed_ones():
    """A closed box and a separate open square sheet: the box is output at its faces, the sheet as the
    closed shell of its envelope."""
    bv, bf = box_mesh((-1, -1, -1), (0, 0, 0))
    sheet_v = np.array([[0.4, -1, -0.5], [1, -1, -0.5], [1, 0, -0.5], [0.4, 0, -0.5]])
    sheet_f = np.array([[0, 1, 2], [0, 2, 3]])
    v = np.concatenate((bv, sheet_v))
    f = np.concatenate((bf, sheet_f + len(bv)))
    r = remesh(v, f, res=RES, surface="true")
    wv, wf = check_closed(r)
    assert num_components(wv, wf) == 2
    p = wv.numpy()
    near_box = p[:, 0] < 0.2
    assert box_distance(p[near_box], (-1, -1, -1), (0, 0, 0)).max() / r.dmc.voxel_size < 0.01
    # the sheet's shell: its flat sides are eps = 0.75 voxel above and below it
    z = np.abs(p[~near_box, 2] + 0.5) / r.dmc.voxel_size
    assert np.median(z) == pytest.approx(0.75, abs=0.02)


def test_open_inputs_give_the_envelope_output():
    v = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    f = np.array([[0, 1, 2]])
    a, b = (remesh(v, f, res=RES, surface=s).dmc for s in ("envelope", "true"))
    assert torch.equal(a.coords, b.coords) and torch.equal(a.corner_occ, b.corner_occ)
    assert torch.equal(a.verts, b.verts) and torch.equal(a.split_bits, b.split_bits)


def test_overlapping_boxes_give_their_union():
    v1, f1 = box_mesh((-1, -1, -1), (0.3, 0.3, 0.3))
    v2, f2 = box_mesh((-0.2, -0.4, -0.1), (1, 1, 1))
    r = remesh(np.concatenate((v1, v2)), np.concatenate((f1, f2 + 8)), res=RES, surface="true")
    wv, wf = check_closed(r)
    assert num_components(wv, wf) == 1
    p = wv.numpy()
    d = np.minimum(box_distance(p, (-1, -1, -1), (0.3, 0.3, 0.3)), box_distance(p, (-0.2, -0.4, -0.1), (1, 1, 1)))
    assert d.max() / r.dmc.voxel_size < 0.01
    # no vertex on the parts of the faces that lie inside the other box
    inside_both = np.all((p > (-0.2 + 0.05, -0.4 + 0.05, -0.1 + 0.05)) & (p < (0.3 - 0.05,) * 3), axis=1)
    assert not inside_both.any()
    vol = 1.3**3 + 1.2 * 1.4 * 1.1 - 0.5 * 0.7 * 0.4
    assert float(signed_volume(wv, wf)) == pytest.approx(vol, rel=0.01)


def test_box_inside_box_keeps_only_the_outer_surface():
    v1, f1 = box_mesh((-1, -1, -1), (1, 1, 1))
    v2, f2 = box_mesh((-0.4, -0.4, -0.4), (0.4, 0.4, 0.4))
    wv, wf = check_closed(remesh(np.concatenate((v1, v2)), np.concatenate((f1, f2 + 8)), res=RES, surface="true"))
    assert num_components(wv, wf) == 1
    assert float(wv.abs().max()) == pytest.approx(1.0, abs=1e-3)


@pytest.mark.parametrize("distance", ["linf", "l2"])
def test_true_surface_does_not_depend_on_the_distance_for_thick_parts(distance):
    v, f = box_mesh((-1, -0.63, -0.37), (1, 0.71, 0.4))
    r = remesh(v, f, res=RES, surface="true", distance=distance)
    wv, _ = check_closed(r)
    assert box_distance(wv.numpy(), (-1, -0.63, -0.37), (1, 0.71, 0.4)).max() / r.dmc.voxel_size < 0.01
