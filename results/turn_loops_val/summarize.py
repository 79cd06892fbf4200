"""Collect results/turn_loops_val/*/results.json into table.md (run: python results/turn_loops_val/summarize.py).

`--planner turn_loops=true` (facing again, by turns alone, a direction already faced in the same cell makes
the turns of that loop no-ops where they were taken, so exploration starts there) on top of Table 1's
Adaptformer settings before it (warm_start, explore_noops, noop_scope=local, turns_last; MultiRoom with 16
chains), on VALIDATION maps with Table 1's Adaptformer checkpoints. The maze rows use 40 maps (one start
each), MultiRoom 60 runs, KeyCorridor 3 seeds x 20 maps. Each folder is the --out of its command (in the
table); the *_base folders of G2Close, G1, MultiRoom and KeyCorridor are copies of
results/turns_last_val/*_turns_last, the same commands. Below the table: per row, the episodes that
turn_loops turned from failure into success and back (same maps, same starts).
"""

import json
import sys
from pathlib import Path

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE.parent))
from planner_val_table import planner_table  # noqa: E402

ROWS = ["GoToObjMazeS4G2", "GoToObjMazeS4G2Close", "GoToObjMazeS4G1", "MultiRoomN2S4", "KeyCorridorS3R3"]
ORDER = [f"{r}_{s}" for r in ROWS for s in ("base", "turn_loops")]
LABEL = {f"{r}_{s}": f"{r}, {'turn_loops' if s == 'turn_loops' else 'without'}" for r in ROWS
         for s in ("base", "turn_loops")}


def paired(row: str) -> str:
    a, b = (json.loads((HERE / f"{row}_{s}" / "results.json").read_text())["episodes"][row]
            for s in ("base", "turn_loops"))
    assert [(x["seed"], x["start_index"]) for x in a] == [(y["seed"], y["start_index"]) for y in b]
    won = sum(not x["success"] and y["success"] for x, y in zip(a, b))
    lost = sum(x["success"] and not y["success"] for x, y in zip(a, b))
    return f"- {row}: {len(a)} episodes, turn_loops won {won} and lost {lost}"


rows = [r for r in ROWS if all((HERE / f"{r}_{s}" / "results.json").exists() for s in ("base", "turn_loops"))]
text = planner_table(HERE, ORDER, LABEL, count=None, digits=1) + "\n" + "\n".join(paired(r) for r in rows) + "\n"
(HERE / "table.md").write_text(text)
print(text, end="")
