# Variant "value map" (docs/efficient_plans.md): a learned value map toward the first goal and the
# sub-goal in every state token, K = 20 Bellman-Ford steps over the four moves with a learned cost per
# cell, the state token reading v at the agent's cell and its neighbours' differences in steps of the
# return-to-go, and the maps regressed onto the demonstrations' own steps to go (weight 1). The one
# value-map setting that measured a gain: GoToObjMazeS4G2, 3 training seeds, extended planner, SPL
# 0.60 +- 0.01 against 0.45 +- 0.01, successful episodes 41.7 against 61.6 steps
# (results/value_features_relative/paired.txt). A model option beyond the paper; on top of any row
# config and method overlay (LEAP's too).
#   adaptformer fit --config configs/maze.yaml --config configs/variants/value_map.yaml
#   adaptformer fit --config configs/maze.yaml --config configs/methods/leap.yaml --config configs/variants/value_map.yaml
#   adaptformer benchmark --table 1 --rows GoToObjMazeS4G2 --methods adaptformer \
#       --override model.value_iteration=20 --override model.value_supervision=1.0 --work runs/value_map
#   (the benchmark takes this overlay's keys as its overrides)
model:
  value_iteration: 20
  value_supervision: 1.0
