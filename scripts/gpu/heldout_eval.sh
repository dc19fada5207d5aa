#!/usr/bin/env bash
# Held-out evaluation of a corpus_vae run (issue 18): the corpus' test split (each source's hash-held-out
# items + the shared meshes, Topo-Bench-mini) and, for the train / held-out gap, up to TRAIN_ITEMS
# training items, at each resolution. One eval.py per (split, res); reports under EVAL/<split>_<res>/.
# Usage: bash scripts/gpu/heldout_eval.sh RUN EVAL "64 128" [DEVICE=gpu] [hydra overrides...]
# Collect with: python scripts/collect_heldout.py EVAL --out docs/heldout
set -euo pipefail
run=${1:?usage: heldout_eval.sh RUN EVAL RES [DEVICE] [overrides...]}
eval_dir=${2:?}
ress=${3:?}
dev=${4:-gpu}
shift $(( $# < 4 ? $# : 4 ))
here=$(cd "$(dirname "$0")/../.." && pwd)
ckpt=$run/checkpoints/last.ckpt
remesh_dev=$([ "$dev" = gpu ] && echo cuda || echo cpu)
for res in $ress; do
  python3 "$here/eval.py" "ckpt_path=$ckpt" "trainer=$dev" "remesher.device=$remesh_dev" "data.res=$res" \
    "hydra.run.dir=$eval_dir/heldout_$res" model.num_renders=0 "$@"
  python3 "$here/eval.py" "ckpt_path=$ckpt" "trainer=$dev" "remesher.device=$remesh_dev" "data.res=$res" \
    ++data.source.test_split=train "trainer.limit_test_batches=${TRAIN_ITEMS:-60}" \
    "hydra.run.dir=$eval_dir/train_$res" model.num_renders=0 "$@"
done
