"""Collect results/turn_loops_val/*/results.json into table.md (run: python results/turn_loops_val/summarize.py).

`--planner plugins.noop_explore.turn_loops=loop` (facing again, by turns alone, a direction already faced in the same cell makes
the turns of that loop no-ops where they were taken, so exploration starts there) on top of Table 1's
Adaptformer settings before it (warm_start, explore_noops, noop_scope=local, turns_last; MultiRoom with 16
chains), then `--planner plugins.noop_explore.enter_cleared=true` on top of that (after an exploration step made the cell ahead
enterable, step into it; an exploration step facing an enterable cell enters it first), then
`--planner plugins.noop_explore.turn_loops=cell` on top of both (a closed loop records every turn taken in the cell since
arriving, not only the loop's), on VALIDATION maps
with Table 1's Adaptformer checkpoints; and, for comparison, LEAP's Table 1 checkpoints with the same
exploration settings (folder leap/). The maze rows use 40 maps (one start
each), MultiRoom 60 runs, KeyCorridor 3 seeds x 20 maps. Each folder is the --out of its command (in the
table); the *_base folders of G2Close, G1, MultiRoom and KeyCorridor are copies of
results/turns_last_val/*_turns_last, the same commands. Below the table: per row, the episodes that
turn_loops turned from failure into success and back (same maps, same starts).

The *_retrained and *_loop_cell folders use the checkpoints of a later run of the same Table 1 benchmark
commands from an empty work dir (training with 1 thread beside another fit; the earlier maze checkpoint
was trained with 2 threads alone, and floating-point order differs): *_retrained repeats the
turn_loops + enter_cleared command with them, *_loop_cell adds loop_scope=cell; the two are paired.
"""

import json
import sys
from pathlib import Path

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE.parent))
from planner_val_table import planner_table  # noqa: E402

ROWS = ["GoToObjMazeS4G2", "GoToObjMazeS4G2Close", "GoToObjMazeS4G1", "MultiRoomN2S4", "KeyCorridorS3R3"]
SETTINGS = {"base": "without", "turn_loops": "turn_loops", "enter_cleared": "turn_loops + enter_cleared",
            "retrained": "turn_loops + enter_cleared, retrained checkpoint",
            "loop_cell": "turn_loops + enter_cleared + loop_scope=cell, retrained checkpoint"}
ORDER = [f"{r}_{s}" for r in ROWS for s in SETTINGS]
LABEL = {f"{r}_{s}": f"{r}, {label}" for r in ROWS for s, label in SETTINGS.items()}
# LEAP (its checkpoints of Table 1, oracle goals, open-loop plans) with the same exploration settings
# (warm_start applies to replanning every step only, so it is left out): leap/<row>
ORDER += [f"leap/{r}" for r in ROWS]
LABEL |= {f"leap/{r}": f"{r}, LEAP with explore_noops, noop_scope=local, turns_last, turn_loops, enter_cleared"
          for r in ROWS}


def paired(row: str, a_name: str, b_name: str) -> str | None:
    files = [HERE / f"{row}_{s}" / "results.json" for s in (a_name, b_name)]
    if not all(f.exists() for f in files):
        return None
    a, b = (json.loads(f.read_text())["episodes"][row] for f in files)
    assert [(x["seed"], x["start_index"]) for x in a] == [(y["seed"], y["start_index"]) for y in b]
    won = sum(not x["success"] and y["success"] for x, y in zip(a, b))
    lost = sum(x["success"] and not y["success"] for x, y in zip(a, b))
    return f"- {row}: {len(a)} episodes, {SETTINGS[b_name]} against {SETTINGS[a_name]}: won {won}, lost {lost}"


pairs = [paired(r, a, b) for r in ROWS for a, b in (("base", "turn_loops"), ("turn_loops", "enter_cleared"),
                                                     ("enter_cleared", "retrained"), ("retrained", "loop_cell"))]
text = (planner_table(HERE, ORDER, LABEL, count=None, digits=1) + "\n"
        + "\n".join(p for p in pairs if p) + "\n")
(HERE / "table.md").write_text(text)
print(text, end="")
