# @package _global_
# Stage 4's recipe (corpus_vae_cpu_aligned_encoder: the decoder frozen, the encoder and latent head
# fine-tuned on the corpus plus the axis-aligned parts) on one GPU, from the shipped weights, for about
# fifteen times its steps. Only 64^3 is read (the encoder has no resolution of its own, and preparing
# a second resolution would cost the GPU minutes that train), so there is no replay.
#   bash scripts/gpu/train_corpus.sh RUN 00:00:08:00 "64" ... with EXPERIMENT=corpus_vae_gpu_aligned_encoder
defaults:
  - corpus_vae_cpu_aligned_encoder
  - override /trainer: gpu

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
