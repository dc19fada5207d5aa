"""Long-running fuzzer for the .dmc decoder: mutated valid files and random bytes must decode or raise
CodecError; anything else (another exception, a crash) is reported and the input saved.

    python scripts/fuzz_codec.py --seconds 600 [--inputs 20000] [--seed 0] [--out bench/results/fuzz_failures]

Mutations: bit flips, byte overwrites, truncation, insertion, chunk overwrites; each applied with the
checksum left stale (tests the CRC), recomputed (tests the checks behind it) or with the size field
and CRC both fixed. Each input is decoded by the warp kernels, the torch engine (on the CPU) and the
numpy reference: all must give the same verdict (and the same grid). Prints counts by outcome and
the most frequent error reasons.
"""

from __future__ import annotations

import argparse
import collections
import re
import struct
import sys
import time
import traceback
import zlib
from pathlib import Path

import numpy as np
import torch

from topomesh.codec import CodecError, decode, encode
from topomesh.geometry import shapes
from topomesh.geometry.dmc_grid import dmc_grid_from_mesh
from topomesh.geometry.flexicubes import flexicubes
from topomesh.geometry.grid import SparseGrid

SIZE_OFFSET = 42  # header field file_size (see topomesh.codec.container)


def seed_files() -> list[bytes]:
    out = []
    for name, res in (("torus", 10), ("two_spheres", 8), ("box", 6)):
        g = SparseGrid.dense(res)
        grid = dmc_grid_from_mesh(flexicubes(g, shapes.sample_corners(g, shapes.SHAPES[name])))
        for stage in (True, False, "zlib", "lzma", "none"):
            out.append(encode(grid, offset_bits=int(np.random.default_rng(res).integers(1, 17)), lossless_stage=stage))
        out.append(encode(grid, lossless_stage=True, offset_levels=3 + res))
        out.append(encode(grid, lossless_stage=True, offset_levels=17 + res))  # nibble-coded offsets
    return out


def reseal(b: bytearray, fix_size: bool) -> bytearray:
    if fix_size and len(b) >= SIZE_OFFSET + 8:
        struct.pack_into("<Q", b, SIZE_OFFSET, len(b))
    if len(b) >= 4:
        b[-4:] = struct.pack("<I", zlib.crc32(bytes(b[:-4])))
    return b


def mutate(data: bytes, rng: np.random.Generator) -> bytes:
    b = bytearray(data)
    for _ in range(int(rng.integers(1, 5))):
        if not b:
            break
        pos = int(rng.integers(len(b)))
        op = rng.integers(5)
        if op == 0:
            b[pos] ^= 1 << int(rng.integers(8))
        elif op == 1:
            b[pos] = int(rng.integers(256))
        elif op == 2:
            del b[pos:]
        elif op == 3:
            b[pos:pos] = rng.bytes(int(rng.integers(1, 9)))
        else:
            chunk = rng.bytes(int(rng.integers(1, 33)))
            b[pos:pos + len(chunk)] = chunk
    seal = rng.integers(3)
    return bytes(b if seal == 0 else reseal(b, fix_size=seal == 2))


def same_grid(a, b) -> bool:
    return (a.res, a.origin, a.voxel_size) == (b.res, b.origin, b.voxel_size) and all(
        torch.equal(getattr(a, f), getattr(b, f)) for f in ("coords", "corner_occ", "verts", "split_bits"))


def check(data: bytes) -> str:
    """'decoded' or the numpy reference's CodecError reason; AssertionError when an engine (warp,
    torch) disagrees with it."""
    verdicts = {}
    for engine in ("numpy", "warp", "torch"):
        try:
            verdicts[engine] = decode(data, engine=engine)
        except CodecError as e:
            verdicts[engine] = str(e)
    ref = verdicts.pop("numpy")
    for engine, fast in verdicts.items():
        if isinstance(ref, str):
            assert isinstance(fast, str), f"{engine} decoded what numpy refuses ({ref})"
            continue
        assert not isinstance(fast, str), f"{engine} refuses what numpy decodes ({fast})"
        assert fast.coords.shape[0] == fast.verts.shape[0] and same_grid(fast, ref), f"{engine} and numpy grids differ"
    return ref if isinstance(ref, str) else "decoded"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="how long to run (default 60)")
    ap.add_argument("--inputs", type=int, default=0, help="stop after this many inputs (0: run for --seconds)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="bench/results/fuzz_failures", help="folder for failing inputs")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    seeds = seed_files()
    outcomes: collections.Counter[str] = collections.Counter()
    reasons: collections.Counter[str] = collections.Counter()
    failures = 0
    t_start = time.monotonic()
    t_end = t_start + args.seconds
    while (sum(outcomes.values()) < args.inputs) if args.inputs else (time.monotonic() < t_end):
        if rng.random() < 0.1:
            data = (b"TDMC\x01\x00" if rng.random() < 0.5 else b"") + rng.bytes(int(rng.integers(0, 2000)))
        else:
            data = mutate(seeds[int(rng.integers(len(seeds)))], rng)
        try:
            verdict = check(data)
            if verdict == "decoded":
                outcomes["decoded"] += 1
            else:
                outcomes["CodecError"] += 1
                reasons[re.sub(r"\d+", "N", verdict)[:70]] += 1
        except Exception:
            failures += 1
            outcomes["FAILURE"] += 1
            out = Path(args.out)
            out.mkdir(parents=True, exist_ok=True)
            path = out / f"failure_{args.seed}_{failures}.dmc"
            path.write_bytes(data)
            print(f"FAILURE (input saved to {path}):\n{traceback.format_exc()}", file=sys.stderr)
    total, seconds = sum(outcomes.values()), time.monotonic() - t_start
    print(f"{total} inputs in {seconds:.0f} s ({total / seconds:.0f}/s): {dict(outcomes)}")
    for reason, count in reasons.most_common(12):
        print(f"  {count:>7}  {reason}")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
