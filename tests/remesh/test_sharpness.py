"""Sharp features: the L∞ envelope keeps the ~90° edges that the L2 envelope rounds (the true surface keeps
them with either distance: tests/remesh/test_true_surface.py)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from tests.helpers import check_closed
from topomesh.metrics.fidelity import dihedral_angles, sharp_fraction
from topomesh.remesh.io import load_mesh
from topomesh.remesh.pipeline import remesh


def _near_right_angle(a: np.ndarray) -> float:
    return float(((a >= 80) & (a <= 100)).mean())


def test_rotated_cube_keeps_its_edges_only_with_linf():
    m = trimesh.creation.box()
    v = m.vertices @ Rotation.from_euler("xyz", [20, 35, 10], degrees=True).as_matrix().T
    a = {}
    for distance in ("linf", "l2"):
        wv, wf = check_closed(remesh(v, m.faces, res=32, distance=distance, surface="envelope"))
        a[distance] = dihedral_angles(wv.numpy(), wf.numpy())
    # L∞: the 12 cube edges appear as chains of ~90° mesh edges; L2: rounded, none near 90°
    assert np.sum((a["linf"] >= 80) & (a["linf"] <= 100)) > 100
    assert np.sum((a["l2"] >= 80) & (a["l2"] <= 100)) < 10
    assert (a["linf"] >= 60).mean() > 3 * (a["l2"] >= 60).mean()


@pytest.mark.parametrize("name", ["featuretype.stl", "fandisk.obj"])
def test_linf_keeps_sharp_edges_that_l2_rounds(shared_meshes, name):
    v, f = load_mesh(shared_meshes / name)
    out = {}
    for distance in ("linf", "l2"):
        wv, wf = check_closed(remesh(v, f, res=64, distance=distance, surface="envelope"))
        out[distance] = (wv.numpy(), wf.numpy())
    # concave edges stay sharp under both distances, so the gap comes from the convex ones
    s_inf, s_l2 = (sharp_fraction(*out[d], min_angle=60.0) for d in ("linf", "l2"))
    assert s_inf > 1.3 * s_l2, (s_inf, s_l2)
    r_inf, r_l2 = (_near_right_angle(dihedral_angles(*out[d])) for d in ("linf", "l2"))
    assert r_inf > 1.6 * r_l2, (r_inf, r_l2)


def test_dihedral_angles_of_a_cube():
    m = trimesh.creation.box()
    a = dihedral_angles(m.vertices, m.faces)
    assert np.sum(np.isclose(a, 90.0)) == 12 and np.sum(np.isclose(a, 0.0, atol=1e-6)) == 6
