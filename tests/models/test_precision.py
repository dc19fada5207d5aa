"""Mixed precision and compilation of the network: bf16 autocast keeps the geometry and the losses in
float32 and the loss close to the float32 one; the compiled dense parts give the eager result."""

from __future__ import annotations

import pytest
import torch

from tests.models.synthetic import batch_of, encoder_points, sdf_gt, tiny_model
from topomesh.geometry import shapes
from topomesh.losses import TopoMeshLoss
from topomesh.models.compile import compile_dense_parts, dense_parts


def run(model, gts, autocast: bool):
    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=autocast):
        out = model(*batch_of(gts), gts=gts, teacher_forcing=True, gt_pruning=True, sample=False)
        total, terms = TopoMeshLoss()(out.decoded, gts, out.latent.kl())
    return out, total, terms


def test_bf16_autocast_keeps_geometry_float32_and_loss_close():
    gts = [sdf_gt(res=16)[0], sdf_gt(shapes.torus, res=16)[0]]
    model = tiny_model().train()
    _, t32, terms32 = run(model, gts, False)
    assert bool(torch.isfinite(t32))
    out, t16, terms16 = run(model, gts, True)
    tiled = out.decoded.tiled
    assert tiled.mesh.verts.dtype == torch.float32 and tiled.corner_logits.dtype == torch.float32
    assert out.latent.mean.dtype == torch.float32 and all(lg.dtype == torch.float32 for lg in out.decoded.prune_logits)
    assert all(v.dtype == torch.float32 for v in terms16.values())
    for k in terms32:
        torch.testing.assert_close(terms16[k], terms32[k], rtol=5e-2, atol=5e-3, msg=k)
    t16.backward()
    grads = [p.grad for p in model.parameters()]
    assert all(g is not None and g.dtype == torch.float32 and bool(torch.isfinite(g).all()) for g in grads)


@pytest.mark.slow
def test_compiled_dense_parts_equal_eager():
    gts = [sdf_gt(res=16)[0]]
    model = tiny_model().eval()
    assert [type(m).__name__ for m in dense_parts(model)] == ["Sequential"] * 3  # point MLP + 2 transformer MLPs
    with torch.no_grad():
        ref = run(model, gts, False)[1]
        assert compile_dense_parts(model) == 3
        got = run(model, gts, False)[1]
    torch.testing.assert_close(got, ref, rtol=1e-4, atol=1e-5)
    assert list(model.state_dict()) == list(tiny_model().state_dict())  # names unchanged by compiling


def test_topovae_speed_switches_give_the_same_step():
    from functools import partial

    from topomesh.data.collate import MeshSample, collate_meshes
    from topomesh.lit import TopoVAE

    gts = [sdf_gt(res=16)[0], sdf_gt(shapes.torus, res=16)[0]]
    samples = []
    for i, gt in enumerate(gts):
        p, n = encoder_points(gt)
        samples.append(MeshSample(str(i), 16, p.float(), n.float(), gt, p[:8].float(), n[:8].float()))
    batch = collate_meshes(samples)
    losses = []
    for impl, batched in (("per_offset", False), ("gather_gemm", True)):
        net = tiny_model()
        model = TopoVAE(net.encoder, net.latent, net.decoder, optimizer=partial(torch.optim.AdamW, lr=1e-3),
                        sparse_conv_impl=impl, batched_extraction=batched)
        assert {m.impl for m in model.modules() if hasattr(m, "impl")} == {impl}
        assert model.net.decoder.batched_extraction == batched
        out = model(batch, teacher_forcing=True, gt_pruning=True, sample=False)
        losses.append(model.loss(out.decoded, batch.gts, out.latent.kl())[0])
    torch.testing.assert_close(losses[1], losses[0], rtol=1e-4, atol=1e-5)
    with pytest.raises(ValueError, match="impl"):
        TopoVAE(net.encoder, net.latent, net.decoder, sparse_conv_impl="dense")
    from topomesh.losses.render import RenderLoss

    assert TopoMeshLoss().supports_tiled and not RenderLoss().supports_tiled
    render = TopoVAE(net.encoder, net.latent, net.decoder, loss=RenderLoss(), batched_extraction=True)
    assert not render.net.decoder.batched_extraction  # scored per shape: decoded per shape
