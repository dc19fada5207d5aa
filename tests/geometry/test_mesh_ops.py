"""mesh_ops.edge_stats: the keyed sort against a row-wise reference, and the watertight / manifold /
orientation flags on shapes whose answers are known."""

import pytest
import torch
import trimesh

from topomesh.geometry import mesh_ops


def rowwise(faces):
    """The reference: unique vertex pairs by a row-wise unique."""
    directed = torch.cat((faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]))
    und, counts = torch.unique(directed.sort(dim=1).values, dim=0, return_counts=True)
    return und, counts, torch.unique(directed, dim=0).shape[0] == directed.shape[0]


@pytest.mark.parametrize("dtype", [torch.int64, torch.int32])
def test_edge_stats_matches_rowwise_reference(dtype):
    g = torch.Generator().manual_seed(0)
    faces = torch.randint(0, 40, (300, 3), generator=g).to(dtype)  # soups: repeated and non-manifold edges
    st = mesh_ops.edge_stats(faces)
    und, counts, consistent = rowwise(faces)
    assert st.edges.dtype == dtype
    assert torch.equal(st.edges, und) and torch.equal(st.counts, counts) and st.consistent == consistent


def test_edge_stats_flags_on_known_meshes():
    m = trimesh.creation.icosphere(2)
    v, f = torch.as_tensor(m.vertices), torch.as_tensor(m.faces, dtype=torch.long)
    st = mesh_ops.edge_stats(f)
    assert st.watertight and st.edge_manifold and st.consistent
    assert st.edges.shape[0] == f.shape[0] * 3 // 2
    flipped = f.clone()
    flipped[0] = flipped[0].flip(0)  # one face against its neighbours
    assert not mesh_ops.edge_stats(flipped).consistent
    open_ = mesh_ops.edge_stats(f[1:])
    assert not open_.watertight and open_.edge_manifold
    fin = torch.cat((f, torch.tensor([[int(f[0, 0]), int(f[0, 1]), v.shape[0]]])))  # a third face on an edge
    assert not mesh_ops.edge_stats(fin).edge_manifold


def test_edge_stats_empty():
    st = mesh_ops.edge_stats(torch.zeros((0, 3), dtype=torch.long))
    assert st.edges.shape == (0, 2) and st.watertight and st.consistent
