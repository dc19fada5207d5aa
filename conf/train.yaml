# @package _global_
# Training entry point: python train.py [group=option ...] [key=value ...]
# The order of the defaults sets the override order (later wins); experiment comes last.
defaults:
  - _self_
  - paths: default
  - hydra: default
  - data: procedural
  - remesher: linf
  - model: topo_vae
  - encoder: voxel_point
  - latent: gaussian
  - decoder: flexi_decoupled
  - loss: default
  - callbacks: default
  - trainer: default
  - logger: wandb
  - experiment: null
  - debug: null

task_name: train
seed: 0
# torch intra-op threads (null: torch's default); 1 is much faster on small or shared CPUs
torch_threads: null
# fit, then test the final weights and write the evaluation report (test/report/report.md)
train: true
test: true
# resume: a checkpoint file, or "last" (the last.ckpt of this run's checkpoint folder; pair it with
# hydra.run.dir=<the interrupted run's folder>)
ckpt_path: null
init_weights: null   # start the network from a weights file, a run's checkpoint, "shipped" or (generators) "shipped64" (fine-tuning; a new run)
init_new: []         # generators: modules kept fresh, not loaded from init_weights (e.g. [structure.refine], [structure])
# multi-resolution test after the final one: null, a list (e.g. [32, 64, 128]) or "trained" (every stage
# of callbacks.progressive_resolution); metrics test_res<r>/*, meshes under <run>/test_res<r>
eval_resolutions: null
# what a sweep optimises (returned by main)
optimized_metric: val/cd
