"""Collect results/maze_planner_val/*/results.json into table.md (run: python results/maze_planner_val/summarize.py).

Planner settings of one checkpoint (configs/maze.yaml, best val/success) on 20 VALIDATION maps of
GoToObjMazeS4G2 (adaptformer test --split val: seeds 500,000+, not the test maps), one start each.
Each folder's results.json holds the exact command (meta.command) and the planner settings used.
"""

import sys
from pathlib import Path

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE.parent))
from planner_val_table import planner_table  # noqa: E402

ORDER = ("proposal", "nearest", "warm_start", "execute_horizon", "temperature_0.5", "argmax", "oracle_goals")
text = planner_table(HERE, ORDER, count="maps")
(HERE / "table.md").write_text(text)
print(text, end="")
