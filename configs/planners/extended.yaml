# Every planner behaviour beyond the paper, the same for every method: the per-step (pseudo-
# likelihood) energy scored at every iteration, a proposal kept only if it lowers it, and the planner
# plug-ins warm_start and noop_explore (no-op memory, exploration, turn loops, entering cleared
# cells; picked on validation maps: README, Deviations from the paper). Each method keeps its own
# K, S, sampling and execution. Used as: adaptformer benchmark --planners extended
energy: per_step
accept: lower
plugins:
  warm_start: {}
  noop_explore: {scope: local, turns_last: true, turn_loops: loop, enter_cleared: true}
