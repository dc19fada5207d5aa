#!/usr/bin/env bash
# Paper Table 3 on one GPU: single-shape overfits of featuretype.stl and fandisk.obj, run side by side
# (one process each; the small model leaves the GPU mostly idle, so they share it well):
#   mesh-level loss at 128, render loss at 128 (same step budget), mesh-level loss at 64 and 32.
# Usage: bash scripts/gpu/overfit.sh OUT_DIR [MAX_STEPS=3000] [MAX_TIME=00:00:06:40] [MESHES...]
# (TRAINER=cpu for a quick check of the script on a machine without a GPU)
# MAX_TIME (Lightning's DD:HH:MM:SS) is a safety stop so that the test still runs inside a time-limited
# job; each run's metrics.json records the steps it reached. Collect with scripts/collect_overfit.py.
set -uo pipefail
out=${1:?usage: overfit.sh OUT_DIR [MAX_STEPS] [MAX_TIME] [MESHES...]}
steps=${2:-3000}
max_time=${3:-00:00:06:40}
shift $(( $# < 3 ? $# : 3 ))
meshes=("$@")
[ ${#meshes[@]} -gt 0 ] || meshes=(featuretype.stl fandisk.obj)
here=$(cd "$(dirname "$0")/../.." && pwd)
mkdir -p "$out"
pids=()
for mesh in "${meshes[@]}"; do
  stem=${mesh%.*}
  for run in "default 128" "render 128" "default 64" "default 32"; do
    set -- $run
    name=${stem}_${1}_${2}
    extra=()
    [ "$1" = render ] && extra=(model.loss.views=8 model.loss.size=256)
    python3 "$here/train.py" experiment=overfit "trainer=${TRAINER:-gpu}" torch_threads=2 "data.source.include=[$mesh]" \
      "data.res=$2" "loss=$1" "trainer.max_steps=$steps" "+trainer.max_time=$max_time" \
      callbacks.model_checkpoint=null "hydra.run.dir=$out/$name" "${extra[@]}" > "$out/$name.log" 2>&1 &
    pids+=($!)
  done
done
fail=0
for p in "${pids[@]}"; do wait "$p" || fail=1; done
exit $fail
