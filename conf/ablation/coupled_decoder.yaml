# @package _global_
# Ablation: the coupled FlexiCubes decoder (SDF sign and magnitude from one head) instead of the decoupled one.
defaults:
  - override /decoder: flexi
