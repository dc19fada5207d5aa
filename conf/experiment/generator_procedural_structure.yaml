# @package _global_
# The shipped 32^3 generator's last run: 3,000 more steps of its structure stage alone (stage 1; the
# sparse DiT frozen, model.trained_stages), from the 12,000-step generator of experiment=generator_procedural
# (init_weights). Held-out mean 1-NNA 0.789 -> 0.755, COV 0.43 -> 0.45 (docs/results.md); the same
# run with the 64^3 stage's convolution refinement (model.structure.conv_blocks=2,
# init_new=[structure.refine]) scored the same (0.753), so the shipped file has none. 6 minutes on one
# CPU core, then the test.
#   python train.py experiment=generator_procedural_structure init_weights=<the 12,000-step generator>
defaults:
  - generator_procedural

task_name: generator_procedural_structure
init_weights: shipped

model:
  trained_stages: [structure]
  optimizer:
    lr: 3.0e-4

trainer:
  max_steps: 3000
