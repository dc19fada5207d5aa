# @package model
# The shipped CPU demo generator: both stages 64 wide, 3 blocks (~0.4M parameters, ~1.7 MB in float32)
structure:
  channels: 64
  depth: 3
  num_heads: 4
  patch_size: 2
  mlp_ratio: 4.0
  pos_freqs: 6
dit:
  channels: 64
  depth: 3
  num_heads: 4
  window_size: 256     # windowed on CPU (full attention over ~1,000 voxels is 3x slower here)
  mlp_ratio: 4.0
  pos_freqs: 6
