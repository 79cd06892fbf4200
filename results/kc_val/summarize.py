"""Collect results/kc_val/*/results.json into table.md (run: python results/kc_val/summarize.py).

Why Adaptformer trails LEAP on KeyCorridorS3R3: planner variants of the Table 1 Adaptformer checkpoint on
VALIDATION maps (adaptformer test --split val, 3 seeds x 20 initialisations), all with Table 1's
warm_start, explore_noops and noop_scope=local. Each folder's results.json holds the exact command
(meta.command); `python results/kc_val/trace.py <folder>` replays its failures and counts how far
each failed run got (key, unlocked door, facing the ball, with the key in hand).
"""

import sys
from pathlib import Path

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE.parent))
from planner_val_table import planner_table  # noqa: E402

ORDER = ["arrival", "oracle", "act_in_place", "act_in_place_s8"]
WHAT = {
    "arrival": "goal and sub-goal reached on arrival (`reach=arrival`, the rule before this change)",
    "oracle": "oracle goal (the ball until picked up) and no sub-goal, as LEAP",
    "act_in_place": "the ball reached once picked up, the sub-goal once left (`reach=mission`, the default)",
    "act_in_place_s8": "the default rule with 8 Gibbs chains instead of 2",
}
text = planner_table(HERE, ORDER, WHAT, count=None, digits=1)
(HERE / "table.md").write_text(text)
print(text, end="")
