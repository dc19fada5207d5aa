# @package _global_
# Single-shape overfit (paper Table 3): one real CAD mesh, the default model, one GPU.
#   python train.py experiment=overfit                                  # featuretype.stl at 128, mesh-level loss
#   python train.py experiment=overfit loss=render                      # the render-loss ablation
#   python train.py experiment=overfit data.source.include=[fandisk.obj] data.res=64
# Metrics compare the decoded mesh with the GT DMC mesh at the same resolution (the paper's
# "corresponding ground truth"). On a 2-core CPU use data.res=32 trainer.max_steps=600.
defaults:
  - override /data: mesh_folder
  - override /logger: csv

task_name: overfit

data:
  source:
    root: ${paths.meshes_dir}
    include: [featuretype.stl]
  res: 128
  holdout: false
  num_val: 1
  num_test: 1
  batch_size: 1
  repeat: 250          # one epoch = 250 steps on the one shape
  samples: 65536
  eval_points: 8192

model:
  optimizer:
    lr: 1.0e-3
  scheduler:
    _target_: torch.optim.lr_scheduler.CosineAnnealingLR
    _partial_: true
    T_max: ${trainer.max_steps}
    eta_min: 1.0e-5
  metrics:
    points: 100000
    sharp_points: 16384
  num_renders: 1
  render_size: 384

trainer:
  max_steps: 3000
  check_val_every_n_epoch: 4
  log_every_n_steps: 10

callbacks:
  model_checkpoint:
    every_n_train_steps: 1000
