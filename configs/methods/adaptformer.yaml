# Adaptformer (the default of every row config), as an explicit overlay:
#   adaptformer fit --config configs/maze.yaml --config configs/methods/adaptformer.yaml
model:
  plugins:
    goal_augmentation: {}
    discriminator: {lambda2: 0.1}
    entropy: {beta: 1.0, lr: 0.01, init_lambda: 1.0}
  policy_head: gaussian
  use_goal_conditioning: true
  goal_source: augmentation
  use_subgoal: true
  subgoal_dropout: 0.5   # hide the sub-goal of half the training windows (0: the paper's method)
