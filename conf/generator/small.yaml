# @package model
# The shipped CPU demo generator: both stages 64 wide, 3 blocks (514k parameters, 2.1 MB in float32)
structure:
  channels: 64
  depth: 3
  num_heads: 4
  patch_size: 2
  mlp_ratio: 4.0
  pos_freqs: 6
  conv_blocks: 0       # full-resolution 3^3 conv refinement blocks after the transformer (ConvRefine)
  conv_channels: 32
dit:
  channels: 64
  depth: 3
  num_heads: 4
  window_size: 256     # full attention for 32^3 shapes (~200 latent voxels); windows for 64^3 ones (~800)
  mlp_ratio: 4.0
  pos_freqs: 6
  conv_blocks: 0       # residual sparse 3^3 conv blocks before / after the transformer
