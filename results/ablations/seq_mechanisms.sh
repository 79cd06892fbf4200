#!/usr/bin/env bash
# Mechanism measurements of the GoToSeqS5R2 Table 2 checkpoints (docs/ablations.md, "Mechanisms").
# Usage: results/ablations/seq_mechanisms.sh WORK RUN...
#   WORK: the --work folder of `adaptformer benchmark --table 2 --rows GoToSeqS5R2 ...` (e.g. runs/t2)
#   RUN:  training folders under WORK/train, e.g. seq__adaptformer seq__no_entropy__seed1
# Per RUN it writes results/ablations/seq/RUN/: training.txt (the logged curves) and probes.txt (on 10
# GoToSeqS5R2 test maps with the paper's planner: the step-0 action distribution, the realizability of
# the plans and, for models with goal augmentation, the proposals against the mission's goals); for
# the full model (seq__adaptformer*) also `adaptformer test` on the protocol's 150 test episodes with
# the paper's planner and the oracle's goal in place of the proposals: oracle_paper/ (the nearest
# remaining goal, the default) and oracle_next_paper/ (the nearest goal the mission can take now).
set -euo pipefail
work=$1; shift
for run in "$@"; do
  out=results/ablations/seq/$run
  mkdir -p "$out"
  ckpt=$(ls "$work/train/$run/checkpoints/"best-*.ckpt | tail -n 1)
  paper=(--planner energy=window --planner accept=always)
  adaptformer probe --ckpt "$work/train/$run" --measure training > "$out/training.txt"
  measures=(actions plans)
  case $run in seq__no_gc*) ;; *) measures+=(goals) ;; esac
  {
    echo "# checkpoint: $ckpt"
    for m in "${measures[@]}"; do
      echo "\$ adaptformer probe --ckpt CKPT --env GoToSeqS5R2 --measure $m --maps 10 ${paper[*]}"
      adaptformer probe --ckpt "$ckpt" --env GoToSeqS5R2 --measure "$m" --maps 10 "${paper[@]}"
    done
  } > "$out/probes.txt" 2>&1
  case $run in
    seq__adaptformer*)
      adaptformer test --ckpt "$ckpt" --env GoToSeqS5R2 --preset paper --planner goal_source=oracle --threads 1 \
        --no-progress --out "$out/oracle_paper" > /dev/null
      adaptformer test --ckpt "$ckpt" --env GoToSeqS5R2 --preset paper --planner goal_source=oracle \
        --planner oracle_goals=next --threads 1 --no-progress --out "$out/oracle_next_paper" > /dev/null ;;
  esac
done
