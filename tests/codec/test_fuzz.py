"""Property-based fuzzing: mutated valid files (with the checksum left stale or recomputed, so that the
checks behind it are reached too) and random bytes decode to a grid or raise CodecError, nothing else."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from tests.codec.grids import random_grid, shape_grid
from tests.codec.helpers import mutate, mutations, reseal, with_size

from topomesh.codec import CodecError, decode, encode
from topomesh.codec.container import HEADER
from topomesh.geometry.dmc_grid import DMCGrid

FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@pytest.fixture(scope="module")
def seeds() -> list[bytes]:
    torus, rand = shape_grid("torus", res=8), random_grid(0, res=4, all_split_bits=True)
    return [encode(torus, 5), encode(torus, 9, False), encode(rand, 3, "zlib"), encode(rand, 12, "lzma"),
            encode(rand, 4, "none"), encode(rand, 2, True), encode(torus, lossless_stage=False, offset_levels=300)]


def decodes_or_refuses(data: bytes) -> None:
    try:
        grid = decode(data)
    except CodecError as e:
        assert str(e)
        return
    assert isinstance(grid, DMCGrid)
    n = grid.num_voxels
    assert grid.coords.shape == (n, 3) and grid.verts.shape == (n, 4, 3) and grid.split_bits.shape == (n, 3)
    assert n == 0 or (int(grid.coords.min()) >= 0 and int(grid.coords.max()) < grid.res)


@FUZZ
@given(which=st.integers(0, 6), ops=mutations(), seal=st.sampled_from(["stale", "crc", "size+crc"]))
def test_mutated_files(seeds, which, ops, seal):
    b = mutate(seeds[which], ops)
    if seal == "crc" and len(b) >= 4:
        b = bytearray(reseal(b))
    elif seal == "size+crc" and len(b) >= HEADER.size:
        b = bytearray(with_size(bytes(b)))
    decodes_or_refuses(bytes(b))


@FUZZ
@given(data=st.binary(max_size=400), magic=st.booleans())
def test_random_bytes(data, magic):
    decodes_or_refuses((b"TDMC\x01\x00" if magic else b"") + data)


@FUZZ
@given(which=st.integers(0, 6), start=st.integers(0, 10**6), chunk=st.binary(min_size=1, max_size=64))
def test_resealed_overwrites_behind_the_header(seeds, which, start, chunk):
    """Overwrite part of the table or the streams and fix size and CRC: only the format checks remain."""
    b = bytearray(seeds[which])
    start = HEADER.size + start % max(1, len(b) - HEADER.size - 4)
    b[start:start + len(chunk)] = chunk[: max(0, len(b) - 4 - start)]
    decodes_or_refuses(with_size(bytes(b)))


def test_seeds_decode(seeds):
    for data in seeds:
        assert decode(data).num_voxels > 0
    assert np.all([d[:4] == b"TDMC" for d in seeds])
