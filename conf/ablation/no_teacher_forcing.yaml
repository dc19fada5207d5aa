# @package _global_
# Ablation: the mesh losses on the model's own topology from the first step (no GT topology, §3.3).
callbacks:
  teacher_forcing:
    schedule: "off"
