# @package _global_
# Stage 4's recipe (corpus_vae_cpu_aligned_encoder: the decoder frozen, the encoder and latent head
# fine-tuned on the corpus plus the axis-aligned parts) on one GPU, from the shipped weights, for 15
# times its steps, at 64^3 only (preparing a second resolution costs GPU minutes that train).
#   EXPERIMENT=corpus_vae_gpu_aligned_encoder bash scripts/gpu/train_corpus.sh RUN 00:00:09:00 "64" \
#     data.source.sources.shared=null
# Measured (one H200, 6,000 steps in 12 GPU minutes, 8.9 steps/s; docs/results.md, "stage 5"): held-out
# F1 at 64^3 gains (shared meshes 0.690 -> 0.721) but at 128^3 falls (0.745 -> 0.713). The encoder does
# depend on the resolution after all: without 128^3 steps it forgets that grid. Add 128 to the prepared
# resolutions and replay it (callbacks.progressive_resolution.replay=[128] replay_every=2), as the
# shipped stage 5 did in its CPU continuation.
defaults:
  - corpus_vae_cpu_aligned_encoder
  - override /trainer: default   # accelerator auto: train_corpus.sh passes trainer=gpu

task_name: corpus_vae_gpu_aligned_encoder
torch_threads: null

data:
  num_workers: 6
  pin_memory: true
  prepare_workers: 12

model:
  num_renders: 0

trainer:             # no validation: held-out evaluation is eval.py's, afterwards on any machine
  max_steps: 6000
  limit_val_batches: 0

callbacks:
  progressive_resolution:
    stages: [[0, 64]]
    replay: null
  model_checkpoint:
    every_n_train_steps: 250
