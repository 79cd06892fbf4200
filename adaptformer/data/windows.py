"""Training windows over demonstration episodes (the batch format of docs/architecture.md).

A window of ``H`` steps starts at every step ``t0`` (``0 <= t0 < T``) of every episode of
``T`` actions. Step ``t`` of the window is episode step ``t0 + t``; it is valid while
``t0 + t < T``. Past the end: ``actions = PAD_ACTION``, ``rtg = 0``, ``valid = False`` and the
state (``pos``, ``direction``, ``carrying``) repeats the episode's final state (the one after
its last action).

Rewards for the return-to-go: ``r_t = +1`` on the step that completes the mission (the last
step of a successful episode), ``-1`` on every other step; ``rtg_t = sum_{k >= t} r_k`` to the
episode's end. ``subgoal`` is the agent position at the window's last valid step. ``goal_togo``
is the number of steps from each step to the one at which the demonstration reaches the goal that
comes first (see ``reached_first``), -1 where it never does (and on padding). ``hindsight`` (only when
some episode was relabelled in hindsight) marks the windows whose goals are what the episode reached.

``expert`` marks the valid steps whose action is a training target: every valid step, except the
random actions of a perturbed expert (``bot_noiseP`` / ``bfs_noiseP``, flagged per step in the
dataset), which stay in the window as context (the states they led to are real) but are not taught
as the policy's actions.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import torch
from torch.utils.data import Dataset

from adaptformer import DIR_VEC, PAD_ACTION

from .tokenizer import MissionTokenizer


def step_rewards(n_actions: int, success: bool) -> np.ndarray:
    """``(T,)`` float32: -1 per step, +1 on the last step of a successful episode."""
    r = -np.ones(n_actions, dtype=np.float32)
    if success and n_actions > 0:
        r[-1] = 1.0
    return r


def episode_rtg(n_actions: int, success: bool) -> np.ndarray:
    """``(T,)`` float32 return-to-go ``rtg_t = sum_{k>=t} r_k`` (see ``step_rewards``)."""
    return np.cumsum(step_rewards(n_actions, success)[::-1])[::-1].astype(np.float32)


def goal_change_steps(goals: np.ndarray) -> np.ndarray:
    """``(T+1,)`` per step t of an episode with remaining goals ``(T+1, G, 2)``: the first state
    from t on in which the remaining-goal set has changed (a goal was reached), else the last state."""
    n = len(goals)
    differs = (goals[1:] != goals[:-1]).any(axis=tuple(range(1, goals.ndim)))  # (T,) the set changes from t to t + 1
    nxt = np.where(differs, np.arange(1, n), n)  # (T,) t + 1 where it changes, else "none"
    later = np.minimum.accumulate(nxt[::-1])[::-1]  # (T,) the first change at or after t
    return np.append(np.where(later == n, n - 1, later), n - 1).astype(np.int64)


def goal_steps_to_go(goals: np.ndarray, success: bool) -> np.ndarray:
    """``(T,)`` float32: steps from each step t < T to the state in which the demonstration reaches
    its next goal (the first goal of ``reached_first``); -1 where none is reached from t on."""
    n = len(goals)
    change = goal_change_steps(goals)[:-1]  # (T,)
    # a goal is reached when the set changes from t on, or the mission ends done
    reached = (goals[:-1] != goals[change]).any(axis=tuple(range(1, goals.ndim))) | bool(success)
    togo = (change - np.arange(n - 1)).astype(np.float32)
    return np.where(reached, togo, -1.0).astype(np.float32)


def reached_first(goals: np.ndarray, pos: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """Goals (T+1, G, 2) reordered so that, at each step, the goal the demonstration reaches next comes first.

    A mission like "go to a red ball" matches every red ball, in no particular order; the agent
    goes to one of them. That one is the goal the agent faces (or stands on) at the last step before
    the remaining-goal set next changes, or at the episode's end. Goal conditioning and the
    relative-goal feature read the first goal, so it has to be the one the actions lead to.
    """
    changes = goal_change_steps(goals)  # the next state (from t on) in which a goal was reached, or the end
    goals = goals.copy()
    for t in range(len(goals) - 1, -1, -1):
        change = changes[t]
        front = pos[change] + np.asarray(DIR_VEC[int(direction[change]) % 4])
        g = goals[t]
        ok = g[:, 0] >= 0
        if ok.sum() < 2:
            continue
        d = np.minimum(np.abs(g - front).sum(1), np.abs(g - pos[change]).sum(1))
        order = np.argsort(np.where(ok, d, np.iinfo(np.int64).max), kind="stable")
        goals[t] = g[order]
    return goals


def split_episodes(n_episodes: int, val_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Deterministic split of episode indices into ``(train, val)``, sorted.

    ``val`` holds ``round(val_fraction * n)`` episodes (at least 1 when ``val_fraction > 0``
    and ``n >= 2``; never all of them).
    """
    if not 0.0 <= val_fraction < 1.0:
        raise ValueError(f"val_fraction must be in [0, 1), got {val_fraction}")
    n_val = int(round(val_fraction * n_episodes))
    if val_fraction > 0 and n_episodes >= 2:
        n_val = max(1, n_val)
    n_val = min(n_val, max(0, n_episodes - 1))
    perm = np.random.default_rng(int(seed)).permutation(n_episodes)
    return np.sort(perm[n_val:]), np.sort(perm[:n_val])


class WindowDataset(Dataset):
    """All ``H``-step windows of a list of episodes, precomputed into tensors.

    ``episodes``: EpisodeRecord-like objects (``grid (T+1, W, H, 3)``, ``pos``, ``direction``,
    ``carrying``, ``goals (T+1, G, 2)``, ``actions (T,)``, ``mission``, ``success``).
    ``grid_size``: ``(W, H)`` to pad every grid to (default: the largest in ``episodes``);
    padding cells are 0 ("unseen"). Items are dicts with the keys of docs/architecture.md.
    """

    def __init__(
        self,
        episodes: Sequence,
        horizon: int,
        tokenizer: MissionTokenizer,
        max_mission_len: int,
        max_clauses: int,
        grid_size: tuple[int, int] | None = None,
    ):
        if horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {horizon}")
        self.horizon = H = int(horizon)
        eps = [e for e in episodes if len(e.actions) > 0]
        self.n_episodes = len(eps)
        if grid_size is None:
            grid_size = (
                max((e.grid.shape[1] for e in eps), default=1),
                max((e.grid.shape[2] for e in eps), default=1),
            )
        W, Hg = int(grid_size[0]), int(grid_size[1])
        self.grid_size = (W, Hg)
        g = max((e.goals.shape[1] for e in eps), default=1)

        # One row per window start: the start state's grid is the only per-window map.
        n = sum(len(e.actions) for e in eps)
        self._grid = torch.zeros((n, W, Hg, 3), dtype=torch.uint8)
        pos = np.zeros((n, H, 2), np.int64)
        direction = np.zeros((n, H), np.int64)
        carrying = np.zeros((n, H), np.int64)
        actions = np.full((n, H), PAD_ACTION, np.int64)
        rtg = np.zeros((n, H), np.float32)
        goal_togo = np.full((n, H), -1.0, np.float32)
        valid = np.zeros((n, H), bool)
        expert = np.zeros((n, H), bool)
        goals = np.full((n, g, 2), -1, np.int64)
        subgoal = np.zeros((n, 2), np.int64)
        ep_index = np.zeros(n, np.int64)
        # relabelled episodes (EpisodeRecord.hindsight) mark their windows; the key is in the batch only
        # when some episode is relabelled, so demonstration batches keep their format
        self.has_hindsight = any(bool(getattr(e, "hindsight", False)) for e in eps)
        hindsight = np.zeros(n, bool)
        t0_index = np.zeros(n, np.int64)
        missions = np.zeros((max(1, len(eps)), max_mission_len), np.int64)
        clauses = np.zeros((max(1, len(eps)), max_clauses, max_mission_len), np.int64)

        row = 0
        for ei, e in enumerate(eps):
            T = len(e.actions)
            missions[ei] = tokenizer.encode(e.mission, max_mission_len)
            clauses[ei] = tokenizer.encode_clauses(e.mission, max_clauses, max_mission_len)
            ertg = episode_rtg(T, bool(e.success))
            # Pad the per-step arrays with H copies of the final state / PAD action.
            idx = np.minimum(np.arange(T + H), T)
            e_pos = np.asarray(e.pos)[idx]
            e_dir = np.asarray(e.direction)[idx]
            e_car = np.asarray(e.carrying)[idx]
            e_act = np.concatenate([np.asarray(e.actions, np.int64), np.full(H, PAD_ACTION, np.int64)])
            e_rtg = np.concatenate([ertg, np.zeros(H, np.float32)])
            e_togo = np.concatenate([goal_steps_to_go(np.asarray(e.goals), bool(e.success)),
                                     np.full(H, -1.0, np.float32)])
            own = getattr(e, "expert_action", None)
            own = np.ones(T, bool) if own is None else np.asarray(own, bool)
            e_own = np.concatenate([own, np.zeros(H, bool)])
            gw, gh = e.grid.shape[1], e.grid.shape[2]
            self._grid[row : row + T, :gw, :gh] = torch.from_numpy(np.ascontiguousarray(e.grid[:T]))
            ge = reached_first(np.asarray(e.goals), np.asarray(e.pos), np.asarray(e.direction))[:T]
            goals[row : row + T, : ge.shape[1]] = ge
            win = np.arange(T)[:, None] + np.arange(H)[None, :]  # (T, H) episode step per slot
            sl = slice(row, row + T)
            pos[sl] = e_pos[win]
            direction[sl] = e_dir[win]
            carrying[sl] = e_car[win]
            actions[sl] = e_act[win]
            rtg[sl] = e_rtg[win]
            goal_togo[sl] = e_togo[win]
            valid[sl] = win < T
            expert[sl] = e_own[win]
            last = np.minimum(np.arange(T) + H - 1, T - 1)
            subgoal[sl] = np.asarray(e.pos)[last]
            ep_index[sl] = ei
            hindsight[sl] = bool(getattr(e, "hindsight", False))
            t0_index[sl] = np.arange(T)
            row += T

        self.pos = torch.from_numpy(pos)
        self.direction = torch.from_numpy(direction)
        self.carrying = torch.from_numpy(carrying)
        self.actions = torch.from_numpy(actions)
        self.rtg = torch.from_numpy(rtg)
        self.goal_togo = torch.from_numpy(goal_togo)
        self.valid = torch.from_numpy(valid)
        self.expert = torch.from_numpy(expert)
        self.goals = torch.from_numpy(goals)
        self.subgoal = torch.from_numpy(subgoal)
        self.episode_index = torch.from_numpy(ep_index)
        self.hindsight = torch.from_numpy(hindsight)
        self.t0 = torch.from_numpy(t0_index)
        self._mission = torch.from_numpy(missions)
        self._clauses = torch.from_numpy(clauses)

    def __len__(self) -> int:
        return int(self.actions.shape[0])

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        return self.batch(i)

    def batch(self, index) -> dict[str, torch.Tensor]:
        """One window (an int) or a whole batch (an index tensor) in one gather, faster than collating items."""
        index = torch.as_tensor(index, dtype=torch.long)
        e = self.episode_index[index]
        out = {
            "grid": self._grid[index].long(),
            "pos": self.pos[index],
            "direction": self.direction[index],
            "carrying": self.carrying[index],
            "actions": self.actions[index],
            "rtg": self.rtg[index],
            "goal_togo": self.goal_togo[index],
            "valid": self.valid[index],
            "expert": self.expert[index],
            "mission": self._mission[e],
            "mission_clauses": self._clauses[e],
            "goals": self.goals[index],
            "subgoal": self.subgoal[index],
        }
        if self.has_hindsight:
            out["hindsight"] = self.hindsight[index]
        return out
