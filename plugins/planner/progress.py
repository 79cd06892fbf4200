"""value_progress: among a replan's chains, prefer the one whose planned states get nearer the goal
by the model's own value map."""

from __future__ import annotations

import numpy as np

from plugins.planner.base import PlannerPlugin, register_planner_plugin

TARGETS = ("goal", "subgoal")


@register_planner_plugin("value_progress")
class ValueProgress(PlannerPlugin):
    """Adds ``-weight`` x (v(s_{L-1}) - v(s_0)) to each chain's energy where the planner picks the
    chain: v is the model's value map toward the first goal (``target: goal``) or the sub-goal
    (``subgoal``) in steps (``model.value_iteration``; with ``model.value_supervision`` it is minus the
    learned steps to go), s_0 the current cell and s_{L-1} the plan's last planned cell. So each
    planned step nearer the target by the map lowers the energy by ``weight``: a term for reaching the
    goal sooner, read from what the model learned and the model's own predicted states; no cell type
    or move rule is written in. Matters only with S > 1 chains; needs a model with value maps."""

    description = "pick among chains with a bonus for the planned progress along the model's value map"
    needs_value_maps = True

    def __init__(self, weight: float = 1.0, target: str = "goal"):
        if isinstance(weight, bool) or not isinstance(weight, (int, float)) or weight < 0:
            raise ValueError(f"value_progress weight must be a number >= 0, got {weight!r}")
        if target not in TARGETS:
            raise ValueError(f"value_progress target must be one of {', '.join(TARGETS)}, got {target!r}")
        self.weight, self.target = float(weight), target

    def chain_penalty(self, plans, state, memory):
        v = plans.values[TARGETS.index(self.target)]  # (W, H) in steps
        last = np.clip(plans.length.astype(np.int64) - 1, 0, None)  # (S,)
        rows = np.arange(len(last))
        end = plans.pos[rows, last]  # (S, 2)
        start = plans.pos[:, 0]  # (S, 2)
        W, H = v.shape
        at = lambda c: v[np.clip(c[:, 0], 0, W - 1), np.clip(c[:, 1], 0, H - 1)]  # noqa: E731
        return -self.weight * (at(end) - at(start))
