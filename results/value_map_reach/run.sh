#!/usr/bin/env bash
# The value map toward slot 0 at every replan (probe.txt), and GoToSeqS5R2 with the oracle's goal
# (seq_oracle_*/): docs/efficient_plans.md, "Where the map does not carry". Run from the repository
# root with the Table 1 value-map trainings of `adaptformer benchmark ... --work runs/vsr`
# (results/table1_value_map/README.md).
set -euo pipefail
out=results/value_map_reach
: > $out/probe.txt
# the checkpoints Table 1's value-map rows evaluated (results/table1_value_map/table1.json)
for row in GoToObjMazeS4G2:maze:9 KeyCorridorS3R3:keycorridor:9 GoToSeqS5R2:seq:9 MultiRoomN2S4:multiroom:19; do
  IFS=: read -r env run epoch <<< "$row"
  adaptformer probe --ckpt runs/vsr/train/${run}__adaptformer__6197e57b/checkpoints/best-epoch=$epoch.ckpt \
    --env $env --measure values | tail -n 1 >> $out/probe.txt
done
ckpt=runs/vsr/train/seq__adaptformer__6197e57b/checkpoints/best-epoch=9.ckpt
for preset in extended paper; do
  adaptformer test --ckpt $ckpt --env GoToSeqS5R2 --preset $preset --planner goal_source=oracle \
    --out $out/seq_oracle_$preset --overwrite
  adaptformer test --ckpt $ckpt --env GoToSeqS5R2 --preset $preset --planner goal_source=oracle \
    --planner oracle_goals=next --out $out/seq_oracle_${preset}_next --overwrite
done
