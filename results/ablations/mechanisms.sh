#!/usr/bin/env bash
# Mechanism measurements of the Table 2 checkpoints (docs/ablations.md, "Mechanisms").
# Usage: results/ablations/mechanisms.sh WORK RUN...
#   WORK: the --work folder of `adaptformer benchmark --table 2 ...` (e.g. runs/t2)
#   RUN:  training folders under WORK/train, e.g. maze__adaptformer seq__no_entropy__seed1
# Per RUN it writes results/ablations/<maze|seq>/RUN/: training.txt (the logged curves) and
# probes.txt (10 test maps, the paper's planner), and:
# - maze__*: probes.txt holds the step-0 action distribution on GoToObjMazeS4G1 and the realizability
#   of the plans on GoToObjMazeS4G2; g1_paper/ is `adaptformer test` on 20 GoToObjMazeS4G1 test maps x
#   5 starts with the paper's planner (unblocking needs pick up / drop, which the demonstrations never
#   show).
# - seq__*: probes.txt holds, on GoToSeqS5R2, the step-0 action distribution, the realizability of the
#   plans and, for models with goal augmentation, the proposals against the mission's goals; for the
#   full model (seq__adaptformer*) also `adaptformer test` on the protocol's 150 test episodes with the
#   paper's planner and the oracle's goal in place of the proposals: oracle_paper/ (the nearest
#   remaining goal, the default) and oracle_next_paper/ (the nearest goal the mission can take now).
set -euo pipefail
work=$1; shift
paper=(--planner energy=window --planner accept=always)
probe() {  # ENV MEASURE: one probe on the checkpoint, its command line first
  echo "\$ adaptformer probe --ckpt CKPT --env $1 --measure $2 --maps 10 ${paper[*]}"
  adaptformer probe --ckpt "$ckpt" --env "$1" --measure "$2" --maps 10 "${paper[@]}"
}
for run in "$@"; do
  case $run in
    maze__*) out=results/ablations/maze/$run ;;
    seq__*) out=results/ablations/seq/$run ;;
    *) echo "mechanisms.sh: $run is neither a maze__ nor a seq__ training folder" >&2; exit 2 ;;
  esac
  mkdir -p "$out"
  ckpt=$(ls "$work/train/$run/checkpoints/"best-*.ckpt | tail -n 1)
  adaptformer probe --ckpt "$work/train/$run" --measure training > "$out/training.txt"
  case $run in
    maze__*)
      { echo "# checkpoint: $ckpt"; probe GoToObjMazeS4G1 actions; probe GoToObjMazeS4G2 plans; } > "$out/probes.txt" 2>&1
      adaptformer test --ckpt "$ckpt" --env GoToObjMazeS4G1 --preset paper --episodes 20 --starts 5 --threads 1 \
        --no-progress --out "$out/g1_paper" > /dev/null ;;
    seq__*)
      measures=(actions plans)
      case $run in seq__no_gc*) ;; *) measures+=(goals) ;; esac
      {
        echo "# checkpoint: $ckpt"
        for m in "${measures[@]}"; do probe GoToSeqS5R2 "$m"; done
      } > "$out/probes.txt" 2>&1
      case $run in
        seq__adaptformer*)
          adaptformer test --ckpt "$ckpt" --env GoToSeqS5R2 --preset paper --planner goal_source=oracle --threads 1 \
            --no-progress --out "$out/oracle_paper" > /dev/null
          adaptformer test --ckpt "$ckpt" --env GoToSeqS5R2 --preset paper --planner goal_source=oracle \
            --planner oracle_goals=next --threads 1 --no-progress --out "$out/oracle_next_paper" > /dev/null ;;
      esac ;;
  esac
done
