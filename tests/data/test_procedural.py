"""The procedural CAD generator: the legacy kinds kept as they were, every part family a valid
watertight solid in the unit cube, determinism, class labels from names, and remeshing."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from tests.helpers import assert_valid_mesh
from topomesh.data.cad import FAMILIES as CAD_FAMILIES
from topomesh.data.cad import WITH_HOLES, build
from topomesh.data.cad.gears import involute_outline
from topomesh.data.procedural import (
    FAMILIES,
    KINDS,
    LEGACY_KINDS,
    cad_shape,
    cad_shapes,
    check_kinds,
    family_of,
    flatten,
    write_cad_shapes,
)

ITEMS_PER_KIND = 3


def genus(verts: np.ndarray, faces: np.ndarray) -> int:
    """Genus of a closed connected triangle mesh from its Euler characteristic (E = 3F / 2)."""
    return 1 - (len(verts) - 3 * len(faces) // 2 + len(faces)) // 2


def components(verts: np.ndarray, faces: np.ndarray) -> int:
    """Connected pieces of a mesh (vertices linked through faces)."""
    a = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]]])
    g = coo_matrix((np.ones(len(a)), (a[:, 0], a[:, 1])), shape=(len(verts), len(verts)))
    return connected_components(g, directed=False)[0]


def test_kinds_keep_the_legacy_nine_first_and_add_the_families():
    assert KINDS[:9] == LEGACY_KINDS == (
        "box", "cylinder", "plate_holes", "slot", "fillet_box", "bracket", "tube", "shaft", "boolean")
    assert KINDS[9:] == tuple(CAD_FAMILIES)
    assert len(CAD_FAMILIES) >= 20 and len(set(KINDS)) == len(KINDS)
    assert FAMILIES == KINDS and WITH_HOLES <= set(CAD_FAMILIES)
    # the legacy kinds still draw exactly what they drew (the demo's shapes): volumes of seed 0
    volumes = (0.186598, 0.336753, 0.086491, 0.149725, 0.389375, 0.084515, 0.104339, 0.278081, 0.560768)
    for i, (name, v, f) in enumerate(cad_shapes(9, seed=0)):
        assert name == f"{i:04d}_{LEGACY_KINDS[i]}"
        assert trimesh.Trimesh(v, f, process=False).volume == pytest.approx(volumes[i], abs=2e-6)


@pytest.mark.parametrize("kind", KINDS)
def test_every_kind_is_a_watertight_solid_in_the_unit_cube(kind):
    k = KINDS.index(kind)
    shapes = [cad_shape(k + r * len(KINDS), seed=3) for r in range(ITEMS_PER_KIND)]
    for name, v, f in shapes:
        assert family_of(name) == kind
        assert v.dtype == np.float64 and f.dtype == np.int64
        assert_valid_mesh(torch.from_numpy(v), torch.from_numpy(f), watertight=True)
        mesh = trimesh.Trimesh(v, f, process=False)
        assert mesh.is_watertight and mesh.is_winding_consistent and mesh.is_volume, name
        assert mesh.volume > 1e-3, name  # outward oriented, not a sliver
        assert np.abs(v).max() <= 1.0, name
        assert components(v, f) == 1, name
        if kind in WITH_HOLES:
            assert genus(v, f) >= 1, name
        if kind in CAD_FAMILIES:  # centred with longest side 1 before the rotation about the origin
            radius = np.linalg.norm(v, axis=1).max()
            assert 0.5 - 1e-6 <= radius <= np.sqrt(3.0) / 2 + 1e-6, name
    # distinct items of one kind (the box and cylinder kinds only vary in size)
    sizes = {(len(v), round(float(np.ptp(v, axis=0).sum()), 6)) for _, v, _ in shapes}
    assert len(sizes) == ITEMS_PER_KIND


def test_holes_and_shells_are_what_the_families_say():
    k = len(KINDS)
    g = {kind: [genus(*cad_shape(KINDS.index(kind) + r * k, seed=1)[1:]) for r in range(4)]
         for kind in ("flange", "pipe_tee", "pipe_elbow", "hex_nut", "open_shell", "keyed_shaft")}
    assert all(x >= 5 for x in g["flange"])  # bore + at least 4 bolts
    assert all(x in (2, 3) for x in g["pipe_tee"])  # tee or cross
    assert g["pipe_elbow"] == [1] * 4 and g["hex_nut"] == [1] * 4
    assert g["open_shell"] == [0] * 4 and g["keyed_shaft"] == [0] * 4
    for r in range(4):  # thin-walled: far less material than the bounding box
        _, v, f = cad_shape(KINDS.index("open_shell") + r * k, seed=1)
        mesh = trimesh.Trimesh(v, f, process=False)
        assert mesh.volume < 0.5 * mesh.convex_hull.volume


def test_items_are_deterministic_and_depend_on_seed_and_index():
    for i in (9, 19, 37, 38):  # plate_grid_holes, flange, boolean_union, boolean_difference
        n1, v1, f1 = cad_shape(i, seed=5)
        n2, v2, f2 = cad_shape(i, seed=5)
        assert n1 == n2 and np.array_equal(v1, v2) and np.array_equal(f1, f2)
        _, v3, _ = cad_shape(i, seed=6)
        _, v4, _ = cad_shape(i + len(KINDS), seed=5)  # same kind, next item
        assert not np.array_equal(v1, v3) and not np.array_equal(v1, v4)
    a = cad_shapes(4, seed=2, kinds=["spur_gear", "pulley"])
    assert [family_of(n) for n, _, _ in a] == ["spur_gear", "pulley", "spur_gear", "pulley"]
    assert not np.array_equal(a[0][1], a[2][1])


def _aspect(v: np.ndarray) -> float:
    """Shortest / longest extent along the vertices' principal axes (the random rotation removed)."""
    c = v - v.mean(0)
    x = c @ np.linalg.eigh(c.T @ c)[1]
    e = x.max(0) - x.min(0)
    return float(e.min() / e.max())


def test_flat_parts_are_the_same_parts_squashed_into_watertight_plates():
    # a gear, a bolt, a tee, a housing, a union: each squashed to an aspect ratio in the range, still one closed solid
    for i in (28, 25, 26, 33, 37):
        name, v, f = cad_shape(i, seed=3)
        name_f, vf, ff = cad_shape(i, seed=3, flat=(0.03, 0.1))
        assert name_f == name and len(vf) == len(v) and np.array_equal(ff, f)  # same part, same label
        assert 0.03 * 0.9 < _aspect(vf) < 0.1 * 1.1 and _aspect(v) > 0.2
        m = trimesh.Trimesh(vf, ff, process=False)
        assert m.is_watertight and m.is_winding_consistent and m.volume > 0
        again = cad_shape(i, seed=3, flat=(0.03, 0.1))[1]
        assert np.array_equal(again, vf)


def test_flatten_squashes_the_shortest_side_and_never_stretches():
    from topomesh.data.cad.primitives import box

    b = flatten(box([1.0, 0.5, 0.8]), 0.1).bounding_box()
    assert np.allclose(np.array(b[3:]) - np.array(b[:3]), [1.0, 0.1, 0.8])
    b = flatten(box([1.0, 0.05, 0.8]), 0.1).bounding_box()  # already thinner: unchanged
    assert np.allclose(np.array(b[3:]) - np.array(b[:3]), [1.0, 0.05, 0.8])


def _axis_aligned_area(v: np.ndarray, f: np.ndarray) -> float:
    """The fraction of a mesh's area on faces whose normal is within 1 degree of an axis."""
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    a = np.linalg.norm(n, axis=1)
    aligned = np.abs(n).max(1) > np.cos(np.radians(1.0)) * a
    return float(a[aligned].sum() / a.sum())


def test_rotation_zero_keeps_flat_faces_on_the_axis_planes_and_the_same_part():
    for i in (2, 9, 31):  # plate with holes, plate with a hole grid, chamfered block
        _, v, f = cad_shape(i, seed=4)
        _, va, fa = cad_shape(i, seed=4, rotation=0.0)
        _, vq, fq = cad_shape(i, seed=4, rotation=0.0, quarter_turns=True)
        assert _axis_aligned_area(v, f) < 0.05 and _axis_aligned_area(va, fa) > 0.5
        assert _axis_aligned_area(vq, fq) > 0.5 and np.array_equal(fa, f)
        # the same solid: equal volume, and the rotated part's inertia eigenvalues
        ma, mr = trimesh.Trimesh(va, fa, process=False), trimesh.Trimesh(v, f, process=False)
        assert ma.is_watertight and np.isclose(ma.volume, mr.volume, rtol=1e-6)
        assert np.allclose(np.linalg.eigvalsh(ma.moment_inertia), np.linalg.eigvalsh(mr.moment_inertia), rtol=1e-5)
    def extents(**kw) -> np.ndarray:
        return np.ptp(cad_shape(9, seed=4, rotation=0.0, **kw)[1], axis=0)

    # the plate lies another way round: the same extents, permuted
    assert not np.allclose(extents(quarter_turns=True), extents())
    assert np.allclose(np.sort(extents(quarter_turns=True)), np.sort(extents()))
    with pytest.raises(ValueError, match="rotation"):
        cad_shape(0, rotation=-1.0)


@pytest.mark.parametrize("flat", [(0.0, 0.1), (0.2, 0.1), (0.1, 1.5), (0.1,), "thin"])
def test_bad_flat_ranges_are_refused(flat):
    with pytest.raises(ValueError, match="flat"):
        cad_shape(0, flat=flat)


def test_write_cad_shapes_names_carry_the_family(tmp_path):
    paths = write_cad_shapes(tmp_path, 3, seed=4, kinds=["hex_bolt", "ring_gear", "gear_rack"])
    assert [family_of(p.name) for p in paths] == ["hex_bolt", "ring_gear", "gear_rack"]
    again = write_cad_shapes(tmp_path / "b", 3, seed=4, kinds=["hex_bolt", "ring_gear", "gear_rack"])
    assert all(x.read_bytes() == y.read_bytes() for x, y in zip(paths, again, strict=True))


def test_family_of_reads_labels_and_rejects_other_names(tmp_path):
    assert family_of("0012_spur_gear") == "spur_gear"
    assert family_of("12345_box") == "box"
    assert family_of(tmp_path / "0003_pipe_tee.obj") == "pipe_tee"
    assert FAMILIES.index(family_of("0007_shaft")) == 7
    for bad in ("spur_gear", "0001_sphere_of_doom", "x1_box", "0001_box.stl", "0001_"):
        with pytest.raises(ValueError, match="not a procedural item name"):
            family_of(bad)
    with pytest.raises(ValueError, match="unknown procedural shape kind"):
        check_kinds(["spur_gear", "warp_drive"])
    with pytest.raises(ValueError, match="unknown CAD part family"):
        build("warp_drive", np.random.default_rng(0))


def test_involute_outline_spans_root_to_tip():
    for teeth in (8, 13, 20):
        pts = involute_outline(teeth, 0.5)
        m = 2 * 0.5 / (teeth + 2)
        r = np.linalg.norm(pts, axis=1)
        assert r.max() == pytest.approx(0.5) and r.min() == pytest.approx(m * teeth / 2 - 1.25 * m)
        # each tooth has a tip land (2 points); the lands' middles are 2 pi / teeth apart
        tips = pts[r > 0.5 - 1e-9]
        assert len(tips) == 2 * teeth
        mid = np.angle(tips[0::2, 0] + 1j * tips[0::2, 1] + tips[1::2, 0] + 1j * tips[1::2, 1])
        step = np.mod(np.diff(mid), 2 * np.pi)
        np.testing.assert_allclose(step, 2 * np.pi / teeth, atol=1e-9)
        area = 0.5 * abs(np.dot(pts[:, 0], np.roll(pts[:, 1], -1)) - np.dot(pts[:, 1], np.roll(pts[:, 0], -1)))
        assert np.pi * r.min() ** 2 < area < np.pi * 0.5**2
    with pytest.raises(ValueError, match=">= 6 teeth"):
        involute_outline(4, 0.5)


@pytest.mark.parametrize("kind", ["open_shell", "spur_gear", "pipe_tee"])
def test_remeshed_families_are_watertight(kind):
    from topomesh.remesh.pipeline import remesh

    _, v, f = cad_shape(KINDS.index(kind), seed=0)
    result = remesh(v, f, 32)
    out = result.dmc.to_mesh(world=True)
    assert_valid_mesh(out.verts, out.faces, watertight=True)
    # the envelope grows the part by < 1 voxel: the bounding boxes agree to within 2 voxels
    voxel = float(result.dmc.voxel_size)
    lo, hi = out.verts.double().amin(0).numpy(), out.verts.double().amax(0).numpy()
    assert np.abs(lo - v.min(0)).max() < 2 * voxel and np.abs(hi - v.max(0)).max() < 2 * voxel
