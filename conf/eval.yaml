# @package _global_
# Evaluation: python eval.py ckpt_path=<run>/checkpoints/last.ckpt [experiment=<the run's experiment>]
# The model, data and remesher settings are read from the training run's config.yaml next to the
# checkpoint when it exists (override any of them on the command line; data=<option> replaces the
# run's data source); otherwise from these defaults. The same groups as train.yaml compose here, so
# every training experiment evaluates with the same overrides; eval runs none of the callbacks.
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
  - logger: csv
  - experiment: null

task_name: eval
seed: 0
torch_threads: null
ckpt_path: ???
use_train_config: true
# also test at these resolutions: null, a list, or "trained" (the run's progressive-resolution stages)
eval_resolutions: null
# render the K worst test meshes by F1 in the report
report_worst: 4
