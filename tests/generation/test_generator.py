"""The two stages' networks and the generator: shapes, identity start, resolution independence, the
structure stage's samples are valid sparse grids, seeded sampling, guidance, and both stages learn."""

from __future__ import annotations

import pytest
import torch

from topomesh.generation.generator import LatentGenerator, UnknownClassError, _item_generators, build_generator
from topomesh.generation.sparse_dit import SparseLatentDiT
from topomesh.generation.structure import (
    StructureFlow,
    occupancy_grid,
    occupancy_signal,
    patchify,
    signal_to_coords,
    unpatchify,
)
from topomesh.models.sparse.tensor import SparseVoxelTensor, validate_voxel_coords

CLASSES = ["shell", "plane"]


def tiny(latent_res: int = 8, channels: int = 4, width: int = 32, conv_blocks: int = 0) -> LatentGenerator:
    torch.manual_seed(0)
    return LatentGenerator(StructureFlow(2, width, 2, 2, 2, 2.0, 4),
                           SparseLatentDiT(2, channels, width, 2, 2, 64, 2.0, 4, conv_blocks), CLASSES,
                           [0.5] * channels, [2.0] * channels, latent_res, latent_res * 4)


def randomise(module: torch.nn.Module) -> None:
    """Non-zero weights everywhere (adaLN-zero starts as the identity with a zero output)."""
    g = torch.Generator().manual_seed(3)
    with torch.no_grad():
        for p in module.parameters():
            p.copy_(0.2 * torch.randn(p.shape, generator=g))


def test_patchify_round_trip():
    x = torch.randn(2, 1, 8, 8, 8)
    t = patchify(x, 2)
    assert t.shape == (2, 64, 8)
    assert torch.equal(unpatchify(t, 1, 2, 4), x)
    # a token holds one 2x2x2 block
    assert torch.equal(t[0, 0], x[0, 0, :2, :2, :2].reshape(-1))


def test_occupancy_signal_round_trip():
    coords = torch.tensor([[0, 1, 2, 3], [0, 0, 0, 0], [1, 7, 7, 7]])
    occ = occupancy_grid(coords, 2, 8)
    assert occ.shape == (2, 1, 8, 8, 8) and float(occ.sum()) == 3
    back = signal_to_coords(occupancy_signal(occ))
    assert torch.equal(back, coords[torch.argsort(coords[:, 0] * 512 + coords[:, 1] * 64 + coords[:, 2] * 8
                                                  + coords[:, 3])])


def test_untrained_networks_predict_zero_velocity():
    gen = tiny()
    x = torch.randn(3, 1, 8, 8, 8)
    t, lab = torch.rand(3), torch.tensor([0, 1, 2])
    assert torch.equal(gen.structure(x, t, lab), torch.zeros_like(x))
    coords = torch.tensor([[0, 1, 1, 1], [0, 2, 1, 1], [2, 0, 0, 0]])
    z = SparseVoxelTensor(coords, torch.randn(3, 4), 8, 3)
    assert torch.equal(gen.dit(z, t, lab), torch.zeros(3, 4))


def test_networks_run_at_any_resolution_and_condition_on_time_and_class():
    gen = tiny()
    randomise(gen)
    for r in (4, 8, 16):
        out = gen.structure(torch.randn(2, 1, r, r, r), torch.rand(2), torch.tensor([0, 2]))
        assert out.shape == (2, 1, r, r, r) and bool(torch.isfinite(out).all())
    x = torch.randn(1, 1, 8, 8, 8)
    a = gen.structure(x, torch.tensor([0.3]), torch.tensor([0]))
    assert not torch.allclose(a, gen.structure(x, torch.tensor([0.7]), torch.tensor([0])))
    assert not torch.allclose(a, gen.structure(x, torch.tensor([0.3]), torch.tensor([1])))
    with pytest.raises(ValueError, match="not divisible by patch_size"):
        gen.structure(torch.randn(1, 1, 7, 7, 7), torch.rand(1), torch.tensor([0]))
    with pytest.raises(ValueError, match=r"labels must lie in \[0, 2\]"):
        gen.structure(x, torch.rand(1), torch.tensor([3]))


@pytest.mark.parametrize("conv_blocks", [0, 1])
def test_sparse_dit_items_do_not_see_each_other(conv_blocks):
    gen = tiny(conv_blocks=conv_blocks)
    randomise(gen)
    c0 = torch.tensor([[0, 1, 1, 1], [0, 2, 1, 1], [0, 3, 3, 2]])
    c1 = torch.tensor([[1, 5, 5, 5], [1, 6, 5, 5]])
    f0, f1 = torch.randn(3, 4), torch.randn(2, 4)
    t, lab = torch.tensor([0.4, 0.6]), torch.tensor([0, 1])
    both = gen.dit(SparseVoxelTensor(torch.cat((c0, c1)), torch.cat((f0, f1)), 8, 2), t, lab)
    alone = gen.dit(SparseVoxelTensor(c0, f0, 8, 1), t[:1], lab[:1])
    assert torch.allclose(both[:3], alone, atol=1e-5)


def test_structure_samples_are_valid_sparse_grids():
    gen = tiny()
    randomise(gen.structure)  # an untrained-but-random field: samples anywhere in the grid
    lat = gen.sample(5, "shell", steps=3, cfg=2.0, seed=4, batch_size=2)
    assert len(lat) == 5 and any(z.num_voxels for z in lat)
    for z in lat:
        assert z.coords.dtype == torch.int64 and z.coords.shape[1] == 3 and z.latent_res == 8
        assert z.feats.shape == (z.num_voxels, 4) and bool(torch.isfinite(z.feats).all())
        c4 = torch.cat((torch.zeros_like(z.coords[:, :1]), z.coords), dim=1)
        validate_voxel_coords(c4, 8)  # integer, in [0, 8), unique
    # a batch of them is one valid batched grid too
    coords = gen.sample_structure(torch.tensor([0, 1, 2]), 8, steps=2, cfg=1.0)
    validate_voxel_coords(coords, 8)
    assert int(coords[:, 0].max()) <= 2


def test_sampling_is_seeded_and_independent_of_the_batch_size():
    gen = tiny()
    randomise(gen)
    a = gen.sample(3, "plane", steps=2, seed=7, batch_size=3)
    b = gen.sample(3, "plane", steps=2, seed=7, batch_size=1)
    c = gen.sample(3, "plane", steps=2, seed=8, batch_size=3)
    for x, y in zip(a, b, strict=True):
        # batched and single GEMMs round differently (features of magnitude ~10 after the Euler steps)
        assert torch.equal(x.coords, y.coords) and torch.allclose(x.feats, y.feats, rtol=1e-4, atol=1e-4)
    assert any(not torch.equal(x.coords, y.coords) or not torch.allclose(x.feats, y.feats) for x, y in zip(a, c,
                                                                                                          strict=True))


def test_guidance_scale_one_is_the_conditional_model():
    gen = tiny()
    randomise(gen)
    labels = torch.tensor([0, 1])
    coords = torch.tensor([[0, 1, 1, 1], [0, 2, 2, 2], [1, 3, 3, 3]])
    g = [torch.Generator().manual_seed(i) for i in range(2)]
    one = gen.sample_features(coords, labels, 8, steps=2, cfg=1.0, generators=g)
    g = [torch.Generator().manual_seed(i) for i in range(2)]
    three = gen.sample_features(coords, labels, 8, steps=2, cfg=3.0, generators=g)
    assert not torch.allclose(one, three)  # guidance changes the samples
    # unconditional samples (the null label) are the same at every guidance scale
    null = torch.full((2,), gen.null_label)
    u1 = gen.sample_features(coords, null, 8, steps=2, cfg=1.0, generators=[torch.Generator().manual_seed(0)] * 2)
    u3 = gen.sample_features(coords, null, 8, steps=2, cfg=3.0, generators=[torch.Generator().manual_seed(0)] * 2)
    assert torch.equal(u1, u3)


def test_structure_cfg_guides_stage_one_alone():
    gen = tiny()
    randomise(gen)
    kw = dict(steps=2, cfg=3.0, seed=7)
    base = gen.sample(3, "plane", **kw)
    same = gen.sample(3, "plane", structure_cfg=3.0, **kw)
    assert all(torch.equal(a.coords, b.coords) and torch.equal(a.feats, b.feats)
               for a, b in zip(base, same, strict=True))
    other = gen.sample(3, "plane", structure_cfg=1.0, **kw)
    labels = torch.full((3,), gen.label_id("plane"))
    gens = _item_generators(7, 0, 3)
    # stage 1 at guidance 1 is the conditional structure model's sample
    want = gen.sample_structure(labels, 8, 2, 1.0, 1.0, gens)
    assert torch.equal(torch.cat([torch.cat([torch.full((z.coords.shape[0], 1), k), z.coords], 1)
                                  for k, z in enumerate(other)]), want)
    assert any(not torch.equal(a.coords, b.coords) for a, b in zip(base, other, strict=True))


def test_structure_sampler_changes_stage_one_alone():
    gen = tiny()
    randomise(gen)
    kw = dict(steps=3, cfg=3.0, seed=5)
    base = gen.sample(3, "plane", **kw)
    heun = gen.sample(3, "plane", structure_sampler="heun", **kw)
    labels = torch.full((3,), gen.label_id("plane"))
    want = gen.sample_structure(labels, 8, 3, 3.0, 1.0, _item_generators(5, 0, 3), sampler="heun")
    assert torch.equal(torch.cat([torch.cat([torch.full((z.coords.shape[0], 1), k), z.coords], 1)
                                  for k, z in enumerate(heun)]), want)
    # stage 2 keeps Euler: on a voxel set both runs share, its features are the same
    same = [(a, b) for a, b in zip(base, heun, strict=True) if torch.equal(a.coords, b.coords)]
    assert all(torch.equal(a.feats, b.feats) for a, b in same)
    with pytest.raises(ValueError, match="unknown sampler 'rk4'"):
        gen.sample(1, "plane", structure_sampler="rk4", **kw)


def test_bad_sampling_arguments_are_refused():
    gen = tiny()
    with pytest.raises(UnknownClassError, match="unknown class 'gear'; known classes: shell, plane"):
        gen.sample(1, "gear")
    with pytest.raises(ValueError, match="number of samples must be >= 1"):
        gen.sample(0, "shell")
    with pytest.raises(ValueError, match="steps must be >= 1"):
        gen.sample(1, "shell", steps=0)


def test_spec_rebuilds_the_same_generator():
    gen = tiny()
    randomise(gen)
    again = build_generator(gen.spec())
    again.load_state_dict(gen.state_dict())
    a = gen.sample(2, "shell", steps=2, seed=1)
    b = again.sample(2, "shell", steps=2, seed=1)
    assert all(torch.equal(x.coords, y.coords) and torch.equal(x.feats, y.feats) for x, y in zip(a, b, strict=True))


def shell_and_plane(r: int = 8) -> tuple[torch.Tensor, torch.Tensor]:
    """Two class patterns at r³: the shell of the cube [2, 5]³ (class 0) and the plane x = 3 (class 1)."""
    ar = torch.arange(r)
    x, y, z = torch.meshgrid(ar, ar, ar, indexing="ij")
    inside = lambda lo, hi: (x >= lo) & (x <= hi) & (y >= lo) & (y <= hi) & (z >= lo) & (z <= hi)  # noqa: E731
    shell = inside(2, 5) & ~inside(3, 4)
    plane = x == 3
    return torch.nonzero(shell), torch.nonzero(plane)


def test_both_stages_learn_two_class_conditional_patterns():
    """Trained on two fixed shapes (a cube shell and a plane, each with its own latent values), the
    generator samples the right voxel set for each class and latents near the class's values."""
    torch.manual_seed(0)
    gen = LatentGenerator(StructureFlow(2, 32, 2, 2, 2, 2.0, 4), SparseLatentDiT(2, 2, 32, 2, 2, 128, 2.0, 4),
                          CLASSES, [0.0, 0.0], [1.0, 1.0], 8, 32)
    shell, plane = shell_and_plane()
    values = {0: torch.tensor([1.5, -1.0]), 1: torch.tensor([-1.0, 0.5])}
    opt = torch.optim.AdamW(gen.parameters(), 3e-3)
    for _ in range(300):
        labels = torch.tensor([0, 1, 0, 1])
        coords = torch.cat([torch.cat((torch.full((c.shape[0], 1), b), c), 1)
                            for b, c in enumerate([shell, plane, shell, plane])])
        feats = torch.stack([values[int(labels[b])] for b in coords[:, 0]])
        terms = gen.losses(coords, feats, labels, 8, label_dropout=0.1, t_sampling="logit_normal")
        opt.zero_grad()
        (terms["structure"] + terms["latent"]).backward()
        opt.step()
    for name, want, value in (("shell", shell, values[0]), ("plane", plane, values[1])):
        for z in gen.sample(2, name, steps=10, cfg=2.0, seed=5):
            got = {tuple(c) for c in z.coords.tolist()}
            ref = {tuple(c) for c in want.tolist()}
            iou = len(got & ref) / max(len(got | ref), 1)
            assert iou > 0.8, (name, iou)
            assert torch.allclose(z.feats.mean(0), value, atol=0.3), (name, z.feats.mean(0))


def test_stage_two_alone_samples_features_on_the_given_voxel_sets():
    gen = tiny()
    randomise(gen)
    sets = [torch.tensor([[3, 1, 1], [1, 1, 1], [2, 1, 1]]), torch.tensor([[7, 7, 7]]),
            torch.tensor([[0, 0, 0], [0, 0, 1]])]
    a = gen.sample_on(sets, "shell", steps=2, seed=5, batch_size=3)
    b = gen.sample_on(sets, "shell", steps=2, seed=5, batch_size=1)
    for s, x, y in zip(sets, a, b, strict=True):
        assert torch.equal(x.coords, torch.unique(s, dim=0)) and x.label == "shell" and x.latent_res == 8
        assert x.feats.shape == (s.shape[0], 4) and bool(torch.isfinite(x.feats).all())
        assert torch.allclose(x.feats, y.feats, rtol=1e-4, atol=1e-4)  # the batch does not change an item
    # the features follow the class and the seed
    assert not torch.allclose(a[0].feats, gen.sample_on(sets[:1], "plane", steps=2, seed=5)[0].feats)
    assert not torch.allclose(a[0].feats, gen.sample_on(sets[:1], "shell", steps=2, seed=6)[0].feats)
    with pytest.raises(ValueError, match=r"outside \[0, 8\)"):
        gen.sample_on([torch.tensor([[8, 0, 0]])])
    with pytest.raises(ValueError, match="non-empty"):
        gen.sample_on([torch.zeros(0, 3, dtype=torch.long)])
    with pytest.raises(UnknownClassError):
        gen.sample_on(sets, "gear")


def test_the_structure_refinement_starts_as_the_transformer_alone():
    plain = StructureFlow(2, 32, 2, 2, 2, 2.0, 4)
    randomise(plain)
    refined = StructureFlow(2, 32, 2, 2, 2, 2.0, 4, conv_blocks=2, conv_channels=8)
    missing, unexpected = refined.load_state_dict(plain.state_dict(), strict=False)
    assert not unexpected and missing and all(k.startswith("refine.") for k in missing)
    x, t, lab = torch.randn(2, 1, 8, 8, 8), torch.tensor([0.2, 0.9]), torch.tensor([0, 1])
    assert torch.equal(refined(x, t, lab), plain(x, t, lab))  # its last convolution starts at zero
    randomise(refined.refine)
    for r in (8, 16):  # still any resolution divisible by the patch size
        out = refined(torch.randn(1, 1, r, r, r), t[:1], lab[:1])
        assert out.shape == (1, 1, r, r, r) and bool(torch.isfinite(out).all())
    assert not torch.allclose(refined(x, t, lab), plain(x, t, lab))
    assert refined.spec()["conv_blocks"] == 2 and "conv_blocks" not in plain.spec()  # old files keep their spec
    rebuilt = StructureFlow(**refined.spec())
    assert len(rebuilt.refine.blocks) == 2 and rebuilt.refine.out.in_channels == 8
    with pytest.raises(ValueError, match="conv_blocks must be >= 0"):
        StructureFlow(2, conv_blocks=-1)


def test_a_stage_left_out_has_no_loss_and_no_gradient():
    gen = tiny()
    randomise(gen)
    coords = torch.tensor([[0, 1, 1, 1], [0, 2, 1, 1], [1, 3, 3, 3]])
    feats, labels = torch.randn(3, 4), torch.tensor([0, 1])
    terms = gen.losses(coords, feats, labels, 8, stages=["structure"])
    assert float(terms["latent"]) == 0.0 and float(terms["structure"]) > 0
    terms["structure"].backward()
    assert all(p.grad is None for p in gen.dit.parameters())
    assert any(p.grad is not None and bool(p.grad.abs().sum() > 0) for p in gen.structure.parameters())
    both = gen.losses(coords, feats, labels, 8, generator=torch.Generator().manual_seed(1))
    one = gen.losses(coords, feats, labels, 8, generator=torch.Generator().manual_seed(1), stages=["latent"])
    assert torch.equal(both["latent"], one["latent"])  # a stage's noise does not depend on the other's
    with pytest.raises(ValueError, match="unknown generator stages"):
        gen.losses(coords, feats, labels, 8, stages=["dit"])


def _component_sizes(coords: torch.Tensor, res: int):
    """(labels (R, R, R), sizes indexed by label) of a voxel set's 26-connected components (scipy)."""
    import numpy as np
    from scipy import ndimage

    g = np.zeros((res,) * 3, bool)
    g[tuple(coords.T.numpy())] = True
    lab, _ = ndimage.label(g, ndimage.generate_binary_structure(3, 3))
    return lab, np.bincount(lab.ravel())


def test_drop_small_components_agrees_with_scipy_labelling():
    from topomesh.generation.structure import drop_small_components

    g = torch.Generator().manual_seed(0)
    coords = torch.nonzero(torch.rand(3, 10, 10, 10, generator=g) < 0.12)  # many components, per item
    for k in (2, 3, 5):
        kept = drop_small_components(coords, 10, k)
        want = []
        for b in range(3):
            item = coords[coords[:, 0] == b]
            lab, sizes = _component_sizes(item[:, 1:], 10)
            want.append(item[torch.from_numpy(sizes[lab[tuple(item[:, 1:].T.numpy())]] >= k)])
        assert 0 < kept.shape[0] < coords.shape[0]
        assert torch.equal(kept, torch.cat(want)), k  # the same voxels, in the input's order
    assert torch.equal(drop_small_components(coords, 10, 0), coords)


def test_min_component_removes_stray_voxels_from_samples():
    gen = tiny()
    randomise(gen.structure)
    gen.threshold = 3.0  # a sparse set of the random field: a large component and single voxels
    raw = gen.sample(4, "shell", steps=3, seed=1)
    gen.min_component = 4
    clean = gen.sample(4, "shell", steps=3, seed=1)
    assert any(_component_sizes(z.coords, 8)[1][1:].min() < 4 for z in raw)  # the random field has specks
    for a, b in zip(raw, clean, strict=True):
        assert not b.num_voxels or _component_sizes(b.coords, 8)[1][1:].min() >= 4
        assert set(map(tuple, b.coords.tolist())) <= set(map(tuple, a.coords.tolist()))
    assert any(z.num_voxels for z in clean)
    assert build_generator(gen.spec()).min_component == 4
    with pytest.raises(ValueError, match="min_component must be >= 0"):
        LatentGenerator(gen.structure, gen.dit, CLASSES, [0.0] * 4, [1.0] * 4, 8, 32, min_component=-1)


def _scipy_fill(occ: torch.Tensor):
    import numpy as np
    from scipy import ndimage

    return np.stack([ndimage.binary_fill_holes(o[0].numpy() > 0.5) for o in occ])


def test_fill_enclosed_agrees_with_scipy_and_leaves_leaking_shells_open():
    from topomesh.generation.structure import fill_enclosed

    shell, _ = shell_and_plane()
    occ = occupancy_grid(torch.cat((torch.zeros_like(shell[:, :1]), shell), 1), 1, 8)
    filled = fill_enclosed(occ)
    assert int(filled.sum()) == 4 ** 3  # the cube [2, 5]³ with its 2³ cavity
    leaky = occ.clone()
    leaky[0, 0, 2, 3, 3] = 0.0  # a one-voxel hole in a wall: the cavity joins the outside
    assert torch.equal(fill_enclosed(leaky), leaky)
    g = torch.Generator().manual_seed(2)
    rand = (torch.rand(4, 1, 9, 9, 9, generator=g) < 0.45).float()  # random sets with many cavities
    got = fill_enclosed(rand)
    assert bool((got > rand).any())
    assert torch.equal(got[:, 0] > 0.5, torch.from_numpy(_scipy_fill(rand)))


def test_solid_shell_is_the_boundary_layer_and_closes_every_solid():
    from topomesh.generation.structure import fill_enclosed, solid_shell, structure_occupancy, structure_volume

    shell, _ = shell_and_plane()
    occ = occupancy_grid(torch.cat((torch.zeros_like(shell[:, :1]), shell), 1), 1, 8)
    assert torch.equal(solid_shell(fill_enclosed(occ)), occ)  # a one-voxel shell round-trips exactly
    assert torch.equal(structure_occupancy(structure_volume(occ, "solid"), "solid"), occ)
    assert torch.equal(structure_volume(occ, "shell"), occ)
    g = torch.Generator().manual_seed(5)
    smooth = torch.nn.functional.avg_pool3d(torch.rand(3, 1, 12, 12, 12, generator=g), 3, stride=1)
    solid = (smooth > 0.5).float()  # random blobs (10³), with cavities and parts touching the border
    layer = solid_shell(solid)
    assert bool((layer <= solid).all()) and bool((layer < solid).any())
    # every solid voxel is on the layer or enclosed by it: the layer has no gap to the outside
    assert bool((fill_enclosed(layer) >= solid).all())
    full = torch.ones(1, 1, 6, 6, 6)
    assert int(solid_shell(full).sum()) == 6 ** 3 - 4 ** 3  # the grid's border counts as outside
    with pytest.raises(ValueError, match="structure_target must be one of"):
        structure_volume(occ, "volume")


def test_a_solid_structure_stage_learns_a_closed_shell(tmp_path):
    """Trained on the cube shell's solid, stage 1 samples the shell itself (its solid's boundary); the
    spec, a saved file and its model card keep the target."""
    from topomesh.generation.model_card import write_card
    from topomesh.generation.weights import load_generator, save_generator

    torch.manual_seed(0)
    gen = LatentGenerator(StructureFlow(2, 32, 2, 2, 2, 2.0, 4), SparseLatentDiT(2, 2, 32, 2, 2, 128, 2.0, 4),
                          CLASSES, [0.0, 0.0], [1.0, 1.0], 8, 32, structure_target="solid")
    shell, plane = shell_and_plane()
    opt = torch.optim.AdamW(gen.structure.parameters(), 3e-3)
    for _ in range(200):
        labels = torch.tensor([0, 1, 0, 1])
        coords = torch.cat([torch.cat((torch.full((c.shape[0], 1), b), c), 1)
                            for b, c in enumerate([shell, plane, shell, plane])])
        terms = gen.losses(coords, torch.zeros(coords.shape[0], 2), labels, 8, stages=["structure"])
        opt.zero_grad()
        terms["structure"].backward()
        opt.step()
    ref = {tuple(c) for c in shell.tolist()}
    coords = gen.sample_structure(torch.tensor([0, 0]), 8, steps=10, cfg=2.0)
    for b in range(2):
        got = {tuple(c) for c in coords[coords[:, 0] == b, 1:].tolist()}
        assert len(got & ref) / len(got | ref) > 0.8
    spec = gen.spec()
    assert spec["structure_target"] == "solid" and build_generator(spec).structure_target == "solid"
    assert "structure_target" not in tiny().spec()  # files written before it stay as they were
    save_generator(tmp_path / "g.pt", gen, {"state_sha256": "0" * 64, "file": "topovae.pt"})
    assert load_generator(tmp_path / "g.pt")[0].structure_target == "solid"
    assert "stage 1 models the solid" in write_card(tmp_path / "g.pt", tmp_path / "CARD.md").read_text()
    with pytest.raises(ValueError, match="structure_target must be one of"):
        LatentGenerator(gen.structure, gen.dit, CLASSES, [0.0] * 2, [1.0] * 2, 8, 32, structure_target="volume")
