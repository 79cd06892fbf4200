"""Hindsight relabelling of the online phase's own episodes (`adaptformer finetune`).


A rollout that completed its mission is kept as it ran: its returns-to-go come from the steps it
actually took (``data.windows.episode_rtg``), so a shorter success teaches a higher return. A rollout
that failed is relabelled to a mission it did complete: it went somewhere. The relabelled goal is the
place it got farthest from its start (Manhattan distance of the agent's cell; the first arrival there,
so the loops after it are cut), the episode ends at that arrival as a success, and its goal sets
become that one cell, as a demonstration's would. How the goal is written follows the level's own
goals: a goal the agent stands on (MiniGrid's goal square, MultiRoom) is the agent's cell; a goal it
faces (the BabyAI objects of GoTo missions) is the cell in front of it. The episode is marked
``hindsight``, so goal augmentation does not learn the relabelled cell as the mission's goal; the
transformer does, and learns which actions reach a cell, door openings and moved blockers included.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from minigrid.core.constants import OBJECT_TO_IDX

from adaptformer import DIR_VEC
from adaptformer.envs.experts import EpisodeRecord

GOAL_SQUARE = OBJECT_TO_IDX["goal"]


def stands_on_goal(ep: EpisodeRecord) -> bool:
    """True when the level's goals are cells the agent stands on (a goal square at the first goal)."""
    g = np.asarray(ep.goals)[0]
    ok = g[:, 0] >= 0
    if not ok.any():
        return False
    x, y = (int(v) for v in g[ok][0])
    grid = np.asarray(ep.grid)[0]
    return 0 <= x < grid.shape[0] and 0 <= y < grid.shape[1] and int(grid[x, y, 0]) == GOAL_SQUARE


def farthest_step(ep: EpisodeRecord) -> int:
    """The first step at which the agent's cell is farthest (Manhattan) from its start cell."""
    pos = np.asarray(ep.pos)
    d = np.abs(pos - pos[0]).sum(1)
    return int(np.argmax(d))  # the first maximum


def reached_goals_step(ep: EpisodeRecord) -> int:
    """The last step at which the episode completed one of its mission's goals (its remaining goals got
    fewer), 0 when it completed none."""
    n = (np.asarray(ep.goals)[:, :, 0] >= 0).sum(1)
    drops = np.flatnonzero(n[1:] < n[:-1])
    return int(drops[-1]) + 1 if len(drops) else 0


def relabel(ep: EpisodeRecord) -> EpisodeRecord | None:
    """The episode as the replay buffer keeps it: itself when it succeeded; when it failed, the
    hindsight episode described in the module docstring, or None when the agent never left its cell
    (there is nothing it reached)."""
    if bool(ep.success):
        return ep
    pos = np.asarray(ep.pos)
    direction = np.asarray(ep.direction)
    k = farthest_step(ep)
    if k == 0:
        return None
    if stands_on_goal(ep):
        goal = pos[k]
    else:
        goal = pos[k] + np.asarray(DIR_VEC[int(direction[k]) % 4])
    g_max = np.asarray(ep.goals).shape[1]
    goals = np.full((k + 1, g_max, 2), -1, np.int64)
    goals[:k, 0] = goal  # the last state has none left: the relabelled mission is complete there
    rewards = np.zeros(k, np.float32)
    rewards[-1] = 1.0
    own = None if ep.expert_action is None else np.asarray(ep.expert_action)[:k]
    return replace(
        ep, grid=np.asarray(ep.grid)[: k + 1], pos=pos[: k + 1], direction=direction[: k + 1],
        carrying=np.asarray(ep.carrying)[: k + 1], goals=goals, actions=np.asarray(ep.actions)[:k],
        rewards=rewards, success=True, expert_action=own, hindsight=True,
    )
