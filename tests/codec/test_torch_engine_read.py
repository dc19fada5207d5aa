"""The torch decoder (``torch_morton_read``) against the numpy reference: the same grid from the same
bytes, and the same verdict on damaged files."""

from __future__ import annotations

import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from tests.codec.grids import offsets_out_of_cell, random_grid, shape_grid
from tests.codec.test_bad_input import with_size
from tests.codec.test_fast import GRIDS, LEVELS, assert_same_grid, verdict
from tests.codec.test_fuzz import mutate, mutations

from topomesh.codec import decode, encode
from topomesh.codec.container import HEADER
from topomesh.geometry.dmc_grid import DMCGrid


@pytest.mark.parametrize("name", sorted(GRIDS))
def test_same_grid_as_the_reference(name):
    grid = GRIDS[name]()
    for levels in LEVELS:
        for stage in (True, "none"):
            ref = encode(grid, lossless_stage=stage, offset_levels=levels, engine="numpy")
            assert_same_grid(decode(ref, engine="torch"), decode(ref, engine="numpy"))


def test_remeshed_surface_matches_the_reference(shared_meshes):
    pipeline = pytest.importorskip("topomesh.remesh.pipeline", reason="topomesh.remesh not available")
    io = pytest.importorskip("topomesh.remesh.io", reason="topomesh.remesh.io not available")
    verts, faces = io.load_mesh(shared_meshes / "fandisk.obj")
    grid = pipeline.remesh(verts, faces, 64, device="cpu").dmc
    for levels in (5, 1 << 10):
        ref = encode(grid, offset_levels=levels, engine="numpy")
        assert_same_grid(decode(ref, engine="torch"), decode(ref, engine="numpy"))


@pytest.fixture(scope="module")
def seeds() -> list[bytes]:
    """test_fast's seed files (digits, one byte plane, exceptions, all split bits), written by the reference."""
    torus, rand = shape_grid("torus", res=8), random_grid(0, res=4, all_split_bits=True)
    return [encode(torus, 5, engine="numpy"), encode(rand, 4, "none", engine="numpy"),
            encode(rand, 2, True, engine="numpy"),
            encode(offsets_out_of_cell(torus), lossless_stage="none", offset_levels=300, engine="numpy")]


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(which=st.integers(0, 3), ops=mutations())
def test_damaged_files_get_the_reference_verdict(seeds, which, ops):
    """With size and CRC fixed, the torch decoder sees the damage; it refuses exactly what the reference refuses."""
    b = mutate(seeds[which], ops)
    data = with_size(bytes(b)) if len(b) >= HEADER.size else bytes(b)
    fast, ref = verdict(data, "torch"), verdict(data, "numpy")
    assert (fast is None) == (ref is None)
    if ref is not None:
        assert_same_grid(fast, ref)


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_cuda_decode_matches_the_cpu_one():
    for name in sorted(GRIDS):
        grid = GRIDS[name]()
        for levels in (2, 5, 17, 300, 1 << 16):
            data = encode(grid, offset_levels=levels, engine="numpy")
            back = decode(data, device="cuda")  # auto: torch for a CUDA device
            assert back.verts.is_cuda and back.coords.is_cuda
            assert_same_grid(DMCGrid(back.res, back.coords.cpu(), back.corner_occ.cpu(), back.verts.cpu(),
                                     back.split_bits.cpu(), back.origin, back.voxel_size),
                             decode(data, engine="torch"))
