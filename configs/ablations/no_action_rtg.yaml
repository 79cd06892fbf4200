# Ablation "w/o action token + RTG" (paper Table 2): state tokens only; the action at step t is read
# from the state token.   adaptformer fit --config configs/maze.yaml --config configs/ablations/no_action_rtg.yaml
model:
  use_action_rtg_tokens: false
