# @package _global_
# The shipped 64^3 generator's stage 1 continued for 3,000 steps at lr 2e-4, as the "more steps" run of
# docs/results.md ("Stage 1 on the solid": mean held-out 1-NNA 0.771, not better than the shipped 0.752),
# now with an exponential moving average of the weights (callbacks.ema; decay 0.999, a horizon of about
# 1,000 steps), which validates, tests and exports the average. The same run otherwise: the effect of
# the average alone.
# Stage 2 stays frozen, so the latents must be those of the VAE it was trained on: stage 3's (topovae.pt of
# git 8fc6d03; the shipped VAE has its decoder but a later encoder, and init_weights refuses it).
#   git show 8fc6d03:src/topomesh/pretrained/weights/topovae.pt > topovae_stage3.pt
#   python train.py experiment=generator_procedural_64_solid_ema data.vae=topovae_stage3.pt
# Measured, not shipped (docs/results.md, "A moving average of the weights"): validation structure loss
# 0.0939 against 0.0953 without the average, held-out mean 1-NNA 0.766 against 0.771 (shipped: 0.752).
defaults:
  - generator_procedural_64_solid

task_name: generator_procedural_64_solid_ema

model:
  optimizer:
    lr: 2.0e-4

callbacks:
  ema:
    _target_: topomesh.callbacks.ema.EMA
    decay: 0.999
