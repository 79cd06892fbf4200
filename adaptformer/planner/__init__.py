"""The paper's Algorithm 2 (``gibbs``), its energies and accept rules (``energy``), goal tokens and reach
rule (``goals``), model batches (``window``), the plug-in interface (``plugin``) and the one builder of
planners and their presets (``build``)."""

from adaptformer.planner.build import build_planner, load_preset
from adaptformer.planner.config import PlannerConfig, apply_overrides
from adaptformer.planner.gibbs import GibbsPlanner, Plan
from adaptformer.planner.goals import EpisodeMemory, acts_on_objects, drop_reached, nearest_goal
from adaptformer.planner.plugin import PLANNER_PLUGINS, PlannerPlugin, build_plugins, register_planner_plugin
from adaptformer.streams import hash_uniform

__all__ = ["EpisodeMemory", "GibbsPlanner", "PLANNER_PLUGINS", "Plan", "PlannerConfig", "PlannerPlugin",
           "acts_on_objects", "apply_overrides", "build_planner", "build_plugins", "drop_reached", "hash_uniform",
           "load_preset", "nearest_goal", "register_planner_plugin"]
