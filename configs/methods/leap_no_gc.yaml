# LEAP without goal conditioning (LEAP⊖GC), as an overlay on a row config:
#   adaptformer fit --config configs/maze.yaml --config configs/methods/leap_no_gc.yaml
# As LEAP, but the model sees no goal tokens in training or planning.
model:
  plugins: {goal_augmentation: false, discriminator: false, entropy: false}
  policy_head: categorical
  use_goal_conditioning: false
  goal_source: none
  use_subgoal: false
  planner: {iterations: 10, n_samples: 1, argmax: true, execute: horizon}
