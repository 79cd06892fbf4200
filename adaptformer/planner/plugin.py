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

import fnmatch
import importlib
import inspect
from collections.abc import Mapping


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


class UnknownPlannerPluginError(KeyError, ValueError):
    """A planner plug-in name that is not registered; the message lists the registered names."""

    def __str__(self) -> str:  # KeyError would print the message with quotes around it
        return str(self.args[0]) if self.args else ""


class PluginRegistry:
    """Short names -> plug-in classes (subclasses of ``base``); ``packages`` are imported on demand
    (their modules register their classes), ``kind`` names the plug-ins in messages."""

    def __init__(self, base: type, kind: str, packages: tuple[str, ...] = ()):
        self.base, self.kind, self.packages = base, kind, tuple(packages)
        self._classes: dict[str, type] = {}
        self._loaded = False

    def load(self) -> None:
        """Import the plug-in packages (once): their plug-ins register themselves."""
        if not self._loaded:
            for package in self.packages:
                importlib.import_module(package)
            self._loaded = True

    def register(self, name: str):
        def decorator(cls: type) -> type:
            if not (isinstance(cls, type) and issubclass(cls, self.base)):
                raise TypeError(f"registering {self.kind} {name!r} needs a {self.base.__name__} subclass, got {cls!r}")
            old = self._classes.get(name)
            # re-registering the same class (a module reloaded) is fine; a different one is a clash
            if old is not None and (old.__module__, old.__qualname__) != (cls.__module__, cls.__qualname__):
                raise ValueError(f"{self.kind} name {name!r} is already registered by {old.__module__}.{old.__qualname__}")
            cls.name = name
            if not cls.description:
                cls.description = (inspect.getdoc(cls) or "").split("\n")[0]
            self._classes[name] = cls
            return cls

        return decorator

    def get(self, name: str) -> type:
        if name not in self._classes:
            self.load()
        if name not in self._classes:
            known = ", ".join(sorted(self._classes)) or "(none)"
            raise UnknownPlannerPluginError(f"unknown {self.kind} {name!r}; registered {self.kind}s: {known}")
        return self._classes[name]

    def list(self, pattern: str = "*") -> list[tuple[str, str]]:
        """(name, description) of the registered plug-ins whose name matches ``pattern``, sorted."""
        self.load()
        return [(n, self._classes[n].description) for n in sorted(self._classes) if fnmatch.fnmatch(n, pattern)]

    def build(self, spec: Mapping | None) -> dict:
        """spec: name -> init args (a mapping, True for defaults, False/None to switch it off) -> name ->
        instance, in the spec's order; one line for a bad name or argument."""
        plugins: dict = {}
        for name, args in (spec or {}).items():
            cls = self.get(name)
            if args is False or args is None:
                continue
            if args is True:
                args = {}
            if not isinstance(args, Mapping):
                raise ValueError(f"{self.kind} {name!r}: expected a mapping of init args, true, false or null, got {args!r}")
            accepted = [p for p in inspect.signature(cls.__init__).parameters if p != "self"]
            unknown = sorted(set(args) - set(accepted))
            if unknown:
                raise ValueError(f"{self.kind} {name!r} has no argument(s) {unknown}; it accepts {accepted}")
            plugins[name] = cls(**args)
        return plugins


PLANNER_PLUGINS = PluginRegistry(PlannerPlugin, kind="planner plug-in", packages=("plugins.planner",))
register_planner_plugin = PLANNER_PLUGINS.register


def build_plugins(spec: Mapping | None) -> list:
    """Planner plug-in instances of a spec {name: args}, in its order; one line for a bad name or argument."""
    return list(PLANNER_PLUGINS.build(spec).values())
