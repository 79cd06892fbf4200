#!/usr/bin/env bash
# The limited-view study of docs/view.md: GoToLocalS8N7G2 under the agent's view (configs/profiles/agent_view.yaml)
# against the full grid, Adaptformer and LEAP, the paper's planner, training seeds 0-2, each training one
# 1-thread lane (cached under $WORK: a stopped run resumes where it was when called again).
#   results/view/run.sh [SEED ...]   train and evaluate these seeds (default 0 1 2), both views, in turn
#                                     (ROW=GoToObjMazeS4G2 results/view/run.sh ...: the maze row instead;
#                                     METHODS=adaptformer, VIEWS=agent: fewer of them)
#   results/view/run.sh table         write results/view/table.md from the tables the runs wrote
#                                     (results/view/{full,agent}/table1.json, each run's rows merged in)
set -euo pipefail
cd "$(dirname "$0")/../.."
WORK=${WORK:-runs/view}
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
ROWS=(--rows ${ROW:-GoToLocalS8N7G2} --methods ${METHODS:-adaptformer leap} --planners paper --no-progress --work "$WORK/bench")
bench() {  # VIEW SEEDS...
  local view=$1; shift
  local profile=(); [ "$view" = agent ] && profile=(--profile agent_view)
  adaptformer benchmark "${ROWS[@]}" "${profile[@]}" --train-seeds "$@" --out "results/view/$view"
}
if [ "${1:-}" = table ]; then
  python results/view/table.py results/view/full/table1.json results/view/agent/table1.json > results/view/table.md
  exit
fi
for s in "${@:-0 1 2}"; do for s1 in $s; do for v in ${VIEWS:-agent full}; do bench "$v" "$s1"; done; done; done
