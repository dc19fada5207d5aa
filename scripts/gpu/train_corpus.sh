#!/usr/bin/env bash
# One time-limited GPU job of the shipped Topo-VAE's training (experiment=corpus_vae, or EXPERIMENT), resumable:
# prepares the corpus resolutions not prepared yet, then trains until MAX_TIME from RUN/checkpoints/last.ckpt
# if there is one (or from RESUME_CKPT, a checkpoint carried from an earlier machine). Run it again with
# the same RUN to continue; the curriculum, the LR schedule and the data order continue where they stopped.
# Usage: bash scripts/gpu/train_corpus.sh RUN MAX_TIME "PREPARE_RES" [hydra overrides...]
#   e.g. bash scripts/gpu/train_corpus.sh /root/runs/vae 00:00:06:00 "32 64" data.source.sources.shared=null
# Writes RUN/prepare.json (meshes/s per source and resolution); OUT (if set) gets last.ckpt (split into
# 15 MB parts when larger), the CSV metrics and the prepare figures.
# MAX_TIME (DD:HH:MM:SS) counts the run's whole training time: a resumed run restores the time it has
# trained, so a second job of 5 more minutes after 8:30 passes 00:00:13:30, not 00:00:05:00.
set -euo pipefail
run=${1:?usage: train_corpus.sh RUN MAX_TIME PREPARE_RES [overrides...]}
max_time=${2:?}
prep_res=${3:-}
shift 3
exp=${EXPERIMENT:-corpus_vae}
here=$(cd "$(dirname "$0")/../.." && pwd)
mkdir -p "$run/checkpoints"
if [ -n "${RESUME_CKPT:-}" ] && [ ! -f "$run/checkpoints/last.ckpt" ]; then
  cp "$RESUME_CKPT" "$run/checkpoints/last.ckpt"
fi
if [ -n "$prep_res" ]; then
  # shellcheck disable=SC2086
  python3 "$here/scripts/prepare_corpus.py" --res $prep_res --device cuda --workers "${PREP_WORKERS:-12}" \
    --out "$run/prepare.json" --experiment "$exp" --override "$@"
fi
resume=()
[ -f "$run/checkpoints/last.ckpt" ] && resume=(ckpt_path=last)
python3 "$here/train.py" "experiment=$exp" trainer=gpu remesher.device=cuda "hydra.run.dir=$run" \
  "+trainer.max_time=$max_time" "${resume[@]}" "$@"
if [ -n "${OUT:-}" ]; then
  ck="$run/checkpoints/last.ckpt"
  if [ -f "$ck" ]; then
    if [ "$(stat -c %s "$ck")" -gt 15000000 ]; then split -b 15000000 -d "$ck" "$OUT/last.ckpt.part"; else cp "$ck" "$OUT/"; fi
  fi
  # the CSV logger starts its file again on a resume: keep each job's part
  if [ -f "$run/csv/metrics.csv" ]; then cp "$run/csv/metrics.csv" "$OUT/metrics_$(date +%s).csv"; fi
  if [ -f "$run/prepare.json" ]; then cp "$run/prepare.json" "$OUT/prepare_${prep_res// /_}.json"; fi
fi
