# @package _global_
# The shipped CPU demo generator (src/topomesh/generation/weights/generator.pt): 4 procedural families
# (320 shapes each, hash splits 75 / 5 / 20 %; 80 each gave a held-out 1-NNA 0.044 worse) at res 32
# (the shipped CPU Topo-VAE trained there first, then at 64^3, then its decoder alone at 128^3, which
# kept the latents; 8^3 latents) encoded by the shipped Topo-VAE, the small two-stage generator, 12,000
# steps on one CPU core (49 minutes); the test samples every family
# against its held-out shapes. The lead's GPU run on the full corpus is experiment=generator_corpus.
#   python train.py experiment=generator_procedural
defaults:
  - /generator: small
  - override /model: latent_flow
  - override /data: latents
  - override /data@data.meshes: corpus
  - override /encoder: null
  - override /latent: null
  - override /decoder: null
  - override /loss: null
  - override /trainer: cpu
  - override /logger: csv

task_name: generator_procedural
torch_threads: 1
optimized_metric: val/loss

data:
  batch_size: 16
  eval_batch_size: 16
  meshes:
    res: 32
    source:
      val_fraction: 0.05
      test_fraction: 0.2
      sources:
        cad:
          source:
            num_shapes: 1280
            kinds: [box, cylinder, tube, bracket]
        pybullet: null
        shared: null

model:
  optimizer:
    lr: 1.0e-3
  scheduler:
    _target_: torch.optim.lr_scheduler.CosineAnnealingLR
    _partial_: true
    T_max: ${trainer.max_steps}
    eta_min: 1.0e-5

trainer:
  max_steps: 12000
  check_val_every_n_epoch: 20
  log_every_n_steps: 20
  gradient_clip_val: 1.0

callbacks:
  teacher_forcing: null
  gt_guided_pruning: null
  model_checkpoint:
    every_n_train_steps: 500
    save_top_k: 0
