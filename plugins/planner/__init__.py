"""Planner plug-ins: behaviours beyond the paper's Algorithm 2, registered by name in ``PLANNER_PLUGINS``
(``adaptformer.planner.plugin``, the interface they implement; the registry imports this package the
first time it is asked for a plug-in).

Set them under ``model.planner.plugins`` in YAML (``plugins: {warm_start: {}, noop_explore: {scope:
local}}``) or per run with ``--planner plugins.warm_start={}``; ``adaptformer plugins`` lists them.
"""

from adaptformer.planner.plugin import PLANNER_PLUGINS, PlannerPlugin, register_planner_plugin
from plugins.planner.noops import NoopExplore, NoopMemory
from plugins.planner.warm_start import WarmStart

__all__ = ["PLANNER_PLUGINS", "PlannerPlugin", "register_planner_plugin", "NoopExplore", "NoopMemory", "WarmStart"]
