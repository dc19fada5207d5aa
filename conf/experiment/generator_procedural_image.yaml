# @package _global_
# The image-conditioning option (paper §4.4 conditions on renders; here a depth image of the shape from
# one fixed view, generation.image_cond, and a small CNN encoder trained here, since pretrained DINO
# weights cannot be downloaded): the shipped 32^3 generator fine-tuned with both stages conditioned on
# the depth image of each item's reference cloud as well as its class. The image encoder and the two
# image projections start fresh (the projections at zero, so the first step is the class-conditional
# generator); each item's image and label are dropped apart with probability 0.1 (classifier-free
# guidance over both). The latents are those of the VAE the shipped generator was trained on
# (its stage 3; git show 8fc6d03:src/topomesh/pretrained/weights/topovae.pt > stage3.pt).
#   python train.py experiment=generator_procedural_image data.vae=stage3.pt
#   python train.py experiment=generator_procedural_image data.vae=stage3.pt init_weights=<run>/generator.pt \
#     'init_new=[]' model.optimizer.lr=2e-4                  # the shipped generator_image.pt's second 3,000 steps
# scripts/image_conditioning.py scores it: each held-out shape against samples conditioned on its image
# (6,000 steps: Chamfer to the shape 0.0249 against 0.0419 class-only, retrieval top-1 13 %, chance 1.4 %;
# docs/results.md, "Image conditioning").
defaults:
  - generator_procedural

task_name: generator_procedural_image
init_weights: shipped
init_new: [image_encoder, structure.cond.image_proj, dit.cond.image_proj]

model:
  image:
    size: 32
    dim: 128
    channels: 16
  optimizer:
    lr: 3.0e-4
  test_baseline: false

trainer:
  max_steps: 3000
