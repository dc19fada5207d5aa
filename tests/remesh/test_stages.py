"""Unit checks of the warp stages against independent references (scipy.ndimage, trimesh)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh
from scipy import ndimage
from scipy.spatial import cKDTree

from topomesh.remesh import bitgrid
from topomesh.remesh.clean import clean_mesh
from topomesh.remesh.distance import KAPPA, build_field
from topomesh.remesh.voxelize import voxelize_surface


def _dense(layout: bitgrid.Layout, words) -> np.ndarray:
    r = layout.r
    out = np.zeros((r, r, r), dtype=bool)
    pts = bitgrid.points_of(layout, words).numpy()
    out[pts[:, 0], pts[:, 1], pts[:, 2]] = True
    return out


def _words_from_dense(layout: bitgrid.Layout, dense: np.ndarray, device: str):
    words = layout.zeros(device)
    bitgrid.set_points(layout, words, torch.as_tensor(np.argwhere(dense), device=device))
    return words


@pytest.mark.parametrize("res", [20, 37, 64])
def test_points_round_trip_in_key_order(device, res):
    layout = bitgrid.Layout(res)
    rng = np.random.default_rng(res)
    pts = np.unique(rng.integers(0, res + 1, size=(500, 3)), axis=0)
    words = layout.zeros(str(device))
    bitgrid.set_points(layout, words, torch.as_tensor(pts, device=device))
    back = bitgrid.points_of(layout, words).cpu().numpy()
    keys = (back[:, 0] * (res + 1) + back[:, 1]) * (res + 1) + back[:, 2]
    assert np.all(np.diff(keys) > 0)
    np.testing.assert_array_equal(back, pts)  # np.unique sorts rows lexicographically = key order
    probe = torch.as_tensor(rng.integers(0, res + 1, size=(300, 3)), device=device)
    ref = {tuple(p) for p in pts.tolist()}
    got = bitgrid.get_points(layout, words, probe).cpu().numpy()
    np.testing.assert_array_equal(got, [tuple(p) in ref for p in probe.cpu().numpy().tolist()])


@pytest.mark.parametrize(("res", "rad"), [(37, 1), (40, 2), (70, 3)])
def test_dilation_matches_scipy(res, rad):
    layout = bitgrid.Layout(res)
    rng = np.random.default_rng(rad)
    dense = rng.random((res + 1,) * 3) < 0.003
    got = _dense(layout, bitgrid.dilate(layout, _words_from_dense(layout, dense, "cpu"), rad))
    ref = ndimage.binary_dilation(dense, structure=np.ones((2 * rad + 1,) * 3, dtype=bool))
    np.testing.assert_array_equal(got, ref)


@pytest.mark.parametrize(("res", "density"), [(33, 0.3), (40, 0.25), (63, 0.2)])
def test_flood_fill_matches_connected_components(res, density):
    layout = bitgrid.Layout(res)
    rng = np.random.default_rng(res)
    blocked = rng.random((res + 1,) * 3) < density
    # a closed hollow box in the middle: its inside must not be reached
    lo, hi = res // 4, 3 * res // 4
    shell = np.zeros_like(blocked)
    shell[lo:hi + 1, lo:hi + 1, lo:hi + 1] = True
    shell[lo + 1:hi, lo + 1:hi, lo + 1:hi] = False
    blocked |= shell
    reach, rounds = bitgrid.flood_fill(layout, _words_from_dense(layout, blocked, "cpu"))
    labels, _ = ndimage.label(~blocked)  # 6-connectivity
    border = np.unique(np.concatenate([labels[0].ravel(), labels[-1].ravel(), labels[:, 0].ravel(),
                                       labels[:, -1].ravel(), labels[:, :, 0].ravel(), labels[:, :, -1].ravel()]))
    ref = np.isin(labels, border[border > 0])
    np.testing.assert_array_equal(_dense(layout, reach), ref)
    assert not ref[lo + 1:hi, lo + 1:hi, lo + 1:hi].any()
    assert rounds >= 1


def test_voxelisation_is_exact_enough():
    """Every voxel holding a point of a triangle is marked; every marked corner is within sqrt(3)
    (a voxel diagonal) of a triangle."""
    res = 24
    rng = np.random.default_rng(0)
    verts = rng.uniform(3, res - 3, size=(30, 3))
    faces = np.arange(30).reshape(10, 3)
    layout = bitgrid.Layout(res)
    words, _ = voxelize_surface(torch.as_tensor(verts), torch.as_tensor(faces), res)
    marked = _dense(layout, words)
    mesh = trimesh.Trimesh(verts, faces, process=False)
    samples, _ = trimesh.sample.sample_surface(mesh, 100000, seed=1)
    vox = np.floor(samples).astype(int)
    for off in np.ndindex(2, 2, 2):
        c = vox + np.array(off)
        assert marked[c[:, 0], c[:, 1], c[:, 2]].all()
    # distance to the dense samples over-estimates the distance to the triangles by < 0.15
    dist, _ = cKDTree(samples).query(np.argwhere(marked).astype(float))
    assert dist.max() <= np.sqrt(3) + 0.15
    # and it is tight: the corner set is not much bigger than the surface's voxel shell needs
    assert marked.sum() < 8 * len(np.unique(vox, axis=0))


def test_triangles_in_lattice_planes_are_voxelised():
    """Long thin triangles lying in a lattice plane normal to their dominant axis: round-off in the
    plane's height over a column once put its range upside down and marked no voxel at all."""
    res = 64
    rng = np.random.default_rng(3)
    layout = bitgrid.Layout(res)
    for axis in range(3):
        uv = rng.uniform(4, res - 4, size=(40, 3, 2))
        verts = np.zeros((40, 3, 3))
        others = [a for a in range(3) if a != axis]
        verts[:, :, others[0]], verts[:, :, others[1]] = uv[..., 0], uv[..., 1]
        verts[:, :, axis] = rng.integers(5, res - 5, size=(40, 1)) - 2e-15  # a hair below a lattice plane
        verts = verts.reshape(-1, 3)
        faces = np.arange(120).reshape(40, 3)
        marked = _dense(layout, voxelize_surface(torch.as_tensor(verts), torch.as_tensor(faces), res)[0])
        samples, _ = trimesh.sample.sample_surface(trimesh.Trimesh(verts, faces, process=False), 20000, seed=1)
        c = np.round(samples).astype(int)  # the plane's own lattice corner next to each sample
        assert marked[c[:, 0], c[:, 1], c[:, 2]].all()


@pytest.mark.parametrize("res", [20, 37, 64])
def test_paired_keeps_corners_two_thick_along_every_axis(res):
    layout = bitgrid.Layout(res)
    rng = np.random.default_rng(res)
    dense = ndimage.binary_dilation(rng.random((res + 1,) * 3) < 0.02)
    got = _dense(layout, bitgrid.paired(layout, _words_from_dense(layout, dense, "cpu")))
    padded = np.pad(dense, 1)
    ref = dense.copy()
    for ax in range(3):
        inner = [slice(1, -1)] * 3
        lo, hi = list(inner), list(inner)
        lo[ax], hi[ax] = slice(0, -2), slice(2, None)
        ref &= padded[tuple(lo)] | padded[tuple(hi)]
    np.testing.assert_array_equal(got, ref)
    assert 0 < ref.sum() < dense.sum()


def test_grow_spreads_only_through_free_corners():
    res = 30
    layout = bitgrid.Layout(res)
    free = np.zeros((res + 1,) * 3, dtype=bool)
    free[2:10, 5, 5] = True  # a line, and a separate island
    free[20:25, 20, 20] = True
    seed = np.zeros_like(free)
    seed[2, 5, 5] = True
    got, _ = bitgrid.grow(layout, _words_from_dense(layout, seed, "cpu"), _words_from_dense(layout, free, "cpu"))
    ref = np.zeros_like(free)
    ref[2:10, 5, 5] = True
    np.testing.assert_array_equal(_dense(layout, got), ref)
    assert bitgrid.count(layout, got) == 8


def test_linf_and_l2_distances_near_a_cube_corner(device):
    m = trimesh.creation.box(extents=(10.0, 10.0, 10.0))
    v = torch.as_tensor(m.vertices + 20.0, device=device)
    clean = clean_mesh(v, torch.as_tensor(m.faces, device=device), device)
    eps = 1.0
    linf = build_field(clean, clean.verts, "linf", eps)
    l2 = build_field(clean, clean.verts, "l2", eps)
    corner = torch.tensor([25.0, 25.0, 25.0])
    pts = torch.stack([corner + torch.tensor(d) for d in ([0.6, 0.6, 0.6], [0.9, 0.3, 0.0], [0.5, -2.0, -3.0],
                                                         [3.0, 3.0, 3.0])]).to(device)
    d_inf, g_inf = linf.at_points(pts)
    d_2, g_2 = l2.at_points(pts)
    d_inf, g_inf, d_2, g_2 = (t.cpu() for t in (d_inf, g_inf, d_2, g_2))
    # vertex: max of the three plane distances; edge: max of two; face: plain distance
    np.testing.assert_allclose(d_inf[:3].numpy(), [0.6, 0.9, 0.5], atol=1e-4)
    np.testing.assert_allclose(d_2[:3].numpy(), [np.sqrt(3) * 0.6, np.sqrt(0.9), 0.5], atol=1e-4)
    np.testing.assert_allclose(g_inf[1].numpy(), [1.0, 0.0, 0.0], atol=1e-5)
    np.testing.assert_allclose(g_2[0].numpy(), np.full(3, 1 / np.sqrt(3)), atol=1e-5)
    # beyond the query radius: D is the radius (L2) or radius / kappa (L∞), both >= eps
    assert float(d_2[3]) == pytest.approx(eps + 1.0) and float(d_inf[3]) == pytest.approx((KAPPA * eps + 1) / KAPPA)
    # L∞ is never above L2 (Q lies on every incident plane)
    assert bool((d_inf <= d_2 + 1e-6).all())
