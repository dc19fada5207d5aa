# @package _global_
# The CPU demo generator's 64^3 stage: the shipped generator (experiment=generator_procedural, 8^3
# latents of 32^3 inputs) fine-tuned on the same 4 procedural families encoded at 64^3 (16^3 latents;
# the shipped Topo-VAE's encoder trained at 64^3). The progressive curriculum 32 -> 64 in two runs, as
# the VAE's stages: this run starts from the 32^3 generator's weights (init_weights; the latent
# statistics are the 64^3 data's). About 1 s a step on one CPU core; the test samples every family at
# 64^3 against its held-out shapes. docs/results.md measured it both ways: from the earlier shipped
# generator on 80 shapes a family (data.meshes.source.sources.cad.source.num_shapes=320) and, as
# configured, on 320 a family (6,000 steps: trainer.max_steps=6000); neither is shipped.
#   python train.py experiment=generator_procedural_64
defaults:
  - generator_procedural

task_name: generator_procedural_64
init_weights: shipped   # the shipped generator.pt; or a generator file / LatentFlowModule checkpoint

data:
  meshes:
    res: 64

model:
  optimizer:
    lr: 3.0e-4

trainer:
  max_steps: 3000
