"""Where a checkpoint's sub-goal proposals lie, relative to the goal the planner conditions on.

    python results/subgoal/subgoal_quality.py CKPT ENV [--maps 10] [--planner KEY=VALUE ...]

Runs the first --maps test maps (start 0) one at a time with the checkpoint's planner and, at every
replan that conditions on a goal and a sub-goal, measures cell distances on the map (BFS over
cells; walls, closed doors and objects block, the goal's own cell is the source): d(a, g) from the
agent to the slot-0 goal, d(s, g) from the sub-goal, d(a, s) from the agent to the sub-goal. Prints
one line: the share of replans with a sub-goal, and among those the share whose sub-goal is

- nearer the goal than the agent (d(s, g) < d(a, g)),
- on a shortest path to it (d(a, s) + d(s, g) == d(a, g), the agent's own cell excluded),
- the agent's own cell,
- farther from the goal than the agent, or unreachable.

A sub-goal off the path to the goal pulls the plan away from it: the model was trained on windows
whose sub-goal is where the demonstration went (the window's last cell), always on the way.
"""

from __future__ import annotations

import sys
from collections import deque
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "explore_noops"))
from goal_accuracy import replan_args, replan_episodes  # noqa: E402  (results/explore_noops/goal_accuracy.py)

PASSABLE = {1, 3, 8, 10}  # empty, floor, goal square, the agent's own cell
DOOR = 4


def distances(grid: np.ndarray, source: tuple[int, int]) -> np.ndarray:
    """BFS steps from source to every cell over passable cells (open doors pass); -1 unreachable."""
    W, H = grid.shape[:2]
    free = np.isin(grid[..., 0], list(PASSABLE)) | ((grid[..., 0] == DOOR) & (grid[..., 2] == 0))
    dist = np.full((W, H), -1, dtype=np.int64)
    dist[source] = 0
    queue = deque([source])
    while queue:
        x, y = queue.popleft()
        for nx, ny in ((x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1)):
            if 0 <= nx < W and 0 <= ny < H and dist[nx, ny] < 0 and free[nx, ny]:
                dist[nx, ny] = dist[x, y] + 1
                queue.append((nx, ny))
    return dist


def classify(grid: np.ndarray, agent, goal, sub) -> str:
    """'own' | 'path' | 'nearer' | 'farther' for one replan (see the module docstring)."""
    agent, goal, sub = (tuple(int(v) for v in c) for c in (agent, goal, sub))
    if sub == agent:
        return "own"
    to_goal = distances(grid, goal)
    d_ag, d_sg = int(to_goal[agent]), int(to_goal[sub])
    if d_ag < 0 or d_sg < 0:
        return "farther"
    d_as = int(distances(grid, agent)[sub])
    if d_as >= 0 and d_as + d_sg == d_ag:
        return "path"
    return "nearer" if d_sg < d_ag else "farther"


def main(argv=None) -> int:
    args = replan_args(argv, __doc__, ["plugins.warm_start={}", "plugins.noop_explore.scope=local",
                                       "plugins.noop_explore.turns_last=true", "plugins.noop_explore.turn_loops=loop",
                                       "plugins.noop_explore.enter_cleared=true"],
                       "planner settings (default: Table 1's extended planner plug-ins)")

    counts = {"own": 0, "path": 0, "nearer": 0, "farther": 0}
    seen = {"replans": 0, "with_sub": 0}

    def on_replan(env, state, mem):
        goals = [g for g in mem.goals if g[0] >= 0]  # the tokens the replan conditioned on
        seen["replans"] += 1
        sub = mem.subgoal
        if goals and sub is not None and sub[0] >= 0:
            seen["with_sub"] += 1
            counts[classify(state["grid"], state["pos"], goals[0], sub)] += 1

    planner, episodes, successes = replan_episodes(args.ckpt, args.env, args.maps, args.planner, on_replan)
    replans, with_sub = seen["replans"], seen["with_sub"]
    if not with_sub:
        print(f"{args.env}: {replans} replans, none with a goal and a sub-goal (goal_source {planner.goal_source!r})")
        return 1
    share = {k: v / with_sub for k, v in counts.items()}
    print(f"{args.env}: {episodes} episodes, {successes} successes, {replans} replans, {with_sub / replans:.1%} "
          f"with a sub-goal; of those the sub-goal is on a shortest path to the slot-0 goal in {share['path']:.1%}, "
          f"off it but nearer the goal than the agent in {share['nearer']:.1%}, the agent's own cell in "
          f"{share['own']:.1%}, farther or unreachable in {share['farther']:.1%}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
