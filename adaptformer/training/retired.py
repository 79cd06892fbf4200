"""Model options and plug-in arguments removed for measuring no gain (docs/retired.md), as checkpoints
written before still carry them in their hyperparameters.

A checkpoint whose retired option changed nothing (its old default where it was inert, or the one
setting the code still computes) loads with the key dropped; one that really used a retired setting
gets one line naming the option and the last commit that reads it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

# the last commit whose code reads the options below (`git checkout` it to load such a checkpoint)
LAST_COMMIT = "f4c006f"


@dataclass(frozen=True)
class Retired:
    kept: object  # the one value whose computation the code keeps (the option's key is dropped)
    needs_maps: bool  # the option only acted with value maps built (value_iteration > 0, goal tokens on)
    what: str  # what the retired settings were
    now: str  # what the code computes instead


RETIRED_MODEL_OPTIONS = {
    "value_iteration_kind": Retired(
        "shortest_path", True, "the value maps as a value iteration network",
        "value maps are the Bellman-Ford form only (as value_iteration_kind=shortest_path)"),
    "value_features": Retired(
        "relative", True, "the maps' raw values at five cells in the state token",
        "the state token reads the neighbours' differences only (as value_features=relative)"),
    "value_move_supervision": Retired(
        0.0, False, "a cross-entropy of the demonstrations' moves over the value maps",
        "that loss is gone (as value_move_supervision=0)"),
}


class RetiredOptionError(ValueError):
    """A checkpoint that used a retired model option; the message is one line."""


def drop_retired(hparams: Mapping) -> dict:
    """``hparams`` without the retired model options that changed nothing; RetiredOptionError for one
    that was used."""
    maps = int(hparams.get("value_iteration", 0) or 0) > 0 and bool(hparams.get("use_goal_conditioning", True))
    out = dict(hparams)
    for name, option in RETIRED_MODEL_OPTIONS.items():
        if name not in out:
            continue
        value = out.pop(name)
        if value == option.kept or (option.needs_maps and not maps):
            continue
        raise RetiredOptionError(
            f"model.{name}={value!r} is retired ({option.what}; no measured gain: docs/retired.md) and "
            f"{option.now}: load it with adaptformer at commit {LAST_COMMIT}, the last that reads it "
            f"(git checkout {LAST_COMMIT}), or retrain without it")
    return out


@dataclass(frozen=True)
class RetiredArg:
    """A plug-in argument removed: given its kept value (or any value, where ``kept`` is ANY: it acted
    only with a setting refused on its own) it is dropped; any other value is one line."""
    kept: object
    what: str  # what the retired settings were
    commit: str  # the last commit that reads it


ANY = object()  # RetiredArg.kept for an argument that acted only beside another retired setting

# (plug-in, argument) -> RetiredArg
RETIRED_PLUGIN_ARGS = {
    ("goal_augmentation", "order"): RetiredArg(
        "clause", "order=next, proposals sorted by a heat map of the goal reached next", "6b415fa"),
    ("goal_augmentation", "next_weight"): RetiredArg(ANY, "the weight of that heat map's loss", "6b415fa"),
}


def drop_retired_args(plugin: str, args: Mapping) -> dict:
    """The plug-in's init ``args`` without the retired arguments that change nothing; RetiredOptionError
    (a ValueError, one line) for one given another value."""
    out = dict(args)
    for (name, arg), retired in RETIRED_PLUGIN_ARGS.items():
        if name != plugin or arg not in out:
            continue
        value = out.pop(arg)
        if retired.kept is ANY or value == retired.kept:
            continue
        raise RetiredOptionError(
            f"plug-in {plugin!r} argument {arg}={value!r} is retired ({retired.what}; no measured gain: "
            f"docs/retired.md): remove it, or use adaptformer at commit {retired.commit}, the last that reads "
            f"it (git checkout {retired.commit})")
    return out
