"""The closed part of the input (``remesh.solid``): closedness, inside tests against exact winding numbers,
edge hits; and the ``surface`` setting of the remesher."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh
import yaml

from tests.helpers import box_mesh
from topomesh.remesh.clean import clean_mesh, vertex_components
from topomesh.remesh.pipeline import DEFAULT_SURFACE, SURFACES, Remesher, remesh
from topomesh.remesh.solid import build_solid

REPO = Path(__file__).resolve().parents[2]


def winding_numbers(verts: np.ndarray, faces: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Exact generalized winding numbers (Van Oosterom-Strackee solid angles) of points (N, 3)."""
    out = np.empty(len(pts))
    for i, p in enumerate(pts):
        a, b, c = (verts[faces[:, k]] - p for k in range(3))
        la, lb, lc = (np.linalg.norm(x, axis=1) for x in (a, b, c))
        det = np.einsum("ij,ij->i", a, np.cross(b, c))
        den = la * lb * lc + (a * b).sum(1) * lc + (b * c).sum(1) * la + (c * a).sum(1) * lb
        out[i] = np.arctan2(det, den).sum() / (2 * np.pi)
    return out


def test_closed_components():
    v, f = box_mesh()
    assert bool(clean_mesh(v, f).closed.all())
    top = v[f].mean(axis=1)[:, 2] > 0.99
    assert not bool(clean_mesh(v, f[~top]).closed.any())  # an open box is a sheet
    flipped = f.copy()
    flipped[0] = flipped[0, ::-1]
    assert not bool(clean_mesh(v, flipped).closed.any())  # one face the wrong way round: unbalanced edges
    # a CAD seam split by round-off (vertex copies 1e-16 apart) is still closed
    v2 = np.concatenate((v, v[:1] + np.array([0.0, 0.0, 1e-13])))
    f2 = f.copy()
    first = int(np.flatnonzero((f2 == 0).any(axis=1))[0])
    f2[first][f2[first] == 0] = len(v)  # one face uses the copy: open under an exact weld
    c = clean_mesh(v2, f2)
    assert c.verts.shape[0] == 9 and bool(c.closed.all())
    # a closed box beside an open triangle: per component
    both_v = np.concatenate((v, [[3, 0, 0], [4, 0, 0], [3, 1, 0]]))
    both_f = np.concatenate((f, [[8, 9, 10]]))
    c = clean_mesh(both_v, both_f)
    np.testing.assert_array_equal(c.closed.numpy(), [True] * 12 + [False])
    assert int(c.component.max()) == 1


def test_vertex_components_match_trimesh():
    m = trimesh.util.concatenate([trimesh.creation.icosphere(2).apply_translation([3 * k, 0, 0]) for k in range(5)])
    lab = vertex_components(len(m.vertices), torch.as_tensor(m.faces))
    assert torch.unique(lab).numel() == 5
    ref = trimesh.graph.connected_component_labels(m.face_adjacency, node_count=len(m.faces))
    pairs = {(int(lab[f[0]]), int(r)) for f, r in zip(m.faces, ref, strict=True)}
    assert len(pairs) == 5


def _grid_solid(v, f):
    c = clean_mesh(v, f)
    return c, build_solid(c, c.verts)


def _off_surface(w: np.ndarray) -> np.ndarray:
    return np.abs(w - np.round(w)) < 0.01  # off the surface the winding number is an integer


def test_inside_matches_exact_winding_numbers_for_overlapping_parts():
    """Two overlapping boxes (separate components, each tested by its pseudo-normal): inside = winding
    number of the union >= 1/2 (corners on a face count as inside)."""
    v1, f1 = box_mesh((0, 0, 0), (6, 5, 4))
    v2, f2 = box_mesh((3.3, 2.2, 1.4), (9, 8, 7))
    v, f = np.concatenate((v1, v2)), np.concatenate((f1, f2 + 8))
    pts = np.stack(np.meshgrid(*[np.arange(-1, 11)] * 3, indexing="ij"), axis=-1).reshape(-1, 3)
    w = winding_numbers(v, f, pts.astype(float))
    _, solid = _grid_solid(v, f)
    got = solid.inside(torch.as_tensor(pts)).numpy()
    off = _off_surface(w)
    np.testing.assert_array_equal(got[off], (w >= 0.5)[off])
    assert got[~off].all() and (~off).sum() > 50  # corners on the faces touch: inside


def test_inside_of_a_self_crossing_component():
    """The same two boxes made one closed component that crosses itself (joined by a doubled
    triangle, which encloses nothing): the faces that cross are tested by winding number."""
    v1, f1 = box_mesh((0, 0, 0), (4, 4, 4))
    v2, f2 = box_mesh((2.5, 2.5, 2.5), (6.5, 6.5, 6.5))
    v, f = np.concatenate((v1, v2)), np.concatenate((f1, f2 + 8))
    a = int(np.flatnonzero((v1 == [4, 4, 4]).all(1))[0])
    b = 8 + int(np.flatnonzero((v2 == [6.5, 2.5, 2.5]).all(1))[0])
    v = np.concatenate((v, [[5.0, 3.0, 4.5]]))
    f = np.concatenate((f, [[a, b, 16], [a, 16, b]]))
    c, solid = _grid_solid(v, f)
    assert int(c.component.max()) == 0 and bool(c.closed.all())
    pts = np.stack(np.meshgrid(*[np.arange(-1, 9)] * 3, indexing="ij"), axis=-1).reshape(-1, 3) + 0.25
    w = winding_numbers(v, f, pts)
    got = solid.inside(torch.as_tensor(pts)).numpy()
    off = _off_surface(w)
    np.testing.assert_array_equal(got[off], (w >= 0.5)[off])
    assert ((w > 0.5) & off).sum() > 100


def test_edge_hits_land_on_the_surface():
    v, f = box_mesh((0.3, 0.3, 0.3), (5.3, 5.3, 5.3))
    _, solid = _grid_solid(v, f)
    outer = torch.tensor([[0.0, 2.0, 2.0], [2.0, 6.0, 2.0], [2.0, 2.0, 0.3]])  # the last touches the face
    inner = torch.tensor([[1.0, 2.0, 2.0], [2.0, 5.0, 2.0], [2.0, 2.0, 1.3]])
    hit, pts, nrm = solid.edge_hits(outer, inner)
    assert bool(hit.all())
    np.testing.assert_allclose(pts.numpy(), [[0.3, 2, 2], [2, 5.3, 2], [2, 2, 0.3]], atol=2e-3)
    np.testing.assert_allclose(np.abs(nrm.numpy()), [[1, 0, 0], [0, 1, 0], [0, 0, 1]], atol=1e-5)
    # an edge in the plane of a face (grazing): no ray hit, the nearest-point fallback finds it
    hit, pts, _ = solid.edge_hits(torch.tensor([[0.3, 2.0, 6.0]]), torch.tensor([[0.3, 2.0, 5.0]]))
    assert bool(hit.all()) and float(pts[0, 2]) == pytest.approx(5.3, abs=1 / 16)


def test_thin_closed_parts_are_not_solid():
    """A doubled sheet (a closed zero-volume component) encloses nothing: it keeps the envelope."""
    sheet_v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    f = np.array([[0, 1, 2], [0, 2, 1]])
    c = clean_mesh(sheet_v, f)
    assert bool(c.closed.all()) and build_solid(c, c.verts * 100) is None


def test_surface_setting():
    assert set(SURFACES) == {"true", "envelope"}
    assert Remesher().surface == DEFAULT_SURFACE
    with pytest.raises(ValueError, match="surface"):
        Remesher(surface="offset")
    with pytest.raises(ValueError, match="surface"):
        Remesher(surface=False)
    assert Remesher(surface=True).surface == "true"  # an unquoted YAML / Hydra ``true``
    with pytest.raises(ValueError, match="surface"):
        remesh(*box_mesh(), res=16, surface="")
    for name in ("linf", "l2"):
        conf = yaml.safe_load((REPO / "conf" / "remesher" / f"{name}.yaml").read_text())
        assert conf["surface"] in SURFACES
