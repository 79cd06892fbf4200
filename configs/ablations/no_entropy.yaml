# Ablation "w/o entropy" (paper Table 2): no entropy term and no λ1 (the policy may turn deterministic).
#   adaptformer fit --config configs/maze.yaml --config configs/ablations/no_entropy.yaml
model:
  plugins:
    goal_augmentation: {}
    discriminator: {lambda2: 0.1}
    entropy: false
