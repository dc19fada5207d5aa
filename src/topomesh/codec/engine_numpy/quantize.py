"""Dual-vertex rows of a DMC record and their quantisation inside the voxel.

Rows. Voxel n stores ``tables.ROWS_PER_CASE[case_n]`` vertex rows, the most dual vertices its corner
case can have under any face rule (1 for unambiguous cases). This count is a function of the corner
occupancy alone, so it costs nothing in the file and needs no ``dmc_topology`` (whose face-rule
resolution is global and slow); rows beyond a voxel's true group count are stored like the others
and come back as stored (conventionally 0).

Quantisation. With ``L`` levels (``2**b`` for ``b`` offset bits; any L in [2, 65536] may be asked
for, so that the step can match another codec's) a row's offset ``o = vertex - voxel_coords`` in
[0, 1]^3 becomes ``q = min(floor(o * L), L - 1)`` and decodes to ``(q + 0.5) / L``
(``tables.dequantise``): every coordinate comes back within half a step, ``1 / (2 L)`` voxel. A row
with a coordinate outside [0, 1] (FlexiCubes with corner deformation can leave the cell; unused rows
are 0) is an *exception* and is kept exactly as a float32 offset instead.

Prediction (lossless stage). The decoder knows each voxel's case before its vertices, so ``q`` is
stored as the wrapped difference to the quantised centroid of the midpoints of the crossing edges of
the row's group (``tables.PREDICTED_OFFSET``), zig-zag folded so that small residuals are small
numbers.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from topomesh.codec.tables import ROWS_PER_CASE, predicted_table


@dataclass(frozen=True)
class Rows:
    """The stored rows of N voxels, voxel by voxel, groups in order: row r belongs to voxel
    ``voxel[r]``, group ``group[r]``. Both are None when every voxel has exactly one row (the usual
    surface: row i is voxel i, group 0), which spares the index arrays."""

    voxel: np.ndarray | None
    group: np.ndarray | None
    count: int

    def per_row(self, a: np.ndarray) -> np.ndarray:
        """Per-voxel values (N, ...) -> per-row values (R, ...)."""
        return a if self.voxel is None else a[self.voxel]


def rows_of(case: np.ndarray) -> Rows:
    """The rows of voxels with corner cases ``case`` (N,) uint8."""
    count = ROWS_PER_CASE[case]
    if bool((count == 1).all()):
        return Rows(None, None, case.shape[0])
    voxel = np.repeat(np.arange(case.shape[0], dtype=np.int64), count)
    start = np.cumsum(count) - count
    return Rows(voxel, np.arange(voxel.shape[0], dtype=np.int64) - start[voxel], voxel.shape[0])


def level_bits(levels: int) -> int:
    """Bits of one quantised coordinate in [0, levels)."""
    return (levels - 1).bit_length()


def quantise(offsets: np.ndarray, levels: int) -> tuple[np.ndarray, np.ndarray]:
    """offsets: (R, 3) float in voxel units. Returns (q (R, 3) int32 in [0, levels), exception (R,)
    bool): q is 0 for exception rows (a coordinate outside [0, 1] or not finite)."""
    scale = offsets.dtype.type(levels)
    scaled = offsets * scale
    bad = ~((scaled >= 0.0) & (scaled <= scale))  # NaN fails both comparisons
    q = np.minimum(scaled, scale - 1)
    if not bad.any():
        return q.astype(np.int32), np.zeros(offsets.shape[0], dtype=bool)
    exception = bad.any(axis=1)
    q[exception] = 0
    return q.astype(np.int32), exception  # truncation is floor for q >= 0


@functools.cache
def _predicted_table_group0(levels: int) -> np.ndarray:
    return np.ascontiguousarray(predicted_table(levels)[:, 0])  # (256, 3)


def predicted_q(case: np.ndarray, group: np.ndarray | None, levels: int) -> np.ndarray:
    """(R, 3) int32 quantised prediction of each row from its voxel's case (R,) and group (R,) (None: 0)."""
    if group is None:
        return _predicted_table_group0(levels)[case]
    return predicted_table(levels)[case, group]


def fold_residual(q: np.ndarray, pred: np.ndarray, levels: int) -> np.ndarray:
    """Zig-zag folded ``q - pred`` modulo ``levels``: values in [0, levels), small for good predictions."""
    d = q - pred
    r = d & (levels - 1) if levels & (levels - 1) == 0 else d % levels
    r = np.where(r >= (levels + 1) // 2, r - levels, r)  # signed, in [-levels/2, levels/2)
    return ((r << 1) ^ (r >> 31)).astype(np.uint8 if levels <= 256 else np.uint16)


def unfold_residual(z: np.ndarray, pred: np.ndarray, levels: int) -> np.ndarray:
    """Inverse of ``fold_residual``: z (R, 3) in [0, levels) -> q (R, 3) int32."""
    z = z.astype(np.int32)
    q = pred + ((z >> 1) ^ -(z & 1))
    return q & (levels - 1) if levels & (levels - 1) == 0 else q % levels
