# @package _global_
# Ablation: training data remeshed with the L2 distance (rounded edges) instead of L-inf; evaluation
# still scores against the L-inf ground truth (eval.py remesher=linf in scripts/ablations.sh).
defaults:
  - override /remesher: l2
