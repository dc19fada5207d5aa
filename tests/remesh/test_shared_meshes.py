"""Every shared real mesh (open, non-manifold, soups, internal parts, ...) remeshes into a closed mesh."""

from __future__ import annotations

import pytest
import torch

from tests.helpers import check_closed, meshes_dir, num_components
from topomesh.metrics import grid_sharp_f1
from topomesh.metrics.fidelity import fidelity
from topomesh.remesh.io import load_mesh
from topomesh.remesh.pipeline import remesh

MESHES = sorted(p.name for p in meshes_dir().glob("*") if p.suffix.lower() in {".stl", ".obj", ".ply"})
if not MESHES:  # keeps the parametrisation visible (and skipped by the fixture) without the folder
    MESHES = ["fandisk.obj"]


@pytest.mark.parametrize("surface", ["true", "envelope"])
@pytest.mark.parametrize("name", MESHES)
def test_shared_mesh_becomes_closed(shared_meshes, name, surface):
    v, f = load_mesh(shared_meshes / name)
    r = remesh(v, f, res=40, surface=surface)
    check_closed(r)


@pytest.mark.parametrize("surface", ["true", "envelope"])
@pytest.mark.parametrize("name", ["soup.stl", "thingi10k_59849.stl", "joined_tetrahedra.obj", "thingi10k_138207.stl"])
def test_soups_sheets_and_non_manifold_inputs_close(shared_meshes, name, surface):
    v, f = load_mesh(shared_meshes / name)
    for distance in ("linf", "l2"):
        _, wf = check_closed(remesh(v, f, res=32, distance=distance, surface=surface))
        assert wf.shape[0] > 100


@pytest.mark.parametrize("name", ["fandisk.obj", "featuretype.stl", "plate_holes.stl"])
def test_true_surface_puts_the_cad_parts_edges_where_the_input_has_them(shared_meshes, name):
    """At res 96 the envelope's edges sit eps sqrt 2 off the input's, the true surface's on them (bar
    fillets and holes a few voxels across, whose facets the grid bends by 30 degrees or more); its
    Chamfer distance is a fraction of the envelope's (whose dilation dominates it)."""
    v, f = load_mesh(shared_meshes / name)
    tv, tf = torch.as_tensor(v, dtype=torch.float64), torch.as_tensor(f, dtype=torch.long)
    out = {}
    for surface in ("envelope", "true"):
        r = remesh(v, f, res=96, surface=surface)
        wv, wf = check_closed(r)
        out[surface] = (grid_sharp_f1(wv, wf, tv, tf, r.dmc.voxel_size, tau_vox=0.5)["f1_sharp_vox"],
                        fidelity(v, f, wv.numpy(), wf.numpy(), n=20000).chamfer)
    assert out["envelope"][0] < 0.05 and out["true"][0] > 0.65, out
    assert out["true"][1] < 0.4 * out["envelope"][1], out


@pytest.mark.parametrize(("surface", "res"), [("envelope", 48), ("true", 96)])
def test_overlapping_components_merge(shared_meshes, surface, res):
    """counter_84k: 6 overlapping closed components; the output is their union's outer surface,
    with no shells left inside. (Its 5 pins are 12 units across, 1.5 voxels at res 48: there the true
    surface cuts their tips, which stick out by 0.7 voxel, off the plate.)"""
    v, f = load_mesh(shared_meshes / "counter_84k.ply")
    wv, wf = check_closed(remesh(v, f, res=res, surface=surface))
    assert num_components(wv, wf) <= 2


# Chamfer (sum of both ways' mean squared distance in the [-1, 1] frame) and ANC bounds at res 64:
# the dilation by eps = 0.75 voxel (0.027 in that frame) dominates the CD (~ 2 x 0.027^2).
FIDELITY = {"spot.obj": (2.5e-3, 0.95), "fandisk.obj": (2.5e-3, 0.95), "plate_holes.stl": (2.5e-3, 0.95),
            "teapot.stl": (2.5e-3, 0.9)}


@pytest.mark.parametrize("name", sorted(FIDELITY))
def test_fidelity_is_bounded(shared_meshes, name):
    v, f = load_mesh(shared_meshes / name)
    wv, wf = check_closed(remesh(v, f, res=64))
    fd = fidelity(v, f, wv.numpy(), wf.numpy(), n=20000)
    max_cd, min_anc = FIDELITY[name]
    assert fd.chamfer < max_cd, fd
    assert fd.anc > min_anc, fd


@pytest.mark.slow
@pytest.mark.parametrize("res", [128, 256])
@pytest.mark.parametrize("name", MESHES)
def test_shared_mesh_becomes_closed_high_res(shared_meshes, name, res):
    v, f = load_mesh(shared_meshes / name)
    check_closed(remesh(v, f, res=res))
