"""Vectorised packing of fixed-width integers into bytes (no per-element Python loop)."""

from __future__ import annotations

import numpy as np

from topomesh.codec.errors import CodecError
from topomesh.codec.tables import NIBBLE_ESCAPE, digit_table, digits_per_byte


def pack_words(words: np.ndarray, nbytes: int) -> bytes:
    """The low ``nbytes`` bytes (little-endian) of each (N,) uint64 word, concatenated: N * nbytes bytes."""
    as_bytes = np.ascontiguousarray(words, dtype="<u8").view(np.uint8).reshape(-1, 8)
    return as_bytes[:, :nbytes].tobytes()


def unpack_words(data: bytes, count: int, nbytes: int) -> np.ndarray:
    """Inverse of ``pack_words``: (count,) uint64."""
    if len(data) != count * nbytes:
        raise CodecError(f"packed stream has {len(data)} bytes, expected {count} x {nbytes}")
    out = np.zeros((count, 8), dtype=np.uint8)
    out[:, :nbytes] = np.frombuffer(data, dtype=np.uint8).reshape(count, nbytes)
    return out.view("<u8").reshape(count).astype(np.uint64, copy=False)


def join_fields(fields: list[np.ndarray], widths: list[int]) -> np.ndarray:
    """Concatenate bit fields (the first most significant) into one (N,) uint64 word each."""
    word = np.zeros(fields[0].shape[0], dtype=np.uint64)
    for f, w in zip(fields, widths, strict=True):
        word = (word << np.uint64(w)) | (f.astype(np.uint64) & np.uint64((1 << w) - 1))
    return word


def split_fields(words: np.ndarray, widths: list[int]) -> list[np.ndarray]:
    """Inverse of ``join_fields``: the fields as (N,) int64."""
    out = []
    for w in reversed(widths):
        out.append((words & np.uint64((1 << w) - 1)).astype(np.int64))
        words = words >> np.uint64(w)
    return out[::-1]


def byte_planes(values: np.ndarray, nbytes: int) -> bytes:
    """Little-endian bytes of integers (any shape) regrouped by significance: all low bytes, then
    all next bytes, ... (a transposition that lets a byte compressor see the mostly-zero high bytes
    as long runs)."""
    flat = np.ascontiguousarray(values.reshape(-1), dtype="<u8").view(np.uint8).reshape(-1, 8)
    return np.ascontiguousarray(flat[:, :nbytes].T).tobytes()


def from_byte_planes(data: bytes, count: int, nbytes: int) -> np.ndarray:
    """Inverse of ``byte_planes``: (count,) uint64."""
    if len(data) != count * nbytes:
        raise CodecError(f"byte-plane stream has {len(data)} bytes, expected {count} x {nbytes}")
    out = np.zeros((count, 8), dtype=np.uint8)
    out[:, :nbytes] = np.frombuffer(data, dtype=np.uint8).reshape(nbytes, count).T
    return out.view("<u8").reshape(count).astype(np.uint64, copy=False)


def pack_bits(bits: np.ndarray) -> bytes:
    """(K,) bool -> ceil(K / 8) bytes, bit i of the stream at bit i % 8 of byte i // 8."""
    return np.packbits(bits.astype(bool), bitorder="little").tobytes()


def unpack_bits(data: bytes, count: int) -> np.ndarray:
    """Inverse of ``pack_bits``: (count,) bool; CodecError unless the length matches exactly."""
    if len(data) != (count + 7) // 8:
        raise CodecError(f"bit stream has {len(data)} bytes, expected {(count + 7) // 8} for {count} bits")
    return np.unpackbits(np.frombuffer(data, dtype=np.uint8), count=count, bitorder="little").astype(bool)


def pack_digits(values: np.ndarray, levels: int) -> bytes:
    """(M,) integers in [0, levels) -> ceil(M / k) bytes, k = ``digits_per_byte``: k consecutive values
    as one base-``levels`` number (the first most significant), zero padded. Joint symbols let a
    byte compressor's Huffman stage spend less than one bit on a likely value."""
    k = digits_per_byte(levels)
    pad = (-values.shape[0]) % k
    v = np.concatenate((values.astype(np.uint8), np.zeros(pad, np.uint8))).reshape(-1, k)
    sym = v[:, 0].copy()
    for j in range(1, k):
        sym = sym * np.uint8(levels) + v[:, j]  # < 256 by the choice of k
    return sym.tobytes()


def unpack_digits(data: bytes, count: int, levels: int) -> np.ndarray:
    """Inverse of ``pack_digits``: (count,) uint8; CodecError on a symbol >= levels**k or nonzero padding."""
    k = digits_per_byte(levels)
    if len(data) != -(-count // k):
        raise CodecError(f"digit stream has {len(data)} bytes, expected {-(-count // k)} for {count} values")
    table, valid = digit_table(levels)
    sym = np.frombuffer(data, dtype=np.uint8)
    if valid < 256 and sym.size and int(sym.max()) >= valid:
        raise CodecError(f"digit symbol {sym.max()} beyond {levels}**{k}")
    flat = table[sym].reshape(-1)
    if flat[count:].any():
        raise CodecError("nonzero padding in the digit stream")
    return flat[:count]


def pack_nibbles(values: np.ndarray) -> bytes:
    """(M,) integers in [0, 256) -> ceil(M / 2) bytes of 4-bit codes (value j at byte j // 2, the high
    nibble for even j; a zero nibble pads odd M), min(value, 15) each, then one byte ``value - 15``
    for each code 15, in order."""
    v = np.asarray(values).astype(np.uint8, copy=False)
    nib = np.minimum(v, np.uint8(NIBBLE_ESCAPE))
    if nib.shape[0] % 2:
        nib = np.append(nib, np.uint8(0))
    pairs = (nib[0::2] << np.uint8(4)) | nib[1::2]
    return pairs.tobytes() + (v[v >= NIBBLE_ESCAPE] - np.uint8(NIBBLE_ESCAPE)).tobytes()


def unpack_nibbles(data: bytes, count: int) -> np.ndarray:
    """Inverse of ``pack_nibbles``: (count,) int32 (range-checked by the caller); CodecError on a
    short stream, nonzero padding or an escape count that disagrees with the stream's length."""
    raw = np.frombuffer(data, dtype=np.uint8)
    half = (count + 1) // 2
    if raw.shape[0] < half:
        raise CodecError(f"nibble stream has {raw.shape[0]} bytes, needs {half} for {count} values")
    nib = np.empty(2 * half, dtype=np.uint8)
    nib[0::2], nib[1::2] = raw[:half] >> 4, raw[:half] & 15
    if count % 2 and nib[-1]:
        raise CodecError("nonzero padding in the nibble stream")
    values = nib[:count].astype(np.int32)
    escaped = np.flatnonzero(values == NIBBLE_ESCAPE)
    if escaped.shape[0] != raw.shape[0] - half:
        raise CodecError(f"nibble stream has {raw.shape[0] - half} escape bytes for {escaped.shape[0]} escapes")
    values[escaped] += raw[half:]
    return values
