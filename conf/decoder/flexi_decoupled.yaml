# @package model.decoder
# The paper's decoder: topology from occupancy o, geometry from magnitude u (DMC + FlexiCubes)
_target_: topomesh.models.decoder.flexi_decoupled.FlexiDecoupledDecoder
latent_channels: ${model.latent.latent_channels}
channels: [128, 64, 32]   # width at the latent res, then after each x2 upsampling (one per encoder downsampling)
depth: 2
num_heads: 4
window_size: 64
delta_bound: 0.45
keep_logit: 0.0    # at inference, keep a child voxel whose keep logit exceeds this (lower keeps more)
