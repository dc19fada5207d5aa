# @package _global_
# The paper's ablations on held-out shapes at one small, equal budget that a 2-core CPU affords (issue 18):
# the default model on a 260-item corpus (200 CAD parts + 60 pybullet objects; the shared meshes held
# out), 16^3 -> 32^3, 1,200 steps at batch 4 (about 5 minutes a variant on one core). Each variant is
# one file of conf/ablation/; the sweep is
#   python train.py +sweep=paper_ablations experiment=ablation_cpu
# and scripts/ablations.sh runs it, scores every run on the same L-inf ground truth and tabulates it.
defaults:
  - corpus_vae
  - override /trainer: cpu

task_name: ablation_cpu
torch_threads: 1
test: false            # scored by eval.py against one common ground truth (scripts/ablations.sh)

data:
  batch_size: 4
  samples: 4096
  eval_points: 2048
  num_workers: 0
  pin_memory: false
  prepare_workers: 1
  source:
    sources:
      cad:
        source:
          num_shapes: 200
      pybullet:
        source:
          limit: 60

model:
  metrics:
    points: 10000
    sharp_points: 2048
  num_renders: 0

trainer:
  max_steps: 1200
  check_val_every_n_epoch: 1000   # no validation: the budget goes to training, the scores to eval.py
  limit_val_batches: 0
  log_every_n_steps: 10

callbacks:
  teacher_forcing:
    decay_start: 200
  progressive_resolution:
    stages: [[0, 16], [400, 32]]
  model_checkpoint:
    every_n_train_steps: 200
