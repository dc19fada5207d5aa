"""Round trips: exact coordinates, occupancy and split bits; vertices within half a quantisation step."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from tests.codec.grids import offsets_out_of_cell, random_grid, shape_grid, used_rows
from tests.codec.helpers import assert_same_grid
from tests.helpers import assert_valid_mesh

from topomesh.codec import CodecError, decode, encode, info, sort_by_key
from topomesh.codec import container as C
from topomesh.geometry.dmc_grid import DMCGrid
from topomesh.remesh import io as remesh_io
from topomesh.remesh import pipeline as remesh_pipeline

STAGES = [True, "zlib", "lzma", "none", False]


def assert_round_trip(orig: DMCGrid, back: DMCGrid, bits: int, exact_rows: torch.Tensor | None = None,
                      levels: int | None = None) -> None:
    assert back.res == orig.res and back.origin == orig.origin and back.voxel_size == orig.voxel_size
    a, b = sort_by_key(orig), sort_by_key(back)
    assert torch.equal(a.coords, b.coords)
    assert torch.equal(a.corner_occ, b.corner_occ)
    assert torch.equal(a.split_bits, b.split_bits)
    rows = used_rows(a)
    err = (a.verts - b.verts.to(a.verts.dtype)).abs().amax(dim=2)[rows]  # (V,) max over xyz
    half_step = 0.5 / (levels or 2**bits)
    float32_slack = 4 * orig.res * float(np.finfo(np.float32).eps)
    assert float(err.max()) <= half_step + float32_slack, (float(err.max()), half_step)
    if exact_rows is not None:  # rows outside their cell are kept to float32
        ex = (a.verts - b.verts.to(a.verts.dtype)).abs().amax(dim=2)[exact_rows]
        assert float(ex.max()) <= float32_slack


@pytest.mark.parametrize("stage", STAGES)
@pytest.mark.parametrize("name", ["torus", "two_spheres", "box"])
def test_shapes_round_trip(name, stage):
    grid = shape_grid(name)
    for bits in (1, 4, 10, 16):
        back = decode(encode(grid, offset_bits=bits, lossless_stage=stage))
        assert_round_trip(grid, back, bits)


@pytest.mark.parametrize("stage", STAGES)
def test_offset_levels_between_bit_depths(stage):
    grid = random_grid(1)
    for levels in (3, 9, 300, 65536):
        data = encode(grid, lossless_stage=stage, offset_levels=levels)
        assert info(data).offset_levels == levels
        assert_round_trip(grid, decode(data), 0, levels=levels)


@pytest.mark.parametrize("stage", STAGES)
def test_random_cases_round_trip(stage):
    """Every corner case, voxels with 2-4 dual vertices, split bits also on non-crossing edges."""
    for seed in range(3):
        for all_split in (False, True):
            grid = random_grid(seed, all_split_bits=all_split)
            assert int(grid.topology().num_groups.max()) >= 2
            for bits in (2, 10):
                assert_round_trip(grid, decode(encode(grid, bits, stage)), bits)


@pytest.mark.parametrize("stage", [True, False])
def test_vertices_outside_cell_are_kept_exactly(stage):
    grid = offsets_out_of_cell(shape_grid("torus"))
    data = encode(grid, 6, stage)
    assert info(data).num_exceptions > 0
    a = sort_by_key(grid)
    moved = ((a.verts - a.coords[:, None, :]) < 0).any(dim=2) | ((a.verts - a.coords[:, None, :]) > 1).any(dim=2)
    assert_round_trip(grid, decode(data), 6, exact_rows=moved & used_rows(a))


def test_decoded_mesh_is_watertight_and_in_world_coordinates():
    grid = shape_grid("torus", res=20, origin=(3.0, -1.0, 0.5))
    back = decode(encode(grid, 10))
    m0, m1 = grid.to_mesh(world=True), back.to_mesh(world=True)
    assert_valid_mesh(m1.verts, m1.faces, watertight=True)
    # vertices and faces are numbered in voxel-key order, so the meshes correspond row by row
    assert torch.equal(m0.faces, m1.faces)
    assert float((m0.verts - m1.verts).abs().max()) <= grid.voxel_size * (0.5 / 2**10 + 1e-5)


def test_packed_layout_keeps_voxel_order_and_morton_reorders():
    grid = shape_grid("sphere", res=16)
    perm = torch.randperm(grid.num_voxels, generator=torch.Generator().manual_seed(0))
    shuffled = DMCGrid(grid.res, grid.coords[perm], grid.corner_occ[perm], grid.verts[perm], grid.split_bits[perm],
                       grid.origin, grid.voxel_size)
    packed = decode(encode(shuffled, 8, lossless_stage=False))
    assert torch.equal(packed.coords, shuffled.coords)
    morton = decode(encode(shuffled, 8))
    assert torch.equal(decode(encode(morton, 8)).coords, morton.coords)  # Morton order is a fixed point
    assert not torch.equal(morton.coords, shuffled.coords)


def test_reencoding_a_decoded_grid_is_stable():
    grid = shape_grid("two_spheres")
    once = encode(grid, 7)
    assert encode(decode(once), 7) == once


def test_half_and_double_precision_vertices():
    grid = shape_grid("box", res=10)
    for dtype in (torch.float64, torch.bfloat16):
        g = DMCGrid(grid.res, grid.coords, grid.corner_occ, grid.verts.to(dtype), grid.split_bits)
        back = decode(encode(g, 8))
        ref = DMCGrid(grid.res, grid.coords, grid.corner_occ, g.verts.double(), grid.split_bits)
        assert_round_trip(ref, back, 8)  # against the vertices as given (bfloat16 ones rounded already)
        assert back.verts.dtype == torch.float32 and back.num_voxels == grid.num_voxels


def test_empty_grid_round_trips():
    empty = DMCGrid(8, torch.zeros((0, 3), dtype=torch.long), torch.zeros((0, 8), dtype=torch.bool),
                    torch.zeros((0, 4, 3)), torch.zeros((0, 3), dtype=torch.bool))
    for stage in STAGES:
        back = decode(encode(empty, 5, stage))
        assert back.num_voxels == 0 and back.res == 8


def test_decode_device_argument(device):
    back = decode(encode(shape_grid("box", res=12), 8), device=device)
    assert back.coords.device.type == device.type and back.verts.device.type == device.type


def test_packed_size_is_the_fixed_width_record_size():
    from topomesh.codec.container import ENTRY, HEADER, STREAMS, TRAILER

    grid = shape_grid("torus", res=32)  # 5 bits an axis: 3*5 + 11 = 26 bits -> 4 bytes a voxel
    overhead = HEADER.size + ENTRY.size * len(STREAMS[0]) + TRAILER.size
    assert len(encode(grid, 10, False)) == overhead + grid.num_voxels * (4 + 4)
    assert len(encode(grid, 2, False)) == overhead + grid.num_voxels * (4 + 1)


def test_lossless_stage_is_smaller_than_packed():
    grid = shape_grid("torus", res=32)
    packed, zstd = len(encode(grid, 10, False)), len(encode(grid, 10, True))
    assert zstd < 0.6 * packed, (zstd, packed)


def test_remeshed_shared_mesh_round_trip(shared_meshes):
    verts, faces = remesh_io.load_mesh(shared_meshes / "fandisk.obj")
    grid = remesh_pipeline.remesh(verts, faces, 64, device="cpu").dmc
    for stage in (True, False):
        back = decode(encode(grid, 10, stage))
        assert_round_trip(grid, back, 10)
        m = back.to_mesh()
        assert_valid_mesh(m.verts, m.faces, watertight=True)


@pytest.mark.parametrize("stage", [True, False])
def test_inconsistent_shared_corners_still_round_trip(stage):
    """A grid whose voxels disagree on a shared corner (invalid for DMCGrid.validate) is kept exactly."""
    grid = shape_grid("torus", res=12)
    occ = grid.corner_occ.clone()
    occ[:5, 7] = ~occ[:5, 7]
    bad = DMCGrid(grid.res, grid.coords, occ, grid.verts, grid.split_bits, grid.origin, grid.voxel_size)
    with pytest.raises(ValueError, match="disagrees"):
        bad.validate()
    back = sort_by_key(decode(encode(bad, 8, stage)))
    assert torch.equal(back.corner_occ, sort_by_key(bad).corner_occ)
    if stage:
        assert info(encode(grid, 8)).streams["occupancy"][1] < info(encode(bad, 8)).streams["occupancy"][1]


def _raw_streams(data: bytes) -> tuple[C.Header, list[bytes]]:
    header, streams, pos = C.read_header(data)
    raw = []
    for s in streams:
        raw.append(C.decompress(bytes(data[pos:pos + s.stored_size]), s.raw_size, header.compressor, s.name))
        pos += s.stored_size
    return header, raw


@pytest.mark.parametrize("engine", ["numpy", "warp", "torch"])
def test_version_1_files_still_decode(engine):
    """Version 1 stored 17..48 levels as plain bytes; the same grid comes back from such a file, and
    a version 1 header with version 2's nibble flag is refused."""
    from dataclasses import replace

    from topomesh.codec.engine_numpy import bitpack

    grid = shape_grid("torus", res=16)
    current = encode(grid, offset_levels=24)
    h, raw = _raw_streams(current)
    assert h.version == 2 and h.flags & C.FLAG_NIBBLE_RESIDUALS
    raw[3] = bitpack.unpack_nibbles(raw[3], 3 * (h.num_rows - h.num_exceptions)).astype(np.uint8).tobytes()
    old = C.write_container(replace(h, version=1, flags=h.flags & ~C.FLAG_NIBBLE_RESIDUALS), raw, None)
    assert_same_grid(decode(old, engine=engine), decode(current, engine="numpy"))
    with pytest.raises(CodecError, match="reserved header bits"):
        decode(C.write_container(replace(h, version=1), _raw_streams(current)[1], None), engine=engine)
