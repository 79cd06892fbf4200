#!/usr/bin/env bash
# Mechanism measurements of the GoToObjMazeS4G2 Table 2 checkpoints (docs/ablations.md, "Mechanisms").
# Usage: results/ablations/maze_mechanisms.sh WORK RUN...
#   WORK: the --work folder of `adaptformer benchmark --table 2 --rows GoToObjMazeS4G2 ...` (e.g. runs/t2)
#   RUN:  training folders under WORK/train, e.g. maze__adaptformer maze__no_entropy__seed1
# Per RUN it writes results/ablations/maze/RUN/: training.txt (the logged curves), probes.txt (the
# paper planner's step-0 action distribution on GoToObjMazeS4G1 and the realizability of its plans on
# GoToObjMazeS4G2, 10 test maps each) and g1_paper/ (`adaptformer test` on 20 GoToObjMazeS4G1 test
# maps x 5 starts with the paper's planner: unblocking needs pick up / drop, which the demonstrations
# never show).
set -euo pipefail
work=$1; shift
for run in "$@"; do
  out=results/ablations/maze/$run
  mkdir -p "$out"
  ckpt=$(ls "$work/train/$run/checkpoints/"best-*.ckpt | tail -n 1)
  paper=(--planner energy=window --planner accept=always)
  adaptformer probe --ckpt "$work/train/$run" --measure training > "$out/training.txt"
  {
    echo "# checkpoint: $ckpt"
    echo "\$ adaptformer probe --ckpt CKPT --env GoToObjMazeS4G1 --measure actions --maps 10 ${paper[*]}"
    adaptformer probe --ckpt "$ckpt" --env GoToObjMazeS4G1 --measure actions --maps 10 "${paper[@]}"
    echo "\$ adaptformer probe --ckpt CKPT --env GoToObjMazeS4G2 --measure plans --maps 10 ${paper[*]}"
    adaptformer probe --ckpt "$ckpt" --env GoToObjMazeS4G2 --measure plans --maps 10 "${paper[@]}"
  } > "$out/probes.txt" 2>&1
  adaptformer test --ckpt "$ckpt" --env GoToObjMazeS4G1 --preset paper --episodes 20 --starts 5 --threads 1 \
    --no-progress --out "$out/g1_paper" > /dev/null
done
