# @package _global_
# The shipped CPU Topo-VAE with its decoder frozen and its encoder and latent head fine-tuned on the corpus
# plus the axis-aligned parts of corpus_vae_cpu_128_aligned (400 as built, 200 thin plates, each turned by
# random quarter turns). The decoder-only fine-tune on that data closed only a fifth of the gap between
# flat faces on the axis planes and turned ones, and GT-guided pruning closes only part of it: the latent
# misplaces such a face, so the encoder has to learn the pose. The decoder stays as shipped, so the
# generators, which sample latents and decode them, produce the same meshes.
#   python scripts/prepare_corpus.py --res 128 64 32 --experiment corpus_vae_cpu_aligned_encoder   # optional
#   python train.py experiment=corpus_vae_cpu_aligned_encoder
# 400 steps took 18 min on two threads and are the shipped topovae.pt (stage 4): held-out F1 at 128^3 on
# the shared meshes 0.701 -> 0.745, on all 65 held-out items 0.837 -> 0.855 (docs/results.md).
defaults:
  - corpus_vae_cpu_128_aligned

task_name: corpus_vae_cpu_aligned_encoder

data:
  res: 64

model:
  frozen: [decoder]

trainer:
  max_steps: 400

callbacks:
  progressive_resolution:  # 64^3 teaches the encoder most cheaply, but it needs the other grids too: at
    stages: [[0, 64]]      # 64^3 alone it forgets 128^3 (stage 5, docs/results.md); every 4th step at
                           # 128^3 and 32^3 in turn
    replay: [128, 32]
    replay_every: 4
