"""Generation metrics on analytic cases: identical sets, disjoint far sets, hand-computed 1-NNA,
Chamfer of known clouds, watertightness and the sharp-edge fraction of a cube."""

from __future__ import annotations

import math

import pytest
import torch
import trimesh

from topomesh.generation.metrics import (
    chamfer_distance,
    coverage,
    distribution_metrics,
    evaluate_sets,
    is_watertight,
    minimum_matching_distance,
    one_nna,
    pairwise_chamfer,
    point_cloud,
    sharp_edge_fraction,
)


def clouds(n: int, seed: int, offset: float = 0.0) -> list[torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return [torch.rand(64, 3, generator=g, dtype=torch.float64) * 0.5 + offset + 0.3 * i for i in range(n)]


def test_chamfer_of_known_clouds():
    a = torch.tensor([[0.0, 0.0, 0.0]])
    b = torch.tensor([[0.3, 0.4, 0.0]])
    assert chamfer_distance(a, b) == pytest.approx(2 * 0.25)  # |d|² = 0.25, both directions
    c = clouds(1, 0)[0]
    assert chamfer_distance(c, c) == 0.0
    # a cloud against itself plus far outliers: only the outliers' direction grows
    far = torch.cat((c, torch.tensor([[10.0, 0.0, 0.0]], dtype=torch.float64)))
    assert chamfer_distance(c, far) > 1.0
    with pytest.raises(ValueError, match="non-empty"):
        chamfer_distance(torch.zeros(0, 3), c)


def test_pairwise_chamfer_matches_the_single_distance_and_is_symmetric():
    xs, ys = clouds(3, 1), clouds(2, 2, offset=0.1)
    d = pairwise_chamfer(xs, ys)
    assert d.shape == (3, 2)
    for i in range(3):
        for j in range(2):
            assert float(d[i, j]) == pytest.approx(chamfer_distance(xs[i], ys[j]), rel=1e-12)
    s = pairwise_chamfer(xs)
    assert torch.equal(s, s.t()) and bool((s.diagonal() == 0).all())


@pytest.mark.parametrize("same", [True, False])
@pytest.mark.parametrize("ragged", [True, False])
def test_the_torch_chamfer_matrices_match_the_kdtree_ones(device, same, ragged):
    """The device path (exact float64 distance matrices, several pairs per cdist, chunked here by a
    small batch_bytes) against the k-d trees, on equal-sized and ragged clouds."""
    g = torch.Generator().manual_seed(5)
    sizes = [64, 40, 64, 17, 64] if ragged else [64] * 5
    xs = [torch.rand(n, 3, generator=g, dtype=torch.float64) for n in sizes]
    ys = None if same else [torch.rand(n, 3, generator=g, dtype=torch.float64) + 0.2 for n in sizes[:4]]
    want = pairwise_chamfer(xs, ys, backend="kdtree")
    got = pairwise_chamfer([x.to(device) for x in xs], None if ys is None else [y.to(device) for y in ys],
                           backend="torch", batch_bytes=3 * 8 * 64 * 64)
    assert got.device.type == "cpu" and got.dtype == torch.float64
    torch.testing.assert_close(got, want, rtol=1e-12, atol=1e-15)
    if same:
        assert torch.equal(got, got.t()) and bool((got.diagonal() == 0).all())
    with pytest.raises(ValueError, match="unknown Chamfer backend"):
        pairwise_chamfer(xs, backend="faiss")


def test_identical_sets_cover_everything_match_exactly_and_are_indistinguishable():
    s = clouds(6, 3)
    m = distribution_metrics(s, [c.clone() for c in s])
    assert m["cov"] == 1.0 and m["mmd"] == 0.0
    assert m["1nna"] == 0.5  # each point's only nearest neighbour is its copy: a tie with itself (docstring)


def test_disjoint_far_sets_are_fully_separated():
    s, r = clouds(5, 4), clouds(5, 5, offset=100.0)
    m = distribution_metrics(s, r)
    assert m["1nna"] == 1.0
    # every sample's nearest reference is the one closest to the samples: a collapsed set covers 1 of 5
    assert m["cov"] == pytest.approx(1 / 5)
    assert m["mmd"] > 100.0 ** 2


def test_one_nna_by_hand():
    # points on a line: S = {0, 1}, R = {1.1, 5}; nearest of 0 -> 1 (S, right), 1 -> 1.1 (R, wrong),
    # 1.1 -> 1 (S, wrong), 5 -> 1.1 (R, right): accuracy 2 / 4
    pos = {"s": [0.0, 1.0], "r": [1.1, 5.0]}

    def d(a, b):
        return torch.tensor([[abs(x - y) for y in b] for x in a], dtype=torch.float64)

    assert one_nna(d(pos["s"], pos["r"]), d(pos["s"], pos["s"]), d(pos["r"], pos["r"])) == 0.5
    # S = {0, 1}, R = {4, 5}: every nearest neighbour in the own set
    assert one_nna(d([0.0, 1.0], [4.0, 5.0]), d([0.0, 1.0], [0.0, 1.0]), d([4.0, 5.0], [4.0, 5.0])) == 1.0
    # a tie between the sets at a positive distance splits the point's vote: S = {0}, R = {-1, 1, 9}:
    # 0 -> {-1, 1} both R (0 of 2), -1 -> 0 (S, 0), 1 -> 0 (S, 0), 9 -> 1 (R, 1): mean 1 / 4
    assert one_nna(d([0.0], [-1.0, 1.0, 9.0]), d([0.0], [0.0]), d([-1.0, 1.0, 9.0], [-1.0, 1.0, 9.0])) == 0.25


def test_coverage_and_mmd_by_hand():
    d = torch.tensor([[0.1, 0.9, 0.5], [0.2, 0.8, 0.4]])  # both samples match reference 0
    assert coverage(d) == pytest.approx(1 / 3)
    assert minimum_matching_distance(d) == pytest.approx((0.1 + 0.8 + 0.4) / 3)


def test_watertight_and_sharp_edge_fraction_of_a_cube():
    box = trimesh.creation.box()
    v, f = torch.from_numpy(box.vertices), torch.from_numpy(box.faces)
    assert is_watertight(f)
    # 18 edges: 12 cube edges at 90 degrees, 6 flat face diagonals
    assert sharp_edge_fraction(v, f) == pytest.approx(12 / 18)
    assert not is_watertight(f[1:]) and not is_watertight(f[:0])
    ico = trimesh.creation.icosphere(subdivisions=3)
    assert sharp_edge_fraction(torch.from_numpy(ico.vertices), torch.from_numpy(ico.faces)) == 0.0


def test_evaluate_sets_counts_empty_samples_and_uses_the_rest():
    box = trimesh.creation.box()
    v, f = torch.from_numpy(box.vertices), torch.from_numpy(box.faces)
    refs = [point_cloud(v, f, 512, seed=10 + i) for i in range(3)]
    m = evaluate_sets([(v, f), (v, f), (torch.zeros(0, 3), torch.zeros(0, 3, dtype=torch.long))], refs,
                      ref_sharp=[2 / 3] * 3, points=512)
    assert m["num_samples"] == 3 and m["num_empty"] == 1 and m["num_refs"] == 3
    assert m["watertight"] == pytest.approx(2 / 3)
    assert m["sharp_frac"] == pytest.approx(2 / 3) and m["sharp_frac_ref"] == pytest.approx(2 / 3)
    assert m["mmd"] < 0.05 and 0.0 <= m["1nna"] <= 1.0  # the same shape, other samples
    none = evaluate_sets([(torch.zeros(0, 3), torch.zeros(0, 3, dtype=torch.long))], refs)
    assert none["watertight"] == 0.0 and math.isnan(none["1nna"])


def _box_shell(lo: int, hi: int) -> torch.Tensor:
    """Voxels of the one-voxel-thick surface of the cube [lo, hi]³."""
    r = torch.arange(lo, hi + 1)
    g = torch.stack(torch.meshgrid(r, r, r, indexing="ij"), -1).reshape(-1, 3)
    return g[((g == lo) | (g == hi)).any(1)]


def test_structure_stats_count_components_and_closed_shells():
    from topomesh.generation.metrics import structure_stats

    shell = _box_shell(2, 6)
    assert structure_stats(shell, 10) == {"components": 1.0, "closed": 1.0}
    # a one-voxel hole opens the cavity to the outside
    holed = shell[~((shell[:, 0] == 4) & (shell[:, 1] == 4) & (shell[:, 2] == 2))]
    assert structure_stats(holed, 10) == {"components": 1.0, "closed": 0.0}
    stray = torch.cat((shell, torch.tensor([[9, 9, 9], [0, 0, 9]])))
    assert structure_stats(stray, 10) == {"components": 3.0, "closed": 1.0}
    # a cavity against the grid's border is still inside the shell
    assert structure_stats(_box_shell(0, 9), 10)["closed"] == 1.0
    assert structure_stats(torch.zeros(0, 3, dtype=torch.long), 10) == {"components": 0.0, "closed": 0.0}
    with pytest.raises(ValueError, match=r"in \[0, 10\)"):
        structure_stats(torch.tensor([[10, 0, 0]]), 10)
