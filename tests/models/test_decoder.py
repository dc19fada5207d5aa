"""FlexiCubes decoders end to end on tiny latents."""

from __future__ import annotations

import pytest
import torch

from tests.helpers import assert_valid_mesh
from tests.models.synthetic import encoder_points, sdf_gt
from topomesh.geometry.dmc_grid import corner_occupancy
from topomesh.losses import TopoMeshLoss
from topomesh.models.decoder import FlexiDecoder, FlexiDecoupledDecoder
from topomesh.models.decoder.output import corner_mean
from topomesh.models.encoder import VoxelPointEncoder
from topomesh.models.latent import DiagonalGaussianLatent
from topomesh.models.sparse import SparseVoxelTensor
from topomesh.models.targets import gt_corner_occupancy, gt_voxel_coords, gt_voxel_pyramid

DECODERS = [FlexiDecoupledDecoder, FlexiDecoder]


@pytest.fixture(scope="module")
def sphere16():
    return sdf_gt(res=16)[0]


def tiny_decoder(cls):
    return cls(latent_channels=8, channels=(16, 16, 8), depth=2, num_heads=2, window_size=16)


def latent_for(gt, res, seed=0):
    g = torch.Generator().manual_seed(seed)
    coords = gt_voxel_coords([gt], res)
    return SparseVoxelTensor(coords, torch.randn(coords.shape[0], 8, generator=g), res)


def compact(verts, faces):
    """Drop vertices no face uses (dual vertices of cells whose quads are incomplete)."""
    used, inv = torch.unique(faces, return_inverse=True)
    return verts[used], inv.reshape(faces.shape)


@pytest.mark.parametrize("cls", DECODERS)
def test_gt_guided_teacher_forced_decoding_reproduces_gt_topology(cls, sphere16):
    torch.manual_seed(0)
    dec = tiny_decoder(cls)
    out = dec(latent_for(sphere16, 4), keep_coords=gt_voxel_pyramid([sphere16], dec.level_resolutions(4)),
              teacher=[sphere16], training_mesh=True)
    assert out.prune_res == [8, 16] and len(out.shapes) == 1
    sh = out.shapes[0]
    gt_grid = sphere16.sparse_grid()
    assert torch.equal(torch.sort(sh.grid.voxel_keys).values, torch.sort(gt_grid.voxel_keys).values)
    gt_topo = sphere16.topology()
    assert torch.equal(sh.mesh.topology.quad_keys, gt_topo.quad_keys)
    assert torch.equal(sh.mesh.topology.vert_keys, gt_topo.vert_keys)
    assert sh.mesh.faces.shape[0] == 4 * gt_topo.quads.shape[0]
    assert_valid_mesh(sh.mesh.verts, sh.mesh.faces, watertight=True)
    # corner deformations stay under half a voxel, and corner fields are averages of the voxels'
    assert float(sh.corner_values["delta"].detach().abs().max()) < 0.5
    for name, v in sh.voxel_corner_values.items():
        if name in sh.corner_values:
            ref = corner_mean(sh.grid, v)
            torch.testing.assert_close(sh.corner_values[name].reshape(ref.shape), ref)


@pytest.mark.parametrize("cls", DECODERS)
def test_inference_decoding_prunes_by_head_and_gives_valid_mesh(cls, sphere16, device):
    torch.manual_seed(1)
    dec = tiny_decoder(cls).to(device).eval()
    with torch.no_grad():
        for blk in dec.trunk.blocks:  # keep most children so the random net yields a surface
            blk.prune_head[1].bias.fill_(2.0)
    z = latent_for(sphere16, 4)
    z = SparseVoxelTensor(z.coords.to(device), z.feats.to(device), 4)
    with torch.no_grad():
        out = dec(z)
    for lg, cc, r in zip(out.prune_logits, out.prune_coords, out.prune_res, strict=True):
        assert lg.shape == (cc.shape[0],) and int(cc[:, 1:].max()) < r
    sh = out.shapes[0]
    kept = out.prune_logits[-1] > 0
    assert sh.grid.num_voxels == int(kept.sum())
    assert sh.mesh.split_02 is not None and sh.mesh.faces.shape[0] > 0
    torch.testing.assert_close(sh.occ, sh.corner_logits > 0, rtol=0, atol=0)  # topology from the prediction
    assert_valid_mesh(*compact(sh.mesh.verts, sh.mesh.faces))


def test_teacher_forcing_uses_gt_occupancy_where_known(sphere16):
    torch.manual_seed(2)
    dec = tiny_decoder(FlexiDecoupledDecoder).eval()
    out = dec(latent_for(sphere16, 4), teacher=[sphere16])
    sh = out.shapes[0]
    gt_occ, known = gt_corner_occupancy(sh.grid, sphere16)
    assert torch.equal(sh.occ[known], gt_occ[known])
    assert torch.equal(sh.occ[~known], (sh.corner_logits > 0)[~known])


@pytest.mark.parametrize("cls", DECODERS)
def test_gradients_reach_every_parameter(cls, sphere16):
    torch.manual_seed(3)
    enc = VoxelPointEncoder(16, channels=(8, 16, 16), out_channels=16, num_freqs=4, attn_heads=2, depth=2,
                            num_heads=2, window_size=16)
    lat = DiagonalGaussianLatent(16, 8)
    dec = tiny_decoder(cls)
    pts, nrm = encoder_points(sphere16)
    latent = lat(enc(pts, nrm))
    out = dec(latent.z, keep_coords=gt_voxel_pyramid([sphere16], dec.level_resolutions(4)), teacher=[sphere16],
              training_mesh=True)
    total, terms = TopoMeshLoss()(out, [sphere16], latent.kl())
    total.backward()
    for module in (enc, lat, dec):
        for name, p in module.named_parameters():
            assert p.grad is not None, f"{type(module).__name__}.{name} got no gradient"
            assert bool(torch.isfinite(p.grad).all()), f"{name} has a non-finite gradient"
    assert all(bool(torch.isfinite(v)) for v in terms.values())


def test_batched_decoding_splits_grids(sphere16):
    torch.manual_seed(4)
    other = sdf_gt(res=16, sdf=lambda p: (p - 0.1).norm(dim=-1) - 0.45)[0]
    coords = gt_voxel_coords([sphere16, other], 4)
    z = SparseVoxelTensor(coords, torch.randn(coords.shape[0], 8), 4)
    dec = tiny_decoder(FlexiDecoupledDecoder)
    out = dec(z, keep_coords=gt_voxel_pyramid([sphere16, other], dec.level_resolutions(4)),
              teacher=[sphere16, other], training_mesh=False)
    for sh, gt in zip(out.shapes, (sphere16, other), strict=True):
        assert torch.equal(sh.mesh.topology.quad_keys, gt.topology().quad_keys)
        gt_occ, known = gt_corner_occupancy(sh.grid, gt)
        assert bool(known.all()) and torch.equal(sh.occ, gt_occ)
        assert int(gt_occ.sum()) == int(corner_occupancy(gt.sparse_grid(), gt.corner_occ).sum())


@pytest.mark.parametrize("cls", DECODERS)
def test_decoding_survives_pruning_everything(cls, sphere16):
    dec = tiny_decoder(cls).eval()
    with torch.no_grad():
        dec.trunk.blocks[-1].prune_head[1].bias.fill_(-1e4)
        out = dec(latent_for(sphere16, 4))
        sh = out.shapes[0]
        assert sh.grid.num_voxels == 0 and sh.mesh.faces.shape == (0, 3)
        total, terms = TopoMeshLoss()(out, [sphere16])
    assert bool(torch.isfinite(total)) and float(terms["occ"]) > 0


def test_decoder_rejects_bad_arguments(sphere16):
    dec = tiny_decoder(FlexiDecoupledDecoder)
    z = latent_for(sphere16, 4)
    with pytest.raises(ValueError, match="one voxel set per upsampling level"):
        dec(z, keep_coords=gt_voxel_pyramid([sphere16], [16]))
    with pytest.raises(ValueError, match="one DMCGrid per batch grid"):
        dec(z, teacher=[sphere16, sphere16])
    with pytest.raises(ValueError, match="latent with 8 channels"):
        dec(z.replace(torch.zeros(z.num_voxels, 3)))
    with pytest.raises(ValueError, match="res 8"):
        FlexiDecoupledDecoder(channels=(16, 8), depth=1, num_heads=2)(z, teacher=[sphere16])
    with pytest.raises(ValueError, match="delta_bound"):
        FlexiDecoupledDecoder(delta_bound=0.6)
    with pytest.raises(ValueError, match="keep_logit"):
        FlexiDecoupledDecoder(keep_logit=float("nan"))


@pytest.mark.parametrize("cls", DECODERS)
def test_a_lower_keep_logit_keeps_more_voxels(cls, sphere16):
    torch.manual_seed(3)
    dec = tiny_decoder(cls).eval()
    z = latent_for(sphere16, 4)
    first, parents = {}, {}
    with torch.no_grad():
        for blk in dec.trunk.blocks:  # logits around 0, so that the threshold matters at every level
            blk.prune_head[1].bias.fill_(0.5)
        for t in (1.0, 0.0, -1.0):
            dec.keep_logit = t
            out = dec(z)
            # every level keeps exactly the children whose logit exceeds the threshold
            assert out.shapes[0].grid.num_voxels == int((out.prune_logits[-1] > t).sum())
            first[t] = out.prune_logits[0]
            # the second level's candidates are the children of the first level's kept voxels
            parents[t] = set(map(tuple, (out.prune_coords[1][:, 1:] // 2).unique(dim=0).tolist()))
            kept0 = out.prune_coords[0][out.prune_logits[0] > t][:, 1:]
            assert parents[t] == set(map(tuple, kept0.tolist()))
    # the first level's logits come from the latent alone; a lower threshold keeps a superset of its voxels
    assert torch.equal(first[1.0], first[-1.0])
    assert parents[1.0] <= parents[0.0] <= parents[-1.0] and len(parents[1.0]) < len(parents[-1.0])
    with pytest.raises(ValueError, match="keep_logit"):
        dec.keep_logit = "low"
        dec(z)
