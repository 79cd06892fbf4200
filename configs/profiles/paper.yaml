# The paper profile: every training, model and planner behaviour beyond the paper's method (Algorithm 1
# for training, Algorithm 2 for planning) off or at the paper's value, as an overlay on any row config
# and method overlay (given last; each switch with its default and the paper's: docs/deviations.md):
#   adaptformer fit --config configs/maze.yaml --config configs/profiles/paper.yaml
#   adaptformer fit --config configs/maze.yaml --config configs/methods/leap.yaml --config configs/profiles/paper.yaml
# What it leaves to the row and the method: the plug-ins and their arguments (model.plugins; a later config
# replaces that mapping whole, so setting it here would switch LEAP's plug-ins back on), the policy head,
# goal source, goal conditioning and sub-goal token (what makes a method), the data (the row's expert and
# episodes) and the network itself, whose goal augmentation reads the symbolic grid (the paper's MLP
# reads DINOv2 image features, a pretrained vision model this library does not ship): docs/deviations.md.
model:
  plan_loss_weight: 0.0        # no all-masked "plan start" pass: Algorithm 1 masks one step per copy
  state_loss_weight: 0.0       # L_pi is the action NLL, -lambda1 H and lambda2 L_gen; the state heads learn from L_gen alone (none for LEAP: no discriminator)
  togo_loss_weight: 0.0        # the steps-to-go head (no such head in the paper) trained on nothing; the planner does not read it (plan_length: horizon)
  subgoal_dropout: 0.0         # the sub-goal token in every training window (the paper conditions on S_g always)
  masked_copies: null          # one masked copy per step t = 1..H of every window, as Algorithm 1's loop
  value_iteration: 0           # no value map (a model option beyond the paper)
  value_supervision: 0.0       # and no regression of one
  state_features: false        # the state token of pose and carrying alone (no goal offsets, no cell features here and ahead)
  # Planner settings set over the row's and the method's model.planner, key by key (model.planner itself
  # would be replaced whole by this file, losing the method's K, argmax and execution):
  planner_overrides:
    energy: window             # Algorithm 2 line 3: the masked NLL of the pass given tau\I, minus lambda1 H
    accept: always             # Algorithm 2 line 7: every proposal replaces the plan
    n_samples: 1               # Algorithm 2 runs one trajectory: no chains to pick among
    plan_length: horizon       # every plan spans H steps (no steps-to-go head sizing it)
    reach_memory: false        # no memory of reached proposals: each replan conditions on the proposals as given
    oracle_pick: episode       # LEAP only: the oracle's goal picked once (nearest, Euclidean) and kept until reached, as LEAP's code
    oracle_goals: remaining    # LEAP only: among every goal of the mission, as LEAP's code
    plugins: {}                # no planner plug-in (warm_start, noop_explore: beyond Algorithm 2)
    # iterations (K): the row's and the method's; Algorithm 2 leaves K a hyperparameter and gives no value
    # n_mask (|I|): the planner's default 2; Algorithm 2 draws I ~ [1..H] without saying how many steps
    # horizon (H): the row's data.horizon (the model's trained horizon); the paper names H, not its value
