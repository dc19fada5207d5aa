"""Batched paths against per-grid ones: a tiled batch decodes to every grid's own mesh, its loss terms
and gradients equal the per-grid ones, and the batched GT voxel sets equal a per-GT loop."""

from __future__ import annotations

import pytest
import torch

from tests.models.synthetic import sdf_gt
from topomesh.geometry import shapes
from topomesh.losses import TopoMeshLoss
from topomesh.models.decoder import FlexiDecoder, FlexiDecoupledDecoder
from topomesh.models.sparse import SparseVoxelTensor
from topomesh.models.targets import dilate_coords, gt_voxel_coords, gt_voxel_pyramid, unique_coords
from topomesh.models.tiling import GridTiling


@pytest.fixture(scope="module")
def gts():
    box = lambda p: shapes.box(p, half=(0.55, 0.35, 0.3))  # noqa: E731
    return [sdf_gt(res=16)[0], sdf_gt(shapes.torus, res=16)[0], sdf_gt(box, res=16)[0]]


def decoder(cls, seed=0):
    torch.manual_seed(seed)
    return cls(latent_channels=8, channels=(16, 16, 8), depth=1, num_heads=2, window_size=16)


def latent(gts, seed=0):
    g = torch.Generator().manual_seed(seed)
    coords = gt_voxel_coords(gts, 4)
    return SparseVoxelTensor(coords, torch.randn(coords.shape[0], 8, generator=g), 4, len(gts))


def test_tiling_layout():
    t = GridTiling(9, 16)
    assert t.side == 3 and t.stride == 17 and t.tiled_res == 51
    off = t.offsets("cpu")
    assert off.shape == (9, 3) and torch.unique(off, dim=0).shape[0] == 9
    # every corner of grid b (in [0, 16]^3 + offset) maps back to b
    corners = torch.tensor([[0, 0, 0], [16, 16, 16], [16, 0, 7]])
    for b in range(9):
        assert bool((t.tile_of(corners + off[b]) == b).all())
    assert GridTiling(1, 8).tiled_res == 8 and GridTiling(8, 8).side == 2  # one grid: its own tiling
    with pytest.raises(ValueError, match="res 16"):
        t.tile_gts([sdf_gt(res=8)[0]] * 9)


@pytest.mark.parametrize("cls", [FlexiDecoupledDecoder, FlexiDecoder])
@pytest.mark.parametrize("teacher,training", [(True, True), (False, False)])
def test_tiled_extraction_equals_per_grid(gts, cls, teacher, training):
    dec = decoder(cls)
    z = latent(gts)
    keep = gt_voxel_pyramid(gts, dec.level_resolutions(4), band=1)
    out = dec(z, keep_coords=keep, teacher=gts if teacher else None, training_mesh=training)
    tiled, tiling = out.tiled, out.tiling
    assert tiled is not None and tiled.num_items == 3
    off = tiling.offsets("cpu")
    topo = tiled.mesh.topology
    vert_item = tiled.voxel_batch[topo.vert_voxel]
    face_item = tiled.voxel_batch[topo.quad_voxels[tiled.mesh.face_quad, 0]]
    for b, sh in enumerate(out.shapes):  # the per-grid extraction, as the per-grid path runs it
        assert sh.grid.res == 16 and tiled.grid.res == tiling.tiled_res
        assert int((vert_item == b).sum()) == sh.mesh.topology.num_verts
        assert int((face_item == b).sum()) == sh.mesh.faces.shape[0]
        # the same vertices (by key) at the same positions, shifted into the tile
        tiled_keys = topo.vert_keys[vert_item == b]
        vox = sh.grid.coords[sh.mesh.topology.vert_voxel] + off[b]
        keys = (vox[:, 0] * (tiling.tiled_res + 1) + vox[:, 1]) * (tiling.tiled_res + 1) + vox[:, 2]
        keys = keys * 4 + sh.mesh.topology.vert_group
        order_t, order_s = torch.argsort(tiled_keys), torch.argsort(keys)
        assert torch.equal(tiled_keys[order_t], keys[order_s])
        tv = tiled.mesh.verts[: topo.num_verts][vert_item == b][order_t] - off[b]
        torch.testing.assert_close(tv, sh.mesh.verts[: sh.mesh.topology.num_verts][order_s], atol=1e-4, rtol=0)
        assert int((tiled.occ & (tiling.tile_of(tiled.grid.corners) == b)).sum()) == int(sh.occ.sum())


@pytest.mark.parametrize("teacher", [True, False])
def test_tiled_loss_equals_per_grid_loss_and_gradients(gts, teacher):
    loss = TopoMeshLoss(topo=1.0, vert=1.0, normal=1.0, occ=1.0, con=0.5, reg=0.5)
    results = []
    for batched in (False, True):
        dec = decoder(FlexiDecoupledDecoder, seed=1)
        dec.batched_extraction = batched
        z = latent(gts, seed=2)
        feats = z.feats.clone().requires_grad_(True)
        out = dec(z.replace(feats), keep_coords=gt_voxel_pyramid(gts, dec.level_resolutions(4)),
                  teacher=gts if teacher else None, training_mesh=True)
        assert (out.tiled is not None) == batched
        total, terms = loss(out, gts)
        total.backward()
        grads = [feats.grad] + [p.grad if p.grad is not None else torch.zeros_like(p) for p in dec.parameters()]
        results.append((total.detach(), {k: v.detach() for k, v in terms.items()}, grads))
    (t0, terms0, g0), (t1, terms1, g1) = results
    assert set(terms0) == set(terms1)
    for k in terms0:
        torch.testing.assert_close(terms1[k], terms0[k], atol=2e-5, rtol=1e-4, msg=k)
    torch.testing.assert_close(t1, t0, atol=2e-5, rtol=1e-4)
    for a, b in zip(g0, g1, strict=True):
        torch.testing.assert_close(b, a, atol=1e-5, rtol=1e-3)
    assert float(terms0["vert"]) > 0 and float(terms0["topo"]) > 0  # not a trivially equal zero


def test_tiled_loss_on_empty_prediction_is_finite(gts):
    dec = decoder(FlexiDecoupledDecoder).eval()
    with torch.no_grad():
        dec.trunk.blocks[-1].prune_head[1].bias.fill_(-1e4)
        out = dec(latent(gts))
        total, terms = TopoMeshLoss()(out, gts)
    assert out.tiled.grid.num_voxels == 0 and bool(torch.isfinite(total)) and float(terms["occ"]) > 0
    assert float(terms["vert"]) == 0 and float(terms["topo"]) == 0


def test_batched_gt_voxel_sets_equal_a_per_gt_loop(gts):
    for band in (0, 1, 2):
        for res in (16, 8, 4):
            ref = []
            for b, gt in enumerate(gts):
                fine = dilate_coords(gt.coords.long(), gt.res, band)
                c = unique_coords(fine // (gt.res // res), res)
                ref.append(torch.cat((torch.full_like(c[:, :1], b), c), dim=1))
            assert torch.equal(gt_voxel_coords(gts, res, band), torch.cat(ref)), (band, res)
        pyr = gt_voxel_pyramid(gts, [4, 8, 16], band)
        for c, r in zip(pyr, [4, 8, 16], strict=True):
            assert torch.equal(c, gt_voxel_coords(gts, r, band))
    with pytest.raises(ValueError, match="power of two"):
        gt_voxel_coords(gts, 6)
    with pytest.raises(ValueError, match="share one res"):
        gt_voxel_coords([gts[0], sdf_gt(res=8)[0]], 4)


def test_pruning_targets_built_for_gt_pruning_are_reused_by_the_loss(gts):
    from tests.models.synthetic import batch_of, tiny_model
    from topomesh.losses import prune_bce
    from topomesh.models.targets import gt_voxel_key_pyramid

    model = tiny_model().train()
    out = model(*batch_of(gts), gts=gts, teacher_forcing=True, gt_pruning=True).decoded
    keys = out.gt_voxel_keys_for(gts)
    assert keys is not None and out.gt_voxel_keys_for(list(reversed(gts))) is None
    for k, ref in zip(keys, gt_voxel_key_pyramid(gts, out.prune_res), strict=True):
        assert torch.equal(k, ref)
    args = (out.prune_logits, out.prune_coords, out.prune_res, gts)
    torch.testing.assert_close(prune_bce(*args, keys), prune_bce(*args), rtol=0, atol=0)
    banded = model(*batch_of(gts), gts=gts, gt_pruning=True, gt_band=1).decoded
    assert banded.gt_voxel_keys is None  # widened sets are not the loss's targets


def test_mesh_batch_moves_and_pins_every_tensor(gts, device):
    from tests.models.synthetic import encoder_points
    from topomesh.data.collate import MeshSample, collate_meshes

    samples = [MeshSample(str(i), 16, *encoder_points(g), g, *encoder_points(g)) for i, g in enumerate(gts)]
    batch = collate_meshes(samples)
    tensors = lambda b: [b.points, b.normals, b.batch, *b.eval_points, *b.eval_normals,  # noqa: E731
                         *(t for g in b.gts for t in (g.coords, g.corner_occ, g.verts, g.split_bits))]
    moved = batch.to(device, non_blocking=True)
    assert all(t.device.type == device.type for t in tensors(moved))
    assert all(torch.equal(a.cpu(), b) for a, b in zip(tensors(moved), tensors(batch), strict=True))
    assert [g.res for g in moved.gts] == [16] * 3 and moved.ids == batch.ids
    if device.type == "cuda":  # pinning needs an accelerator
        pinned = batch.pin_memory()
        assert all(t.is_pinned() for t in tensors(pinned))
