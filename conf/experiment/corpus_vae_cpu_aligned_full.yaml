# @package _global_
# As corpus_vae_cpu_aligned_encoder, with nothing frozen: encoder, latent head and decoder all learn the
# axis-aligned parts. The latent space moves, so the shipped generators do not fit the result.
#   python train.py experiment=corpus_vae_cpu_aligned_full
defaults:
  - corpus_vae_cpu_aligned_encoder

task_name: corpus_vae_cpu_aligned_full

model:
  frozen: []
