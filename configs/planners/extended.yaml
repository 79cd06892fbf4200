# Every planner behaviour beyond the paper, the same for every method: the paper's planner (Algorithm
# 2: every proposal taken, the masked NLL of the pass given tau\I picks the chain) plus the planner
# plug-ins warm_start and noop_explore (no-op memory, exploration, turn loops, entering cleared cells;
# picked on validation maps: README, Deviations from the paper), so the two presets differ in the
# plug-ins alone (and trim_padding, which changes no plan: the passes leave out the condition tokens
# no env has, docs/planner.md "Speed"). Each method keeps its own K, S, sampling and execution. Before, this preset also
# scored the per-step energy at every iteration and kept a proposal only if it lowered it (energy:
# per_step, accept: lower): 4-5x the planning time at the same validation success on
# GoToObjMazeS4G2 (docs/planner.md, "A whole evaluation"). Used as: adaptformer benchmark --planners extended
energy: window
accept: always
trim_padding: true
plugins:
  warm_start: {}
  noop_explore: {scope: local, turns_last: true, turn_loops: loop, enter_cleared: true}
