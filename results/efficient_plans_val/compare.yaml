# Sampler and conditioning settings against path length on validation maps (README.md).
# adaptformer compare results/efficient_plans_val --out results/efficient_plans_val/table.md
digits: 0
count: episodes
columns: [success, spl, length, stall, command]
pairs:
  - {a: extended, b: extended_s8, label: "S=8 against S=2"}
  - {a: extended, b: extended_temp0.7, label: "temperature 0.7 against 1"}
  - {a: extended, b: extended_noise0, label: "no logit noise against the policy's own"}
  - {a: extended, b: extended_oracle, label: "oracle goals against proposals"}
  - {a: extended, b: extended_argmax, label: "argmax against sampling"}
  - {a: extended, b: dart0.2_extended, label: "bot_noise0.2 demonstrations against the bot's"}
  - {a: base_s0_extended, b: vi20_s0_extended, label: "value iteration (K=20) against none, extended"}
  - {a: base_s0_paper, b: vi20_s0_paper, label: "value iteration (K=20) against none, paper"}
  - {a: base_s0_extended_oracle, b: vi20_s0_extended_oracle, label: "value iteration (K=20) against none, extended, oracle goals"}
  - {a: base_s0_extended, b: vsp20_s0_ep9_extended, label: "supervised shortest-path map against none, extended"}
  - {a: base_s0_paper_oracle_argmax, b: vsp20_s0_ep9_paper_oracle_argmax, label: "supervised shortest-path map against none, paper, oracle goals, argmax"}
  - {a: base_s0_extended, b: vsr20_s0_ep9_extended, label: "supervised map, relative features, against none, extended"}
  - {a: base_s0_paper, b: vsr20_s0_ep9_paper, label: "supervised map, relative features, against none, paper"}
  - {a: vsp20_s0_ep9_extended_oracle_argmax, b: vsr20_s0_ep9_extended_oracle_argmax, label: "relative against raw value features, extended, oracle goals, argmax"}
  - {a: vsr20_s0_ep9_extended, b: vsr20_s0_ep9_extended_vp1, label: "relative features, value_progress 1 against none, extended"}
  - {a: vsr20_s0_ep9_extended_s8, b: vsr20_s0_ep9_extended_vp1_s8, label: "relative features, value_progress 1 against none, extended, S=8"}
  - {a: vsr20_s0_ep9_extended_s8, b: vsr20_s0_ep9_extended_vp3_s8, label: "relative features, value_progress 3 against none, extended, S=8"}
entries:
  - {path: paper, label: "paper preset (K=4, S=2)"}
  - {path: paper_s8, label: "paper preset, S=8"}
  - {path: paper_noise0, label: "paper preset, action_noise 0"}
  - {path: extended, label: "extended preset (K=4, S=2)"}
  - {path: extended_s8, label: "extended, S=8"}
  - {path: extended_k8, label: "extended, K=8"}
  - {path: extended_temp0.7, label: "extended, temperature 0.7"}
  - {path: extended_temp0.5, label: "extended, temperature 0.5"}
  - {path: extended_noise0.5, label: "extended, action_noise 0.5"}
  - {path: extended_noise0, label: "extended, action_noise 0"}
  - {path: extended_far-12, label: "extended, far_return -12"}
  - {path: extended_far-20, label: "extended, far_return -20"}
  - {path: extended_far-30, label: "extended, far_return -30"}
  - {path: extended_goals1, label: "extended, n_goals 1"}
  - {path: extended_argmax, label: "extended, argmax"}
  - {path: extended_oracle, label: "extended, oracle goals"}
  - {path: extended_oracle_argmax, label: "extended, oracle goals + argmax"}
  - {path: extended_novelty1, label: "extended, novelty 1"}
  - {path: extended_novelty1_s8, label: "extended, novelty 1, S=8"}
  - {path: extended_novelty3_s8, label: "extended, novelty 3, S=8"}
  - {path: dart0.2_paper, label: "trained on bot_noise0.2 demos, paper preset"}
  - {path: dart0.2_extended, label: "trained on bot_noise0.2 demos, extended preset"}
  - {path: base_s0_paper, label: "training seed 0, paper preset"}
  - {path: base_s0_extended, label: "training seed 0, extended preset"}
  - {path: vi20_s0_paper, label: "seed 0 + value_iteration 20, paper preset"}
  - {path: vi20_s0_extended, label: "seed 0 + value_iteration 20, extended preset"}
  - {path: base_s0_extended_oracle, label: "training seed 0, extended preset, oracle goals"}
  - {path: vi20_s0_extended_oracle, label: "seed 0 + value_iteration 20, extended preset, oracle goals"}
  - {path: base_s0_paper_oracle_argmax, label: "training seed 0, paper preset, oracle goals, argmax"}
  - {path: vsp20_s0_ep9_extended, label: "seed 0 + supervised shortest-path map, extended preset"}
  - {path: vsp20_s0_ep9_extended_oracle_argmax, label: "seed 0 + supervised shortest-path map, extended, oracle goals, argmax"}
  - {path: vsp20_s0_ep9_paper_oracle_argmax, label: "seed 0 + supervised shortest-path map, paper, oracle goals, argmax"}
  - {path: vsr20_s0_ep9_paper, label: "seed 0 + supervised map, relative features, paper preset"}
  - {path: vsr20_s0_ep9_extended, label: "seed 0 + supervised map, relative features, extended preset"}
  - {path: vsr20_s0_ep9_extended_oracle_argmax, label: "seed 0 + supervised map, relative features, extended, oracle goals, argmax"}
  - {path: vsr20_s0_ep9_extended_s8, label: "seed 0 + supervised map, relative features, extended, S=8"}
  - {path: vsr20_s0_ep9_extended_vp1, label: "seed 0 + supervised map, relative features, extended + value_progress 1"}
  - {path: vsr20_s0_ep9_extended_vp1_s8, label: "seed 0 + supervised map, relative features, extended + value_progress 1, S=8"}
  - {path: vsr20_s0_ep9_extended_vp3_s8, label: "seed 0 + supervised map, relative features, extended + value_progress 3, S=8"}
  - {path: vsr20_s0_ep9_extended_vp1sub_s8, label: "seed 0 + supervised map, relative features, extended + value_progress 1 (sub-goal map), S=8"}
