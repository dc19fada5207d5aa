"""Sparse tensor layers against dense torch references and slow loops."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from topomesh.models.sparse import (
    SparseConv3d,
    SparseGroupNorm,
    SparseTransformer,
    SparseUpsample,
    SparseVoxelTensor,
    serialized_windows,
    sparse_downsample,
)
from topomesh.models.sparse.attention import morton_code, windowed_attention
from topomesh.models.sparse.sampling import child_coords


def random_sparse(n_per_batch=(20, 13), res=6, channels=3, seed=0, dtype=torch.float32, device="cpu"):
    g = torch.Generator().manual_seed(seed)
    rows = []
    for b, n in enumerate(n_per_batch):
        cells = torch.randperm(res**3, generator=g)[:n]
        xyz = torch.stack((cells // (res * res), (cells // res) % res, cells % res), dim=1)
        rows.append(torch.cat((torch.full((n, 1), b), xyz), dim=1))
    coords = torch.cat(rows).to(device)
    feats = torch.randn(coords.shape[0], channels, generator=g, dtype=dtype).to(device)
    return SparseVoxelTensor(coords, feats, res)


def dense_conv_weight(conv: SparseConv3d) -> torch.Tensor:
    k = conv.kernel_size
    return conv.weight.reshape(k, k, k, conv.in_channels, conv.out_channels).permute(4, 3, 0, 1, 2)


def test_conv_equals_dense_conv3d_on_full_grid(device):
    torch.manual_seed(0)
    dense = torch.randn(2, 3, 5, 5, 5, device=device)
    x = SparseVoxelTensor.from_dense(dense)
    conv = SparseConv3d(3, 4).to(device)
    ref = F.conv3d(dense, dense_conv_weight(conv), conv.bias, padding=1)
    torch.testing.assert_close(conv(x).to_dense(), ref, atol=1e-5, rtol=1e-5)


def test_conv_is_submanifold_dense_conv_at_active_sites(device):
    torch.manual_seed(1)
    # float64: on CUDA, cuDNN computes float32 convolutions in TF32, far from the gather path
    x = random_sparse(device=device, dtype=torch.float64)
    conv = SparseConv3d(3, 2).double().to(device)
    ref = F.conv3d(x.to_dense(), dense_conv_weight(conv), conv.bias, padding=1)  # absent voxels are zeros
    b, i, j, k = x.coords.unbind(1)
    out = conv(x)
    assert torch.equal(out.coords, x.coords)
    torch.testing.assert_close(out.feats, ref[b, :, i, j, k], atol=1e-5, rtol=1e-5)


def test_conv_gradcheck_and_cache():
    x = random_sparse((6, 4), res=3, channels=2, dtype=torch.float64)
    conv = SparseConv3d(2, 2).double()
    feats = x.feats.clone().requires_grad_(True)
    assert torch.autograd.gradcheck(lambda f: conv(x.replace(f)).feats, (feats,))
    assert x.neighbour_index(3) is x.replace(x.feats * 2).neighbour_index(3)  # shared per voxel set


@pytest.mark.parametrize("chunk", [None, 40])
def test_gather_gemm_conv_equals_per_offset_conv(device, chunk):
    x = random_sparse((30, 25), res=5, channels=3, dtype=torch.float64, device=device)
    conv = SparseConv3d(3, 4).double().to(device)
    conv.chunk_elements = chunk  # 40 values: one row per chunk
    w = torch.randn(x.num_voxels, 4, dtype=torch.float64, device=device)
    outs = []
    for impl in ("per_offset", "gather_gemm"):
        conv.impl = impl
        conv.zero_grad()
        f = x.feats.clone().requires_grad_(True)
        y = conv(x.replace(f)).feats
        (y * w).sum().backward()
        outs.append((y.detach(), f.grad, conv.weight.grad, conv.bias.grad))
    for a, b in zip(*outs, strict=True):
        torch.testing.assert_close(b, a, atol=1e-12, rtol=1e-10)


def test_gather_gemm_gradcheck_and_impl_switch():
    from topomesh.models.sparse.conv import _GatherGemm, set_sparse_conv_impl

    x = random_sparse((7, 5), res=3, channels=2, dtype=torch.float64)
    index = x.neighbour_gather_index(3)
    g = torch.Generator().manual_seed(7)
    args = (x.feats.clone().requires_grad_(True), torch.randn(27 * 2, 3, generator=g, dtype=torch.float64,
                                                               requires_grad=True),
            torch.randn(3, generator=g, dtype=torch.float64, requires_grad=True))
    for chunk in (1 << 20, 60):
        assert torch.autograd.gradcheck(lambda f, w, b, c=chunk: _GatherGemm.apply(f, w, b, index, c), args)
    net = torch.nn.Sequential(SparseConv3d(2, 2), SparseConv3d(2, 2, impl="per_offset"))
    assert set_sparse_conv_impl(net, "per_offset") == 2 and {m.impl for m in net} == {"per_offset"}
    with pytest.raises(ValueError, match="impl"):
        SparseConv3d(2, 2, impl="dense")


def test_conv_under_autocast_runs_in_bfloat16():
    x = random_sparse((20, 13), res=6, channels=3)
    conv = SparseConv3d(3, 4)
    ref = conv(x).feats
    for impl in ("gather_gemm", "per_offset"):
        conv.impl = impl
        with torch.autocast("cpu", dtype=torch.bfloat16):
            y = conv(x).feats
        assert y.dtype == torch.bfloat16
        torch.testing.assert_close(y.float(), ref, atol=5e-2, rtol=5e-2)


def test_index_counts_and_device_constants(device):
    from topomesh.geometry import dmc_tables as T
    from topomesh.geometry.grid import device_const
    from topomesh.models.sparse.tensor import index_counts

    idx = torch.randint(0, 7, (500,), generator=torch.Generator().manual_seed(9)).to(device)
    assert torch.equal(index_counts(idx, 9), torch.bincount(idx, minlength=9))
    assert index_counts(idx, 9, torch.float32).dtype == torch.float32
    a = device_const(T.EDGE_CORNERS[:, 0], device)
    assert a is device_const(T.EDGE_CORNERS[:, 0], device) and a.device.type == device.type  # copied once
    assert a.tolist() == T.EDGE_CORNERS[:, 0].tolist() and device_const(T.EDGE_CORNERS[:, 1], device).tolist() == \
        T.EDGE_CORNERS[:, 1].tolist()
    assert device_const([[0, 1], [2, 3]], device).tolist() == [[0, 1], [2, 3]]


def test_downsample_mean_max_equal_dense_pooling(device):
    torch.manual_seed(2)
    dense = torch.randn(2, 3, 4, 4, 4, device=device)
    x = SparseVoxelTensor.from_dense(dense)
    torch.testing.assert_close(sparse_downsample(x, "mean").to_dense(), F.avg_pool3d(dense, 2))
    torch.testing.assert_close(sparse_downsample(x, "max").to_dense(), F.max_pool3d(dense, 2))


def test_downsample_sparse_matches_loop():
    x = random_sparse((30, 25), res=6, channels=2)
    for mode in ("mean", "max"):
        y = sparse_downsample(x, mode)
        assert y.res == 3
        parents = {tuple(c) for c in torch.cat((x.coords[:, :1], x.coords[:, 1:] // 2), 1).tolist()}
        assert {tuple(c) for c in y.coords.tolist()} == parents
        for row, c in enumerate(y.coords.tolist()):
            kids = ((x.coords[:, 0] == c[0]) & (x.coords[:, 1:] // 2 == torch.tensor(c[1:])).all(1))
            ref = x.feats[kids].mean(0) if mode == "mean" else x.feats[kids].amax(0)
            torch.testing.assert_close(y.feats[row], ref)


def test_upsample_children_and_round_trip(device):
    x = random_sparse(device=device)
    ch = child_coords(x.coords)
    assert ch.shape == (8 * x.num_voxels, 4)
    assert torch.equal(ch[3::8, 1:], x.coords[:, 1:] * 2 + torch.tensor([1, 1, 0], device=device))  # child 3
    rep = SparseUpsample(3, 3, mode="repeat")(x)
    assert rep.res == 2 * x.res and rep.coords.unique(dim=0).shape[0] == rep.num_voxels
    back = sparse_downsample(rep, "mean")
    rows = x.lookup(back.coords)
    assert back.num_voxels == x.num_voxels and bool((rows >= 0).all())
    torch.testing.assert_close(back.feats, x.feats[rows])
    up = SparseUpsample(3, 2).to(device)
    y = up(x)
    split = up.split(x.feats).reshape(x.num_voxels, 8, 2)
    torch.testing.assert_close(y.feats.reshape(x.num_voxels, 8, 2), split)


def test_group_norm_equals_dense_group_norm():
    torch.manual_seed(3)
    dense = torch.randn(2, 6, 3, 3, 3)
    norm = SparseGroupNorm(3, 6)
    with torch.no_grad():
        norm.weight.uniform_(0.5, 2)
        norm.bias.uniform_(-1, 1)
    ref = torch.nn.GroupNorm(3, 6)
    ref.load_state_dict(norm.state_dict())
    out = norm(SparseVoxelTensor.from_dense(dense)).to_dense()
    torch.testing.assert_close(out, ref(dense), atol=1e-5, rtol=1e-5)


def test_morton_code_bits():
    pts = torch.tensor([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1], [2, 0, 0], [3, 3, 3]])
    assert morton_code(pts, 2).tolist() == [1, 2, 4, 7, 8, 63]
    xyz = torch.randint(0, 1024, (2000, 3), generator=torch.Generator().manual_seed(8))
    ref = torch.zeros(2000, dtype=torch.long)  # bit by bit: bit i of axis a goes to bit 3 i + a
    for i in range(10):
        for a in range(3):
            ref |= ((xyz[:, a] >> i) & 1) << (3 * i + a)
    assert torch.equal(morton_code(xyz, 10), ref)


@pytest.mark.parametrize("shift", [0, 3])
def test_windowed_attention_equals_naive_per_window(device, shift):
    torch.manual_seed(4)
    x = random_sparse((23, 11), res=5, device=device)
    w = 7
    window, pos, nw = serialized_windows(x, w, shift)
    # partition: unique slots, windows within one grid, consecutive along the Morton order
    assert torch.unique(window * w + pos).numel() == x.num_voxels
    assert bool((pos < w).all()) and int(window.max()) == nw - 1
    for k in range(nw):
        assert torch.unique(x.batch[window == k]).numel() == 1
    q, k_, v = (torch.randn(x.num_voxels, 2, 4, device=device) for _ in range(3))
    out = windowed_attention(q, k_, v, window, pos, nw, w)
    ref = torch.empty_like(out)
    for win in range(nw):
        idx = torch.nonzero(window == win).squeeze(1)
        a = torch.einsum("ihd,jhd->hij", q[idx], k_[idx]) / 2.0  # sqrt(4)
        ref[idx] = torch.einsum("hij,jhd->ihd", a.softmax(dim=-1), v[idx])
    torch.testing.assert_close(out, ref, atol=1e-5, rtol=1e-5)


def test_windowed_attention_gradcheck():
    x = random_sparse((9, 5), res=3, channels=1)
    window, pos, nw = serialized_windows(x, 4, 1)
    g = torch.Generator().manual_seed(6)
    qkv = tuple(torch.randn(x.num_voxels, 2, 3, generator=g, dtype=torch.float64, requires_grad=True)
                for _ in range(3))
    assert torch.autograd.gradcheck(lambda q, k, v: windowed_attention(q, k, v, window, pos, nw, 4), qkv)


def test_transformer_is_permutation_equivariant():
    torch.manual_seed(5)
    x = random_sparse((17, 9), res=4, channels=8)
    net = SparseTransformer(8, depth=2, num_heads=2, window_size=4).eval()
    perm = torch.randperm(x.num_voxels)
    y = net(x).feats
    yp = net(SparseVoxelTensor(x.coords[perm], x.feats[perm], x.res)).feats
    torch.testing.assert_close(yp, y[perm], atol=1e-5, rtol=1e-5)


def test_invalid_inputs_raise():
    with pytest.raises(ValueError, match="duplicate"):
        SparseVoxelTensor(torch.tensor([[0, 1, 1, 1], [0, 1, 1, 1]]), torch.zeros(2, 1), 4)
    with pytest.raises(ValueError, match=r"\[0, 4\)"):
        SparseVoxelTensor(torch.tensor([[0, 4, 1, 1]]), torch.zeros(1, 1), 4)
    with pytest.raises(ValueError, match="feats"):
        SparseVoxelTensor(torch.tensor([[0, 1, 1, 1]]), torch.zeros(2, 1), 4)
    with pytest.raises(ValueError, match="input channels"):
        SparseConv3d(2, 2)(random_sparse(channels=3))
    with pytest.raises(ValueError, match="odd"):
        sparse_downsample(random_sparse(res=5))
    with pytest.raises(ValueError, match="divide"):
        SparseGroupNorm(4, 6)
