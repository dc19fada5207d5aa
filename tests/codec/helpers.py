"""Shared by the codec tests: damaging ``.dmc`` files on purpose (header fields, size and CRC
rewritten so that a change reaches the checks behind them) and comparing grids and verdicts."""

from __future__ import annotations

import struct
import zlib

import pytest
import torch
from hypothesis import strategies as st

from topomesh.codec import CodecError, encode
from topomesh.geometry.dmc_grid import DMCGrid

# header field offsets (see container.HEADER)
OFF_VERSION, OFF_LAYOUT, OFF_COMPRESSOR, OFF_FLAGS, OFF_LEVELS = 4, 6, 7, 8, 10
OFF_RES, OFF_N, OFF_ROWS, OFF_EXC, OFF_SIZE, OFF_VOXEL_SIZE = 14, 18, 26, 34, 42, 74


def reseal(data: bytes | bytearray) -> bytes:
    """Recompute the CRC trailer, so that a mutation reaches the checks behind the checksum."""
    body = bytes(data[:-4])
    return body + struct.pack("<I", zlib.crc32(body))


def with_size(data: bytes) -> bytes:
    """Rewrite the file-size field and the CRC after splicing streams."""
    b = bytearray(data)
    struct.pack_into("<Q", b, OFF_SIZE, len(b))
    return reseal(b)


def set_header(data: bytes, offset: int, fmt: str, value) -> bytes:
    """``data`` with the header field at ``offset`` (struct format ``fmt``) set to ``value``, resealed."""
    b = bytearray(data)
    struct.pack_into(fmt, b, offset, value)
    return reseal(b)


def mutations():
    """Hypothesis strategy: 1 to 4 edits (flip a bit, put a byte, cut the tail, insert a byte)."""
    flip = st.tuples(st.just("flip"), st.integers(0, 10**6), st.integers(0, 7))
    put = st.tuples(st.just("put"), st.integers(0, 10**6), st.integers(0, 255))
    cut = st.tuples(st.just("cut"), st.integers(0, 10**6), st.just(0))
    grow = st.tuples(st.just("insert"), st.integers(0, 10**6), st.integers(0, 255))
    return st.lists(st.one_of(flip, put, cut, grow), min_size=1, max_size=4)


def mutate(data: bytes, ops) -> bytearray:
    """Apply edits drawn from ``mutations`` (positions wrap around the current length)."""
    b = bytearray(data)
    for op, pos, val in ops:
        if not b:
            break
        pos %= len(b)
        if op == "flip":
            b[pos] ^= 1 << val
        elif op == "put":
            b[pos] = val
        elif op == "cut":
            del b[pos:]
        else:
            b.insert(pos, val)
    return b


def assert_same_grid(a: DMCGrid, b: DMCGrid) -> None:
    """Same res and normalisation, and every field equal with the same dtype, voxel for voxel."""
    assert (a.res, a.origin, a.voxel_size) == (b.res, b.origin, b.voxel_size)
    for field in ("coords", "corner_occ", "verts", "split_bits"):
        x, y = getattr(a, field), getattr(b, field)
        assert x.dtype == y.dtype and torch.equal(x, y), field


def assert_refuses_invalid_grids(grid: DMCGrid, engine: str) -> None:
    """Duplicates, coordinates outside the grid, NaN vertices and a wrong dtype: each a CodecError."""
    fields = (grid.coords, grid.corner_occ, grid.verts, grid.split_bits)
    with pytest.raises(CodecError, match="3 duplicate"):
        encode(DMCGrid(grid.res, *(torch.cat([t, t[:3]]) for t in fields)), 6, engine=engine)
    with pytest.raises(CodecError, match=r"lie in \[0, 5\)"):
        encode(DMCGrid(5, *fields), 6, engine=engine)
    negative = grid.coords.clone()
    negative[0, 0] = -1
    with pytest.raises(CodecError, match=rf"lie in \[0, {grid.res}\)"):
        encode(DMCGrid(grid.res, negative, *fields[1:]), 6, engine=engine)
    nan = grid.verts.clone()
    nan[0, 0, 1] = float("nan")
    with pytest.raises(CodecError, match="NaN"):
        encode(DMCGrid(grid.res, grid.coords, grid.corner_occ, nan, grid.split_bits), 6, engine=engine)
    with pytest.raises(CodecError, match="corner_occ must be a bool"):
        encode(DMCGrid(grid.res, grid.coords, grid.corner_occ.int(), grid.verts, grid.split_bits), 6, engine=engine)
