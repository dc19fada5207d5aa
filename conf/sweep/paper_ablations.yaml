# @package _global_
# The paper's five ablations in one multirun, each a one-factor change of the reference (conf/ablation/):
#   python train.py +sweep=paper_ablations experiment=ablation_cpu
# scripts/ablations.sh runs it, scores every run against one L-inf ground truth with eval.py and
# tabulates the scores with scripts/collect_sweep.py.
task_name: paper_ablations
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      +ablation: default,coupled_decoder,render_loss,no_teacher_forcing,fixed_resolution,l2_ground_truth
