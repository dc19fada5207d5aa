# @package _global_
# Ablation: depth + normal render losses instead of the mesh-level vertex / normal terms (paper Table 3).
defaults:
  - override /loss: render
