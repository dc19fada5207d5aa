# @package _global_
# A larger structure stage (stage 1) for the shipped 64^3 generator, trained from scratch on one GPU. The
# CPU runs levelled off (3,000 more solid-target steps of the 3-block, 64-wide stage 1 did not lower
# 1-NNA; docs/results.md, "Stage 1 on the solid"), so this one is 6 blocks, 128 wide, with the 3^3
# convolution refinement, at batch 64. Stage 2 (the sparse DiT) is the shipped one, frozen: it was
# trained on the latents of the VAE of stage 3 (the shipped VAE's decoder, its earlier encoder), so
# data.vae names that VAE, whose latent statistics the DiT was trained with. Whatever encodes the
# latents, the voxel sets stage 1 learns are the data's own.
#   EXPERIMENT=generator_procedural_64_solid_gpu bash scripts/gpu/train_generator.sh RUN 00:00:09:00 \
#     data.vae=<the stage-3 Topo-VAE: git show 8fc6d03:src/topomesh/pretrained/weights/topovae.pt>
# Measured, not shipped (one H200, 8,000 steps in 7.5 minutes; docs/results.md, "A larger stage 1 on one
# GPU"): held-out mean 1-NNA 0.859 against the shipped 0.752, validation structure loss 0.124 against
# 0.0985 and still falling. From scratch it learns more slowly than the small stage 1 from its shell start.
defaults:
  - generator_procedural_64_solid
  - override /trainer: default   # accelerator auto: train_generator.sh passes trainer=gpu

task_name: generator_procedural_64_solid_gpu
torch_threads: null
init_weights: shipped64
init_new: [structure]   # all of stage 1 starts fresh (another size); stage 2 loads

data:
  batch_size: 64
  eval_batch_size: 64
  encode_batch_size: 16
  num_workers: 4
  meshes:
    prepare_workers: 12

model:
  structure:
    channels: 128
    depth: 6
    num_heads: 4
    conv_blocks: 2
    conv_channels: 32
  optimizer:
    lr: 3.0e-4
  decode_batch_size: 32

trainer:
  max_steps: 8000
  check_val_every_n_epoch: 40
  precision: bf16-mixed

callbacks:
  model_checkpoint:
    every_n_train_steps: 500
