"""Collect results/leave_val/*/results.json into table.md (run: python results/leave_val/summarize.py).

`--planner plugins.reach.rule=leave` (a sub-goal counts as reached once the agent has stood on it and left it, in
go-to missions too) on VALIDATION maps of the go-to rows, with Table 1's Adaptformer checkpoints and
settings (warm_start, explore_noops, noop_scope=local, 2 chains). The default rule (`reach=mission`:
on arrival in go-to missions) gave 35 % on G2Close and 55 % on G1 (results/samples_val/table.md, S=2)
and 26.7 % on MultiRoom (results/multiroom_planner_val/table.md, S=2): waiting for the agent to leave
the sub-goal helps only where the mission acts on objects (KeyCorridor, results/kc_val/).
"""

import sys
from pathlib import Path

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE.parent))
from planner_val_table import planner_table  # noqa: E402

ORDER = ["GoToObjMazeS4G2Close", "GoToObjMazeS4G1", "MultiRoomN2S4"]
text = planner_table(HERE, ORDER, {n: f"{n}, reach=leave" for n in ORDER}, count=None, digits=1)
(HERE / "table.md").write_text(text)
print(text, end="")
