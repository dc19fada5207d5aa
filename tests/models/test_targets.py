"""GT targets seen from the decoder: the key-based voxel unique against torch's row-wise one."""

import torch

from topomesh.models.targets import dilate_coords, unique_coords


def test_unique_coords_equals_rowwise_unique():
    g = torch.Generator().manual_seed(0)
    for res in (1, 7, 64, 1024):
        c = torch.randint(0, res, (5000, 3), generator=g)
        assert torch.equal(unique_coords(c, res), torch.unique(c, dim=0))
    assert unique_coords(torch.zeros(0, 3, dtype=torch.long), 8).shape == (0, 3)


def test_dilation_is_the_chebyshev_ball_clipped_to_the_grid():
    c = torch.tensor([[0, 0, 0], [5, 5, 5]])
    d = dilate_coords(c, 8, 1)
    want = {(x, y, z) for x in range(2) for y in range(2) for z in range(2)}
    want |= {(x, y, z) for x in range(4, 7) for y in range(4, 7) for z in range(4, 7)}
    assert {tuple(r) for r in d.tolist()} == want and d.shape[0] == len(want)
    assert torch.equal(d, torch.unique(d, dim=0))  # sorted rows
