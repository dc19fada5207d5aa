"""GTGuidedPruning: training keeps the GT narrow band at every level and still trains the pruning heads;
evaluation uses the heads."""

from __future__ import annotations

import pytest
import torch

from tests.callbacks.common import StepRecorder, datamodule, tiny_model, trainer
from topomesh.callbacks import GTGuidedPruning
from topomesh.geometry.grid import point_keys
from topomesh.models.targets import gt_voxel_coords, match_keys


def _final_voxels_and_band(tmp_path, cache_dir, band):
    model = tiny_model(gt_pruning=False)
    seen = []
    real = model.loss.forward

    def spy(decoded, gts, *a, **kw):
        total, terms = real(decoded, gts, *a, **kw)
        seen.append((decoded.shapes[0].grid, gts[0], terms["occ"]))
        return total, terms

    model.loss.forward = spy
    trainer(tmp_path, [GTGuidedPruning(band=band)], max_steps=1).fit(model, datamodule=datamodule(cache_dir))
    grid, gt, occ = seen[0]
    return grid, gt, occ, model


@pytest.mark.parametrize("band", [0, 1])
def test_training_keeps_the_gt_voxels_and_trains_the_heads(tmp_path, cache_dir, band):
    grid, gt, occ, model = _final_voxels_and_band(tmp_path, cache_dir, band)
    assert model.gt_pruning is True and model.gt_band == band
    res = grid.res
    kept = point_keys(grid.coords, res)
    gt_vox = point_keys(gt.coords.long(), res)
    banded = point_keys(gt_voxel_coords([gt], res, band)[:, 1:], res)
    assert bool((match_keys(gt_vox, kept) >= 0).all()), "a GT voxel was pruned"
    assert bool((match_keys(kept, banded) >= 0).all()), "a voxel outside the GT band was kept"
    if band:
        assert kept.numel() > gt_vox.numel()  # the band widens the GT set
    assert occ.requires_grad and float(occ) > 0  # the pruning heads are still supervised


def test_until_step_hands_pruning_back_to_the_heads(tmp_path, cache_dir):
    rec = StepRecorder(lambda t, m, b: m.gt_pruning)
    trainer(tmp_path, [GTGuidedPruning(band=1, until_step=2), rec], max_steps=4).fit(
        tiny_model(), datamodule=datamodule(cache_dir))
    assert rec.seen == {0: True, 1: True, 2: False, 3: False}


def test_evaluation_uses_the_models_own_heads(cache_dir):
    dm = datamodule(cache_dir)
    dm.setup("fit")
    batch = next(iter(dm.val_dataloader()))
    model = tiny_model(gt_pruning=True, gt_band=1).eval()
    calls = []
    real = model.net.forward
    model.net.forward = lambda *a, **kw: calls.append(kw) or real(*a, **kw)
    with torch.no_grad():
        model.validation_step(batch, 0)
    assert calls and calls[0]["gt_pruning"] is False and calls[0]["gts"] is None


def test_bad_band():
    with pytest.raises(ValueError, match="band"):
        GTGuidedPruning(band=-1)
