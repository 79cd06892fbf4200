"""Goal bookkeeping beyond the default: nearest-goal order and other reach rules."""

from __future__ import annotations

import numpy as np

from plugins.planner.base import PlannerPlugin, register_planner_plugin


def commit_nearest(goals: np.ndarray, pos, committed: tuple | None):
    """Goals (G, 2), -1 padded, reordered so slot 0 holds the committed goal while it is still proposed,
    else the one nearest to pos (Manhattan), which becomes the committed goal. -> (goals, committed)."""
    valid = [(int(g[0]), int(g[1])) for g in np.asarray(goals).reshape(-1, 2) if g[0] >= 0]
    out = np.full_like(np.asarray(goals, dtype=np.int64).reshape(-1, 2), -1)
    if not valid:
        return out, None
    if committed not in valid:
        px, py = int(pos[0]), int(pos[1])
        committed = min(valid, key=lambda g: abs(g[0] - px) + abs(g[1] - py))  # ties: proposal order
    ordered = [committed] + [g for g in valid if g != committed]
    out[: len(ordered)] = np.array(ordered, dtype=np.int64)
    return out, committed


@register_planner_plugin("nearest_goal")
class NearestGoal(PlannerPlugin):
    """Slot 0 holds the proposed goal nearest to the agent, kept until reached or no longer proposed."""

    # The goal augmentation orders proposals by mission clause (the first clause's goal first);
    # slot 0 is the goal the state tokens measure their offset to.

    def __init__(self):
        pass

    def order_goals(self, goals, state, memory):
        goals, memory.plugins[self.name] = commit_nearest(goals, state["pos"], memory.plugins.get(self.name))
        return goals


@register_planner_plugin("reach")
class Reach(PlannerPlugin):
    """Another rule of when a proposed goal or sub-goal counts as reached: "arrival" or "leave"."""

    # "arrival": on arrival for every mission (also those that pick up, open or put); "leave": a
    # sub-goal once the agent stood on it and left it, in go-to missions too (planner.goals).

    def __init__(self, rule: str = "leave"):
        if rule not in ("arrival", "leave"):
            raise ValueError(f"reach plug-in: rule must be 'arrival' or 'leave' (the default rule needs no "
                             f"plug-in), got {rule!r}")
        self.rule = rule

    @property
    def reach_rule(self) -> str:
        return self.rule
