# @package _global_
# The shipped Topo-VAE: the default model trained on the corpus (procedural CAD families + pybullet
# objects; the shared meshes held out) with the progressive curriculum 32 -> 64 on one GPU, sized for
# about ten GPU minutes (add [3000, 128] to the stages and raise max_steps where more time is had).
# Resumable: rerun with hydra.run.dir=<run> ckpt_path=last (scripts/gpu/train_corpus.sh does).
#   python train.py experiment=corpus_vae trainer=gpu remesher.device=cuda
defaults:
  - override /data: corpus
  - override /callbacks: curriculum
  - override /logger: csv

task_name: corpus_vae
test: false          # held-out evaluation is its own step (eval.py / scripts/collect_heldout.py)

data:
  res: 32
  batch_size: 8
  samples: 8192       # surface samples per item (encoder input; evaluation draws eval_points of them)
  eval_points: 4096
  prepare_workers: 8
  num_workers: 6       # loader processes decode items beside the training step
  pin_memory: true
  source:
    sources:  # besides the default corpus' turned parts: parts with their flat faces on the axis planes, as
      cad_aligned:  # most real CAD files lie, and thin plates (docs/results.md, "Flat faces on the axis planes")
        weight: 1.0
        source:
          _target_: topomesh.data.sources.ProceduralSource
          num_shapes: 1000
          seed: 11
          kinds: null
          rotation: 0.0
          quarter_turns: true
      cad_flat_aligned:
        weight: 1.0
        source:
          _target_: topomesh.data.sources.ProceduralSource
          num_shapes: 500
          seed: 12
          kinds: null
          flat: [0.02, 0.15]
          rotation: 0.0
          quarter_turns: true

model:
  optimizer:
    lr: 5.0e-4
  scheduler:
    _target_: torch.optim.lr_scheduler.CosineAnnealingLR
    _partial_: true
    T_max: ${trainer.max_steps}
    eta_min: 2.0e-5
  metrics:
    points: 20000
    sharp_points: 4096
  num_renders: 2

trainer:
  max_steps: 3000
  check_val_every_n_epoch: 1
  limit_val_batches: 16
  log_every_n_steps: 20

callbacks:
  teacher_forcing:       # GT topology early, the model's own later (TopoMesh §3.3)
    schedule: linear
    start: 1.0
    end: 0.2
    decay_start: 300
    decay_steps: ${trainer.max_steps}
  progressive_resolution:
    stages: [[0, 32], [500, 64]]
  model_checkpoint:
    every_n_train_steps: 100
    save_top_k: 0
