# @package _global_
# A new structure stage for a trained 64^3 generator: its stage 2 (the sparse DiT) is kept frozen and
# only stage 1 trains, with full-resolution 3^3 convolutions after its patch transformer
# (model.structure.conv_blocks; structure.py says why). Stage 2 alone, on the training shapes' own voxel
# sets, scores about as well as the VAE's reconstructions (model.test_stage2=true), so the samples' gap
# is stage 1's: its samples are shells with gaps in their walls. init_weights: the generator to improve
# (a 64^3 generator file or LatentFlowModule checkpoint; the new modules start at zero, the flow as before).
#   python train.py experiment=generator_procedural_64_structure init_weights=RUN/checkpoints/last.ckpt
defaults:
  - generator_procedural_64

task_name: generator_procedural_64_structure
init_weights: ???
init_new: [structure.refine]

model:
  trained_stages: [structure]
  test_stage2: true
  structure:
    conv_blocks: 2
    conv_channels: 32
  optimizer:
    lr: 3.0e-4

trainer:
  max_steps: 3000
