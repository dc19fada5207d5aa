#!/usr/bin/env bash
# The paper's ablations on held-out shapes (issue 18): trains every variant of conf/ablation/ with the
# same budget (EXPERIMENT, default ablation_cpu), scores each run's last checkpoint with eval.py against
# one ground truth (remesher=linf, the true surface; the test split: each source's hash-held-out items
# and the 17 shared meshes) at RES, and tabulates the scores with scripts/collect_sweep.py.
# Resumable: a variant with RUN/heldout/metrics.json is done; one with a checkpoint continues from it.
# Usage: bash scripts/ablations.sh SWEEP_DIR [EXPERIMENT] [RES] [hydra overrides...]
#   e.g. bash scripts/ablations.sh outputs/ablations ablation_cpu 32
# VARIANTS (env) picks a subset, e.g. VARIANTS="default coupled_decoder".
set -euo pipefail
sweep=${1:?usage: ablations.sh SWEEP_DIR [EXPERIMENT] [RES] [overrides...]}
exp=${2:-ablation_cpu}
res=${3:-32}
shift $(( $# < 3 ? $# : 3 ))
here=$(cd "$(dirname "$0")/.." && pwd)
variants=${VARIANTS:-$(cd "$here/conf/ablation" && ls ./*.yaml | sed 's|^\./||; s|\.yaml$||')}
for v in $variants; do
  run=$sweep/$v
  [ -f "$run/heldout/metrics.json" ] && { echo "ablation $v: done"; continue; }
  resume=()
  [ -f "$run/checkpoints/last.ckpt" ] && resume=(ckpt_path=last)
  python3 "$here/train.py" "experiment=$exp" "+ablation=$v" "hydra.run.dir=$run" "${resume[@]}" "$@"
  python3 "$here/eval.py" "ckpt_path=$run/checkpoints/last.ckpt" remesher=linf "data.res=$res" \
    "hydra.run.dir=$run/heldout" hydra.output_subdir=null model.num_renders=0
done
python3 "$here/scripts/collect_sweep.py" "$sweep" --out "$sweep/table"
