"""The ``.dmc`` container: a fixed header, a stream table, the streams and a CRC-32 trailer.

Layout (all little-endian)::

    header  (HEADER.size = 82 bytes)
        magic        4s   b"TDMC"
        version      u16  FORMAT_VERSION
        layout       u8   0 = packed (voxels in the caller's order), 1 = morton (sorted, delta/octree coded)
        compressor   u8   0 = none, 1 = zstd, 2 = zlib, 3 = lzma (applied to each stream separately)
        flags        u8   bit 0: split bits are stored for all 3 edges (else only crossing ones);
                          bit 1: corner cases stored whole (neighbours disagree on a shared corner);
                          bit 2 (version 2): offsets stream nibble-coded (17..256 levels)
        reserved     u8   0
        levels       u32  quantisation levels per vertex coordinate inside the voxel, 2..65536
                          (2**offset_bits unless asked otherwise)
        res          u32  grid resolution
        num_voxels   u64  N
        num_rows     u64  R, stored dual-vertex rows (see ``quantize``)
        num_except   u64  E, rows kept exactly as float32
        file_size    u64  total length of the file (checked first, so a damaged table reads as corruption)
        origin       3d   world position of grid point (0, 0, 0)
        voxel_size   d    world size of one voxel
    stream table  num_streams(layout) x (raw_size u64, stored_size u64)
    streams       the stored bytes of each stream, in table order
    trailer       u32  CRC-32 of everything before it

Every size is checked against the counts and the file length before anything is allocated, and a
stream is never decompressed past its declared size.
"""

from __future__ import annotations

import lzma
import os
import struct
import zlib
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import zstandard

from topomesh.codec.errors import CodecError
from topomesh.codec.tables import MAX_LEVELS

MAGIC = b"TDMC"
FORMAT_VERSION = 2  # 2: FLAG_NIBBLE_RESIDUALS; version 1 files (without it) are read as well
READ_VERSIONS = (1, 2)
HEADER = struct.Struct("<4sHBBBBIIQQQQ4d")
TRAILER = struct.Struct("<I")
ENTRY = struct.Struct("<QQ")

LAYOUT_PACKED, LAYOUT_MORTON = 0, 1
LAYOUT_NAMES = {LAYOUT_PACKED: "packed", LAYOUT_MORTON: "morton"}
COMPRESSORS = {"none": 0, "zstd": 1, "zlib": 2, "lzma": 3}
COMPRESSOR_NAMES = {v: k for k, v in COMPRESSORS.items()}
STREAMS = {
    LAYOUT_PACKED: ("records", "offsets", "exception_rows", "exception_offsets"),
    LAYOUT_MORTON: ("octree", "occupancy", "split", "offsets", "exception_rows", "exception_offsets"),
}
FLAG_ALL_SPLIT_BITS = 1
FLAG_RAW_OCCUPANCY = 2
FLAG_NIBBLE_RESIDUALS = 4  # version 2: the offsets stream is nibble-coded (``engine_numpy.bitpack.pack_nibbles``)
_ZSTD_MAX_WINDOW = 1 << 27  # 128 MiB: the most any of our frames may ask the decoder to hold
_ZSTD_MT_BYTES, _ZSTD_JOB = 1 << 21, 1 << 20  # streams from 2 MiB up are compressed in 1 MiB jobs
_PARALLEL_BYTES = 1 << 18  # below this, a thread hand-off costs more than it saves
_POOL: tuple[int, ThreadPoolExecutor] | None = None


def thread_pool() -> ThreadPoolExecutor:
    """The codec's two worker threads (streams compressed side by side, ``engine_warp``'s passes:
    zstd and warp's CPU launches release the GIL), one pool per process: a forked data-loader worker
    does not inherit its parent's threads, so it starts its own."""
    global _POOL
    if _POOL is None or _POOL[0] != os.getpid():
        _POOL = (os.getpid(), ThreadPoolExecutor(max_workers=2, thread_name_prefix="dmc-codec"))
    return _POOL[1]


def map_streams(fn, items: list, total_bytes: int) -> list:
    """``[fn(*item) for item in items]``, on two threads when there is enough to share."""
    if total_bytes < _PARALLEL_BYTES or len(items) < 2:
        return [fn(*item) for item in items]
    return list(thread_pool().map(lambda item: fn(*item), items))


@dataclass(frozen=True)
class Header:
    """The fixed header of a ``.dmc`` file (see the module docstring)."""

    version: int
    layout: int
    compressor: int
    flags: int
    levels: int
    res: int
    num_voxels: int
    num_rows: int
    num_exceptions: int
    origin: tuple[float, float, float]
    voxel_size: float

    def pack(self, file_size: int) -> bytes:
        return HEADER.pack(MAGIC, self.version, self.layout, self.compressor, self.flags, 0, self.levels, self.res,
                           self.num_voxels, self.num_rows, self.num_exceptions, file_size, *self.origin,
                           self.voxel_size)


@dataclass(frozen=True)
class Stream:
    name: str
    raw_size: int
    stored_size: int


def _zstd_compressor(level: int, size: int) -> zstandard.ZstdCompressor:
    """A large stream at a fast level is cut into ``_ZSTD_JOB`` jobs that zstd's own workers compress
    side by side (the offsets stream of a 1024^3 grid: 2x faster on 2 cores). zstd writes the same
    frame for any worker count >= 1, so the bytes depend only on the level and the stream's size, not
    on the machine; high levels keep one job (cross-job matches are what they pay for)."""
    if size < _ZSTD_MT_BYTES or level >= 10:
        return zstandard.ZstdCompressor(level=level, write_content_size=True)
    params = zstandard.ZstdCompressionParameters.from_level(level, threads=_zstd_workers(), job_size=_ZSTD_JOB,
                                                            write_content_size=True)
    return zstandard.ZstdCompressor(compression_params=params)


def _zstd_workers() -> int:
    return max(1, min(8, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1))


def compress(data: bytes, compressor: int, level: int | None) -> bytes:
    if compressor == COMPRESSORS["none"] or not data:
        return data
    if compressor == COMPRESSORS["zstd"]:
        return _zstd_compressor(3 if level is None else level, len(data)).compress(data)
    if compressor == COMPRESSORS["zlib"]:
        return zlib.compress(data, 6 if level is None else level)
    return lzma.compress(data, preset=6 if level is None else level)


def decompress(blob: bytes, raw_size: int, compressor: int, name: str) -> bytes:
    """Decompress one stream to exactly ``raw_size`` bytes, or CodecError; never allocates more."""
    if compressor == COMPRESSORS["none"] or raw_size == 0:
        if len(blob) != raw_size:
            raise CodecError(f"stream {name!r}: {len(blob)} bytes stored for {raw_size} raw")
        return blob
    try:
        if compressor == COMPRESSORS["zstd"]:
            if zstandard.frame_content_size(blob) != raw_size:
                raise CodecError(f"stream {name!r}: zstd frame size disagrees with the declared {raw_size} bytes")
            d = zstandard.ZstdDecompressor(max_window_size=_ZSTD_MAX_WINDOW).decompressobj()
            out = d.decompress(blob)
            complete, rest = d.eof, d.unused_data
        elif compressor == COMPRESSORS["zlib"]:
            d = zlib.decompressobj()
            out = d.decompress(blob, raw_size)
            complete, rest = d.eof, d.unconsumed_tail + d.unused_data
        else:
            d = lzma.LZMADecompressor(memlimit=1 << 28)
            out = d.decompress(blob, max_length=raw_size)
            complete, rest = d.eof, d.unused_data
    except (zstandard.ZstdError, zlib.error, lzma.LZMAError) as e:
        raise CodecError(f"stream {name!r} does not decompress: {e}") from e
    if not complete or rest or len(out) != raw_size:
        raise CodecError(f"stream {name!r} decompresses to {len(out)} bytes (complete={complete}, "
                         f"{len(rest)} left over), expected {raw_size}")
    return out


def write_container(header: Header, raw_streams: list[bytes], level: int | None) -> bytes:
    stored = map_streams(compress, [(s, header.compressor, level) for s in raw_streams], sum(map(len, raw_streams)))
    table = b"".join(ENTRY.pack(len(r), len(s)) for r, s in zip(raw_streams, stored, strict=True))
    size = HEADER.size + len(table) + sum(map(len, stored)) + TRAILER.size
    body = b"".join((header.pack(size), table, *stored))
    return body + TRAILER.pack(zlib.crc32(body))


def read_header(data: bytes) -> tuple[Header, list[Stream], int]:
    """Parse and check header, stream table, total length and checksum.

    Returns (header, streams, offset of the first stream). CodecError says what is wrong."""
    if not isinstance(data, bytes | bytearray | memoryview):
        raise CodecError(f"expected bytes, got {type(data).__name__}")
    data = memoryview(data)
    if len(data) < 4 or bytes(data[:4]) != MAGIC:
        raise CodecError(f"not a .dmc file: magic {bytes(data[:4])!r}, expected {MAGIC!r}")
    if len(data) < HEADER.size + TRAILER.size:
        raise CodecError(f"truncated .dmc file: {len(data)} bytes, the header alone needs {HEADER.size + 4}")
    (_, version, layout, compressor, flags, reserved, levels, res, n, rows, exc, size, ox, oy, oz,
     vs) = HEADER.unpack_from(data, 0)
    if version not in READ_VERSIONS:
        raise CodecError(f"unsupported .dmc version {version} (this reader handles versions {READ_VERSIONS})")
    if len(data) < size:
        raise CodecError(f"truncated .dmc file: {len(data)} bytes, its header says {size}")
    if len(data) > size:
        raise CodecError(f".dmc file has {len(data) - size} trailing byte(s) after its {size}")
    (crc,) = TRAILER.unpack_from(data, size - TRAILER.size)
    if zlib.crc32(data[:size - TRAILER.size]) != crc:
        raise CodecError(".dmc checksum mismatch: the file is corrupted")
    if layout not in STREAMS:
        raise CodecError(f"unknown layout id {layout}")
    names = STREAMS[layout]
    table_end = HEADER.size + ENTRY.size * len(names)
    if size < table_end + TRAILER.size:
        raise CodecError(f"file of {size} bytes too short for its stream table ({table_end + 4})")
    streams = [Stream(name, *ENTRY.unpack_from(data, HEADER.size + i * ENTRY.size)) for i, name in enumerate(names)]
    if table_end + sum(st.stored_size for st in streams) + TRAILER.size != size:
        raise CodecError(f"stream table sizes disagree with the file size {size}")
    header = Header(version, layout, compressor, flags, levels, res, n, rows, exc, (ox, oy, oz), vs)
    _check_header(header, reserved)
    return header, streams, table_end


def _check_header(h: Header, reserved: int) -> None:
    known = FLAG_ALL_SPLIT_BITS | FLAG_RAW_OCCUPANCY | (FLAG_NIBBLE_RESIDUALS if h.version >= 2 else 0)
    if reserved != 0 or h.flags & ~known:
        raise CodecError(f"reserved header bits set (flags={h.flags:#x}, reserved={reserved:#x})")
    if h.compressor not in COMPRESSOR_NAMES:
        raise CodecError(f"unknown compressor id {h.compressor}")
    if not 2 <= h.levels <= MAX_LEVELS:
        raise CodecError(f"offset levels must be in [2, {MAX_LEVELS}], got {h.levels}")
    if not all(map(_finite, (*h.origin, h.voxel_size))) or not h.voxel_size > 0:
        raise CodecError(f"bad normalisation: origin {h.origin}, voxel_size {h.voxel_size}")


def _finite(x: float) -> bool:
    return x == x and abs(x) != float("inf")
