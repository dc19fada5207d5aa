# @package _global_
# The reference of the ablations: the paper's choices (decoupled decoder, mesh-level losses, teacher
# forcing, progressive resolution, L-inf ground truth), as the experiment composes them.
