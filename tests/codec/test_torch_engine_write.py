"""The tensor-op encoder (``engine="torch"``, ``torch_morton_write``) against the numpy reference:
the same bytes from the same grid, on the CPU and (marked gpu) from a CUDA grid, and the same
refusals of invalid grids."""

from __future__ import annotations

import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from tests.codec.grids import offsets_out_of_cell, random_grid, shape_grid
from tests.codec.test_fast import GRIDS, LEVELS, shuffled

from topomesh.codec import CodecError, encode
from topomesh.geometry.dmc_grid import DMCGrid


def on(grid: DMCGrid, device: torch.device) -> DMCGrid:
    return DMCGrid(grid.res, grid.coords.to(device), grid.corner_occ.to(device), grid.verts.to(device),
                   grid.split_bits.to(device), grid.origin, grid.voxel_size)


@pytest.mark.parametrize("name", sorted(GRIDS))
def test_same_bytes_as_the_reference(name, device):
    grid = GRIDS[name]()
    moved = on(grid, device)
    for levels in LEVELS:
        for stage in (True, "none"):
            ref = encode(grid, lossless_stage=stage, offset_levels=levels, engine="numpy")
            assert encode(moved, lossless_stage=stage, offset_levels=levels, engine="torch") == ref, levels


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6), res=st.integers(2, 9), levels=st.integers(2, 1 << 16),
       all_split=st.booleans(), outside=st.booleans())
def test_random_grids_give_the_reference_bytes(seed, res, levels, all_split, outside):
    grid = shuffled(random_grid(seed, res=res, all_split_bits=all_split), seed)
    if outside and grid.num_voxels:
        grid = offsets_out_of_cell(grid, seed=seed)
    assert encode(grid, offset_levels=levels, engine="torch") == encode(grid, offset_levels=levels, engine="numpy")


def test_remeshed_surface_gives_the_reference_bytes(shared_meshes):
    pipeline = pytest.importorskip("topomesh.remesh.pipeline", reason="topomesh.remesh not available")
    io = pytest.importorskip("topomesh.remesh.io", reason="topomesh.remesh.io not available")
    verts, faces = io.load_mesh(shared_meshes / "fandisk.obj")
    grid = pipeline.remesh(verts, faces, 64, device="cpu").dmc
    for levels in (5, 17, 1 << 10):
        assert encode(grid, offset_levels=levels, engine="torch") == encode(grid, offset_levels=levels,
                                                                            engine="numpy")


def test_int32_coords_half_and_double_verts():
    grid = shape_grid("box", res=9)
    for g in (DMCGrid(grid.res, grid.coords.int(), grid.corner_occ, grid.verts, grid.split_bits),
              DMCGrid(grid.res, grid.coords, grid.corner_occ, grid.verts.double(), grid.split_bits),
              DMCGrid(grid.res, grid.coords, grid.corner_occ, grid.verts.half(), grid.split_bits)):
        assert encode(g, 6, engine="torch") == encode(g, 6, engine="numpy")


def test_empty_grid_takes_the_numpy_path():
    grid = shape_grid("box", res=9)
    empty = DMCGrid(grid.res, grid.coords[:0], grid.corner_occ[:0], grid.verts[:0], grid.split_bits[:0])
    assert encode(empty, engine="torch") == encode(empty, engine="numpy")


def test_invalid_grids_are_refused(device):
    grid = on(shape_grid("box", res=9), device)
    fields = (grid.coords, grid.corner_occ, grid.verts, grid.split_bits)
    with pytest.raises(CodecError, match="3 duplicate"):
        encode(DMCGrid(grid.res, *(torch.cat([t, t[:3]]) for t in fields)), 6, engine="torch")
    with pytest.raises(CodecError, match=r"lie in \[0, 5\)"):
        encode(DMCGrid(5, *fields), 6, engine="torch")
    negative = grid.coords.clone()
    negative[0, 0] = -1
    with pytest.raises(CodecError, match=r"lie in \[0, 9\)"):
        encode(DMCGrid(grid.res, negative, *fields[1:]), 6, engine="torch")
    nan = grid.verts.clone()
    nan[0, 0, 1] = float("nan")
    with pytest.raises(CodecError, match="NaN"):
        encode(DMCGrid(grid.res, grid.coords, grid.corner_occ, nan, grid.split_bits), 6, engine="torch")
    with pytest.raises(CodecError, match="corner_occ must be a bool"):
        encode(DMCGrid(grid.res, grid.coords, grid.corner_occ.int(), grid.verts, grid.split_bits), 6,
               engine="torch")


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_auto_engine_encodes_a_cuda_grid_on_the_gpu(monkeypatch):
    from topomesh.codec import fast_morton

    grid = shape_grid("torus")

    def no_cpu_kernels(*args, **kwargs):
        raise AssertionError("the warp CPU path ran for a CUDA grid")

    monkeypatch.setattr(fast_morton, "write", no_cpu_kernels)
    assert encode(on(grid, torch.device("cuda")), 8) == encode(grid, 8, engine="numpy")
