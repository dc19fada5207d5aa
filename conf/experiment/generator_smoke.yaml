# @package _global_
# Seconds-long CPU run of the latent generator: 4 procedural shapes at res 32 encoded by the shipped
# Topo-VAE (8^3 latents), a tiny two-stage generator, 30 steps; the test samples, decodes and scores.
#   python train.py experiment=generator_smoke
defaults:
  - /generator: tiny
  - override /model: latent_flow
  - override /data: latents
  - override /encoder: null
  - override /latent: null
  - override /decoder: null
  - override /loss: null
  - override /trainer: cpu
  - override /logger: csv

task_name: generator_smoke
torch_threads: 1
optimized_metric: val/loss

data:
  batch_size: 4
  eval_batch_size: 4
  repeat: 8
  ref_points: 512
  limit: 4
  meshes:
    res: 32
    holdout: false
    num_val: 2
    num_test: 4   # every item (2 per class): the test scores each class against 2 references
    source:
      kinds: [box, tube]

model:
  optimizer:
    lr: 2.0e-3
  sample_steps: 4
  test_points: 512
  render_size: 48

trainer:
  max_steps: 30
  check_val_every_n_epoch: 2
  log_every_n_steps: 1

callbacks:
  teacher_forcing: null       # the VAE's curriculum switches: nothing to switch here
  gt_guided_pruning: null
  model_checkpoint:
    every_n_train_steps: 10
