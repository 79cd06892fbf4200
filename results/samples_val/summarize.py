"""Collect results/samples_val/*/results.json into table.md (run: python results/samples_val/summarize.py).

Gibbs chains per replan (S, `--samples`) on VALIDATION maps (adaptformer test --split val) for the
Table 1 Adaptformer checkpoints of the maze (GoToObjMazeS4G2Close, GoToObjMazeS4G1: 20 maps, one start
each) and KeyCorridorS3R3 (3 seeds x 10 initialisations), all with Table 1's warm_start, explore_noops
and noop_scope=local; S=2 is the configs' planner. MultiRoomN2S4 is in results/multiroom_planner_val/.
Each folder's results.json holds the exact command (meta.command). The KeyCorridor rows ran before
goals of missions that act on objects were kept until acted on; their commands give the same runs with
`--planner plugins.reach.rule=arrival` added (results/kc_val/ has the current rule).
"""

import sys
from pathlib import Path

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE.parent))
from planner_val_table import planner_table  # noqa: E402

ROWS = ("GoToObjMazeS4G2Close", "GoToObjMazeS4G1", "KeyCorridorS3R3")
ORDER = [f"{row}_s{s}" for row in ROWS for s in (2, 8)]
WHAT = {name: f"{name.rsplit('_', 1)[0]}, S={name.rsplit('_s', 1)[1]}" for name in ORDER}
text = planner_table(HERE, ORDER, WHAT, count=None)
(HERE / "table.md").write_text(text)
print(text, end="")
