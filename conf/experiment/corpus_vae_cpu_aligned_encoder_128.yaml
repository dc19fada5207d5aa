# @package _global_
# Stage 5's second part (the shipped topovae.pt): corpus_vae_gpu_aligned_encoder's 6,000 steps at 64^3
# alone lost F1 at 128^3, so 300 more encoder-only steps with every 2nd step at 128^3, on the CPU, at half
# stage 4's lr. 28 minutes on two threads. Held-out F1 at 128^3 on the shared meshes: stage 4 0.745, the
# GPU run 0.713, this 0.770; at 64^3: 0.690, 0.721, 0.727 (docs/results.md, "stage 5").
#   python train.py experiment=corpus_vae_cpu_aligned_encoder_128 init_weights=<GPU run>/checkpoints/last.ckpt
defaults:
  - corpus_vae_cpu_aligned_encoder

task_name: corpus_vae_cpu_aligned_encoder_128
init_weights: null   # pass the GPU run's checkpoint: init_weights=<GPU run>/checkpoints/last.ckpt

model:
  optimizer:
    lr: 1.5e-4

trainer:
  max_steps: 300

callbacks:
  progressive_resolution:
    replay: [128]
    replay_every: 2
