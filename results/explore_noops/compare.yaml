# Table 1's LEAP checkpoints with the explore_noops planner setting, test maps (README.md).
# adaptformer compare results/explore_noops --out results/explore_noops/table.md
by: env
digits: 0
show: [std]
episodes: true
entries:
  - {label: LEAP + explore, paths: [g2close_leap, g1_leap, multiroom_leap]}
  - {label: "LEAP + explore, `noop_scope=local`", paths: [g2close_leap_local, g1_leap_local, multiroom_leap_local]}
