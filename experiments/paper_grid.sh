#!/usr/bin/env bash
# The paper's whole evaluation grid through the Dask path (docs/evaluation.md, "On a cluster
# (Dask)"): methods knn tree svm gpr moments, windows 100..500, grids 5 10 20 30 40 50,
# dims 2 and 3, random folds and recordings held out; 1080 tasks.
#
#   experiments/paper_grid.sh [SCHEDULER] [OUT] [DATASET] [ARGS...]
#     SCHEDULER  local:N (N worker processes here; default local:2) or tcp://HOST:PORT
#     OUT        output folder (default /tmp/evalruns/paper_grid); resumable: run again
#                with the same OUT and it skips every finished task
#     DATASET    dataset folder (default /tmp/sim_paper; simulated, paper-sized, if absent)
#   ARGS...      further `evaluate` options, after the grid's (a later option wins): e.g.
#                --methods knn --windows 100 --grids 5 runs a corner of the grid (the test
#                suite does, on a small dataset)
#   STRIDE=K     every K-th window (default 12: about 10,500 windows per configuration;
#                the run in docs/results.md, section 11, used STRIDE=120: 48 min on 2 cores)
#
# In the background: nohup experiments/paper_grid.sh local:2 > paper_grid.log 2>&1 &
# Needs the cluster extra (scripts/setup.sh --test, or pip install '.[cluster]').
set -euo pipefail
cd "$(dirname "$0")/.."
SCHEDULER="${1:-local:2}"
OUT="${2:-/tmp/evalruns/paper_grid}"
DATASET="${3:-/tmp/sim_paper}"
STRIDE="${STRIDE:-12}"
GOD=.venv/bin/gaze-object-detector
if [[ ! -d "$DATASET" ]]; then
  # clean: the depth of the documented run (the Invisible camera's own gives none)
  "$GOD" simulate --out "$DATASET" --depth-model clean
fi
exec "$GOD" evaluate "$DATASET" --methods knn tree svm gpr moments \
  --windows 100 200 300 400 500 --grids 5 10 20 30 40 50 --dims 2 3 --cv 5 \
  --group-by none recording --stride "$STRIDE" --scheduler "$SCHEDULER" --out "$OUT" \
  "${@:4}"
