#!/usr/bin/env bash
# Goal proposals of the maze's full model, seeds 0-2 (Table 2's checkpoints), the paper's planner,
# 10 test maps: docs/ablations.md, "Goal augmentation". Run from the repository root with runs/t2.
set -euo pipefail
: > results/ablations/maze_goals/probe_goals.txt
for r in maze__adaptformer/checkpoints/best-epoch=29.ckpt maze__adaptformer__seed1/checkpoints/best-epoch=9.ckpt \
         maze__adaptformer__seed2/checkpoints/best-epoch=19.ckpt; do
  echo "$r $(adaptformer probe --ckpt runs/t2/train/$r --env GoToObjMazeS4G2 --measure goals \
    --planner energy=window --planner accept=always | tail -n 1)" >> results/ablations/maze_goals/probe_goals.txt
done
