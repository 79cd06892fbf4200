"""Collect results/turns_last_val/*/results.json into table.md (run: python results/turns_last_val/summarize.py).

`--planner plugins.noop_explore.turns_last=true` (exploration steps draw the untried non-turn actions before the turns) against
the same settings without it, on VALIDATION maps, with Table 1's Adaptformer checkpoints and settings
(warm_start, explore_noops, noop_scope=local; MultiRoom with 16 chains as its Table 1 row). The maze rows
use 40 maps (one start each), MultiRoom 60 runs, KeyCorridor 3 seeds x 20 maps (its base folder is a copy
of results/kc_val/act_in_place). The commands are in the table; each folder is the --out
of its command. Below the table: per row, the episodes that turns_last turned from failure into success
and back (same maps, same starts).
"""

import json
import sys
from pathlib import Path

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE.parent))
from planner_val_table import planner_table  # noqa: E402

ROWS = ["GoToObjMazeS4G2Close", "GoToObjMazeS4G1", "MultiRoomN2S4", "KeyCorridorS3R3"]
# MultiRoom settings tried on top of turns_last (not kept: 1 run of 60 either way)
EXTRA = {"MultiRoomN2S4_turns_last_plan_length_horizon": "MultiRoomN2S4, turns_last, plan_length=horizon",
         "MultiRoomN2S4_turns_last_temperature_0.7": "MultiRoomN2S4, turns_last, temperature=0.7"}
ORDER = [f"{r}_{s}" for r in ROWS for s in ("base", "turns_last")] + list(EXTRA)
LABEL = {f"{r}_{s}": f"{r}, {'turns_last' if s == 'turns_last' else 'uniform draw'}" for r in ROWS
         for s in ("base", "turns_last")} | EXTRA


def paired(row: str) -> str:
    a, b = (json.loads((HERE / f"{row}_{s}" / "results.json").read_text())["episodes"][row]
            for s in ("base", "turns_last"))
    assert [(x["seed"], x["start_index"]) for x in a] == [(y["seed"], y["start_index"]) for y in b]
    won = sum(not x["success"] and y["success"] for x, y in zip(a, b))
    lost = sum(x["success"] and not y["success"] for x, y in zip(a, b))
    return f"- {row}: {len(a)} episodes, turns_last won {won} and lost {lost}"


text = planner_table(HERE, ORDER, LABEL, count=None, digits=1) + "\n" + "\n".join(paired(r) for r in ROWS) + "\n"
(HERE / "table.md").write_text(text)
print(text, end="")
