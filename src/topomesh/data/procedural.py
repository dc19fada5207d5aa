"""Deterministic CAD-like test shapes (manifold3d booleans), the default training data.

The first nine kinds are the original simple solids (plain boxes, cylinders, plates with drilled holes,
slotted blocks, filleted boxes, L-brackets, tubes, stepped shafts and box/sphere intersections; the
demo uses the first six). After them come the part families of ``topomesh.data.cad`` (plates with hole
patterns, brackets, flanges, keyed shafts, gears, housings, shells, extrusions, revolutions, pipe
fittings, fasteners and boolean compositions; see ``topomesh.data.cad.families``), each scaled to a
longest side of 1 and centred. They have flat faces, sharp edges, curved patches and holes (genus > 0),
which is what the sharp-feature metrics are about. Shape ``i`` of a seed depends only on
``(seed, i)``, so a data set is reproducible bit for bit and can be extended; every kind is also a
class label, read back from an item's name with ``family_of``.

    shapes = cad_shapes(8, seed=0)            # [(name, verts (V, 3) float64, faces (F, 3) int64), ...]
    write_cad_shapes(folder, 8, seed=0)       # the same as OBJ files, for ``prepare_dataset``
    family_of("0012_spur_gear")               # "spur_gear"
    cad_shapes(8, seed=0, flat=(0.02, 0.15))  # the same parts squashed into plates (``flatten``)

``flat`` covers what the families rarely make: parts much thinner than they are wide. Their shortest side
is at least a third of their longest for 95 % of the items, while a third of the shared real meshes
(trays, plates, lattices) are under a tenth. Every part is turned by up to 30 degrees about each axis;
``rotation=0`` (with ``quarter_turns``) keeps its flat faces on the axis planes, as most CAD files lie:

    cad_shapes(8, seed=0, rotation=0.0, quarter_turns=True)
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from topomesh.data.cad.families import FAMILIES as CAD_FAMILIES

# the nine original kinds stay first and in this order (the demo and old data sets use them by index)
LEGACY_KINDS = ("box", "cylinder", "plate_holes", "slot", "fillet_box", "bracket", "tube", "shaft", "boolean")
KINDS = LEGACY_KINDS + tuple(CAD_FAMILIES)
# every kind is a class label; FAMILIES.index(label) is its integer id
FAMILIES = KINDS
_NAME = re.compile(r"^\d+_(?P<family>[a-z0-9_]+?)(\.obj)?$")


def _m3():
    import manifold3d

    return manifold3d


def _box(size, center=(0.0, 0.0, 0.0)):
    m3 = _m3()
    return m3.Manifold.cube(list(map(float, size)), center=True).translate(list(map(float, center)))


def _cyl(height, radius, axis="z", center=(0.0, 0.0, 0.0), segments=48):
    m3 = _m3()
    c = m3.Manifold.cylinder(float(height), float(radius), float(radius), segments, center=True)
    if axis == "x":
        c = c.rotate([0.0, 90.0, 0.0])
    elif axis == "y":
        c = c.rotate([90.0, 0.0, 0.0])
    return c.translate(list(map(float, center)))


def _box_shape(rng):
    return _box(rng.uniform(0.4, 1.0, 3))


def _cylinder_shape(rng):
    return _cyl(rng.uniform(0.4, 1.0), rng.uniform(0.2, 0.45), axis=str(rng.choice(["x", "y", "z"])))


def _plate_holes(rng):
    sx, sy, sz = rng.uniform(0.7, 1.0), rng.uniform(0.5, 0.9), rng.uniform(0.12, 0.25)
    plate = _box((sx, sy, sz))
    n = int(rng.integers(1, 5))
    r = rng.uniform(0.05, 0.12)
    xs = np.linspace(-sx / 2 + 1.6 * r, sx / 2 - 1.6 * r, n) if n > 1 else [0.0]
    for x in xs:
        plate = plate - _cyl(2 * sz, r, "z", (x, rng.uniform(-0.1, 0.1) * sy, 0.0))
    return plate


def _slot(rng):
    m3 = _m3()
    block = _box((rng.uniform(0.7, 1.0), rng.uniform(0.4, 0.6), rng.uniform(0.25, 0.45)))
    r, half = rng.uniform(0.07, 0.12), rng.uniform(0.12, 0.25)
    slot = m3.Manifold.batch_hull([_cyl(1.0, r, "z", (-half, 0.0, 0.0)), _cyl(1.0, r, "z", (half, 0.0, 0.0))])
    return block - slot


def _fillet_box(rng):
    m3 = _m3()
    size = rng.uniform(0.5, 1.0, 3)
    r = rng.uniform(0.06, 0.15)
    inner = size / 2 - r
    corners = [m3.Manifold.sphere(float(r), 32).translate([sx * inner[0], sy * inner[1], sz * inner[2]])
               for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
    return m3.Manifold.batch_hull(corners)


def _bracket(rng):
    t = rng.uniform(0.12, 0.22)
    a, b, w = rng.uniform(0.6, 1.0), rng.uniform(0.5, 0.9), rng.uniform(0.3, 0.6)
    base = _box((a, w, t), (0.0, 0.0, -b / 2 + t / 2))
    wall = _box((t, w, b), (-a / 2 + t / 2, 0.0, 0.0))
    hole = _cyl(2 * t, rng.uniform(0.05, 0.1), "z", (a / 6, 0.0, -b / 2 + t / 2))
    return (base + wall) - hole


def _tube(rng):
    r = rng.uniform(0.25, 0.45)
    h = rng.uniform(0.4, 1.0)
    return _cyl(h, r) - _cyl(2 * h, r * rng.uniform(0.4, 0.75))


def _shaft(rng):
    parts, z = [], -0.5
    for _ in range(int(rng.integers(2, 4))):
        h = rng.uniform(0.2, 0.4)
        parts.append(_cyl(h + 1e-3, rng.uniform(0.12, 0.4), "z", (0.0, 0.0, z + h / 2)))
        z += h
    out = parts[0]
    for p in parts[1:]:
        out = out + p
    return out


def _boolean(rng):
    m3 = _m3()
    s = rng.uniform(0.6, 0.9)
    return _box((s, s, s)) ^ m3.Manifold.sphere(float(s * rng.uniform(0.6, 0.8)), 48)


_BUILDERS: dict[str, Callable] = {
    "box": _box_shape, "cylinder": _cylinder_shape, "plate_holes": _plate_holes, "slot": _slot,
    "fillet_box": _fillet_box, "bracket": _bracket, "tube": _tube, "shaft": _shaft, "boolean": _boolean,
}
_KIND_SET = frozenset(KINDS)


def family_of(item_name: str) -> str:
    """The class label of a procedural item from its name (or file name): ``"0012_spur_gear"`` ->
    ``"spur_gear"``. Raises ValueError for a name that is not ``<index>_<kind>`` of a known kind."""
    m = _NAME.match(Path(str(item_name)).name)
    if m is None or m["family"] not in _KIND_SET:
        raise ValueError(f"{item_name!r} is not a procedural item name '<index>_<kind>' with a kind of {list(KINDS)}")
    return m["family"]


def check_kinds(kinds: Sequence[str] | None) -> tuple[str, ...]:
    kinds = tuple(KINDS if kinds is None else kinds)
    unknown = [k for k in kinds if k not in _KIND_SET]
    if unknown or not kinds:
        raise ValueError(f"unknown procedural shape kind(s) {unknown}; choose from {list(KINDS)}")
    return kinds


def check_flat(flat: Sequence[float] | None) -> tuple[float, float] | None:
    """``flat`` as a (lo, hi) pair with 0 < lo <= hi <= 1, or None."""
    if flat is None:
        return None
    try:
        lo, hi = (float(x) for x in flat)
    except (TypeError, ValueError):
        raise ValueError(f"flat must be a pair [lo, hi] of aspect ratios, got {flat!r}") from None
    if not 0.0 < lo <= hi <= 1.0:
        raise ValueError(f"flat must satisfy 0 < lo <= hi <= 1, got [{lo}, {hi}]")
    return lo, hi


DEFAULT_ROTATION = 30.0  # degrees: the largest random turn of a part about each axis


def check_rotation(rotation: float) -> float:
    """``rotation`` as a float angle in [0, 180] degrees."""
    if not 0.0 <= float(rotation) <= 180.0:
        raise ValueError(f"rotation must be an angle in [0, 180] degrees, got {rotation}")
    return float(rotation)


def flatten(solid, aspect: float):
    """``solid`` scaled along the axis of its shortest bounding-box side so that this side becomes
    ``aspect`` times the longest (never stretched: a part already that thin is returned as it is)."""
    b = solid.bounding_box()
    ext = np.array(b[3:]) - np.array(b[:3])
    ax = int(np.argmin(ext))
    k = min(1.0, aspect * float(ext.max()) / float(ext[ax]))
    scale = [1.0, 1.0, 1.0]
    scale[ax] = k
    return solid.scale(scale)


def cad_shape(index: int, seed: int = 0, kinds: Sequence[str] | None = None,
              flat: Sequence[float] | None = None, rotation: float = DEFAULT_ROTATION,
              quarter_turns: bool = False) -> tuple[str, np.ndarray, np.ndarray]:
    """Shape ``index`` of ``seed``: its kind cycles through ``kinds``, its parameters and a random
    rotation come from ``numpy.random.default_rng([seed, index])``.

    flat: (lo, hi): squash the part along its shortest side to an aspect ratio (shortest / longest
        side) drawn log-uniformly from [lo, hi] (from its own stream, so the part is the one that
        ``flat=None`` gives, squashed); its family label stays.
    quarter_turns: then turn the part by random multiples of 90 degrees about each axis (its own
        stream), so that an axis-aligned part does not always lie the way its family builds it.
    rotation: the largest angle, in degrees, of the final random rotation about each axis; 0 keeps the
        part's flat faces on the axis planes, as in most real CAD files (same part either way).

    Returns (name, verts (V, 3) float64, faces (F, 3) int64)."""
    kinds = check_kinds(kinds)
    flat, rotation = check_flat(flat), check_rotation(rotation)
    kind = kinds[index % len(kinds)]
    rng = np.random.default_rng([int(seed), int(index)])
    if kind in _BUILDERS:  # an original kind, drawn exactly as before
        solid = _BUILDERS[kind](rng)
    else:
        from topomesh.data.cad.families import build

        solid = build(kind, rng)
    if flat is not None:
        u = np.random.default_rng([int(seed), int(index), 1]).uniform()
        solid = flatten(solid, float(np.exp(np.log(flat[0]) + u * (np.log(flat[1]) - np.log(flat[0])))))
    if quarter_turns:
        turns = np.random.default_rng([int(seed), int(index), 2]).integers(0, 4, 3)
        solid = solid.rotate([90.0 * float(k) for k in turns])
    angles = rng.uniform(-rotation, rotation, 3)  # drawn even for 0: the stream (and so the part) stays
    if rotation > 0:
        solid = solid.rotate([float(x) for x in angles])
    mesh = solid.to_mesh()
    verts = np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3]
    faces = np.asarray(mesh.tri_verts, dtype=np.int64)
    if faces.shape[0] == 0:
        raise RuntimeError(f"procedural shape {index} ({kind}, seed {seed}) came out empty")
    verts, faces = _drop_unused(verts, faces)
    return f"{index:04d}_{kind}", verts, faces


def _drop_unused(verts: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Remove vertices no face uses (manifold3d can leave a few after a revolve), keeping the order."""
    used = np.zeros(len(verts), dtype=bool)
    used[faces.ravel()] = True
    if used.all():
        return verts, faces
    remap = np.cumsum(used) - 1
    return verts[used], remap[faces]


def cad_shapes(num: int, seed: int = 0, kinds: Sequence[str] | None = None,
               flat: Sequence[float] | None = None, rotation: float = DEFAULT_ROTATION,
               quarter_turns: bool = False) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """The first ``num`` shapes of ``seed`` (see ``cad_shape``)."""
    if num < 1:
        raise ValueError(f"num_shapes must be >= 1, got {num}")
    return [cad_shape(i, seed, kinds, flat, rotation, quarter_turns) for i in range(num)]


def write_obj(path: Path, verts: np.ndarray, faces: np.ndarray) -> None:
    """Plain OBJ text (fixed float format, so equal meshes give equal bytes), written atomically."""
    from topomesh.utils.files import atomic_write

    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in verts]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    atomic_write(Path(path), ("\n".join(lines) + "\n").encode())


def write_cad_shapes(folder, num: int, seed: int = 0, kinds: Sequence[str] | None = None,
                     flat: Sequence[float] | None = None, rotation: float = DEFAULT_ROTATION,
                     quarter_turns: bool = False) -> list[Path]:
    """Write the shapes of ``cad_shapes`` as ``folder/<name>.obj`` (existing files are kept: shapes
    are deterministic). Returns the paths."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    kinds = check_kinds(kinds)
    out = []
    for i in range(num):
        name = f"{i:04d}_{kinds[i % len(kinds)]}"
        p = folder / f"{name}.obj"
        if not p.exists():
            _, v, f = cad_shape(i, seed, kinds, flat, rotation, quarter_turns)
            write_obj(p, v, f)
        out.append(p)
    return out
