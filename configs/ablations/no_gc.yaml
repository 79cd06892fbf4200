# Ablation "w/o GC" (paper Table 2): no goal augmentation, no goal or sub-goal tokens.
#   adaptformer fit --config configs/maze.yaml --config configs/ablations/no_gc.yaml
model:
  plugins:
    goal_augmentation: false
    discriminator: {lambda2: 0.1}
    entropy: {beta: 1.0, lr: 0.01, init_lambda: 1.0}
  use_goal_conditioning: false
  goal_source: none
