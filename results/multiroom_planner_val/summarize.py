"""Collect results/multiroom_planner_val/*/results.json into table.md
(run: python results/multiroom_planner_val/summarize.py).

Planner settings of the Table 1 MultiRoomN2S4 Adaptformer checkpoint (configs/multiroom.yaml, one
100-step random walk, last checkpoint) on 60 VALIDATION runs (adaptformer test --split val: seeds
disjoint from the test runs), all with Table 1's warm_start, explore_noops and noop_scope=local.
Each folder's results.json holds the exact command (meta.command) and the planner settings used.
"""

import sys
from pathlib import Path

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE.parent))
from planner_val_table import planner_table  # noqa: E402

ORDER = ("base", "k10", "argmax", "s8", "s16", "s32")
WHAT = {"base": "config planner (K=4 iterations, S=2 samples)", "k10": "K=10 iterations", "argmax": "argmax",
        "s8": "S=8 samples", "s16": "S=16 samples", "s32": "S=32 samples"}
text = planner_table(HERE, ORDER, WHAT, count="runs", digits=1)
(HERE / "table.md").write_text(text)
print(text, end="")
