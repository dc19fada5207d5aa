"""TopoVAE on real procedural batches: gradients, the callback-facing switches, evaluation and optimisers."""

from __future__ import annotations

from functools import partial

import pytest
import torch

from topomesh.data.datamodule import MeshDataModule
from topomesh.data.sources import ProceduralSource
from topomesh.lit import TopoVAE
from topomesh.losses import TopoMeshLoss
from topomesh.models.decoder import FlexiDecoder, FlexiDecoupledDecoder
from topomesh.models.encoder import VoxelPointEncoder
from topomesh.models.latent import DiagonalGaussianLatent


def make_batch(cache, points="vertices"):
    dm = MeshDataModule(ProceduralSource(3, seed=0), res=16, cache_dir=str(cache), batch_size=2, num_val=1,
                        num_test=1, holdout=False, samples=1024, eval_points=256, points=points, progress=False)
    dm.setup("fit")
    return next(iter(dm.train_dataloader()))


@pytest.fixture(scope="module")
def batch(cache_dir):
    return make_batch(cache_dir)


def tiny(decoder_cls=FlexiDecoupledDecoder, **kw) -> TopoVAE:
    torch.manual_seed(0)
    enc = VoxelPointEncoder(16, channels=(8, 16, 16), out_channels=16, num_freqs=4, attn_heads=2, depth=1,
                            num_heads=2, window_size=16)
    dec = decoder_cls(8, (16, 16, 8), depth=1, num_heads=2, window_size=16)
    return TopoVAE(enc, DiagonalGaussianLatent(16, 8), dec, loss=TopoMeshLoss(),
                   optimizer=partial(torch.optim.AdamW, lr=1e-3), metrics={"points": 2000, "sharp_points": 512},
                   **kw)


# With the remeshed mesh's vertices as input, DMC puts about one vertex in each surface voxel, so the
# voxel-point softmax is often over a single point: its value is 1 whatever the score, and the shared
# query and the key projection can get exactly zero gradient. Dense surface samples (several points
# per voxel) always train them.
SINGLE_POINT_VOXEL_PARAMS = {"net.encoder.query", "net.encoder.key.weight", "net.encoder.key.bias"}


@pytest.mark.parametrize("points", ["samples", "vertices"])
@pytest.mark.parametrize("cls", [FlexiDecoupledDecoder, FlexiDecoder])
def test_gradients_reach_every_parameter(cache_dir, cls, points):
    batch = make_batch(cache_dir, points)
    model = tiny(cls).train()
    loss = model.training_step(batch, 0)
    loss.backward()
    names = [n for n, _ in model.named_parameters()]
    assert names and any(n.startswith("net.encoder") for n in names) and any("prune_head" in n for n in names)
    zero = set()
    for name, p in model.named_parameters():
        assert p.grad is not None, f"{name} got no gradient"
        assert bool(torch.isfinite(p.grad).all()), f"{name} has a non-finite gradient"
        if float(p.grad.abs().sum()) == 0:
            zero.add(name)
    # vertices: the voxels that hold one vertex leave those three without gradient; how many voxels
    # hold more than one depends on the remesher's surface (the true surface's vertices sit elsewhere)
    assert zero == set() if points == "samples" else zero <= SINGLE_POINT_VOXEL_PARAMS, sorted(zero)


def test_switches_are_attributes_the_training_step_reads(batch, monkeypatch):
    model = tiny().train()
    seen = []
    real = model.net.forward

    def spy(*args, **kw):
        seen.append((kw["teacher_forcing"], kw["gt_pruning"], kw["gt_band"]))
        return real(*args, **kw)

    monkeypatch.setattr(model.net, "forward", spy)
    model.training_step(batch, 0)
    model.teacher_forcing_ratio, model.gt_pruning, model.gt_band = 0.0, False, 0
    model.training_step(batch, 0)
    model.gt_pruning, model.gt_band = True, 1
    model.training_step(batch, 0)
    assert seen == [(True, True, 0), (False, False, 0), (False, True, 1)]


def test_teacher_forcing_changes_the_topology_used_by_the_loss(batch):
    model = tiny().train()
    tf = model(batch, teacher_forcing=True, gt_pruning=True, training_mesh=True)
    free = model(batch, teacher_forcing=False, gt_pruning=True, training_mesh=True)
    for sh, gt in zip(tf.decoded.shapes, batch.gts, strict=True):
        assert torch.equal(sh.mesh.topology.quad_keys, gt.topology().quad_keys)
    assert any(not torch.equal(a.mesh.topology.quad_keys, b.mesh.topology.quad_keys)
               for a, b in zip(tf.decoded.shapes, free.decoded.shapes, strict=True))


def test_partial_teacher_forcing_ratio_mixes_steps():
    model = tiny(teacher_forcing_ratio=0.5)
    torch.manual_seed(0)
    draws = [model.teacher_forcing_now() for _ in range(200)]
    assert 60 < sum(draws) < 140
    with pytest.raises(ValueError, match="teacher_forcing_ratio"):
        tiny(teacher_forcing_ratio=1.5)


def test_evaluation_step_updates_mesh_metrics(batch):
    model = tiny().eval()
    with torch.no_grad():
        pairs = model._eval_step(batch, "val", model.val_metrics)
    assert [p[0] for p in pairs] == batch.ids
    m = model.val_metrics.compute()
    assert int(m["num_meshes"]) == 2 and float(m["cd"]) > 0 and 0 <= float(m["f1"]) <= 1


def test_configure_optimizers_uses_the_partials():
    sched = partial(torch.optim.lr_scheduler.StepLR, step_size=10)
    conf = tiny(scheduler=sched, scheduler_interval="epoch").configure_optimizers()
    assert isinstance(conf["optimizer"], torch.optim.AdamW) and conf["optimizer"].defaults["lr"] == 1e-3
    assert isinstance(conf["lr_scheduler"]["scheduler"], torch.optim.lr_scheduler.StepLR)
    assert conf["lr_scheduler"]["interval"] == "epoch"
    enc = VoxelPointEncoder(16, channels=(8, 16), out_channels=16, num_freqs=2, attn_heads=2, depth=1, num_heads=2)
    bare = TopoVAE(enc, DiagonalGaussianLatent(16, 8), FlexiDecoupledDecoder(8, (16, 8), depth=1, num_heads=2))
    with pytest.raises(ValueError, match="optimizer factory"):
        bare.configure_optimizers()


def test_a_decoder_only_fine_tune_changes_the_decoder_alone(batch):
    model = tiny(frozen=["encoder", "latent"]).train()
    opt = model.configure_optimizers()
    trained = {id(p) for g in opt.param_groups for p in g["params"]}
    assert trained == {id(p) for p in model.net.decoder.parameters()}
    before = {k: v.clone() for k, v in model.net.state_dict().items()}
    model.training_step(batch, 0).backward()
    assert all(p.grad is None for p in model.net.encoder.parameters())
    opt.step()
    after = model.net.state_dict()
    changed = {k.split(".")[0] for k in before if not torch.equal(before[k], after[k])}
    assert changed == {"decoder"}


def test_lr_scale_gives_each_part_its_own_rate_through_the_scheduler():
    model = tiny(lr_scale={"decoder": 0.1},
                 scheduler=partial(torch.optim.lr_scheduler.CosineAnnealingLR, T_max=10, eta_min=0.0))
    conf = model.configure_optimizers()
    opt, sched = conf["optimizer"], conf["lr_scheduler"]["scheduler"]
    lrs = {g["name"]: g["lr"] for g in opt.param_groups}
    assert lrs == pytest.approx({"encoder": 1e-3, "latent": 1e-3, "decoder": 1e-4})
    assert {id(p) for g in opt.param_groups for p in g["params"]} == {id(p) for p in model.parameters()}
    for _ in range(5):
        opt.step()
        sched.step()
    lrs = {g["name"]: g["lr"] for g in opt.param_groups}
    assert lrs["decoder"] == pytest.approx(0.1 * lrs["encoder"]) and lrs["encoder"] == pytest.approx(5e-4)


def test_lr_scale_leaves_frozen_parts_out_and_checks_its_names():
    model = tiny(frozen=["encoder"], lr_scale={"decoder": 0.5})
    assert [g["name"] for g in model.configure_optimizers().param_groups] == ["latent", "decoder"]
    with pytest.raises(ValueError, match=r"lr_scale: unknown network parts \['decodr'\]"):
        tiny(lr_scale={"decodr": 0.1})
    with pytest.raises(ValueError, match="must be > 0"):
        tiny(lr_scale={"decoder": 0.0})


def test_frozen_is_kept_as_a_plain_list_in_the_hyperparameters():
    from omegaconf import ListConfig

    model = tiny(frozen=ListConfig(["encoder", "latent"]))  # as Hydra passes it
    assert type(model.hparams["frozen"]) is list and model.hparams["frozen"] == ["encoder", "latent"]


def test_frozen_names_real_parts_and_leaves_something_to_train():
    with pytest.raises(ValueError, match=r"unknown network parts \['encodr'\]"):
        tiny(frozen=["encodr"])
    with pytest.raises(ValueError, match="nothing would train"):
        tiny(frozen=["encoder", "latent", "decoder"])


def test_padding_repeats_are_left_out_of_an_eval_batch(batch):
    """A DDP padding repeat sharing an eval batch with a real item changes neither the loss nor the
    metrics: the same as the batch of the real item alone."""
    from dataclasses import replace

    padded = replace(batch, padding=[False, True])
    alone = padded.without_padding()
    assert alone.ids == batch.ids[:1] and len(alone.eval_points) == 1 and not any(alone.padding)
    assert torch.equal(alone.points, batch.points[batch.batch == 0]) and int(alone.batch.max()) == 0
    assert replace(batch, padding=[True, True]).without_padding().ids == []
    results = []
    for b in (padded, alone):
        model = tiny().eval()
        with torch.no_grad():
            pairs = model._eval_step(b, "val", model.val_metrics)
        m = model.val_metrics.compute()
        results.append(([p[0] for p in pairs], float(model.val_loss_mean.compute()), float(m["cd"]),
                        int(m["num_meshes"])))
    assert results[0] == results[1] and results[0][0] == batch.ids[:1] and results[0][3] == 1
