"""The learned value map of ``model.value_iteration: K``: a shortest-path cost toward the first goal
and toward the sub-goal through the map, read into every state token.

The only form kept (docs/retired.md: the value iteration network and the raw-value features measured
no gain): K Bellman-Ford steps over the four moves with a learned cost per cell, and as features v at
the agent's cell and each neighbour's v minus it, in steps of the return-to-go
(docs/efficient_plans.md, ``configs/variants/value_map.yaml``)."""

from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from adaptformer.model.config import N_DIRECTIONS, ModelConfig

N_VALUE_FEATURES = 2 * 5  # first goal and sub-goal, each at the agent's cell and its four neighbours


class ShortestPathValues(nn.Module):
    """A learned shortest-path cost to a target cell: K Bellman-Ford steps over the four moves.

    A cost c >= 0 per cell comes from the cell embeddings (softplus of a 1x1 MLP, about 0.1 at the
    start: a tenth of a step, the scale of the return-to-go token); then K times
    v(s) = max(v(s), max over the 4 neighbours n of v(n) - c(s)), with v = 0 at the target and -K
    elsewhere before the first step. v is minus the cheapest path cost to the target through cells
    within K moves, -K beyond. Only the costs are learned, so from the first batch the map ranks the
    cells by a path length through the map (where walls cost as much as free cells, at first) and
    training raises the cost of what blocks the way."""

    def __init__(self, cfg: ModelConfig, hidden: int = 16):
        super().__init__()
        self.iterations = int(cfg.value_iteration)
        self.cost = nn.Sequential(nn.Conv2d(cfg.cnn_channels, hidden, 1), nn.ReLU(), nn.Conv2d(hidden, 1, 1))
        nn.init.constant_(self.cost[2].bias, -2.25)  # softplus(-2.25) = 0.1

    def forward(self, emb: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        """emb (N, W, H, c) cell embeddings, target (N, 2) cells (-1: none) -> values (N, W, H)."""
        N, W, H, _ = emb.shape
        has = target[:, 0] >= 0  # (N,)
        cost = F.softplus(self.cost(emb.permute(0, 3, 1, 2)))[:, 0]  # (N, W, H)
        cell = target[:, 0].clamp(0, W - 1) * H + target[:, 1].clamp(0, H - 1)  # (N,)
        goal = F.one_hot(cell, W * H).bool().reshape(N, W, H)
        far = -float(self.iterations)
        v = torch.where(goal, 0.0, far).to(cost.dtype)  # (N, W, H)
        for _ in range(self.iterations):
            p = F.pad(v, (1, 1, 1, 1), value=far)  # (N, W + 2, H + 2)
            best = torch.stack([p[:, 2:, 1:-1], p[:, :-2, 1:-1], p[:, 1:-1, 2:], p[:, 1:-1, :-2]]).amax(0)
            v = torch.where(goal, 0.0, torch.maximum(v, best - cost))
        return v * has[:, None, None].to(v.dtype)  # no target: no values


def value_maps(model, batch) -> torch.Tensor:
    """The model's value maps toward the first goal and the sub-goal -> (B, 2, W, H); zeros for a
    missing target. Needs ``value_iteration`` on."""
    if model.value_iteration is None:
        raise ValueError("this model has no value maps: train it with model.value_iteration=K (K > 0)")
    first, subgoal = model._first_goal(batch)
    B, W, H = batch["grid"].shape[:3]
    emb = model.grid_encoder.embed(batch["grid"])  # (B, W, H, c)
    v = model.value_iteration(torch.cat([emb, emb]), torch.cat([first, subgoal]))  # (2B, W, H)
    return v.reshape(2, B, W, H).transpose(0, 1)  # (B, 2, W, H)


def value_features(model, batch, values=None) -> torch.Tensor:
    """The value maps read at each step's pose, projected into the state token -> (B, T, d): toward the
    first goal and then the sub-goal, v at the agent's cell, then each of the cells ahead, right,
    behind and left of it as its v minus v here times rtg_scale (about +-1 per step of the
    return-to-go), so which way is downhill is not a small difference on a large offset. ``values``:
    the batch's ``value_maps`` (B, 2, W, H), when already computed."""
    W, H = batch["grid"].shape[1:3]
    pos, direction = batch["pos"], batch["direction"]  # (B, T, 2), (B, T)
    B = pos.shape[0]
    v = (model.value_maps(batch) if values is None else values).reshape(B, 2, W * H)  # (B, 2, W*H)
    at = [pos] + [pos + model.dir_vec[(direction + k) % N_DIRECTIONS] for k in range(N_DIRECTIONS)]
    idx = torch.stack([c[..., 0].clamp(0, W - 1) * H + c[..., 1].clamp(0, H - 1) for c in at], -1)  # (B, T, 5)
    T = idx.shape[1]
    vals = v[:, :, None, :].expand(-1, -1, T, -1).gather(3, idx[:, None].expand(-1, 2, -1, -1))  # (B, 2, T, 5)
    vals = torch.cat([vals[..., :1], (vals[..., 1:] - vals[..., :1]) * model.config.rtg_scale], -1)
    return model.value_proj(vals.permute(0, 2, 1, 3).reshape(B, T, N_VALUE_FEATURES))  # (B, T, d)
