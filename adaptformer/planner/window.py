"""The planner's windows as model batches: building them from observed states, and model calls in chunks.

A window is one chain's plan of T steps: step 0 holds the current state, the later steps the
sampled actions and states. Rows are envs x chains; the map and mission tokens are the same in
every pass of a replan, so they are encoded once (``model.encode_static``) and sliced per chunk.
Batches are built on the model's device, from the host's states in one copy per tensor.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
import torch

from adaptformer import N_ACTIONS
from adaptformer.model.passes import PassOptions, padded_condition
from adaptformer.model.transformer import take_rows


@dataclass
class Plan:
    """Plans of N envs (what ``GibbsPlanner.plan`` returns): the chosen chain of each."""

    actions: torch.Tensor  # (N, T) long
    pos: torch.Tensor  # (N, T, 2) long, step 0 = current position
    direction: torch.Tensor  # (N, T) long
    energy: torch.Tensor  # (N,) energy of the chosen chain (NaN where one chain needs none to be picked)
    energy_trace: torch.Tensor  # (N, S, E): every chain's energy after init and each iteration (accept "lower")
    goals: torch.Tensor  # (N, G, 2) goal tokens used
    subgoal: torch.Tensor  # (N, 2)
    length: torch.Tensor  # (N,) planned steps (the valid prefix of actions)



class MissionTokens:
    """Token ids of each mission text, encoded once per planner."""

    def __init__(self, tokenizer, model_config):
        self.tokenizer = tokenizer
        self.length, self.clauses = int(model_config.max_mission_len), int(model_config.max_clauses)
        self._cache: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    def __call__(self, mission: str) -> tuple[np.ndarray, np.ndarray]:
        if mission not in self._cache:
            L, C = self.length, self.clauses
            self._cache[mission] = (
                np.asarray(self.tokenizer.encode(mission, L), dtype=np.int64),  # (L,)
                np.asarray(self.tokenizer.encode_clauses(mission, C, L), dtype=np.int64),  # (C, L)
            )
        return self._cache[mission]


def base_batch(states: list[dict], horizon: int, missions: MissionTokens, dev) -> dict:
    """One window per env (N rows); steps >= 1 hold step 0's pose until sampled."""
    T, N = horizon, len(states)
    grid = torch.as_tensor(np.stack([s["grid"] for s in states]), dtype=torch.long, device=dev)  # (N, W, H, 3)
    pos0 = torch.as_tensor(np.stack([np.asarray(s["pos"]) for s in states]), dtype=torch.long, device=dev)  # (N, 2)
    dir0 = torch.tensor([int(s["direction"]) for s in states], dtype=torch.long, device=dev)  # (N,)
    carry0 = torch.tensor([int(s.get("carrying", 0)) for s in states], dtype=torch.long, device=dev)  # (N,)
    toks = [missions(s["mission"]) for s in states]
    # R_0 = 2 - T, the return of reaching the goal at step T-1 (plan_length "model" resizes it per chain)
    rtg = (2.0 - T + torch.arange(T, device=dev, dtype=torch.float32)).clamp(max=1.0)  # (T,)
    return {
        "grid": grid,
        "pos": pos0[:, None].expand(N, T, 2).clone(),  # (N, T, 2)
        "direction": dir0[:, None].expand(N, T).clone(),  # (N, T)
        "carrying": carry0[:, None].expand(N, T).clone(),  # (N, T) copied from step 0
        "actions": torch.zeros(N, T, dtype=torch.long, device=dev),  # (N, T) overwritten by sampling
        "rtg": rtg[None].expand(N, T).clone(),  # (N, T)
        "valid": torch.ones(N, T, dtype=torch.bool, device=dev),  # (N, T)
        "mission": torch.as_tensor(np.stack([t[0] for t in toks]), device=dev),  # (N, L)
        "mission_clauses": torch.as_tensor(np.stack([t[1] for t in toks]), device=dev),  # (N, C, L)
    }


def banned_actions(plugins, states: list[dict], memories, dev) -> torch.Tensor | None:
    """(N, A) bool of the actions step 0 may not take (the plug-ins'), or None where there are none;
    built on the host, where the plug-ins' lists are, and moved in one copy."""
    if not plugins:
        return None
    ban = np.zeros((len(states), N_ACTIONS), dtype=bool)
    for i, (st, m) in enumerate(zip(states, memories)):
        for p in plugins:
            ban[i, p.banned(st, m)] = True
    ban[ban.all(1)] = False  # every action failed here: nothing left to exclude
    return torch.as_tensor(ban, device=dev) if ban.any() else None


def pass_options(model, config, batch: dict) -> PassOptions | None:
    """How the model runs a replan's passes (None for a model without PassOptions). trim_padding: the
    condition tokens that are padding in every row of the replan (goal slots no env has, the sub-goal
    where none is given) are left out of all its passes; that costs one read back per replan."""
    if not hasattr(model, "passes"):
        return None
    keep = None
    if config.trim_padding:
        keep = tuple(i for i, padding in enumerate(padded_condition(model, batch)) if not padding)
    return PassOptions(attention=config.attention, keep=keep, compile=config.compile, precision=config.precision)


def size_plans(batch: dict, togo_logits: torch.Tensor) -> None:
    """Set each chain's plan length and return-to-go from the steps-to-go predicted at s_0.

    Demonstration windows stop where the mission is completed (padding after it) and their
    return-to-go counts down to +1 there; a plan of the predicted length is in that distribution.
    The head's last class is clipped ("the horizon or more"): chains predicted there get R_0 = 1 - T,
    as if the mission ended right after the window."""
    T = batch["valid"].shape[1]
    k = togo_logits[:, 0].argmax(-1)  # (B,) steps after this one until the mission ends
    steps = torch.arange(T, device=k.device)
    batch["valid"] = steps[None] <= k[:, None]  # (B, T): L = k + 1 steps, at most T
    batch["rtg"] = (1 - k[:, None] + steps[None]).clamp(max=1).float()  # (B, T) R_t = 1 - (k - t)


def current_state(mask: torch.Tensor) -> torch.Tensor:
    """(B, T) bool, True at step 0: the observed current state stays visible when its action is masked."""
    keep = torch.zeros_like(mask)
    keep[:, 0] = True
    return keep


def chunked(fn, batch: dict, mask, max_rows: int | None, rows_per_item: int = 1, static=None, rows=None):
    """fn(rows, mask, static) over row chunks of at most max_rows sequences; outputs concatenated
    along dim 0. ``rows``: only these rows of the batch (an index tensor). ``static`` is the batch's
    ``model.encode_static`` (None: fn encodes), sliced like the rows."""
    B = batch["valid"].shape[0]
    if rows is not None:
        batch = take_rows(batch, B, rows)
        mask = None if mask is None else mask[rows]
        static = None if static is None else tuple(t[rows] for t in static)
        B = int(rows.numel())
    step = B if not max_rows else max(1, max_rows // rows_per_item)
    outs = []
    for i in range(0, B, step):
        whole = i == 0 and step >= B
        part = batch if whole else take_rows(batch, B, slice(i, i + step))
        st = static if static is None or whole else tuple(t[i:i + step] for t in static)
        outs.append(fn(part, mask if mask is None or whole else mask[i:i + step], st))
    if len(outs) == 1:
        return outs[0]
    if torch.is_tensor(outs[0]):
        return torch.cat(outs, 0)
    first = outs[0]
    return type(first)(**{f.name: None if getattr(first, f.name) is None
                          else torch.cat([getattr(o, f.name) for o in outs], 0) for f in fields(first)})
