# LEAP (Chen et al. 2023) from the same code, as an overlay on a row config:
#   adaptformer fit --config configs/maze.yaml --config configs/methods/leap.yaml
# No plug-ins; a categorical masked-LM policy; at test time the goal comes from the environment's
# oracle (the nearest goal not yet reached) and no sub-goal; greedy (argmax) Gibbs refinement, and
# the whole planned horizon executed open-loop before replanning, as LEAP's public code did.
# The oracle's goal is picked again at every replan (planner oracle_pick: replan, the default); LEAP's
# code picks it once per episode (oracle_pick: episode, the paper profile's): the two measured equal
# within noise on the two-goal rows (results/leap_oracle_pick_val/), and every committed LEAP row
# was planned with the first.
model:
  plugins: {goal_augmentation: false, discriminator: false, entropy: false}
  policy_head: categorical
  goal_source: oracle
  use_subgoal: false
  planner: {iterations: 10, n_samples: 1, argmax: true, execute: horizon}
