"""Planner plug-ins: behaviours beyond the paper's Algorithm 2, registered by name (``PLANNER_PLUGINS``).

Set them under ``model.planner.plugins`` in YAML (``plugins: {warm_start: {}, noop_explore: {scope:
local}}``) or per run with ``--planner plugins.warm_start={}``; ``adaptformer plugins`` lists them.
"""

from plugins.planner.base import PLANNER_PLUGINS, PlannerPlugin, register_planner_plugin
from plugins.planner.goals import NearestGoal, Reach, commit_nearest
from plugins.planner.noops import AvoidNoops, NoopExplore, NoopMemory
from plugins.planner.novelty import Novelty
from plugins.planner.progress import ValueProgress
from plugins.planner.warm_start import WarmStart

__all__ = ["PLANNER_PLUGINS", "PlannerPlugin", "register_planner_plugin", "NearestGoal", "Reach",
           "commit_nearest", "AvoidNoops", "NoopExplore", "NoopMemory", "Novelty",
           "ValueProgress", "WarmStart"]
