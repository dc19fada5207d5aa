# @package _global_
# The generator of the shipped corpus Topo-VAE (GPU): every item of the training corpus (procedural
# CAD families + pybullet objects; the shared meshes held out) encoded once by the VAE at 32^3 and
# 64^3 (8^3 and 16^3 latents for a VAE that downsamples twice), the base generator (~9M parameters,
# 18 MB in float16), the progressive curriculum 32 -> 64, classifier-free guidance over the 39
# families + "pybullet". The test samples every family against its held-out shapes (15 % of the
# corpus by hash; the generator never sees them) and writes <run>/test/generation/report.md.
# Resumable in time-limited jobs (scripts/gpu/train_generator.sh).
#   python train.py experiment=generator_corpus data.vae=<the VAE weights; null: the shipped one>
defaults:
  - /generator: base
  - override /model: latent_flow
  - override /data: latents
  - override /data@data.meshes: corpus
  - override /encoder: null
  - override /latent: null
  - override /decoder: null
  - override /loss: null
  - override /trainer: gpu
  - override /logger: csv

task_name: generator_corpus
optimized_metric: val/loss

data:
  device: cuda
  batch_size: 64
  eval_batch_size: 64
  encode_batch_size: 16
  meshes:
    res: 64
    samples: 8192        # as experiment=corpus_vae: the corpus' prepared cache is shared with the VAE's run
    eval_points: 4096
    prepare_workers: 8
    source:
      test_fraction: 0.15

model:
  optimizer:
    lr: 2.0e-4
  scheduler:
    _target_: torch.optim.lr_scheduler.CosineAnnealingLR
    _partial_: true
    T_max: ${trainer.max_steps}
    eta_min: 1.0e-5
  decode_batch_size: 32

trainer:
  max_steps: 12000
  check_val_every_n_epoch: 5
  log_every_n_steps: 20
  precision: bf16-mixed

callbacks:
  teacher_forcing: null
  gt_guided_pruning: null
  progressive_resolution:
    _target_: topomesh.callbacks.progressive_resolution.ProgressiveResolution
    stages: [[0, 32], [3000, 64]]
  model_checkpoint:
    every_n_train_steps: 500
    save_top_k: 0
