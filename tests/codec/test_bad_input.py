"""Invalid files and grids: always a CodecError that says what is wrong."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import zstandard
from tests.codec.grids import shape_grid
from tests.codec.helpers import (
    OFF_COMPRESSOR,
    OFF_EXC,
    OFF_FLAGS,
    OFF_LAYOUT,
    OFF_LEVELS,
    OFF_N,
    OFF_RES,
    OFF_ROWS,
    OFF_SIZE,
    OFF_VERSION,
    OFF_VOXEL_SIZE,
    reseal,
    set_header,
    with_size,
)

from topomesh.codec import CodecError, decode, encode, info
from topomesh.codec.container import ENTRY, HEADER
from topomesh.geometry.dmc_grid import DMCGrid


@pytest.fixture(scope="module")
def files() -> dict[str, bytes]:
    grid = shape_grid("torus", res=16)
    return {"zstd": encode(grid, 8), "packed": encode(grid, 8, False), "lzma": encode(grid, 8, "lzma"),
            "zlib": encode(grid, 8, "zlib")}


@pytest.mark.parametrize("kind", ["zstd", "packed", "lzma", "zlib"])
def test_truncated(files, kind):
    data = files[kind]
    for cut in (0, 3, 10, HEADER.size, HEADER.size + 20, len(data) // 2, len(data) - 5, len(data) - 1):
        with pytest.raises(CodecError, match=r"truncated|magic"):
            decode(data[:cut])


def test_trailing_bytes(files):
    with pytest.raises(CodecError, match="trailing"):
        decode(files["zstd"] + b"\0")


@pytest.mark.parametrize("kind", ["zstd", "packed"])
def test_flipped_bits_fail_the_checksum(files, kind):
    data = files[kind]
    rng = np.random.default_rng(0)
    positions = [p for p in range(6, len(data)) if not OFF_SIZE <= p < OFF_SIZE + 8]  # all but magic, version, size
    for pos in rng.choice(positions, size=40, replace=False):
        b = bytearray(data)
        b[pos] ^= 1 << int(rng.integers(8))
        with pytest.raises(CodecError, match="checksum"):
            decode(bytes(b))


def test_wrong_magic_and_version(files):
    with pytest.raises(CodecError, match="magic"):
        decode(b"XDMC" + files["zstd"][4:])
    with pytest.raises(CodecError, match="version 7"):
        decode(set_header(files["zstd"], OFF_VERSION, "<H", 7))


def test_random_bytes():
    rng = np.random.default_rng(1)
    for size in (0, 1, 50, 200, 5000):
        with pytest.raises(CodecError):
            decode(rng.bytes(size))
        with pytest.raises(CodecError):  # random bytes behind a valid magic
            decode(b"TDMC" + rng.bytes(size))


def test_not_bytes():
    with pytest.raises(CodecError, match="expected bytes"):
        decode("TDMC")  # type: ignore[arg-type]


@pytest.mark.parametrize("kind", ["zstd", "packed"])
def test_huge_counts_are_refused_before_allocating(files, kind):
    data = files[kind]
    for off, value, match in ((OFF_N, 1 << 40, "exceeds the limit"), (OFF_N, 2**63, "exceeds the limit"),
                              (OFF_ROWS, 1 << 50, "inconsistent counts"), (OFF_EXC, 1 << 50, "inconsistent"),
                              (OFF_N, 4000, "declares|imply")):
        with pytest.raises(CodecError, match=match):
            decode(set_header(data, off, "<Q", value))
    with pytest.raises(CodecError, match="exceeds the limit"):
        decode(data, max_voxels=10)


def test_bad_header_fields(files):
    data = files["zstd"]
    cases = [(OFF_LAYOUT, "<B", 9, "layout"), (OFF_COMPRESSOR, "<B", 9, "compressor"),
             (OFF_LEVELS, "<I", 1, "offset levels"), (OFF_LEVELS, "<I", (1 << 16) + 1, "offset levels"),
             (OFF_FLAGS, "<B", 0x80, "reserved"), (OFF_RES, "<I", 0, "resolution"),
             (OFF_RES, "<I", 1 << 30, "resolution"), (OFF_VOXEL_SIZE, "<d", float("nan"), "normalisation"),
             (OFF_VOXEL_SIZE, "<d", -1.0, "normalisation")]
    for off, fmt, value, match in cases:
        with pytest.raises(CodecError, match=match):
            decode(set_header(data, off, fmt, value))


def test_packed_layout_beyond_its_resolution(files):
    with pytest.raises(CodecError, match="packed layout with res"):
        decode(set_header(files["packed"], OFF_RES, "<I", 1 << 19))


def test_inconsistent_stream_sizes(files):
    data = files["packed"]
    b = bytearray(data)
    raw, stored = ENTRY.unpack_from(b, HEADER.size)
    ENTRY.pack_into(b, HEADER.size, raw + 1, stored)
    with pytest.raises(CodecError, match="declares"):
        decode(reseal(b))


def test_decompression_bomb_is_capped(files):
    """A stream that claims (and would expand to) far more than the counts allow."""
    data = files["zstd"]
    h = bytearray(data[:HEADER.size])
    names = 6
    table_end = HEADER.size + ENTRY.size * names
    entries = [ENTRY.unpack_from(data, HEADER.size + i * ENTRY.size) for i in range(names)]
    bomb = zstandard.ZstdCompressor(level=1).compress(b"\1" * (1 << 24))
    entries[1] = (1 << 24, len(bomb))  # occupancy stream: must be N bytes
    body, pos = [], table_end
    for i, (_raw, stored) in enumerate(ENTRY.unpack_from(data, HEADER.size + j * ENTRY.size) for j in range(names)):
        body.append(bomb if i == 1 else data[pos:pos + stored])
        pos += stored
    table = b"".join(ENTRY.pack(*e) for e in entries)
    with pytest.raises(CodecError, match="declares"):
        decode(with_size(bytes(h) + table + b"".join(body) + b"\0\0\0\0"))


def test_zstd_frame_lying_about_its_size(files):
    data = files["zstd"]
    table_end = HEADER.size + ENTRY.size * 6
    raw0, stored0 = ENTRY.unpack_from(data, HEADER.size)
    fake = zstandard.ZstdCompressor().compress(b"\0" * (raw0 + 1))
    b = bytearray(data[:HEADER.size])
    b += ENTRY.pack(raw0, len(fake)) + data[HEADER.size + ENTRY.size:table_end] + fake + data[table_end + stored0:]
    with pytest.raises(CodecError, match="frame size"):
        decode(with_size(bytes(b)))


def test_info_reads_the_header(files):
    i = info(files["zstd"])
    assert (i.version, i.layout, i.compressor, i.res) == (2, "morton", "zstd", 16)
    assert (i.offset_levels, i.offset_bits) == (256, 8)
    assert i.max_error == 0.5 / 256
    assert i.file_size == len(files["zstd"]) and i.num_rows >= i.num_voxels > 0
    assert sum(stored for _, stored in i.streams.values()) < i.file_size


def test_bad_grids_and_arguments():
    grid = shape_grid("box", res=8)
    with pytest.raises(CodecError, match="offset_bits"):
        encode(grid, 0)
    with pytest.raises(CodecError, match="offset_bits"):
        encode(grid, 17)
    for levels in (1, 65537, 2.5):
        with pytest.raises(CodecError, match="offset_levels"):
            encode(grid, offset_levels=levels)
    with pytest.raises(CodecError, match="lossless_stage"):
        encode(grid, 8, "brotli")

    def variant(**kw):
        fields = dict(res=grid.res, coords=grid.coords, corner_occ=grid.corner_occ, verts=grid.verts,
                      split_bits=grid.split_bits, origin=grid.origin, voxel_size=grid.voxel_size)
        fields.update(kw)
        return DMCGrid(**fields)

    bad_verts = grid.verts.clone()
    bad_verts[0, 0, 0] = float("nan")
    dup = grid.coords.clone()
    dup[1] = dup[0]
    cases = [(variant(verts=bad_verts), "NaN"), (variant(coords=grid.coords + 8), r"\[0, 8\)"),
             (variant(coords=dup), "duplicate"), (variant(corner_occ=grid.corner_occ.float()), "bool"),
             (variant(verts=grid.verts[:, :2]), "shape"), (variant(voxel_size=0.0), "voxel_size"),
             (variant(res=0), "res"), (variant(coords=grid.coords.float()), "integer|int")]
    for g, match in cases:
        with pytest.raises(CodecError, match=match):
            encode(g, 8)
    with pytest.raises(CodecError, match="packed layout supports"):
        encode(variant(res=1 << 18, coords=grid.coords), 8, False)
    assert isinstance(CodecError("x"), ValueError)
    torch.testing.assert_close(decode(encode(grid, 8)).verts.sum(), grid.verts.sum(), rtol=1e-3, atol=1e-3)
