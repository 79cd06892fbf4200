"""Collect results/maze_planner_val/*/results.json into table.md (run: python results/maze_planner_val/summarize.py).

Planner settings of one checkpoint (configs/maze.yaml, best val/success) on 20 VALIDATION maps of
GoToObjMazeS4G2 (adaptformer test --split val: seeds 500,000+, not the test maps), one start each.
Each folder's results.json holds the exact command (meta.command) and the planner settings used.
"""

import json
from pathlib import Path

HERE = Path(__file__).parent
ORDER = ("proposal", "nearest", "warm_start", "execute_horizon", "temperature_0.5", "argmax", "oracle_goals")

lines = ["| planner setting | success % (20 maps) | SPL | successful length / BFS optimum | stall rate | command |",
         "|---|---|---|---|---|---|"]
for name in ORDER:
    f = HERE / name / "results.json"
    if not f.exists():
        continue
    d = json.loads(f.read_text())
    (s,) = d["summaries"].values()
    cmd = d["meta"]["command"].split(" --out ")[0]
    lines.append(f"| {name} | {100 * s['success_mean']:.0f} | {s['spl']:.2f} | {s['mean_length_success']:.0f} / "
                 f"{s['mean_optimal_success']:.0f} | {s['stall_rate']:.2f} | `{cmd}` |")
text = "\n".join(lines) + "\n"
(HERE / "table.md").write_text(text)
print(text, end="")
