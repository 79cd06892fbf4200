"""Short names for plug-ins: register, list with wildcards, build from a YAML-style spec.

Two registries: ``PLUGINS`` (training plug-ins, ``nn.Module``s of the LightningModule) and
``PLANNER_PLUGINS`` (behaviours of the planner beyond Algorithm 2, ``plugins.planner``).
"""

from __future__ import annotations

from adaptformer.registry import PluginRegistry, UnknownPluginError
from plugins.base import Plugin

__all__ = ["PLUGINS", "Plugin", "Registry", "UnknownPluginError", "build_plugins", "get_plugin", "list_plugins",
           "register_plugin"]


class Registry(PluginRegistry):
    """The training plug-ins' registry: subclasses of ``base`` (``Plugin``), named ``kind`` in messages."""

    def __init__(self, base: type = Plugin, kind: str = "plug-in"):
        super().__init__(base, kind)


PLUGINS = Registry()
register_plugin = PLUGINS.register
get_plugin = PLUGINS.get
list_plugins = PLUGINS.list
build_plugins = PLUGINS.build
