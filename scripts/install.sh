#!/usr/bin/env bash
# Installs topomesh and its test tools into the current Python. A CPU machine gets the CPU build of
# torch: torch is installed first (pinned) only when it is missing, so a CUDA torch already present
# is kept and nothing newer is pulled in.
set -euo pipefail
PY=${PYTHON:-python3}
if ! "$PY" -c "import torch" >/dev/null 2>&1; then
  "$PY" -m pip install -q "torch==2.13.0"
fi
"$PY" -m pip install -q -e ".[dev,ray,pybullet]"
