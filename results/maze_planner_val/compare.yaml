# The planner settings of one maze checkpoint on 20 validation maps of GoToObjMazeS4G2 (README.md).
# adaptformer compare results/maze_planner_val --out results/maze_planner_val/table.md
count: maps
digits: 0
entries:
  - path: proposal
  - path: nearest
  - path: warm_start
  - path: execute_horizon
  - path: temperature_0.5
  - path: argmax
  - path: oracle_goals
