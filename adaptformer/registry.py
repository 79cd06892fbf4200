"""Short names for plug-ins, one registry class for both kinds: the training plug-ins (``plugins.PLUGINS``)
and the planner's (``adaptformer.planner.plugin.PLANNER_PLUGINS``). Register by name, list with wildcards,
build from a YAML-style spec, one line for a bad name or argument. Imports no plug-in itself."""

from __future__ import annotations

import fnmatch
import importlib
import inspect
from collections.abc import Mapping

from adaptformer.training.retired import drop_retired_args


class UnknownPluginError(KeyError, ValueError):
    """A plug-in name that is not registered; the message lists the registered names."""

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
            raise UnknownPluginError(f"unknown {self.kind} {name!r}; registered {self.kind}s: {known}")
        return self._classes[name]

    def list(self, pattern: str = "*") -> list[tuple[str, str]]:
        """(name, description) of the registered plug-ins whose name matches ``pattern``, sorted."""
        self.load()
        return [(n, self._classes[n].description) for n in sorted(self._classes) if fnmatch.fnmatch(n, pattern)]

    def build(self, spec: Mapping | None, defaults: Mapping | None = None) -> dict:
        """spec: name -> init args (a mapping, True for defaults, False/None to switch it off) -> name ->
        instance, in the spec's order. ``defaults`` (e.g. d_model, grid_size, horizon of the model config)
        fill the init arguments a plug-in accepts and the spec leaves out."""
        plugins: dict = {}
        for name, args in (spec or {}).items():
            cls = self.get(name)
            if args is False or args is None:
                continue
            if args is True:
                args = {}
            if not isinstance(args, Mapping):
                raise ValueError(f"{self.kind} {name!r}: expected a mapping of init args, true, false or null, got {args!r}")
            args = drop_retired_args(name, args)  # docs/retired.md: dropped where inert, else one line
            params = inspect.signature(cls.__init__).parameters
            accepted = [p for p in params if p != "self"]
            unknown = sorted(set(args) - set(accepted))
            if unknown:
                raise ValueError(f"{self.kind} {name!r} has no argument(s) {unknown}; it accepts {accepted}")
            kwargs = {k: v for k, v in (defaults or {}).items() if k in params}
            kwargs.update(args)
            plugins[name] = cls(**kwargs)
        return plugins


__all__ = ["PluginRegistry", "UnknownPluginError"]
