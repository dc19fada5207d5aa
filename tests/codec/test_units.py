"""The codec's building blocks on their own: Morton codes, octree masks, block occupancy, digit packing."""

from __future__ import annotations

import numpy as np
import pytest

from topomesh.codec import tables
from topomesh.codec.engine_numpy import bitpack, occupancy, octree
from topomesh.codec.engine_numpy.morton import morton_decode, morton_encode
from topomesh.codec.engine_numpy.quantize import fold_residual, unfold_residual
from topomesh.codec.errors import CodecError


def test_morton_round_trip_and_order():
    rng = np.random.default_rng(0)
    c = rng.integers(0, 2**21, (2000, 3))
    assert np.array_equal(morton_decode(morton_encode(c)), c)
    assert list(morton_encode(np.array([[0, 0, 1], [0, 1, 0], [1, 0, 0], [1, 1, 1]]))) == [1, 2, 4, 7]


@pytest.mark.parametrize("res", [1, 2, 5, 64, 1000])
def test_octree_round_trip(res):
    rng = np.random.default_rng(res)
    c = np.unique(rng.integers(0, res, (min(500, res**3), 3)), axis=0)
    codes = np.sort(morton_encode(c))
    masks = octree.encode_octree(codes, tables.octree_levels(res))
    coords, context = octree.decode_octree(masks, tables.octree_levels(res), codes.shape[0])
    assert np.array_equal(morton_encode(coords), codes)
    assert np.array_equal(context, occupancy.block_context(codes))
    with pytest.raises(CodecError):
        octree.decode_octree(masks[:-1], tables.octree_levels(res), codes.shape[0])
    with pytest.raises(CodecError):
        octree.decode_octree(masks, tables.octree_levels(res), codes.shape[0] + 1)


def test_block_occupancy_round_trip_on_a_consistent_field():
    """Cases read from one corner field always round trip, whatever the voxel set."""
    rng = np.random.default_rng(1)
    res = 16
    field = rng.random((res + 1,) * 3) < 0.5
    c = np.unique(rng.integers(0, res, (1500, 3)), axis=0)
    codes = np.sort(morton_encode(c))
    c = morton_decode(codes)
    corners = np.array([[k & 1, (k >> 1) & 1, (k >> 2) & 1] for k in range(8)])
    p = c[:, None, :] + corners[None]
    bits = field[p[..., 0], p[..., 1], p[..., 2]].astype(np.uint8)
    case = occupancy.pack_bytes_as_bits(bits)
    ctx = occupancy.block_context(codes)
    data = occupancy.encode_occupancy(case, ctx)
    assert np.array_equal(occupancy.decode_occupancy(data, ctx), case)
    owned_in_stream = tables.occupancy_tables()[0][ctx][np.argsort(ctx.astype(np.uint16), kind="stable")]
    flipped = bytearray(data)
    flipped[int(np.flatnonzero(owned_in_stream != 255)[0])] = 255  # set bits that voxel does not own
    with pytest.raises(CodecError, match="owns"):
        occupancy.decode_occupancy(bytes(flipped), ctx)


@pytest.mark.parametrize("levels", [2, 3, 7, 16, 17, 255, 300, 65536])
def test_residual_fold_and_digit_packing(levels):
    rng = np.random.default_rng(levels)
    q, p = rng.integers(0, levels, (400, 3)), rng.integers(0, levels, (400, 3))
    z = fold_residual(q.astype(np.int32), p.astype(np.int32), levels)
    assert int(z.max()) < levels and np.array_equal(unfold_residual(z, p.astype(np.int32), levels), q)
    if tables.digits_per_byte(levels) > 1:
        flat = z.reshape(-1)
        for n in (0, 1, flat.shape[0] - 1):
            assert np.array_equal(bitpack.unpack_digits(bitpack.pack_digits(flat[:n], levels), n, levels), flat[:n])


def test_large_zstd_streams_do_not_depend_on_the_worker_count(monkeypatch):
    """Streams past the multi-threading threshold are cut into jobs; the frame must be the same on a
    1-core and a many-core machine, and decompress to the input."""
    from topomesh.codec import container as C

    data = (np.random.default_rng(0).geometric(0.4, C._ZSTD_MT_BYTES + 12345) % 17).astype(np.uint8).tobytes()
    frames = []
    for workers in (1, 2, 3):
        monkeypatch.setattr(C, "_zstd_workers", lambda w=workers: w)
        frames.append(C.compress(data, C.COMPRESSORS["zstd"], None))
    assert frames[0] == frames[1] == frames[2]
    assert C.decompress(frames[0], len(data), C.COMPRESSORS["zstd"], "offsets") == data


@pytest.mark.parametrize("count", [0, 1, 2, 7, 1000])
def test_nibble_round_trip_and_refusals(count):
    rng = np.random.default_rng(count)
    values = np.minimum(rng.geometric(0.3, count) - 1, 47).astype(np.uint8)  # some >= 15: escapes
    data = bitpack.pack_nibbles(values)
    escapes = int((values >= 15).sum())
    assert len(data) == (count + 1) // 2 + escapes
    assert np.array_equal(bitpack.unpack_nibbles(data, count), values)
    with pytest.raises(CodecError, match="escape"):
        bitpack.unpack_nibbles(data + b"\x00", count)  # a byte left over
    if escapes:
        with pytest.raises(CodecError, match="escape"):
            bitpack.unpack_nibbles(data[:-1], count)
    if count % 2:
        bad = bytearray(data)
        bad[(count + 1) // 2 - 1] |= 1  # the padding nibble
        with pytest.raises(CodecError, match=r"padding|escape"):
            bitpack.unpack_nibbles(bytes(bad), count)
    if count:
        with pytest.raises(CodecError, match="needs"):
            bitpack.unpack_nibbles(data[:(count + 1) // 2 - 1], count)
