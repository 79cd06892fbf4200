"""novelty: among a replan's chains, prefer the one whose planned states the episode has not visited."""

from __future__ import annotations

from collections import Counter

import numpy as np

from plugins.planner.base import PlannerPlugin, register_planner_plugin


@register_planner_plugin("novelty")
class Novelty(PlannerPlugin):
    """Adds ``weight`` x (planned steps 1..L-1 whose predicted pose (cell, direction) the agent has
    already been in this episode) to each chain's energy where the planner picks the chain. The poses
    are the model's own predicted states, not the environment's dynamics, and no cell type is read:
    a count-based preference for plans that lead somewhere new, which matters only with S > 1."""

    description = "pick among chains with a penalty on planned poses already visited this episode"

    def __init__(self, weight: float = 1.0):
        if isinstance(weight, bool) or not isinstance(weight, (int, float)) or weight < 0:
            raise ValueError(f"novelty weight must be a number >= 0, got {weight!r}")
        self.weight = float(weight)

    def new_episode(self, memory) -> None:
        memory.plugins[self.name] = Counter()

    def observe(self, state, memory):
        pose = (int(state["pos"][0]), int(state["pos"][1]), int(state["direction"]))
        memory.plugins[self.name][pose] += 1
        return None

    def chain_penalty(self, plans, state, memory):
        visits = memory.plugins[self.name]
        out = np.zeros(len(plans.length))
        for s, (pos, dirs, length) in enumerate(zip(plans.pos, plans.direction, plans.length)):
            out[s] = sum(1 for t in range(1, int(length))
                         if (int(pos[t, 0]), int(pos[t, 1]), int(dirs[t])) in visits)
        return self.weight * out
