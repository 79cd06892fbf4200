"""What the agent has seen: the belief map of a limited field of view (``view: agent``).

With ``view: full`` (the paper's setting) the model reads the whole grid (``extract_state``). With
``view: agent`` it reads a *belief*: the cells observed so far through MiniGrid's own egocentric view
(``agent_view_size`` 7, walls occlude as ``gen_obs_grid`` computes it), each as it looked when last in
view, and every cell never seen set to MiniGrid's ``unseen`` index (0, a token of its own: the full
grid encodes an empty cell as 1). The agent knows its own pose and what it carries; its cell holds the
agent token as in the full-grid state, so the state dict has the same keys and shapes and everything
downstream (datasets, windows, the model, the planner) reads it unchanged.

The belief is updated from one view per step (49 cells), not rebuilt from the episode.
"""

from __future__ import annotations

import numpy as np
from minigrid.core.constants import DIR_TO_VEC, OBJECT_TO_IDX

from adaptformer import VIEWS
from adaptformer.envs.state import AGENT_IDX, extract_state

UNSEEN_IDX = OBJECT_TO_IDX["unseen"]  # 0
_EMPTY = (OBJECT_TO_IDX["empty"], 0, 0)


def check_view(view: str) -> str:
    """``view`` itself, or a one-line ValueError naming the valid ones."""
    if view not in VIEWS:
        raise ValueError(f"unknown view {view!r}: use one of {', '.join(VIEWS)} (full: the whole grid, as the paper; "
                         f"agent: what the agent has seen through its 7x7 view)")
    return view


def visible_cells(env) -> np.ndarray:
    """``(n, 2) int64``: the grid cells in the agent's view now, occlusion included: MiniGrid's
    ``gen_obs_grid`` visibility mask (walls and closed doors occlude, as with ``see_through_walls``
    False, whatever the env's own setting) mapped back to grid coordinates; cells off the grid dropped."""
    u = env.unwrapped
    vs = int(u.agent_view_size)
    top_x, top_y, _, _ = u.get_view_exts(vs)
    view = u.grid.slice(top_x, top_y, vs, vs)
    for _ in range(int(u.agent_dir) + 1):
        view = view.rotate_left()
    mask = view.process_vis(agent_pos=(vs // 2, vs - 1))
    i, j = np.nonzero(mask)  # view coordinates: the agent at (vs // 2, vs - 1), facing -j
    f = np.asarray(DIR_TO_VEC[int(u.agent_dir)], dtype=np.int64)
    r = np.array([-f[1], f[0]], dtype=np.int64)  # the agent's right
    cells = (np.asarray(u.agent_pos, dtype=np.int64)[None, :]
             + (vs - 1 - j)[:, None] * f[None, :] + (i - vs // 2)[:, None] * r[None, :])
    inside = (cells[:, 0] >= 0) & (cells[:, 0] < u.width) & (cells[:, 1] >= 0) & (cells[:, 1] < u.height)
    return cells[inside]


class Belief:
    """The cells an agent has seen in one episode, as last seen. ``update(env)`` after every reset and
    step; ``state(env)`` is ``extract_state`` with the belief for the grid."""

    def __init__(self):
        self.grid: np.ndarray | None = None  # (W, H, 3) uint8, the agent not drawn in; seen: seen_mask(grid)

    def reset(self) -> None:
        self.grid = None

    def update(self, env) -> None:
        u = env.unwrapped
        if self.grid is None or self.grid.shape[:2] != (u.width, u.height):
            self.grid = np.zeros((u.width, u.height, 3), dtype=np.uint8)  # every cell unseen (0, 0, 0)
        for x, y in visible_cells(env):
            c = u.grid.get(int(x), int(y))
            self.grid[x, y] = _EMPTY if c is None else c.encode()

    def state(self, env) -> dict:
        """The state dict of :func:`extract_state`, its ``grid`` what has been seen (unseen cells 0), the
        agent's cell ``(10, 0, direction)``. Updates the belief first."""
        self.update(env)
        s = extract_state(env, grid=False)
        grid = self.grid.copy()
        x, y = (int(v) for v in s["pos"])
        grid[x, y] = (AGENT_IDX, 0, s["direction"])
        s["grid"] = grid
        return s


class Observer:
    """One episode's state reader for a view: ``full`` reads the whole grid, ``agent`` the belief.
    ``reset()`` at the start of an episode, then ``state(env)`` after the reset and every step."""

    def __init__(self, view: str = "full"):
        self.view = check_view(view)
        self.belief = Belief() if view == "agent" else None

    def reset(self) -> None:
        if self.belief is not None:
            self.belief.reset()

    def state(self, env) -> dict:
        return extract_state(env) if self.belief is None else self.belief.state(env)


def seen_mask(grid: np.ndarray) -> np.ndarray:
    """``(..., W, H) bool``: the cells a state's grid holds (not the unseen token)."""
    return np.asarray(grid)[..., 0] != UNSEEN_IDX


__all__ = ["Belief", "Observer", "UNSEEN_IDX", "VIEWS", "check_view", "seen_mask", "visible_cells"]
