# @package _global_
# The CPU fallback's second stage: the shipped CPU Topo-VAE (800 steps at 32^3 on the L-inf envelope)
# fine-tuned on the true-surface ground truth (issue 17's default) of the same 1,000-item corpus at a
# fixed 32^3 (the CPU ablations found the 16^3 -> 32^3 curriculum no help at this budget). A new run:
#   python train.py experiment=corpus_vae_cpu_finetune [trainer.max_steps=...]
# Measured (docs/results.md): +0.17 held-out F1 at 32^3, -0.045 at 64^3, so not shipped; 32^3 alone
# does not carry over to 64^3: the next stage trains at 64^3.
defaults:
  - corpus_vae_cpu

task_name: corpus_vae_cpu_finetune
init_weights: shipped   # the topovae.pt shipped now; corpus_vae_cpu_64.yaml says how to start from the 800-step one

model:
  optimizer:
    lr: 3.0e-4

trainer:
  max_steps: 2400

callbacks:
  teacher_forcing:       # the shipped run stopped at ratio 0.9; continue the decay from there
    start: 0.8
    decay_start: 0
  progressive_resolution: null
