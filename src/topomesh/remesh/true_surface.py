"""Occupancy of the true-surface output: the envelope's occupancy with its outer layer on closed parts removed.

The envelope output (``surface="envelope"``) puts every corner with D < eps inside, so its surface sits
eps outside the input. For the true-surface output, a blocked corner P is moved outside (*flipped*) when

1. it is outside the solid (the closed components, ``solid.Solid``),
2. no open part of the input (sheet, soup, unbalanced component) is within eps of it, so the
   envelope of open parts stays as closed as before, and
3. it lies within ``CORE_REACH`` lattice steps (Chebyshev) of the *core* of the input (the corners
   inside the input that have an inside lattice neighbour along each of x, y and z), and as near
   to the core of the outside (the same for the corners outside the input).

Rule 3 is the thickness rule. A part with no core (a plate, blade or fin thinner than about 2
voxels, and the last voxels of a wedge's tip) keeps its envelope there: one thinner than a voxel may
hold no lattice corner at all and would vanish, and in one 1 to 2 voxels thick the inside corners
may touch only diagonally from one column to the next, so a true surface around them would be
perforated. A plate at least 2 voxels thick has 2 consecutive inside corners in every column along
its steepest axis, overlapping from column to column (6-connected), and has a core. Thick parts
pass at their faces, edges and corners: a corner within eps of a face, or of a 90 degree edge or
corner, is at most 2 steps from a core corner. The same holds for the outside: a slot, groove or
gap between parts narrower than about 2 voxels stays closed, as the envelope closes it (its two
walls would otherwise come within one cell of each other, where their dual vertices can cross).

Flipped corners count as outside only when they connect to the flood fill's outside region
through other flipped corners (``bitgrid.grow``), so the occupancy keeps exactly one outside region
and no internal shells, and nothing inside the solid is ever reached: flipped corners lie outside it.

Crossing edges between a corner inside the input and an outside corner then cross the input's
surface, and ``dual.edge_crossings`` places their points on it.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import warp as wp

from topomesh.remesh import bitgrid
from topomesh.remesh.distance import DistanceField
from topomesh.remesh.solid import Solid

CORE_REACH = 2  # lattice steps from the input's core within which a blocked corner may flip


@dataclass
class TrueOccupancy:
    """reach: outside corners of the output (words); inside: corners inside the input (words);
    stats: counts of the classification."""

    reach: wp.array
    inside: wp.array
    stats: dict[str, int]


def true_occupancy(layout: bitgrid.Layout, blocked_pts: torch.Tensor, reach: wp.array, solid: Solid,
                   open_field: DistanceField | None, eps: float) -> TrueOccupancy:
    """Occupancy of the true-surface output (see the module docstring).

    Args:
        layout: the corner lattice.  blocked_pts: (B, 3) int64 corners with D < eps.
        reach: the envelope's outside corners (the flood fill of the non-blocked corners).
        solid: the input's closed components.  open_field: the distance field of the other faces
            (None when there are none).  eps: the envelope's half-thickness in voxels.
    """
    in_solid = solid.inside(blocked_pts)
    out_pts = blocked_pts[~in_solid]
    # inside the input: enclosed corners (neither reached nor blocked) and blocked ones inside the solid
    inside = bitgrid.complement(layout, reach)
    bitgrid.clear_points(layout, inside, out_pts)
    # rule 3, for the part under the corner and for the gap it lies in
    thick = bitgrid.get_points(layout, bitgrid.dilate(layout, bitgrid.paired(layout, inside), CORE_REACH), out_pts)
    outside = bitgrid.complement(layout, inside)
    wide = bitgrid.get_points(layout, bitgrid.dilate(layout, bitgrid.paired(layout, outside), CORE_REACH), out_pts)
    del outside
    cand = out_pts[thick & wide]
    thin, narrow = int((~thick).sum()), int((thick & ~wide).sum())
    near_open = 0
    if open_field is not None and cand.shape[0]:
        keep = open_field.at_corners(cand) >= eps
        near_open = int((~keep).sum())
        cand = cand[keep]
    free = wp.clone(reach)
    bitgrid.set_points(layout, free, cand)
    reach2, rounds = bitgrid.grow(layout, reach, free)
    stats = {"blocked_in_solid": int(in_solid.sum()), "blocked_outside_solid": int(out_pts.shape[0]),
             "flip_candidates": int(cand.shape[0]), "kept_near_open": near_open, "kept_thin": thin,
             "kept_narrow": narrow, "regrow_rounds": rounds,
             "flipped": bitgrid.count(layout, reach2) - bitgrid.count(layout, reach)}
    return TrueOccupancy(reach=reach2, inside=inside, stats=stats)
