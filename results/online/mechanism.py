"""What the online rollouts did, round by round, read from each run's replay buffer: toggle actions per
episode (door openings: the skill G2Close needs and the demonstrations never show), the share of episodes
that left the room they started in, the rollouts' own success (from state.json), and the mean length of
the successes kept as they ran and of the relabelled failures, each beside its length once its loops are
cut (adaptformer/online/hindsight.py `cut_loops`; in a run with --cut-loops the two are the same).

    python results/online/mechanism.py RUN [RUN ...] > results/online/mechanism.md

RUN: the --out folder of `adaptformer finetune` (its buffer/ datasets are read; the light copies under
results/online/runs/ hold no buffer). The buffer keeps every episode whose agent moved (the ones that
never left their cell are dropped), so the shares are over those.
"""

from __future__ import annotations

import json
import sys
from collections import deque
from pathlib import Path

import numpy as np
from minigrid.core.constants import OBJECT_TO_IDX

from adaptformer.data.storage import is_complete, load_dataset
from adaptformer.online.hindsight import loop_free_steps

TOGGLE = 5
BOUNDARY = {OBJECT_TO_IDX["wall"], OBJECT_TO_IDX["door"]}


def rooms(grid: np.ndarray) -> np.ndarray:
    """(W, H) room index of every cell of a symbolic grid (-1: walls and doors), by flood fill."""
    W, H = grid.shape[:2]
    out = np.full((W, H), -1, np.int64)
    k = 0
    for x in range(W):
        for y in range(H):
            if out[x, y] >= 0 or int(grid[x, y, 0]) in BOUNDARY:
                continue
            q = deque([(x, y)])
            out[x, y] = k
            while q:
                a, b = q.popleft()
                for c, d in ((a + 1, b), (a - 1, b), (a, b + 1), (a, b - 1)):
                    if 0 <= c < W and 0 <= d < H and out[c, d] < 0 and int(grid[c, d, 0]) not in BOUNDARY:
                        out[c, d] = k
                        q.append((c, d))
            k += 1
    return out


def left_start_room(ep) -> bool:
    r = rooms(np.asarray(ep.grid)[0])
    seen = {int(r[int(p[0]), int(p[1])]) for p in np.asarray(ep.pos)} - {-1}
    return len(seen) > 1


def lengths(eps: list) -> str:
    """Mean length of these episodes, and once their loops are cut: "L → l", "-" for none."""
    if not eps:
        return "-"
    return f"{np.mean([len(e) for e in eps]):.1f} → {np.mean([len(loop_free_steps(e)) for e in eps]):.1f}"


def main(runs: list[str]) -> None:
    print("| run | round | online success % | episodes kept | toggles / episode | left the start room % | "
          "successes' length → loops cut | relabelled failures' length → loops cut |")
    print("|---|---|---|---|---|---|---|---|")
    for run in map(Path, runs):
        settings = json.loads((run / "finetune.json").read_text())["settings"]
        state = json.loads((run / "state.json").read_text())
        for r in state["rounds"]:
            path = run / "buffer" / f"{settings['env']}-online-r{r['round']:03d}-v0"
            eps = load_dataset(path)[0] if is_complete(path) else []
            tog = np.mean([int((e.actions == TOGGLE).sum()) for e in eps]) if eps else float("nan")
            left = 100 * np.mean([left_start_room(e) for e in eps]) if eps else float("nan")
            print(f"| {run.name} | {r['round']} | {100 * r['rollouts']['success_rate']:.0f} | {len(eps)} | "
                  f"{tog:.2f} | {left:.0f} | {lengths([e for e in eps if not e.hindsight])} | "
                  f"{lengths([e for e in eps if e.hindsight])} |")


if __name__ == "__main__":
    main(sys.argv[1:])
