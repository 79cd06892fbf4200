"""What a MiniGrid cell is to an agent (stand on it, face it), read from ``extract_state`` dicts.

The planner's bookkeeping and its plug-ins ask these questions (was a goal reached, did an action
change anything, what is ahead); the answers depend on MiniGrid's grid encoding, so they live here.
"""

from __future__ import annotations

import numpy as np

from adaptformer import DIR_VEC

# MiniGrid OBJECT_TO_IDX empty, floor, goal, lava: cells the agent stands on rather than faces; an
# open door is a door (4) in state 0 (STATE_TO_IDX["open"]).
STAND_ON_TYPES = (1, 3, 8, 9)
DOOR_TYPE, DOOR_OPEN = 4, 0
_DIRS = np.array(DIR_VEC, dtype=np.int64)


def stand_on(cell: tuple) -> bool:
    """Whether a grid encoding (type, colour, state) is a cell the agent can stand on."""
    return bool(cell) and (cell[0] in STAND_ON_TYPES or (cell[0] == DOOR_TYPE and cell[2] == DOOR_OPEN))


def pose(state: dict) -> tuple:
    """(x, y, direction, carried object)."""
    return (int(state["pos"][0]), int(state["pos"][1]), int(state["direction"]), int(state.get("carrying", 0)))


def place(state: dict) -> tuple:
    """Cell, carried object and grid: everything but the direction (which the grid also holds at
    the agent's cell)."""
    x, y = int(state["pos"][0]), int(state["pos"][1])
    grid = np.array(state["grid"])
    grid[x, y] = 0
    return (x, y, int(state.get("carrying", 0)), grid.tobytes())


def front(state: dict) -> tuple:
    """(x, y) of the cell the agent faces."""
    return tuple(int(v) for v in np.asarray(state["pos"]) + _DIRS[int(state["direction"])])


def cell(grid: np.ndarray, xy: tuple) -> tuple:
    """The grid encoding (type, colour, state) of cell xy; () off the grid."""
    x, y = xy
    return tuple(int(v) for v in grid[x, y]) if 0 <= x < grid.shape[0] and 0 <= y < grid.shape[1] else ()


def ahead(state: dict) -> tuple:
    """The grid encoding of the cell the agent faces; () off the grid."""
    return cell(state["grid"], front(state))


def situation(state: dict) -> tuple:
    """Pose, carried object and the contents of the cell ahead: what decides whether an action acts
    (forward into a door that was opened since is a new situation)."""
    return pose(state) + ahead(state)


def local_situation(state: dict) -> tuple:
    """Carried object and the contents of the cell ahead, wherever the agent stands."""
    return (int(state.get("carrying", 0)),) + ahead(state)


def same_state(a: dict, b: dict) -> bool:
    """Two ``extract_state`` dicts with the same pose, carried object and grid (an action did nothing)."""
    return pose(a) == pose(b) and np.array_equal(a["grid"], b["grid"])


# ------------------------------------------------------------------ stalling actions of an episode
LEFT, RIGHT = 0, 1


def wasted_turns(actions) -> int:
    """Turns in place beyond the fewest that give the same net rotation, summed over turn runs.

    A run of consecutive left/right actions with net rotation r (mod 4) needs 0, 1 or 2 turns
    (r = 0, 1 or 3, 2); every extra turn in the run is a stalling action (e.g. left-right, or
    three lefts instead of one right).
    """
    total, run, net = 0, 0, 0

    def close(run, net):
        r = net % 4
        return run - (0 if r == 0 else 2 if r == 2 else 1)

    for a in actions:
        a = int(a)
        if a in (LEFT, RIGHT):
            run += 1
            net += 1 if a == RIGHT else -1
        else:
            total += close(run, net)
            run, net = 0, 0
    return total + close(run, net)


def stalling_actions(actions, noops) -> int:
    """Stalling actions of one episode: steps that left the state unchanged + wasted turns."""
    return int(sum(bool(n) for n in noops)) + wasted_turns(actions)


def cell_distances(free, target: tuple) -> dict:
    """Shortest 4-connected path lengths from target over the cells where the (W, H) bool map free is
    true: {cell: steps}, unreachable cells left out (the value-iteration probe's and tests' reference)."""
    from collections import deque

    W, H = free.shape
    dist, queue = {tuple(target): 0}, deque([tuple(target)])
    while queue:
        x, y = queue.popleft()
        for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            n = (x + dx, y + dy)
            if 0 <= n[0] < W and 0 <= n[1] < H and free[n] and n not in dist:
                dist[n] = dist[(x, y)] + 1
                queue.append(n)
    return dist
