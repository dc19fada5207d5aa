# @package model
# The GPU generator: ~9M parameters (18 MB in float16, within the 20 MB a shipped file may take).
# Stage 1 attends over (R/2)^3 = 512 patch tokens of a 16^3 latent grid (a 64^3 VAE); stage 2 over
# windows of 1024 voxels, full attention for the shapes of a 64^3 VAE (~300-1500 latent voxels).
structure:
  channels: 128
  depth: 6
  num_heads: 4
  patch_size: 2
  mlp_ratio: 4.0
  pos_freqs: 6
  conv_blocks: 0       # full-resolution 3^3 conv refinement blocks after the transformer (ConvRefine)
  conv_channels: 32
dit:
  channels: 256
  depth: 6
  num_heads: 8
  window_size: 1024
  mlp_ratio: 4.0
  pos_freqs: 8
  conv_blocks: 0       # residual sparse 3^3 conv blocks before / after the transformer
