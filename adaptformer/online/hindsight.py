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

With ``cut_loops`` (``adaptformer finetune --cut-loops``) a kept episode also loses its loops: where it
came back to a state it had been in (the same grid, pose, carried object and goals left; under the
agent's view the same belief), the steps between the first visit and the last are left out. What
remains is a path of transitions the episode itself took, each from the state it was taken in, so it
is as real as the episode (under noisy actions too: every kept transition happened), only without
the detours; its returns-to-go count the steps of that path. Nothing in it knows about doors,
turns or cells: a state is the whole record of a step.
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


def state_keys(ep: EpisodeRecord) -> list[bytes]:
    """One key per state of the episode (T+1): equal exactly where the grid, the agent's cell and
    direction, what it carries and the goals left are all equal."""
    grid, pos, direction = np.asarray(ep.grid), np.asarray(ep.pos), np.asarray(ep.direction)
    carrying, goals = np.asarray(ep.carrying), np.asarray(ep.goals)
    return [b"".join((grid[t].tobytes(), pos[t].tobytes(), direction[t].tobytes(), carrying[t].tobytes(),
                      goals[t].tobytes())) for t in range(len(pos))]


def loop_free_steps(ep: EpisodeRecord) -> list[int]:
    """The steps of the episode that remain once its loops are cut: from each state the path jumps to
    that state's last visit and takes the step taken there, so every state is on it at most once and
    it ends in the episode's last state."""
    keys = state_keys(ep)
    last = {k: t for t, k in enumerate(keys)}
    steps, t = [], 0
    while True:
        t = last[keys[t]]
        if t == len(keys) - 1:
            return steps
        steps.append(t)
        t += 1


def cut_loops(ep: EpisodeRecord) -> EpisodeRecord:
    """The episode without its loops (module docstring): itself when it has none."""
    steps = loop_free_steps(ep)
    if len(steps) == len(ep.actions):
        return ep
    return _take(ep, [*steps, len(ep.actions)], steps)


def _take(ep: EpisodeRecord, states, steps, **changes) -> EpisodeRecord:
    """The episode holding only these states (indices of T+1) and steps (of T), with ``changes`` over it."""
    own = None if ep.expert_action is None else np.asarray(ep.expert_action)[steps]
    taken = dict(grid=np.asarray(ep.grid)[states], pos=np.asarray(ep.pos)[states],
                 direction=np.asarray(ep.direction)[states], carrying=np.asarray(ep.carrying)[states],
                 goals=np.asarray(ep.goals)[states], actions=np.asarray(ep.actions)[steps],
                 rewards=np.asarray(ep.rewards)[steps], expert_action=own)
    return replace(ep, **{**taken, **changes})


def relabel(ep: EpisodeRecord, cut: bool = False) -> EpisodeRecord | None:
    """The episode as the replay buffer keeps it: itself when it succeeded; when it failed, the
    hindsight episode described in the module docstring, or None when the agent never left its cell
    (there is nothing it reached); with ``cut``, either without its loops."""
    kept = _relabel(ep)
    return cut_loops(kept) if cut and kept is not None else kept


def _relabel(ep: EpisodeRecord) -> EpisodeRecord | None:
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
    return _take(ep, slice(k + 1), slice(k), goals=goals, rewards=rewards, success=True, hindsight=True)
