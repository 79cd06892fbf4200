"""The planner plug-in interface: behaviours beyond the paper's Algorithm 2, as hooks of ``GibbsPlanner``.

The planner calls every enabled plug-in, in the order of the spec, at these points of an episode:

* ``new_episode(memory)``: set up per-episode state (keep it in ``memory.plugins[self.name]``);
* ``observe(state, memory)``: each step, before planning; return an action to execute instead of
  planning (the first plug-in that returns one wins), or None. May clear ``memory.queue`` to force
  a replan of an open-loop plan;
* ``banned(state, memory)``: actions step 0 of every proposal of this replan must not take;
* ``seed_chains(batch, n, S, state, memory, banned)``: after the first proposal, overwrite chain rows
  ``n * S .. n * S + S - 1`` of the batch (e.g. with the previous plan);
* ``planned(state, memory)``: after a replan, ``memory.queue`` holds the plan's actions; return an
  action to execute instead, or None;
* ``chosen(state, memory, action)``: the action the agent executes this step.

When a plug-in's action replaces the plan, the planner drops the plan (``memory.queue`` and
``memory.plan``), so no plug-in builds on a plan that was not followed.

Plug-ins register into ``PLANNER_PLUGINS`` by name (``@register_planner_plugin("name")``) and import
this module; nothing here imports a plug-in. The registry loads the plug-in packages it is given
(``plugins.planner``, the shipped ones) the first time it is asked for a name it does not hold, or
for its list: a planner without plug-ins loads none.
"""

from __future__ import annotations

from collections.abc import Mapping

from adaptformer.registry import PluginRegistry, UnknownPluginError


class PlannerPlugin:
    """Base class of planner plug-ins; `name` is set on registration, `description` is one line."""

    name: str = ""
    description: str = ""

    def setup(self, config) -> None:
        """Called once with the planner's PlannerConfig (seed, horizon, execute mode)."""
        self.config = config

    def new_episode(self, memory) -> None:
        pass

    def observe(self, state: dict, memory) -> int | None:
        return None

    def banned(self, state: dict, memory) -> list[int]:
        return []

    def seed_chains(self, batch: dict, n: int, S: int, state: dict, memory, banned) -> None:
        pass

    def planned(self, state: dict, memory) -> int | None:
        return None

    def chosen(self, state: dict, memory, action: int) -> None:
        pass

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in vars(self).items() if k != "config")
        return f"{type(self).__name__}({args})"


# one registry class for the training and the planner plug-ins (adaptformer/registry.py)
UnknownPlannerPluginError = UnknownPluginError


PLANNER_PLUGINS = PluginRegistry(PlannerPlugin, kind="planner plug-in", packages=("plugins.planner",))
register_planner_plugin = PLANNER_PLUGINS.register


def build_plugins(spec: Mapping | None) -> list:
    """Planner plug-in instances of a spec {name: args}, in its order; one line for a bad name or argument."""
    return list(PLANNER_PLUGINS.build(spec).values())
