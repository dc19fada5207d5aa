# @package model
# A tiny generator for CPU runs (seconds): both stages 32 wide, 2 blocks (~60k parameters)
structure:            # stage 1: DiT over p^3 patches of the dense latent occupancy
  channels: 32
  depth: 2
  num_heads: 2
  patch_size: 2
  mlp_ratio: 2.0
  pos_freqs: 4
  conv_blocks: 0       # full-resolution 3^3 conv refinement blocks after the transformer (ConvRefine)
  conv_channels: 32
dit:                  # stage 2: sparse DiT over the occupied latent voxels
  channels: 32
  depth: 2
  num_heads: 2
  window_size: 256    # voxels per attention window (>= a shape's voxel count: full attention)
  mlp_ratio: 2.0
  pos_freqs: 4
  conv_blocks: 0       # residual sparse 3^3 conv blocks before / after the transformer
