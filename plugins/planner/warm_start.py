"""warm_start: each replan starts one chain from the previous plan, shifted by the executed step."""

from __future__ import annotations

import torch

from adaptformer.planner.plugin import PlannerPlugin, register_planner_plugin


@register_planner_plugin("warm_start")
class WarmStart(PlannerPlugin):
    """Chain 0 of a replan starts from the previous plan shifted by one step (execute "first" only)."""

    # Where the agent stands where the previous plan's step 1 predicted, chain 0 continues that plan
    # (its last step keeps the fresh proposal); the other chains stay fresh and the energy picks.
    # Keeps successive replans consistent instead of re-deciding each turn (left, right, left, ...).

    def __init__(self):
        pass

    def seed_chains(self, batch, n, S, state, memory, banned) -> None:
        if self.config.execute != "first" or memory.plan is None:
            return
        acts, pos, dirs, length = memory.plan
        if length < 2 or tuple(int(v) for v in pos[1]) != tuple(int(v) for v in state["pos"]) \
                or int(dirs[1]) != int(state["direction"]):
            return
        if banned is not None and bool(banned[int(acts[1])]):
            return  # the shifted plan would start with an action seen to fail here
        T, b = batch["actions"].shape[1], n * S
        batch["actions"][b, : T - 1] = torch.as_tensor(acts[1:], device=batch["actions"].device)
        batch["pos"][b, 1 : T - 1] = torch.as_tensor(pos[2:], device=batch["pos"].device)
        batch["direction"][b, 1 : T - 1] = torch.as_tensor(dirs[2:], device=batch["direction"].device)
