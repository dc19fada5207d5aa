# @package model.decoder
# Coupled baseline (TRELLIS / SparseFlex): one signed field s sets topology and geometry
_target_: topomesh.models.decoder.flexi.FlexiDecoder
latent_channels: ${model.latent.latent_channels}
channels: [128, 64, 32]
depth: 2
num_heads: 4
window_size: 64
delta_bound: 0.45
keep_logit: 0.0    # at inference, keep a child voxel whose keep logit exceeds this (lower keeps more)
