"""The paper's Algorithm 2 (``gibbs``), its goal tokens and reach rule (``goals``) and model batches (``window``)."""

from adaptformer.planner.config import PlannerConfig, apply_overrides, build_plugins
from adaptformer.planner.gibbs import GibbsPlanner, Plan
from adaptformer.planner.goals import EpisodeMemory, acts_on_objects, drop_reached, nearest_goal
from adaptformer.streams import hash_uniform

__all__ = ["EpisodeMemory", "GibbsPlanner", "Plan", "PlannerConfig", "acts_on_objects", "apply_overrides",
           "build_plugins", "drop_reached", "hash_uniform", "nearest_goal"]
