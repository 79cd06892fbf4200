# Variant "entropy of the action distribution" (Table 2 studies): full Adaptformer with the entropy
# constraint on H(pi(a_t | ...)), the entropy of the categorical action distribution, as the paper's
# text writes it, instead of the closed-form entropy of the Gaussian over the logits (the default,
# which does not depend on the logits' means). Everything else as configs/methods/adaptformer.yaml.
#   adaptformer fit --config configs/maze.yaml --config configs/variants/entropy_policy.yaml
#   adaptformer benchmark --table 2 --rows GoToObjMazeS4G2 --methods entropy_policy --train-seeds 0 1 2
model:
  plugins:
    goal_augmentation: {}
    discriminator: {lambda2: 0.1}
    entropy: {beta: 1.0, lr: 0.01, init_lambda: 1.0, measure: policy}
  policy_head: gaussian
  use_goal_conditioning: true
  goal_source: augmentation
  use_subgoal: true
  subgoal_dropout: 0.5
