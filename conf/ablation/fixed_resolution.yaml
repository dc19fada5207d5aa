# @package _global_
# Ablation: data.res from the first step, without the progressive-resolution curriculum.
callbacks:
  progressive_resolution: null
