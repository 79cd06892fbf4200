"""How a planner is made: the presets of configs/planners/ and one builder over a trained module or a model.

``build_planner(source, settings, overrides, preset=...)`` is the one place a ``GibbsPlanner`` is put
together for `adaptformer test`, `benchmark`, `finetune`, `probe`, validation rollouts
(``PlannerCallback``) and ``AdaptformerModule.make_planner``. Its ``PlannerConfig`` is built once, from
dicts of PlannerConfig fields (``config.apply_overrides``: a key replaces a field, a dotted key sets one
entry inside it):

* the base: the model's trained ``horizon`` and ``settings``, by default a module's own planner
  settings (``model.planner``, its ``planner_config``);
* a ``preset`` (a name, ``config`` for none, a path or a dict: load_preset) applied over the base
  (its fields replace the base's), then ``overrides`` over that, as `adaptformer test --preset` and
  `finetune --preset` compose them: a dotted override (``plugins.warm_start``) sets one entry of the
  preset's field where the preset has that field, else of the base's.

``view`` (envs/view.py) likewise: a module plans from the view its data was recorded in; another view
is one line (a model trained on full grids has never seen an unseen cell, and one trained on beliefs
never a whole map).

``goal_source`` has one owner, the checkpoint's hyperparameters (``model.goal_source``): a module's
planner takes it from there, ``goal_source`` in a preset or the overrides replaces it, one in
``model.planner`` is not read; a model trained without goal conditioning plans with none. The
planner itself reads it from its config alone.

From a module (duck-typed: ``model``, ``plugins`` with ``goal_augmentation`` / ``entropy``,
``tokenizer``, ``planner_config``, ``hparams``) the builder takes the goal augmentation, lambda1 (the
entropy plug-in, whose buffer is read at every replan), the tokenizer and ``use_subgoal``; a bare
model has none of them unless they are passed.
"""

from __future__ import annotations

import os
from pathlib import Path

from adaptformer.planner.config import PlannerConfig, apply_overrides
from adaptformer.planner.gibbs import GibbsPlanner

OWN_PRESET = "config"  # the "preset" of the checkpoint's own planner: nothing over its settings


class PresetError(ValueError):
    """A planner preset that does not exist or does not load, in one line."""


def preset_dir() -> Path:
    """The folder of the shipped presets (configs/planners/, found from the package: any folder works)."""
    from adaptformer.configs import config_dir

    return config_dir() / "planners"


def preset_names(folder: str | os.PathLike | None = None) -> tuple[str, ...]:
    """``config`` and the presets of ``folder`` (default: the shipped ones), sorted."""
    folder = Path(folder) if folder is not None else preset_dir()
    return (OWN_PRESET, *sorted(p.stem for p in folder.glob("*.yaml")))


def _preset_path(name_or_path: str | os.PathLike, folder: Path, paths: bool) -> Path:
    text = os.fspath(name_or_path)
    if paths and (text.endswith((".yaml", ".yml")) or os.sep in text or (os.altsep and os.altsep in text)):
        return Path(text)  # a file of the user's, as given (relative to the current folder)
    path = folder / f"{text}.yaml"
    if not path.exists():
        from adaptformer.configs import missing_hint, shown

        hint = "" if folder.is_dir() else f"; {missing_hint(folder.parent)}"
        raise PresetError(f"unknown planner preset {text!r}; valid presets: {', '.join(preset_names(folder))} "
                          f"(the files of {shown(folder)}/, or a preset file's path){hint}")
    return path


def load_preset(name_or_path: str | os.PathLike | None, folder: str | os.PathLike | None = None,
                paths: bool = True) -> dict:
    """The planner settings of a preset, checked: a name of ``folder`` (default: the shipped presets,
    configs/planners/<name>.yaml), ``config`` or None for none ({}), or (``paths``) the path of a YAML
    file (one ending in .yaml / .yml or holding a path separator). One line (PresetError) for a preset
    that is missing or does not load."""
    if name_or_path is None or os.fspath(name_or_path) == OWN_PRESET:
        return {}
    import yaml

    from adaptformer.configs import shown

    path = _preset_path(name_or_path, Path(folder) if folder is not None else preset_dir(), paths)
    try:
        preset = yaml.safe_load(path.read_text()) or {}
        if not isinstance(preset, dict):
            raise ValueError("not a mapping of planner settings")
        PlannerConfig.from_dict(apply_overrides({}, preset))
    except FileNotFoundError:
        raise PresetError(f"planner preset file {shown(path)} does not exist: pass a preset name "
                          f"({', '.join(preset_names())}) or the path of a YAML file") from None
    except (OSError, ValueError, yaml.YAMLError) as e:
        raise PresetError(f"{shown(path)}: {' '.join(str(e).split())}: fix the preset or restore it") from None
    return preset


def _plugin(source, name: str):
    plugins = getattr(source, "plugins", None) or {}
    return plugins[name] if name in plugins else None


def _hparam(source, name: str, default=None):
    """A module's hyperparameter (its saved ``hparams``; the attribute of that name otherwise)."""
    hparams = getattr(source, "hparams", None) or {}
    return hparams[name] if name in hparams else getattr(source, name, default)


def planner_settings(source, settings: dict | None = None, overrides: dict | None = None, preset=None) -> dict:
    """The PlannerConfig fields ``build_planner`` plans with (see the module docstring)."""
    model = getattr(source, "model", source)
    is_module = model is not source
    if settings is None:
        settings = getattr(source, "planner_config", None) if is_module else None
    preset = {} if preset is None else preset if isinstance(preset, dict) else load_preset(preset)
    overrides = dict(overrides or {})
    base = {"horizon": model.config.horizon, **(settings or {})}
    cfg = apply_overrides(apply_overrides(base, preset), overrides)
    if "goal_source" not in preset and "goal_source" not in overrides and is_module and _hparam(source, "goal_source") is not None:
        cfg["goal_source"] = _hparam(source, "goal_source")
    if not getattr(model.config, "use_goal_conditioning", True):
        cfg["goal_source"] = "none"
    trained = _hparam(source, "train_view") if is_module else None
    if trained is not None:
        view = cfg.setdefault("view", trained)
        if view != trained:
            raise ValueError(f"this checkpoint was trained on the {trained} view{' (the whole grid)' if trained == 'full' else ' (what the agent has seen)'} "
                             f"and cannot plan from the {view} view: test it with --view {trained}, or train a model with --data.view {view}")
    return cfg


def build_planner(source, settings: dict | None = None, overrides: dict | None = None, *, preset=None,
                  goal_augmentation=None, lambda1=None, tokenizer=None, use_subgoal: bool | None = None):
    """The GibbsPlanner over ``source``: a trained module (an ``AdaptformerModule``, or anything with its
    attributes) or a bare ``EnergyTransformer``. settings, overrides, preset: dicts of PlannerConfig
    fields (``preset`` also a name or a path: load_preset), layered as the module docstring says; the
    keywords replace what the module would give."""
    model = getattr(source, "model", source)
    is_module = model is not source
    config = PlannerConfig.from_dict(planner_settings(source, settings, overrides, preset))
    if use_subgoal is None:
        use_subgoal = bool(_hparam(source, "use_subgoal", True)) if is_module else True
    return GibbsPlanner(
        model, config,
        goal_augmentation=goal_augmentation if goal_augmentation is not None else _plugin(source, "goal_augmentation"),
        lambda1=lambda1 if lambda1 is not None else (_plugin(source, "entropy") or 0.0),
        tokenizer=tokenizer if tokenizer is not None else getattr(source, "tokenizer", None),
        use_subgoal=use_subgoal,
    )
