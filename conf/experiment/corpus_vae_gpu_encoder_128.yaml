# @package _global_
# Stage 6 of the shipped Topo-VAE (docs/results.md, "Stage 6"): the encoder and latent head fine-tuned at
# 128^3 on one GPU from stage 5's weights, the decoder frozen (so the shipped generators decode as
# before), every 4th step at 64^3, with the encoder reading as many surface samples as at inference
# (data.samples_res: 32, as the shipped file carries: 131,072 at 128^3, 32,768 at 64^3; stages 2 to 5
# trained on 8,192 at every grid). On a third of the corpus (the same ids and hash splits), since
# preparing 128^3 costs GPU minutes. On an H200: 1.0-1.2 steps/s; the shipped file is step 700 of this
# run (stopped by its time limit at 11.5 minutes; the cosine had not ended).
#   EXPERIMENT=corpus_vae_gpu_encoder_128 bash scripts/gpu/train_corpus.sh RUN 00:00:11:30 "128 64" init_weights=STAGE5.pt
# (init_weights: shipped, i.e. stage 6 itself, unless given; stage 5 is git show 5cbb41d:src/topomesh/pretrained/weights/topovae.pt)
defaults:
  - corpus_vae_gpu_full_128

task_name: corpus_vae_gpu_encoder_128

data:
  samples_res: 32
  num_workers: 10
  source:
    sources:
      shared: null
      cad:
        source:
          num_shapes: 200
      cad_aligned:
        source:
          num_shapes: 200
      cad_flat_aligned:
        source:
          num_shapes: 100
      pybullet:
        source:
          limit: 100

model:
  frozen: [decoder]
  optimizer:
    lr: 1.5e-4

trainer:
  max_steps: 2500

callbacks:
  progressive_resolution:
    replay: [64]
    replay_every: 4
  model_checkpoint:
    every_n_train_steps: 100
