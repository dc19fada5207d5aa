"""TeacherForcing: the schedule sets the module's ratio at every step, and the GT topology reaches the loss."""

from __future__ import annotations

import pytest

from tests.callbacks.common import StepRecorder, datamodule, tiny_model, trainer
from topomesh.callbacks import TeacherForcing


def test_schedules():
    lin = TeacherForcing("linear", start=1.0, end=0.0, decay_start=2, decay_steps=4)
    assert [lin.ratio(s) for s in range(8)] == [1.0, 1.0, 1.0, 0.75, 0.5, 0.25, 0.0, 0.0]
    assert TeacherForcing("always").ratio(10**6) == 1.0 and TeacherForcing("off").ratio(0) == 0.0
    with pytest.raises(ValueError, match="schedule"):
        TeacherForcing("sometimes")
    with pytest.raises(ValueError, match="end"):
        TeacherForcing("linear", end=1.5)


def test_linear_decay_drives_the_module_ratio(tmp_path, cache_dir):
    tf = TeacherForcing("linear", start=1.0, end=0.0, decay_steps=4)
    rec = StepRecorder(lambda t, m, b: m.teacher_forcing_ratio)
    model = tiny_model()
    trainer(tmp_path, [tf, rec], max_steps=6).fit(model, datamodule=datamodule(cache_dir))
    assert rec.seen == {0: 1.0, 1: 0.75, 2: 0.5, 3: 0.25, 4: 0.0, 5: 0.0}
    assert model.teacher_forcing_ratio == 0.0


def _quad_keys_in_loss(tmp_path, cache_dir, schedule):
    """(predicted quad keys, GT quad keys) of the meshes the loss compared at the first step."""
    model = tiny_model()
    seen = []
    real = model.loss.forward

    def spy(decoded, gts, *a, **kw):
        seen.append((decoded.shapes[0].mesh.topology.quad_keys.sort().values,
                     gts[0].to_mesh().topology.quad_keys.sort().values))
        return real(decoded, gts, *a, **kw)

    model.loss.forward = spy
    trainer(tmp_path, [TeacherForcing(schedule)], max_steps=1).fit(model, datamodule=datamodule(cache_dir))
    return seen[0]


def test_teacher_forcing_changes_the_faces_used_in_the_loss(tmp_path, cache_dir):
    pred_on, gt = _quad_keys_in_loss(tmp_path / "on", cache_dir, "always")
    pred_off, gt_off = _quad_keys_in_loss(tmp_path / "off", cache_dir, "off")
    assert gt.numel() > 0 and bool((gt == gt_off).all())
    # under teacher forcing the predicted mesh has exactly the GT's quads; the untrained model's own differ
    assert pred_on.shape == gt.shape and bool((pred_on == gt).all())
    assert pred_off.shape != gt.shape or not bool((pred_off == gt).all())
