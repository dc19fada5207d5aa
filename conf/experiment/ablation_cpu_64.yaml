# @package _global_
# The paper's ablations at 64^3 (issue 18): ablation_cpu's corpus, model and step budget (1,200 steps at
# batch 4), with the curriculum 32^3 -> 64^3 (step 400) and the samples grown with the surface
# (data.samples_res 32: 4,096 at 32^3, 16,384 at 64^3), so that every surface voxel of a 64^3 item gets
# a latent voxel. About 30 minutes a variant on one core (fixed_resolution 40: 1.85 s a step at 64^3).
#   bash scripts/ablations.sh outputs/ablations64 ablation_cpu_64 64
defaults:
  - ablation_cpu

task_name: ablation_cpu_64

data:
  res: 64
  samples_res: 32

callbacks:
  progressive_resolution:
    stages: [[0, 32], [400, 64]]
