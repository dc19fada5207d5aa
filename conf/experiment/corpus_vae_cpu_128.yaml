# @package _global_
# The CPU fallback's 128^3 stage (no GPU to be had): the shipped CPU Topo-VAE (the 64^3 stage) with its
# encoder and latent head frozen and its decoder fine-tuned at a fixed 128^3, the resolution the
# Topo-Bench-mini targets are measured at, on the same 1,000-item true-surface corpus. Freezing the
# latent side keeps the latent space (latent_cache.latent_space_digest), so the shipped generator, trained
# on the 64^3-stage VAE's latents, still fits the result; it also skips the encoder's backward pass.
#   python scripts/prepare_corpus.py --res 128 --experiment corpus_vae_cpu_128   # optional, 2 workers
#   python train.py experiment=corpus_vae_cpu_128
# Resumable with hydra.run.dir=<run> ckpt_path=last. 600 steps took 77 min (6-8 s a step on two threads)
# and are the shipped topovae.pt (held-out F1 at 128^3 0.551 -> 0.752; docs/results.md). init_weights=shipped
# now reads that result; the 64^3-stage start is
#   git show f86fa5a:src/topomesh/pretrained/weights/topovae.pt > start.pt   (then init_weights=start.pt)
defaults:
  - corpus_vae_cpu_64

task_name: corpus_vae_cpu_128

data:
  res: 128

model:
  frozen: [encoder, latent]

trainer:
  max_steps: 600
  check_val_every_n_epoch: 2
  limit_val_batches: 2

callbacks:
  progressive_resolution:  # 128^3, with every 4th step at 64^3 and 32^3 in turn: the shipped model decodes
    _target_: topomesh.callbacks.progressive_resolution.ProgressiveResolution  # at 64^3, the generator at 32^3
    stages: [[0, 128]]
    replay: [64, 32]
    replay_every: 4
  teacher_forcing:       # the 64^3 stage ended at ratio 0.2
    start: 0.3
    end: 0.1
    decay_start: 0
