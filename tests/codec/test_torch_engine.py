"""The tensor-op engine (``engine_torch``) beyond ``test_fast``'s checks
against the reference: random grids, the dtypes a grid may come in, and the GPU (marked gpu): a CUDA
grid encoded on its device, a file decoded onto one, both giving the reference's bytes and grid."""

from __future__ import annotations

import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from tests.codec.grids import GRIDS, offsets_out_of_cell, random_grid, shape_grid, shuffled
from tests.codec.helpers import assert_refuses_invalid_grids, assert_same_grid

from topomesh.codec import decode, encode
from topomesh.geometry.dmc_grid import DMCGrid

needs_cuda = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")


def on(grid: DMCGrid, device) -> DMCGrid:
    return DMCGrid(grid.res, grid.coords.to(device), grid.corner_occ.to(device), grid.verts.to(device),
                   grid.split_bits.to(device), grid.origin, grid.voxel_size)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6), res=st.integers(2, 9), levels=st.integers(2, 1 << 16),
       all_split=st.booleans(), outside=st.booleans())
def test_random_grids_give_the_reference_bytes_and_grid(seed, res, levels, all_split, outside):
    grid = shuffled(random_grid(seed, res=res, all_split_bits=all_split), seed)
    if outside and grid.num_voxels:
        grid = offsets_out_of_cell(grid, seed=seed)
    ref = encode(grid, offset_levels=levels, engine="numpy")
    assert encode(grid, offset_levels=levels, engine="torch") == ref
    assert_same_grid(decode(ref, engine="torch"), decode(ref, engine="numpy"))


def test_int32_coords_half_and_double_verts():
    grid = shape_grid("box", res=9)
    for g in (DMCGrid(grid.res, grid.coords.int(), grid.corner_occ, grid.verts, grid.split_bits),
              DMCGrid(grid.res, grid.coords, grid.corner_occ, grid.verts.double(), grid.split_bits),
              DMCGrid(grid.res, grid.coords, grid.corner_occ, grid.verts.half(), grid.split_bits)):
        assert encode(g, 6, engine="torch") == encode(g, 6, engine="numpy")


def test_empty_grid_takes_the_numpy_path():
    grid = shape_grid("box", res=9)
    empty = DMCGrid(grid.res, grid.coords[:0], grid.corner_occ[:0], grid.verts[:0], grid.split_bits[:0])
    data = encode(empty, engine="torch")
    assert data == encode(empty, engine="numpy")
    assert decode(data, engine="torch").num_voxels == 0


@pytest.mark.gpu
@needs_cuda
@pytest.mark.parametrize("name", sorted(GRIDS))
@pytest.mark.parametrize("levels", [2, 5, 17, 300, 1 << 16])
def test_cuda_encode_and_decode_match_the_reference(name, levels):
    grid = GRIDS[name]()
    for stage in (True, "none"):
        ref = encode(grid, lossless_stage=stage, offset_levels=levels, engine="numpy")
        assert encode(on(grid, "cuda"), lossless_stage=stage, offset_levels=levels) == ref  # auto: torch on CUDA
        back = decode(ref, device="cuda")  # auto: torch for a CUDA device
        assert back.verts.is_cuda and back.coords.is_cuda
        assert_same_grid(on(back, "cpu"), decode(ref, engine="numpy"))


@pytest.mark.gpu
@needs_cuda
def test_cuda_grids_are_checked_on_the_gpu(monkeypatch):
    from topomesh.codec.engine_warp import layout_morton as warp_morton

    def no_cpu_kernels(*args, **kwargs):
        raise AssertionError("the warp CPU path ran for a CUDA grid")

    monkeypatch.setattr(warp_morton, "write", no_cpu_kernels)
    assert_refuses_invalid_grids(on(shape_grid("box", res=9), "cuda"), "auto")
