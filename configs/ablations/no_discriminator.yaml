# Ablation "w/o discriminator" (paper Table 2): no L_D and no L_G.
#   adaptformer fit --config configs/maze.yaml --config configs/ablations/no_discriminator.yaml
model:
  plugins:
    goal_augmentation: {}
    discriminator: false
    entropy: {beta: 1.0, lr: 0.01, init_lambda: 1.0}
