# Variant "plan fakes" (Table 2 studies): full Adaptformer with the discriminator's generated state
# sequences drawn from the model's own multi-step prediction (s_0 known, every later state sampled
# from the planner's first pass), the paper's S ~ rho_pi, instead of the demonstration window with
# only the masked steps predicted (the default, whose fakes differ from the real window at one step).
# Everything else as configs/methods/adaptformer.yaml.
#   adaptformer fit --config configs/maze.yaml --config configs/variants/disc_plan.yaml
#   adaptformer benchmark --table 2 --rows GoToObjMazeS4G2 --methods disc_plan --train-seeds 0 1 2
model:
  plugins:
    goal_augmentation: {}
    discriminator: {lambda2: 0.1, fakes: plan}
    entropy: {beta: 1.0, lr: 0.01, init_lambda: 1.0}
  policy_head: gaussian
  use_goal_conditioning: true
  goal_source: augmentation
  use_subgoal: true
  subgoal_dropout: 0.5
