# KeyCorridorS3R3: planner variants of the Table 1 Adaptformer checkpoint on validation maps (README.md).
# adaptformer compare results/kc_val --out results/kc_val/table.md
digits: 1
entries:
  - path: arrival
    label: goal and sub-goal reached on arrival (`reach=arrival`, the rule before this change)
  - path: oracle
    label: oracle goal (the ball until picked up) and no sub-goal, as LEAP
  - path: act_in_place
    label: the ball reached once picked up, the sub-goal once left (`reach=mission`, the default)
  - path: act_in_place_s8
    label: the default rule with 8 Gibbs chains instead of 2
