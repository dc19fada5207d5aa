"""CPU and CUDA give the same remeshing (up to float round-off at the envelope's boundary)."""

from __future__ import annotations

import pytest
import torch

from tests.helpers import check_closed
from topomesh.geometry.grid import point_keys
from topomesh.remesh.io import load_mesh
from topomesh.remesh.pipeline import remesh

pytestmark = [pytest.mark.gpu, pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")]


@pytest.mark.parametrize("surface", ["true", "envelope"])
@pytest.mark.parametrize("name", ["fandisk.obj", "soup.stl", "bunny_scan.ply", "counter_84k.ply"])
@pytest.mark.parametrize("distance", ["linf", "l2"])
def test_cpu_and_cuda_agree(shared_meshes, name, distance, surface):
    v, f = load_mesh(shared_meshes / name)
    a = remesh(v, f, res=64, distance=distance, device="cpu", surface=surface)
    b = remesh(v, f, res=64, distance=distance, device="cuda", surface=surface)
    assert b.dmc.device.type == "cuda"
    check_closed(b)
    ka = point_keys(a.dmc.coords, 64)
    kb = point_keys(b.dmc.coords.cpu(), 64)
    common, ia, ib = (torch.as_tensor(x) for x in _intersect(ka, kb))
    assert common.numel() >= 0.995 * max(ka.numel(), kb.numel())
    same_occ = (a.dmc.corner_occ[ia] == b.dmc.corner_occ.cpu()[ib]).all(dim=1)
    assert same_occ.float().mean() > 0.995
    dv = (a.dmc.verts[ia][same_occ] - b.dmc.verts.cpu()[ib][same_occ]).abs().amax(dim=(1, 2))
    assert float(dv.median()) < 1e-3 and float((dv < 0.05).float().mean()) > 0.99


def _intersect(ka: torch.Tensor, kb: torch.Tensor):
    import numpy as np

    return np.intersect1d(ka.numpy(), kb.numpy(), return_indices=True)
