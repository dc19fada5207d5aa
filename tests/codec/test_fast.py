"""The fast engines, warp kernels (``engine_warp``) and tensor ops (``engine_torch``, on the CPU here),
against the numpy reference (``engine_numpy``): the same bytes from the same grid, the same grid from the same bytes,
and the same verdict on damaged files."""

from __future__ import annotations

import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from tests.codec.grids import GRIDS, offsets_out_of_cell, random_grid, shape_grid, shuffled
from tests.codec.helpers import assert_refuses_invalid_grids, assert_same_grid, mutate, mutations, with_size

from topomesh.codec import CodecError, decode, encode
from topomesh.codec.container import HEADER
from topomesh.geometry.dmc_grid import DMCGrid
from topomesh.remesh import io as remesh_io
from topomesh.remesh import pipeline as remesh_pipeline

# levels: 1 bit, digits 3 a byte, 2 a byte, nibbles (few and many escapes), one byte (not a power of two),
# two byte planes
LEVELS = [2, 5, 16, 17, 40, 300, 1 << 10, 1 << 16]
FAST_ENGINES = ["warp", "torch"]  # the compiled CPU kernels and the tensor ops (here on the CPU)


@pytest.mark.parametrize("engine", FAST_ENGINES)
@pytest.mark.parametrize("name", sorted(GRIDS))
def test_same_bytes_and_grid_as_the_reference(name, engine):
    grid = GRIDS[name]()
    for levels in LEVELS:
        for stage in (True, "none"):
            ref = encode(grid, lossless_stage=stage, offset_levels=levels, engine="numpy")
            assert encode(grid, lossless_stage=stage, offset_levels=levels, engine=engine) == ref, levels
            assert_same_grid(decode(ref, engine=engine), decode(ref, engine="numpy"))


@pytest.mark.parametrize("engine", FAST_ENGINES)
def test_remeshed_surface_matches_the_reference(shared_meshes, engine):
    verts, faces = remesh_io.load_mesh(shared_meshes / "fandisk.obj")
    grid = remesh_pipeline.remesh(verts, faces, 64, device="cpu").dmc
    for levels in (5, 17, 1 << 10):
        ref = encode(grid, offset_levels=levels, engine="numpy")
        assert encode(grid, offset_levels=levels, engine=engine) == ref
        assert_same_grid(decode(ref, engine=engine), decode(ref, engine="numpy"))


def test_both_sorts_match_the_reference():
    """Codes of <= 30 bits take the counting sort (two threads from 65536 voxels), longer ones warp's
    radix sort (res > 1024)."""
    big = shuffled(random_grid(3, res=48), 2)
    assert big.num_voxels >= 1 << 16
    small = random_grid(4, res=6)
    spread = small.coords * 300 + torch.tensor([7, 500, 3])
    sparse = shuffled(DMCGrid(2048, spread, small.corner_occ, small.verts + (spread - small.coords)[:, None, :],
                              small.split_bits, small.origin, small.voxel_size), 3)
    for grid in (big, sparse):
        ref = encode(grid, offset_levels=300, engine="numpy")
        assert encode(grid, offset_levels=300, engine="warp") == ref
        assert_same_grid(decode(ref, engine="warp"), decode(ref, engine="numpy"))


def test_int32_coords_and_float64_verts_take_their_paths():
    grid = shape_grid("box", res=9)
    as_int32 = DMCGrid(grid.res, grid.coords.int(), grid.corner_occ, grid.verts, grid.split_bits)
    as_double = DMCGrid(grid.res, grid.coords, grid.corner_occ, grid.verts.double(), grid.split_bits)
    for g in (as_int32, as_double):
        assert encode(g, 6) == encode(g, 6, engine="numpy")


@pytest.mark.parametrize("engine", [*FAST_ENGINES, "numpy"])
def test_invalid_grids_are_refused_before_any_kernel(engine):
    assert_refuses_invalid_grids(shape_grid("box", res=9), engine)
    with pytest.raises(CodecError, match="engine"):
        encode(shape_grid("box", res=9), 6, engine="cuda")


@pytest.fixture(scope="module")
def seeds() -> list[bytes]:
    """Files with digits, one byte plane, exceptions, all split bits, nibbles; written by the reference."""
    torus, rand = shape_grid("torus", res=8), random_grid(0, res=4, all_split_bits=True)
    return [encode(torus, 5, engine="numpy"), encode(rand, 4, "none", engine="numpy"),
            encode(rand, 2, True, engine="numpy"),
            encode(offsets_out_of_cell(torus), lossless_stage="none", offset_levels=300, engine="numpy"),
            encode(rand, lossless_stage="none", offset_levels=33, engine="numpy")]  # nibbles with escapes


def verdict(data: bytes, engine: str):
    try:
        return decode(data, engine=engine)
    except CodecError:
        return None


@pytest.mark.parametrize("engine", FAST_ENGINES)
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(which=st.integers(0, 4), ops=mutations())
def test_damaged_files_get_the_reference_verdict(seeds, engine, which, ops):
    """With size and CRC fixed, the fast engines see the damage; they refuse exactly what the reference refuses."""
    b = mutate(seeds[which], ops)
    data = with_size(bytes(b)) if len(b) >= HEADER.size else bytes(b)
    fast, ref = verdict(data, engine), verdict(data, "numpy")
    assert (fast is None) == (ref is None)
    if ref is not None:
        assert_same_grid(fast, ref)


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_cuda_grid_in_and_out():
    grid = shape_grid("torus")
    cuda = DMCGrid(grid.res, grid.coords.cuda(), grid.corner_occ.cuda(), grid.verts.cuda(), grid.split_bits.cuda(),
                   grid.origin, grid.voxel_size)
    data = encode(cuda, 8)
    assert data == encode(grid, 8, engine="numpy")
    back = decode(data, device="cuda")
    assert back.verts.is_cuda
    assert_same_grid(DMCGrid(back.res, back.coords.cpu(), back.corner_occ.cpu(), back.verts.cpu(),
                             back.split_bits.cpu(), back.origin, back.voxel_size), decode(data, engine="numpy"))


def _round_trip_in_child(data: bytes, queue) -> None:
    queue.put(encode(decode(data), 6) == data)


def test_forked_worker_runs_its_own_threads():
    """A data-loader worker forked after the parent used the codec's threads must not wait on them."""
    import multiprocessing

    grid = shape_grid("torus")
    data = encode(grid, 6)
    assert encode(decode(data), 6) == data  # the parent's pool threads now exist
    ctx = multiprocessing.get_context("fork")
    queue = ctx.Queue()
    child = ctx.Process(target=_round_trip_in_child, args=(data, queue))
    child.start()
    child.join(timeout=60)
    if child.is_alive():
        child.kill()
    assert child.exitcode == 0 and queue.get(timeout=1)


def test_grids_beyond_the_kernels_limit_take_the_numpy_path(monkeypatch):
    from topomesh.codec.engine_warp import layout_morton as warp_morton

    grid = shape_grid("torus", res=12)
    data = encode(grid, 7)
    monkeypatch.setattr(warp_morton, "MAX_VOXELS", grid.num_voxels - 1)

    def no_kernels(*args):
        raise AssertionError("a kernel was launched")

    monkeypatch.setattr(warp_morton, "_launch", no_kernels)
    assert encode(grid, 7) == data
    assert_same_grid(decode(data), decode(data, engine="numpy"))


def test_auto_engine_uses_numpy_where_warp_cannot_run_cpu_kernels(monkeypatch):
    """A CUDA-only warp install (no CPU compiler) must still read and write .dmc files."""
    from topomesh.codec.engine_warp import layout_morton as warp_morton
    from topomesh.utils import warp_setup

    grid = shape_grid("torus", res=16)
    want = encode(grid, engine="numpy")
    monkeypatch.setattr(warp_setup, "warp_cpu_available", lambda: False)

    def no_kernels(*args, **kwargs):
        raise AssertionError("the warp path ran without a CPU backend")

    monkeypatch.setattr(warp_morton, "write", no_kernels)
    monkeypatch.setattr(warp_morton, "read", no_kernels)
    assert encode(grid) == want
    back = decode(want)
    assert torch.equal(back.coords, decode(want, engine="numpy").coords)
    with pytest.raises(CodecError, match="engine must be one of"):
        encode(grid, engine="fast")
