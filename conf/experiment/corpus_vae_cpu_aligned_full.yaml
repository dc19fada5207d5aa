# @package _global_
# As corpus_vae_cpu_aligned_encoder, with nothing frozen: encoder, latent head and decoder all learn the
# axis-aligned parts. The latent space moves, so the shipped generators do not fit the result.
#   python train.py experiment=corpus_vae_cpu_aligned_full
# Measured at step 300 (stopped for time), not shipped: no better than the encoder-only run at 64^3
# (shared meshes as they lie 0.674 vs 0.690, procedural parts as built 0.702 vs 0.692; docs/results.md).
defaults:
  - corpus_vae_cpu_aligned_encoder

task_name: corpus_vae_cpu_aligned_full

model:
  frozen: []
