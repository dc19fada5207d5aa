#!/usr/bin/env bash
# One time-limited GPU job of the latent generator's training (experiment=generator_corpus, or EXPERIMENT), resumable:
# encodes the corpus with the VAE once (latent cache under paths.cache_dir, resumable), then trains until
# MAX_TIME from RUN/checkpoints/last.ckpt if there is one. Run it again with the same RUN to continue;
# once trainer.max_steps is reached a run only restores the weights, tests and exports. Every run ends
# with RUN/generator.pt + RUN/GENERATOR_CARD.md (the weights so far) and, unless test=false is passed,
# the per-family evaluation RUN/test/generation/{report.md,metrics.json}.
# Usage: bash scripts/gpu/train_generator.sh RUN MAX_TIME [hydra overrides...]
#   e.g. bash scripts/gpu/train_generator.sh /root/runs/gen 00:00:08:00 data.vae=/root/runs/vae/topovae.pt test=false
set -euo pipefail
run=${1:?usage: train_generator.sh RUN MAX_TIME [overrides...]}
max_time=${2:?}
shift 2
here=$(cd "$(dirname "$0")/../.." && pwd)
mkdir -p "$run/checkpoints"
resume=()
[ -f "$run/checkpoints/last.ckpt" ] && resume=(ckpt_path=last)
# the meshes are remeshed and encoded on the GPU too; MAX_TIME counts the run's whole training time
python3 "$here/train.py" "experiment=${EXPERIMENT:-generator_corpus}" trainer=gpu data.device=cuda remesher.device=cuda \
  "hydra.run.dir=$run" "+trainer.max_time=$max_time" "${resume[@]}" "$@"
