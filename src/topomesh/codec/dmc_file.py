"""``encode(grid) -> bytes`` and ``decode(bytes) -> grid``: the ``.dmc`` file of a DMC record.

What is kept:
    coordinates, corner occupancy, split bits, res, origin, voxel_size: exactly;
    vertices: each stored row (``engine_numpy.quantize``) within half a quantisation step, ``1 / (2 L)`` voxel per
    coordinate with L = 2**offset_bits levels (or ``offset_levels``); rows outside their voxel's cell
    exactly to float32. The per-voxel group count is not stored: the number of rows of a voxel
    follows from its corner case.

Voxel order: the packed layout (``lossless_stage=False``) keeps the caller's order; the lossless
stage sorts voxels in Morton order and decoding returns them in that order (compare grids by voxel
key, see ``sort_by_key``).

Which engine runs when: see the package docstring (``topomesh.codec``); ``engine="auto"`` is decided
by ``_check_engine``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from topomesh.codec import container as C
from topomesh.codec.engine_numpy import layout_morton, layout_packed
from topomesh.codec.engine_numpy.records import grid_from_records, records_from_grid
from topomesh.codec.engine_torch import layout_morton_read as torch_read
from topomesh.codec.engine_torch import layout_morton_write as torch_write
from topomesh.codec.engine_warp import layout_morton as warp_morton
from topomesh.codec.errors import CodecError
from topomesh.codec.grid_fields import check_normalisation
from topomesh.codec.tables import MAX_LEVELS, MAX_NIBBLE_LEVELS, MAX_OFFSET_BITS
from topomesh.geometry.dmc_grid import DMCGrid
from topomesh.geometry.grid import MAX_RES, point_keys

DEFAULT_MAX_VOXELS = 1 << 27  # about 11 GB of decoded tensors; raise it explicitly for larger grids


@dataclass(frozen=True)
class DMCInfo:
    """What ``info`` reads from a ``.dmc`` file without decoding it."""

    version: int
    layout: str
    compressor: str
    res: int
    offset_levels: int
    num_voxels: int
    num_rows: int
    num_exceptions: int
    origin: tuple[float, float, float]
    voxel_size: float
    file_size: int
    streams: dict[str, tuple[int, int]]  # name -> (raw bytes, stored bytes)

    @property
    def offset_bits(self) -> float:
        """log2 of the levels (an integer unless ``offset_levels`` was asked for)."""
        return math.log2(self.offset_levels)

    @property
    def max_error(self) -> float:
        """Largest error of a quantised vertex coordinate, in voxels (half a step)."""
        return 0.5 / self.offset_levels


def _stage(lossless_stage) -> tuple[int, int]:
    if lossless_stage is False or lossless_stage is None:
        return C.LAYOUT_PACKED, C.COMPRESSORS["none"]
    if lossless_stage is True:
        return C.LAYOUT_MORTON, C.COMPRESSORS["zstd"]
    if isinstance(lossless_stage, str) and lossless_stage in C.COMPRESSORS:
        return C.LAYOUT_MORTON, C.COMPRESSORS[lossless_stage]
    raise CodecError(f"lossless_stage must be True, False or one of {sorted(C.COMPRESSORS)}, got {lossless_stage!r}")


ENGINES = ("auto", "warp", "torch", "numpy")


def _check_engine(engine: str, device: torch.device | str) -> str:
    """The engine to run: ``auto`` is ``torch`` for a CUDA device (the grid's, or the one decoded
    onto), else ``warp`` where warp can run CPU kernels, else ``numpy`` (all three: the same bytes)."""
    if engine not in ENGINES:
        raise CodecError(f"engine must be one of {ENGINES}, got {engine!r}")
    if engine == "auto":
        if torch.device(device).type == "cuda":
            return "torch"
        from topomesh.utils.warp_setup import warp_cpu_available

        return "warp" if warp_cpu_available() else "numpy"
    return engine


def _grid_device(grid: DMCGrid) -> torch.device:
    coords = getattr(grid, "coords", None)
    return coords.device if isinstance(coords, torch.Tensor) else torch.device("cpu")


def encode(grid: DMCGrid, offset_bits: int = 10, lossless_stage: bool | str = True, *,
           offset_levels: int | None = None, level: int | None = None, engine: str = "auto") -> bytes:
    """Serialise a DMCGrid (any device) into ``.dmc`` bytes.

    Args:
        grid: the record; its coordinates must be unique (checked by the lossless stage).
        offset_bits: bits per vertex coordinate inside the voxel, 1..16 (2**offset_bits levels).
        lossless_stage: True or "zstd" (Morton order + octree/residual coding + zstd), "zlib", "lzma",
            "none" (Morton layout, no compressor), or False (packed fixed-width records, order kept).
        offset_levels: quantisation levels per coordinate, 2..65536, instead of ``2**offset_bits``
            (a step of 1/levels voxel, to match an error budget between two bit depths).
        level: compressor level (zstd default 3, up to 22; zlib/lzma default 6).
        engine: "warp" (compiled CPU kernels for the Morton layout, ``engine_warp``; the numpy path
            where they do not apply), "torch" (the Morton layout as tensor ops on the grid's device,
            ``engine_torch``: the GPU path), "numpy" (the reference implementation, ``engine_numpy``;
            all write the same bytes) or "auto" (torch for a CUDA grid, else warp where its CPU
            backend is installed, else numpy). The packed layout is always written by the reference.
    """
    engine = _check_engine(engine, _grid_device(grid))
    if offset_levels is None:
        if not isinstance(offset_bits, int | np.integer) or not 1 <= offset_bits <= MAX_OFFSET_BITS:
            raise CodecError(f"offset_bits must be an integer in [1, {MAX_OFFSET_BITS}], got {offset_bits!r}")
        levels = 1 << int(offset_bits)
    else:
        if not isinstance(offset_levels, int | np.integer) or not 2 <= offset_levels <= MAX_LEVELS:
            raise CodecError(f"offset_levels must be an integer in [2, {MAX_LEVELS}], got {offset_levels!r}")
        levels = int(offset_levels)
    layout, compressor = _stage(lossless_stage)
    origin, voxel_size = check_normalisation(grid.origin, grid.voxel_size)
    fast = None
    if layout == C.LAYOUT_MORTON and engine == "warp":
        fast = warp_morton.write(grid, levels)
    elif layout == C.LAYOUT_MORTON and engine == "torch":
        fast = torch_write.write(grid, levels)
    if fast is not None:
        streams, flags, n, rows, exc = fast
    else:
        rec, codes = records_from_grid(grid, levels, morton=layout == C.LAYOUT_MORTON)
        if layout == C.LAYOUT_PACKED:
            streams, flags = layout_packed.write(rec, grid.res, levels), 0
        else:
            streams, flags = layout_morton.write(rec, codes, grid.res, levels)
        n, rows, exc = rec.num_voxels, rec.q.shape[0], rec.exception_rows.shape[0]
    header = C.Header(C.FORMAT_VERSION, layout, compressor, flags, levels, int(grid.res), n, rows, exc, origin,
                      voxel_size)
    return C.write_container(header, streams, level)


def _check_counts(h: C.Header, streams: list[C.Stream], max_voxels: int) -> None:
    n, rows, exc = h.num_voxels, h.num_rows, h.num_exceptions
    if not 1 <= h.res <= MAX_RES:
        raise CodecError(f"resolution {h.res} outside [1, {MAX_RES}]")
    if n > min(max_voxels, h.res**3):
        raise CodecError(f"{n} voxels exceeds the limit of {min(max_voxels, h.res ** 3)} "
                         f"(res {h.res}, max_voxels {max_voxels})")
    if rows > 4 * n or exc > rows:
        raise CodecError(f"inconsistent counts: {n} voxels, {rows} vertex rows, {exc} exceptions")
    if h.layout == C.LAYOUT_PACKED:
        if h.flags:
            raise CodecError(f"flags {h.flags:#x} are not used by the packed layout")
        if h.res > layout_packed.MAX_RES:
            raise CodecError(f"packed layout with res {h.res} > {layout_packed.MAX_RES}")
        exact = layout_packed.expected_sizes(h.res, h.levels, n, rows, exc)
        limit = exact
    else:
        if h.flags & C.FLAG_NIBBLE_RESIDUALS and not 16 < h.levels <= MAX_NIBBLE_LEVELS:
            raise CodecError(f"nibble-coded offsets with {h.levels} levels (only 17..{MAX_NIBBLE_LEVELS})")
        exact = layout_morton.expected_sizes(h.res, h.levels, n, rows, exc, h.flags)
        limit = layout_morton.max_sizes(h.res, n)
    for s, want, most in zip(streams, exact, limit, strict=True):
        if want is not None and s.raw_size != want:
            raise CodecError(f"stream {s.name!r} declares {s.raw_size} bytes, the counts need {want}")
        if s.raw_size > most:
            raise CodecError(f"stream {s.name!r} declares {s.raw_size} bytes, more than {most} for {n} voxels")


def decode(data: bytes, device: torch.device | str = "cpu", *, max_voxels: int = DEFAULT_MAX_VOXELS,
           engine: str = "auto") -> DMCGrid:
    """Parse ``.dmc`` bytes back into a DMCGrid on ``device``; CodecError on any invalid input.

    ``max_voxels`` bounds what a (valid-looking) file may make the decoder allocate; ``engine`` as
    in ``encode`` (all give the same grid; ``auto`` picks torch for a CUDA ``device``)."""
    engine = _check_engine(engine, device)
    header, streams, start = C.read_header(data)
    _check_counts(header, streams, max_voxels)
    view = memoryview(data)
    jobs, pos = [], start
    for s in streams:
        jobs.append((bytes(view[pos:pos + s.stored_size]), s.raw_size, header.compressor, s.name))
        pos += s.stored_size
    raw = C.map_streams(C.decompress, jobs, sum(s.raw_size for s in streams))
    h = header
    if h.layout == C.LAYOUT_PACKED:
        rec = layout_packed.read(raw, h.res, h.levels, h.num_voxels, h.num_rows, h.num_exceptions)
    elif engine == "torch" and h.num_voxels > 0:
        return torch_read.read(raw, h.res, h.levels, h.num_voxels, h.num_rows, h.num_exceptions, h.flags, h.origin,
                               h.voxel_size, device)
    elif engine == "warp" and 0 < h.num_voxels <= warp_morton.MAX_VOXELS:
        return warp_morton.read(raw, h.res, h.levels, h.num_voxels, h.num_rows, h.num_exceptions, h.flags, h.origin,
                                h.voxel_size, device)
    else:
        rec = layout_morton.read(raw, h.res, h.levels, h.num_voxels, h.num_rows, h.num_exceptions, h.flags)
    return grid_from_records(rec, h.res, h.levels, h.origin, h.voxel_size, device)


def info(data: bytes) -> DMCInfo:
    """Header, counts and stream sizes of ``.dmc`` bytes (checksum verified, streams not decoded)."""
    h, streams, _ = C.read_header(data)
    return DMCInfo(h.version, C.LAYOUT_NAMES[h.layout], C.COMPRESSOR_NAMES[h.compressor], h.res, h.levels,
                   h.num_voxels, h.num_rows, h.num_exceptions, h.origin, h.voxel_size, len(data),
                   {s.name: (s.raw_size, s.stored_size) for s in streams})


def sort_by_key(grid: DMCGrid) -> DMCGrid:
    """The same grid with its voxels in linear-key order (to compare grids whatever their voxel order)."""
    order = torch.argsort(point_keys(grid.coords, grid.res))
    return DMCGrid(grid.res, grid.coords[order], grid.corner_occ[order], grid.verts[order], grid.split_bits[order],
                   grid.origin, grid.voxel_size)
