# @package _global_
# The whole Topo-VAE (encoder, latent head and decoder) fine-tuned on one GPU from the shipped weights
# (stage 5), at 128^3 alone, on stage 5's corpus with half its turned CAD parts (400; preparing 128^3 costs
# GPU minutes: 4.9-8.5 meshes/s per source on 15 workers of an H200 for 600 items,
# docs/heldout/gpu_full128/prepare_h200_128.json).
# Every earlier stage trained at 128^3 on the CPU froze part of the model, and stage 5 (encoder alone,
# 6,000 GPU steps) found the frozen decoder and the model's size to bound it; this run trains the decoder
# too. Measured on a third of the corpus for 2,000 steps (docs/results.md, "Correction: the whole-model
# run, scored at the shipped sample density"; not shipped): scored as the shipped file is
# (eval.py ... data.samples_res=32), shared-mesh F1 / F1-Sharp / ANC at 128^3 0.770 / 0.862 / 0.928 ->
# 0.779 / 0.862 / 0.924, the 65 held-out items 0.879 / 0.935 / 0.954 -> 0.886 / 0.939 / 0.955.
# Training reads 8,192 samples at every grid (data.samples_res unset), as stages 2 to 5 did.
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
