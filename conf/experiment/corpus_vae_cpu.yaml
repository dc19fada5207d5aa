# @package _global_
# The CPU fallback of experiment=corpus_vae (no GPU to be had): the same model on a 1,000-item corpus
# (800 CAD parts + 200 pybullet objects; the shared meshes held out) with the curriculum 32 -> 64.
#   python train.py experiment=corpus_vae_cpu
defaults:
  - corpus_vae
  - override /trainer: cpu

task_name: corpus_vae_cpu
torch_threads: 2

data:
  num_workers: 0
  pin_memory: false
  prepare_workers: 1
  source:
    sources:
      cad:
        source:
          num_shapes: 800
      pybullet:
        source:
          limit: 200
      cad_aligned: null       # the corpus the shipped CPU model trained on (no axis-aligned parts)
      cad_flat_aligned: null

trainer:
  max_steps: 2600
  limit_val_batches: 8

callbacks:
  progressive_resolution:
    stages: [[0, 32], [1800, 64]]
