# @package _global_
# The CPU fallback's 64^3 stage (no GPU to be had): the shipped CPU Topo-VAE (800 steps at 32^3 on the
# L-inf envelope) fine-tuned on the true-surface ground truth (issue 17's default) of the same
# 1,000-item corpus at a fixed 64^3, the resolution it decodes at by default. About 3.2 s a step at
# batch 8 on two quiet CPU threads; 1,000 steps took 65 min (with validation) and are the shipped
# topovae.pt until the 128^3 stage (held-out F1 at 64^3 0.552 -> 0.776; docs/results.md). A new run
# (resumable with hydra.run.dir=<run> ckpt_path=last):
#   python scripts/prepare_corpus.py --res 64 --experiment corpus_vae_cpu_64   # optional, 2 workers
#   python train.py experiment=corpus_vae_cpu_64
# init_weights=shipped reads the file shipped now (the 128^3 stage's result); the 800-step start is
#   git show 688b686:src/topomesh/pretrained/weights/topovae.pt > start.pt   (then init_weights=start.pt)
defaults:
  - corpus_vae_cpu_finetune

task_name: corpus_vae_cpu_64

data:
  res: 64

trainer:
  max_steps: 1000
  check_val_every_n_epoch: 3
  limit_val_batches: 4
