# @package _global_
# Stage 1 on the solid instead of the shell, for the shipped 64^3 generator (model.structure_target=solid).
# The latent voxels are a thin shell, and a sampled shell leaks wherever a wall has a gap (the shell-target
# 64^3 file: 14 % of box samples and 44 % of cylinder samples closed, against all of the data). The
# solid (the shell with its cavity filled, structure.fill_enclosed) is a blob without thin walls; a
# sampled solid's boundary layer (structure.solid_shell) is closed by construction and holds 99-100 % of
# the data's shells. Stage 2 (the sparse DiT) stays frozen; stage 1 fine-tunes from the shell model.
#   python train.py experiment=generator_procedural_64_solid [init_weights=<a 64^3 generator>]
# The shipped generator64.pt is now this run's result, so the default init_weights continues it; the
# measured run (docs/results.md, "Stage 1 on the solid") started from the shell-target file of git 4f6c771.
defaults:
  - generator_procedural_64_structure

task_name: generator_procedural_64_solid
init_weights: shipped64   # the shipped generator64.pt (shipped<res>: the file shipped for res³)
init_new: []

model:
  structure_target: solid
  test_stage2: false
  optimizer:
    lr: 3.0e-4

trainer:
  max_steps: 3000
