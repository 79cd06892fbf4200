"""State extraction and the goal oracle (numpy only)."""

from __future__ import annotations

import numpy as np
from minigrid.core.constants import OBJECT_TO_IDX

AGENT_IDX = OBJECT_TO_IDX["agent"]  # 10


def extract_state(env, grid: bool = True) -> dict:
    """Full-grid state: ``grid (W, H, 3) uint8`` with the agent cell set to ``(10, 0, dir)``,
    ``pos (2,) int64``, ``direction int``, ``carrying int`` (type index, 0 = nothing),
    ``mission str``. ``grid=False``: no grid (``envs/view.py`` sets the belief's)."""
    u = env.unwrapped
    x, y = int(u.agent_pos[0]), int(u.agent_pos[1])
    d = int(u.agent_dir)
    cells = None
    if grid:
        cells = u.grid.encode().astype(np.uint8)
        cells[x, y] = (AGENT_IDX, 0, d)
    carrying = 0 if u.carrying is None else int(OBJECT_TO_IDX[u.carrying.type])
    return {
        "grid": cells,
        "pos": np.array([x, y], dtype=np.int64),
        "direction": d,
        "carrying": carrying,
        "mission": str(u.mission),
    }


def _no_view(self) -> dict:
    return {"image": None, "direction": self.agent_dir, "mission": self.mission}


def skip_view(env):
    """Make ``env`` return observations without the agent-view image (``"image": None``) and return it.

    MiniGrid renders the 7x7 partial view after every step and reset (``gen_obs``), a tenth of a
    rollout's time; planners read the full-grid state through ``extract_state`` instead, so rollouts
    skip it. Rendering (``get_frame``), the bot and the mission verifier do not use ``gen_obs``."""
    u = env.unwrapped
    u.gen_obs = _no_view.__get__(u)
    return env


def _cells(poss):
    return [(int(p[0]), int(p[1])) for p in poss]


def _obj_cells(env, objs):
    out = []
    for o in objs:
        if o is env.unwrapped.carrying:
            continue
        if o.cur_pos is not None and o.cur_pos[0] >= 0:
            out.append((int(o.cur_pos[0]), int(o.cur_pos[1])))
    return out


def _groups(instr, env, done: bool, now: bool = False):
    """Remaining goal cells per open clause, in the order the clauses must be done; ``now``: only the
    clauses the mission can take now (the first open side of a "then" / "after you", see next_goals)."""
    from minigrid.envs.babyai.core.verifier import (
        AfterInstr,
        AndInstr,
        BeforeInstr,
        GoToInstr,
        OpenInstr,
        PickupInstr,
        PutNextInstr,
    )

    if done:
        return []
    if isinstance(instr, GoToInstr):
        return [_cells(instr.desc.obj_poss)]
    if isinstance(instr, OpenInstr):
        return [[c for c, o in zip(_cells(instr.desc.obj_poss), instr.desc.obj_set) if not o.is_open]
                or _cells(instr.desc.obj_poss)]
    if isinstance(instr, PickupInstr):
        return [_obj_cells(env, instr.desc.obj_set)]
    if isinstance(instr, PutNextInstr):
        carried = env.unwrapped.carrying
        move = [] if carried is not None and any(carried is o for o in instr.desc_move.obj_set) \
            else _obj_cells(env, instr.desc_move.obj_set)
        return [move + _cells(instr.desc_fixed.obj_poss)]
    if isinstance(instr, AndInstr):
        return _groups(instr.instr_a, env, instr.a_done == "success", now) + _groups(
            instr.instr_b, env, instr.b_done == "success", now)
    if isinstance(instr, (BeforeInstr, AfterInstr)):
        first, first_done, then, then_done = instr.instr_a, instr.a_done, instr.instr_b, instr.b_done
        if isinstance(instr, AfterInstr):  # "a after you b": b first
            first, first_done, then, then_done = then, then_done, first, first_done
        head = _groups(first, env, first_done == "success", now)
        if now and first_done != "success":
            return head
        return head + _groups(then, env, then_done == "success", now)
    raise TypeError(f"unsupported instruction {type(instr).__name__}")


def remaining_goal_groups(env) -> list[np.ndarray]:
    """Like :func:`remaining_goals` but one ``(n_i, 2)`` array per open clause (in order)."""
    u = env.unwrapped
    done = bool(getattr(u, "mission_done", False))
    instr = getattr(u, "instrs", None)
    if instr is not None:
        groups = _groups(instr, env, done)
    else:
        groups = [] if done else [[
            (x, y) for x in range(u.width) for y in range(u.height)
            if (c := u.grid.get(x, y)) is not None and c.type == "goal"
        ]]
    return [np.array(g, dtype=np.int64).reshape(-1, 2) for g in groups]


def next_goals(env) -> np.ndarray:
    """``(G, 2) int64``: the rows of :func:`remaining_goals` whose reaching completes a clause the mission
    can take now: both sides of an "and", only the first open side of a "then" / "after you" (BabyAI
    counts the second side once the first is done). The same as ``remaining_goals`` for missions
    without sequence clauses."""
    rest = remaining_goals(env)
    instr = getattr(env.unwrapped, "instrs", None)
    if instr is None or not len(rest):
        return rest
    now = {(int(c[0]), int(c[1])) for g in _groups(instr, env, False, now=True) for c in g}
    keep = [i for i, c in enumerate(rest) if (int(c[0]), int(c[1])) in now]
    return rest[keep].reshape(-1, 2)


def remaining_goals(env) -> np.ndarray:
    """``(G, 2) int64`` cells of the mission's targets not yet reached.

    All objects matching a description count. Clauses are interleaved round-robin in the order
    they must be done (row 0 is a target of the first open clause, row 1 of the second one, ...),
    so truncating to ``G_MAX`` rows keeps every clause represented. MultiRoom: the goal square.
    Empty ``(0, 2)`` once the mission is complete.
    """
    groups = remaining_goal_groups(env)
    out, seen = [], set()
    for i in range(max((len(g) for g in groups), default=0)):
        for g in groups:
            if i < len(g):
                c = (int(g[i][0]), int(g[i][1]))
                if c not in seen:
                    seen.add(c)
                    out.append(c)
    return np.array(out, dtype=np.int64).reshape(-1, 2)


def padded_goals(env, g_max: int) -> np.ndarray:
    """``remaining_goals`` truncated / padded with ``-1`` to ``(g_max, 2)``."""
    g = remaining_goals(env)[:g_max]
    out = np.full((g_max, 2), -1, dtype=np.int64)
    out[: len(g)] = g
    return out
