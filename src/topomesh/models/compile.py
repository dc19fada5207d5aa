"""``torch.compile`` of the dense parts of the Topo-VAE: the per-row MLPs whose inputs are plain
(rows, C) tensors (the window transformers' MLPs and the encoder's point MLP). The sparse operators
around them (gathers by neighbour maps, windows, DMC) have data-dependent shapes and stay eager.
Compiled in place (``nn.Module.compile``), so parameter names and checkpoints do not change;
``dynamic=True`` because the number of rows changes every step."""

from __future__ import annotations

from torch import nn

from topomesh.models.encoder.voxel_point import VoxelPointEncoder
from topomesh.models.sparse.transformer import SparseTransformerBlock


def dense_parts(net: nn.Module) -> list[nn.Module]:
    """The submodules of ``net`` that ``compile_dense_parts`` compiles."""
    parts = []
    for m in net.modules():
        if isinstance(m, SparseTransformerBlock):
            parts.append(m.mlp)
        elif isinstance(m, VoxelPointEncoder):
            parts.append(m.point_mlp)
    return parts


def compile_dense_parts(net: nn.Module, **options) -> int:
    """Compile every ``dense_parts`` module of ``net`` in place (options go to ``torch.compile``;
    ``dynamic`` defaults to True). Returns how many."""
    options.setdefault("dynamic", True)
    parts = dense_parts(net)
    for m in parts:
        m.compile(**options)
    return len(parts)
