"""Batched Gibbs-sampling planner (Algorithm 2) and its per-episode goal bookkeeping."""

from adaptformer.planner.gibbs import (
    EpisodeMemory,
    GibbsPlanner,
    Plan,
    PlannerConfig,
    drop_reached,
    hash_uniform,
    nearest_goal,
)

__all__ = ["EpisodeMemory", "GibbsPlanner", "Plan", "PlannerConfig", "drop_reached", "hash_uniform",
           "nearest_goal"]
