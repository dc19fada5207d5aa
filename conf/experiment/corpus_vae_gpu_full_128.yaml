# @package _global_
# The whole Topo-VAE (encoder, latent head and decoder) fine-tuned on one GPU from the shipped weights
# (stage 5), at 128^3 alone, on stage 5's corpus with half its turned CAD parts (400; preparing 128^3 costs
# GPU minutes: 2.7 CAD meshes/s on 14 workers for 60 items, bench/results/gpu/prepare_h100_128_256_second.json).
# Not run yet: no GPU could be started in the session that wrote it. Every earlier stage trained at
# 128^3 on the CPU froze part of the model, and stage 5 (encoder alone, 6,000 GPU steps) found the frozen
# decoder and the model's size to bound it (docs/results.md); this run trains the decoder too.
#   EXPERIMENT=corpus_vae_gpu_full_128 bash scripts/gpu/train_corpus.sh RUN 00:00:08:00 "128" \
#     data.source.sources.shared=null
# The latent space moves with the encoder, so the shipped generators keep the VAE they were trained on.
defaults:
  - corpus_vae_gpu_aligned_encoder

task_name: corpus_vae_gpu_full_128

data:
  res: 128
  source:
    sources:
      cad:
        source:
          num_shapes: 400

model:
  frozen: []
  optimizer:
    lr: 2.0e-4

trainer:
  max_steps: 5000

callbacks:
  progressive_resolution:
    stages: [[0, 128]]
    replay: null
  model_checkpoint:
    every_n_train_steps: 250
