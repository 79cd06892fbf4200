"""The planner's one builder (adaptformer/planner/build.py): presets by name and by path, the layers of
settings, goal_source from the checkpoint alone, and the core's independence from the plug-ins."""

import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from conftest import make_module

from adaptformer.planner.build import OWN_PRESET, PresetError, build_planner, load_preset, preset_names
from adaptformer.planner.energy import ACCEPT_RULES, ENERGY_KINDS

REPO = Path(__file__).resolve().parents[1]


def test_a_preset_by_name_is_the_shipped_file_from_any_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no configs/ here: the presets are found from the package
    assert preset_names() == (OWN_PRESET, "extended", "paper")
    for name in ("paper", "extended"):
        text = (REPO / "configs" / "planners" / f"{name}.yaml").read_text()
        assert load_preset(name) == yaml.safe_load(text)
    assert load_preset(OWN_PRESET) == {} and load_preset(None) == {}


def test_a_preset_by_path_is_read_as_given(tmp_path, monkeypatch):
    (tmp_path / "fast.yaml").write_text("iterations: 2\nplugins: {warm_start: {}}\n")
    assert load_preset(tmp_path / "fast.yaml") == {"iterations": 2, "plugins": {"warm_start": {}}}
    monkeypatch.chdir(tmp_path)
    assert load_preset("fast.yaml") == {"iterations": 2, "plugins": {"warm_start": {}}}  # relative to here
    planner = build_planner(make_module(), preset="fast.yaml")
    assert planner.config.iterations == 2 and [p.name for p in planner.plugins] == ["warm_start"]


@pytest.mark.parametrize("text, words", [("iterations: 2\nbogus: 1\n", "unknown planner key 'bogus'"),
                                         ("- a list\n", "not a mapping of planner settings"),
                                         ("plugins: {warm: {}}\n", "unknown planner plug-in 'warm'")])
def test_a_broken_preset_file_is_one_line_naming_it(tmp_path, text, words):
    (tmp_path / "bad.yaml").write_text(text)
    with pytest.raises(PresetError) as err:
        load_preset(tmp_path / "bad.yaml")
    assert words in str(err.value) and "bad.yaml" in str(err.value) and "\n" not in str(err.value)


def test_a_bad_preset_name_or_missing_file_is_one_clear_line(tmp_path):
    with pytest.raises(PresetError) as err:
        load_preset("nope")
    line = str(err.value)
    assert line.startswith("unknown planner preset 'nope'; valid presets: config, extended, paper") and "\n" not in line
    with pytest.raises(PresetError, match="does not exist") as err:
        load_preset(tmp_path / "none.yaml")
    assert "\n" not in str(err.value)


def test_the_layers_model_horizon_settings_preset_overrides():
    m = make_module(planner={"iterations": 3, "n_samples": 2, "plugins": {"warm_start": {}}})
    cfg = build_planner(m).config
    assert (cfg.horizon, cfg.iterations, cfg.n_samples, cfg.plugins) == (4, 3, 2, {"warm_start": {}})
    cfg = build_planner(m, overrides={"plugins.noop_explore": {}}).config  # a dotted key: one entry inside
    assert cfg.plugins == {"warm_start": {}, "noop_explore": {}}
    cfg = build_planner(m, overrides={"iterations": 1}, preset="paper").config  # the preset's fields replace
    assert (cfg.iterations, cfg.n_samples, cfg.energy, cfg.accept, cfg.plugins) == (1, 2, "window", "always", {})
    assert build_planner(m, settings={}).config.iterations == 10  # settings replace the module's own
    # the module's make_planner is the builder
    assert m.make_planner(iterations=1).config == build_planner(m, overrides={"iterations": 1}).config


def test_goal_source_comes_from_the_checkpoint_alone():
    m = make_module(planner={"goal_source": "none"})  # model.planner's goal_source is not read
    assert build_planner(m).goal_source == "augmentation" == m.hparams["goal_source"]
    assert build_planner(m, overrides={"goal_source": "oracle"}).goal_source == "oracle"
    assert build_planner(m, preset={"goal_source": "oracle"}).goal_source == "oracle"
    assert build_planner(make_module(goal_source="oracle")).goal_source == "oracle"
    assert build_planner(make_module(use_goal_conditioning=False)).goal_source == "none"  # no goal tokens to plan with


def test_every_caller_builds_with_use_subgoal_and_the_module_s_parts():
    from adaptformer.online.finetune import make_planner as finetune_planner
    from adaptformer.training.planner_callback import build_planner as callback_planner

    m = make_module(use_subgoal=False)
    for planner in (build_planner(m), m.make_planner(), callback_planner(m), finetune_planner(m, "paper", {})):
        assert planner.use_subgoal is False and planner.model is m.model and planner.tokenizer is m.tokenizer
        assert planner.goal_augmentation is m.plugin("goal_augmentation")
    assert finetune_planner(m, "paper", {"seed": 3}).config.energy == "window"


def test_validation_selects_with_the_pinned_rule_where_the_module_sets_none():
    """The PlannerCallback's planner is the module's, with the per-step energy and keep-if-lower where
    the module's settings leave them unset, whatever PlannerConfig's defaults are; a module that sets
    them (the paper profile's planner_overrides) validates with its own."""
    from adaptformer.training.planner_callback import SELECTION_PLANNER
    from adaptformer.training.planner_callback import build_planner as callback_planner

    cfg = callback_planner(make_module(), iterations=1).config
    assert (cfg.energy, cfg.accept, cfg.iterations) == ("per_step", "lower", 1) and SELECTION_PLANNER == {
        "energy": "per_step", "accept": "lower"}
    own = callback_planner(make_module(planner={"energy": "window", "accept": "always"})).config
    assert (own.energy, own.accept) == ("window", "always")


def test_a_bare_model_is_planned_with_its_horizon():
    m = make_module()
    planner = build_planner(m.model, {"iterations": 2}, goal_augmentation=m.plugin("goal_augmentation"))
    assert (planner.config.horizon, planner.config.iterations, planner.lambda1) == (4, 2, 0.0)


@pytest.mark.parametrize("energy", sorted(ENERGY_KINDS))
@pytest.mark.parametrize("accept", sorted(ACCEPT_RULES))
def test_the_energy_and_accept_rule_are_chosen_once_from_the_config(energy, accept):
    planner = build_planner(make_module(), overrides={"energy": energy, "accept": accept})
    assert planner.energy_kind is ENERGY_KINDS[energy] and planner.accept_rule is ACCEPT_RULES[accept]


def _modules_after(code: str) -> set:
    out = subprocess.run([sys.executable, "-c", f"import sys\n{code}\nprint(' '.join(sorted(sys.modules)))"],
                         cwd=REPO, capture_output=True, text=True, timeout=300, check=True).stdout.split()
    return set(out)


def test_the_core_imports_no_plug_in():
    loaded = _modules_after("import adaptformer.planner.gibbs, adaptformer.planner.build, adaptformer.planner.rollout")
    assert not {m for m in loaded if m == "plugins" or m.startswith("plugins.")}
    # a planner without plug-ins loads none; naming one loads the plug-in package through the registry
    make = ("import torch\nfrom adaptformer.model.transformer import EnergyTransformer, ModelConfig\n"
            "from adaptformer.planner import GibbsPlanner, PlannerConfig\n"
            "m = EnergyTransformer(ModelConfig(vocab_size=64, d_model=16, n_layers=1, n_heads=2, horizon=4))\n")
    assert "plugins.planner" not in _modules_after(make + "GibbsPlanner(m, PlannerConfig(horizon=4, goal_source='none'))")
    assert "plugins.planner.warm_start" in _modules_after(
        make + "p = GibbsPlanner(m, PlannerConfig(horizon=4, goal_source='none', plugins={'warm_start': {}}))")


def test_no_core_module_names_a_plug_in_module():
    for path in (REPO / "adaptformer" / "planner").glob("*.py"):
        lines = [ln.strip() for ln in path.read_text().splitlines()]
        assert not [ln for ln in lines if ln.startswith(("from plugins", "import plugins"))], path.name
