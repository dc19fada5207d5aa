"""Generation metrics that need no downloaded network: distribution distances between a set of
generated shapes S and a set of reference shapes R (held-out shapes of the same class), compared as
point clouds with the Chamfer distance, plus mesh properties of the samples.

Chamfer distance of clouds a (P, 3) and b (Q, 3): ``mean_a min_b |a - b|² + mean_b min_a |a - b|²``
(squared distances, the sum of both directions, as PointFlow and ``metrics.fidelity``), in the
frame the clouds are given in (here the latent grid's [-1, 1]³, the same for samples and references;
no per-shape normalisation, so size counts).

With D the |S| x |R| Chamfer matrix (Achlioptas et al. 2018, Yang et al. 2019):

- COV, coverage: the fraction of references that are the nearest reference of at least one sample
  (higher is better; low means mode collapse).
- MMD, minimum matching distance: the mean over references of the distance to their nearest sample
  (lower is better; fidelity).
- 1-NNA, 1-nearest-neighbour accuracy: leave-one-out 1-NN classification of S ∪ R into "sample" or
  "reference"; 0.5 when the sets are indistinguishable, 1.0 when they are fully separated. Use
  |S| = |R| (the classifier's prior is then 0.5). Tie convention: when a point's nearest neighbours
  (itself excluded) lie at the same distance in both sets, the point gets the fraction of them in
  its own set as its score; an exact copy of the point (distance 0) also ties with the point itself,
  which votes for its own set. So for identical sets S = R (each point's only nearest neighbour is its
  copy in the other set) every point scores 1/2 and 1-NNA is 0.5, as for indistinguishable sets;
  without exact copies the convention is the usual 1-NN rule.

Mesh properties: the fraction of samples that are watertight (every edge shared by exactly two
faces; an empty mesh is not), and the sharp-edge fraction (interior edges whose face normals differ by
at least ``DEFAULT_SHARP_ANGLE`` degrees, ``metrics.fidelity.sharp_fraction``), to compare against
the references'.

Structure properties (``structure_stats``, of a latent voxel set): its number of 6-connected components
and whether it is a closed shell (encloses a cavity, empty voxels not 6-connected to the grid's
outside). A shape's latent voxels hold its surface, so the data's sets are one closed shell per
solid; gaps in a sampled shell are surface the decoder cannot produce.

Empty samples (no surface) cannot be compared as point clouds: the distribution metrics use the
non-empty ones, and ``evaluate_sets`` reports how many were empty.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from topomesh.geometry import mesh_ops
from topomesh.metrics import DEFAULT_SHARP_ANGLE, sample_surface
from topomesh.metrics.fidelity import sharp_fraction
from topomesh.metrics.knn import nearest

TIE_RTOL = 1e-9  # distances within this relative tolerance of the minimum are ties


def _check_cloud(p: torch.Tensor, what: str) -> None:
    if not isinstance(p, torch.Tensor) or p.dim() != 2 or p.shape[1] != 3 or p.shape[0] == 0:
        shape = tuple(p.shape) if isinstance(p, torch.Tensor) else type(p).__name__
        raise ValueError(f"{what} must be a non-empty (P, 3) point cloud, got {shape}")


def chamfer_distance(a: torch.Tensor, b: torch.Tensor) -> float:
    """Chamfer distance (module docstring) of clouds a (P, 3) and b (Q, 3)."""
    _check_cloud(a, "a")
    _check_cloud(b, "b")
    da, _ = nearest(a.double(), b.double())
    db, _ = nearest(b.double(), a.double())
    return float(da.square().mean() + db.square().mean())


def _kdtrees(clouds: Sequence[torch.Tensor]):
    from scipy.spatial import cKDTree

    return [cKDTree(c.detach().double().cpu().numpy()) for c in clouds]


CHAMFER_BACKENDS = ("auto", "kdtree", "torch")


def pairwise_chamfer(xs: Sequence[torch.Tensor], ys: Sequence[torch.Tensor] | None = None,
                     backend: str = "auto", batch_bytes: int = 1 << 30) -> torch.Tensor:
    """(len(xs), len(ys)) float64 Chamfer distances (on the CPU); ``ys`` None: xs against themselves
    (symmetric, zero diagonal).

    backend "kdtree": one k-d tree per cloud, built once (the CPU's fastest); "torch": exact float64
    distance matrices on the device of ``xs[0]``, as many pairs at a time as fit ``batch_bytes``
    (a GPU's fastest); "auto": torch where ``xs[0]`` is on a GPU, else kdtree.
    """
    if backend not in CHAMFER_BACKENDS:
        raise ValueError(f"unknown Chamfer backend {backend!r}; choose one of {CHAMFER_BACKENDS}")
    for i, c in enumerate(xs):
        _check_cloud(c, f"cloud {i}")
    same = ys is None
    ys = xs if ys is None else ys
    for i, c in enumerate(ys):
        _check_cloud(c, f"cloud {i}")
    if backend == "torch" or (backend == "auto" and xs[0].device.type != "cpu"):
        return _pairwise_chamfer_torch(xs, ys, same, batch_bytes)
    tx, ty = _kdtrees(xs), (None if same else _kdtrees(ys))
    ty = tx if same else ty
    px = [c.detach().double().cpu().numpy() for c in xs]
    py = px if same else [c.detach().double().cpu().numpy() for c in ys]
    out = np.zeros((len(xs), len(ys)))
    for i in range(len(xs)):
        for j in range(i + 1 if same else 0, len(ys)):
            d_xy = ty[j].query(px[i])[0]
            d_yx = tx[i].query(py[j])[0]
            out[i, j] = np.mean(d_xy ** 2) + np.mean(d_yx ** 2)
            if same:
                out[j, i] = out[i, j]
    return torch.from_numpy(out)


def _pairwise_chamfer_torch(xs, ys, same: bool, batch_bytes: int) -> torch.Tensor:
    dev = xs[0].device
    px = [c.detach().to(dev, torch.float64) for c in xs]
    py = px if same else [c.detach().to(dev, torch.float64) for c in ys]
    out = torch.zeros(len(xs), len(ys), dtype=torch.float64, device=dev)
    # equal sizes: many pairs per cdist; ragged clouds: one pair at a time
    stacked = torch.stack(py) if len({c.shape[0] for c in py}) == 1 else None
    for i, x in enumerate(px):
        step = 1 if stacked is None else max(1, batch_bytes // (8 * x.shape[0] * stacked.shape[1]))
        for j0 in range(i + 1 if same else 0, len(py), step):
            ys_ = py[j0][None] if stacked is None else stacked[j0:j0 + step]  # (J, Q, 3)
            d = torch.cdist(x.expand(ys_.shape[0], -1, -1), ys_, compute_mode="donot_use_mm_for_euclid_dist")
            out[i, j0:j0 + ys_.shape[0]] = (d.min(dim=2).values.square().mean(dim=1)
                                             + d.min(dim=1).values.square().mean(dim=1))
    if same:
        out = torch.triu(out, diagonal=1)
        out = out + out.t()
    return out.cpu()


def coverage(d_sr: torch.Tensor) -> float:
    """COV from the |S| x |R| distance matrix: distinct nearest references of the samples / |R|."""
    _check_matrix(d_sr)
    return float(torch.unique(d_sr.argmin(dim=1)).numel() / d_sr.shape[1])


def minimum_matching_distance(d_sr: torch.Tensor) -> float:
    """MMD from the |S| x |R| distance matrix: mean over references of the nearest sample's distance."""
    _check_matrix(d_sr)
    return float(d_sr.min(dim=0).values.mean())


def one_nna(d_sr: torch.Tensor, d_ss: torch.Tensor, d_rr: torch.Tensor) -> float:
    """1-NNA (module docstring, with its tie convention) from the S-R, S-S and R-R distance matrices."""
    _check_matrix(d_sr)
    s, r = d_sr.shape
    if d_ss.shape != (s, s) or d_rr.shape != (r, r):
        raise ValueError(f"need S-S ({s}, {s}) and R-R ({r}, {r}) matrices, got {tuple(d_ss.shape)}, "
                         f"{tuple(d_rr.shape)}")
    if s + r < 3 or s < 1 or r < 1:
        raise ValueError("1-NNA needs at least one sample, one reference and three shapes in all")
    full = torch.cat((torch.cat((d_ss, d_sr), dim=1), torch.cat((d_sr.t(), d_rr), dim=1))).double()
    n = s + r
    own_set = torch.cat((torch.zeros(s, dtype=torch.bool), torch.ones(r, dtype=torch.bool)))
    full = full.clone()
    full.fill_diagonal_(torch.inf)
    dmin = full.min(dim=1).values  # (n,)
    tied = full <= dmin[:, None] * (1 + TIE_RTOL)  # a zero minimum ties only with exact zeros
    same = own_set[None, :] == own_set[:, None]
    own_votes = (tied & same).sum(dim=1).double() + (dmin == 0).double()  # a copy ties with the point itself
    other_votes = (tied & ~same).sum(dim=1).double()
    return float((own_votes / (own_votes + other_votes)).mean()) if n else 0.0


def _check_matrix(d: torch.Tensor) -> None:
    if not isinstance(d, torch.Tensor) or d.dim() != 2 or d.shape[0] == 0 or d.shape[1] == 0:
        raise ValueError(f"need a non-empty 2-D distance matrix, got {getattr(d, 'shape', type(d).__name__)}")


def distribution_metrics(samples: Sequence[torch.Tensor], refs: Sequence[torch.Tensor],
                         backend: str = "auto") -> dict[str, float]:
    """COV, MMD (Chamfer) and 1-NNA (Chamfer) of sample clouds against reference clouds (each (P, 3));
    ``backend``: of ``pairwise_chamfer`` (auto: torch where the samples are on a GPU)."""
    if not samples or not refs:
        raise ValueError(f"need samples and references, got {len(samples)} and {len(refs)}")
    refs = [r.to(samples[0].device) for r in refs]  # on a GPU, every matrix is built there
    d_sr = pairwise_chamfer(samples, refs, backend=backend)
    d_ss, d_rr = pairwise_chamfer(samples, backend=backend), pairwise_chamfer(refs, backend=backend)
    return {"cov": coverage(d_sr), "mmd": minimum_matching_distance(d_sr), "1nna": one_nna(d_sr, d_ss, d_rr)}


def structure_stats(coords: torch.Tensor, res: int) -> dict[str, float]:
    """Of a voxel set (N, 3) int in [0, res): {"components": 6-connected components, "closed": 1.0 if
    it encloses a cavity (empty voxels that no 6-connected path of empty voxels joins to the grid's
    outside), else 0.0}. An empty set has 0 components and is not closed."""
    from scipy import ndimage

    c = coords.detach().long().cpu().numpy()
    if c.ndim != 2 or c.shape[1] != 3 or (c.size and (c.min() < 0 or c.max() >= res)):
        raise ValueError(f"expected (N, 3) voxels in [0, {res}), got shape {tuple(coords.shape)}")
    grid = np.zeros((res, res, res), bool)
    grid[c[:, 0], c[:, 1], c[:, 2]] = True
    six = ndimage.generate_binary_structure(3, 1)
    _, components = ndimage.label(grid, six)
    cavity = ndimage.binary_fill_holes(grid, six).sum() > grid.sum()
    return {"components": float(components), "closed": float(cavity)}


def is_watertight(faces: torch.Tensor) -> bool:
    """Every edge shared by exactly two faces; an empty mesh is not watertight."""
    return faces.shape[0] > 0 and mesh_ops.edge_stats(faces).watertight


def sharp_edge_fraction(verts: torch.Tensor, faces: torch.Tensor, angle: float = DEFAULT_SHARP_ANGLE) -> float:
    """Fraction of interior edges with a dihedral angle >= ``angle`` degrees (0 for an empty mesh)."""
    if faces.shape[0] == 0:
        return 0.0
    return sharp_fraction(verts.detach().double().cpu(), faces.detach().cpu(), min_angle=angle)


def point_cloud(verts: torch.Tensor, faces: torch.Tensor, n: int, seed: int = 0) -> torch.Tensor:
    """(n, 3) area-weighted surface samples (``metrics.sample_surface``), (0, 3) for an empty mesh."""
    return sample_surface(verts.double(), faces.long(), n, seed).points


def evaluate_sets(sample_meshes: Sequence[tuple[torch.Tensor, torch.Tensor]], ref_clouds: Sequence[torch.Tensor],
                  ref_sharp: Sequence[float] | None = None, points: int = 2048, seed: int = 0) -> dict[str, float]:
    """Every metric of one class.

    Args:
        sample_meshes: (verts (V, 3), faces (F, 3)) of the generated shapes.
        ref_clouds: (P, 3) point clouds of the reference shapes.
        ref_sharp: the references' sharp-edge fractions (for ``sharp_frac_ref``), if known.
        points: surface samples per generated mesh.
    Returns:
        cov, mmd, 1nna (NaN when fewer than one non-empty sample), watertight (fraction of all samples),
        sharp_frac (mean over non-empty samples), sharp_frac_ref, num_samples, num_empty, num_refs.
    """
    clouds, sharp, tight = [], [], []
    for i, (v, f) in enumerate(sample_meshes):
        tight.append(is_watertight(f))
        if f.shape[0]:
            clouds.append(point_cloud(v, f, points, seed + i))
            sharp.append(sharp_edge_fraction(v, f))
    out = {"num_samples": float(len(sample_meshes)), "num_empty": float(len(sample_meshes) - len(clouds)),
           "num_refs": float(len(ref_clouds)),
           "watertight": float(np.mean(tight)) if tight else float("nan"),
           "sharp_frac": float(np.mean(sharp)) if sharp else float("nan"),
           "sharp_frac_ref": float(np.mean(ref_sharp)) if ref_sharp else float("nan")}
    if clouds and ref_clouds and len(clouds) + len(ref_clouds) >= 3:
        out.update(distribution_metrics(clouds, ref_clouds))
    else:
        out.update({"cov": float("nan"), "mmd": float("nan"), "1nna": float("nan")})
    return out
