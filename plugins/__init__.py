"""Plug-ins of the Adaptformer trainer; importing this package registers all three. What a training
step asks of a plug-in (its loss term, its own step): plugins/base.py."""

from plugins.base import prefixed
from plugins.registry import (
    PLUGINS,
    Plugin,
    Registry,
    UnknownPluginError,
    build_plugins,
    get_plugin,
    list_plugins,
    register_plugin,
)
from plugins.discriminator import StateDiscriminator
from plugins.entropy import EntropyConstraint
from plugins.goal_augmentation import GoalAugmentation

__all__ = [
    "PLUGINS", "Plugin", "Registry", "UnknownPluginError", "build_plugins", "get_plugin",
    "list_plugins", "prefixed", "register_plugin", "StateDiscriminator", "EntropyConstraint", "GoalAugmentation",
]
