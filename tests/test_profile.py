"""The paper profile (configs/profiles/paper.yaml): over every row config and method overlay it turns
every training, model and planner addition off and keeps the rest; a tiny fit and planning episode run
under it; the switches it needs (togo_loss_weight, planner_overrides, the planner's reach_memory and
oracle_pick) behave as documented; bad values give one line."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from conftest import PYTHON, checkpoint_callback, fixed_batch, make_datamodule, make_module, tiny_config, write_config

REPO = Path(__file__).resolve().parents[1]
PROFILE = REPO / "configs" / "profiles" / "paper.yaml"
ROWS = ("local", "maze", "seq", "keycorridor", "multiroom")
METHODS = (None, "methods/adaptformer", "methods/leap", "methods/leap_no_gc")
OVERLAYS = ("ablations/no_gc", "ablations/no_action_rtg", "ablations/no_entropy", "ablations/no_discriminator",
            "variants/disc_plan", "variants/entropy_policy", "variants/value_map")

# what the profile must set: each addition off, or at the paper's value
MODEL_OFF = {"plan_loss_weight": 0.0, "state_loss_weight": 0.0, "togo_loss_weight": 0.0, "subgoal_dropout": 0.0,
             "masked_copies": None, "value_iteration": 0, "value_supervision": 0.0,
             "state_features": False}
PLANNER_OFF = {"energy": "window", "accept": "always", "n_samples": 1, "plan_length": "horizon",
               "reach_memory": False, "oracle_pick": "episode", "oracle_goals": "remaining", "plugins": {}}
# what the profile must leave to the row and the method (the paper is silent, or they make the method)
PLANNER_KEPT = ("iterations", "n_mask", "horizon", "execute", "argmax", "temperature")


def _resolve(capsys, *configs: str) -> dict:
    """`adaptformer fit --config ... --print_config`, in this process, as a dict."""
    from adaptformer.cli import main

    argv = ["fit"]
    for c in configs:
        argv += ["--config", str(c)]
    old, sys.argv = sys.argv, ["adaptformer"]
    try:
        with pytest.raises(SystemExit) as stop:
            main([*argv, "--print_config"])
    finally:
        sys.argv = old
    out = capsys.readouterr()
    assert stop.value.code in (0, None), out.err
    return yaml.safe_load(out.out)


def _config(name: str) -> Path:
    return REPO / "configs" / f"{name}.yaml"


def _merged_planner(model: dict) -> dict:
    from adaptformer.planner.config import apply_overrides

    return apply_overrides(model.get("planner") or {}, model.get("planner_overrides") or {})


def _check(without: dict, with_profile: dict) -> None:
    model, base = with_profile["model"], without["model"]
    for key, value in MODEL_OFF.items():
        assert model[key] == value, key
    assert model["planner_overrides"] == PLANNER_OFF
    # everything else is the row's and the method's, the planner settings it does not name included
    for key in set(base) - set(MODEL_OFF) - {"planner_overrides"}:
        assert model[key] == base[key], key
    assert with_profile["data"] == without["data"] and with_profile["trainer"] == without["trainer"]
    from adaptformer.planner.config import PlannerConfig

    planner = PlannerConfig.from_dict(_merged_planner(model))
    for key, value in PLANNER_OFF.items():
        assert getattr(planner, key) == value, key
    default = PlannerConfig()
    for key in PLANNER_KEPT:
        assert getattr(planner, key) == (base.get("planner") or {}).get(key, getattr(default, key)), key


@pytest.mark.parametrize("method", METHODS, ids=lambda m: m or "row")
@pytest.mark.parametrize("row", ROWS)
def test_the_profile_turns_every_addition_off_over_every_row_and_method(capsys, row, method):
    configs = [_config(row)] + ([_config(method)] if method else [])
    _check(_resolve(capsys, *configs), _resolve(capsys, *configs, PROFILE))


@pytest.mark.parametrize("overlay", OVERLAYS)
def test_the_profile_goes_over_the_ablations_and_variants_too(capsys, overlay):
    configs = [_config("maze"), _config(overlay)]
    _check(_resolve(capsys, *configs), _resolve(capsys, *configs, PROFILE))


def test_every_setting_of_the_profile_is_in_the_deviations_table():
    text = (REPO / "docs" / "deviations.md").read_text()
    profile = yaml.safe_load(PROFILE.read_text())["model"]
    for key in set(profile) - {"planner_overrides"}:
        assert f"`model.{key}`" in text, key
    for key in profile["planner_overrides"]:
        assert f"`model.planner.{key}`" in text, key
    assert "configs/profiles/paper.yaml" in text


def test_the_module_plans_with_the_planner_overrides_over_its_planner():
    """planner_overrides go over model.planner key by key: the row's and the method's K, argmax and
    execution stay; what a planner preset or --planner sets at test time goes over both."""
    from adaptformer.planner.build import build_planner, planner_settings

    leap = yaml.safe_load(_config("methods/leap").read_text())["model"]
    m = make_module(plugins={}, goal_source="oracle", planner=leap["planner"], planner_overrides=PLANNER_OFF)
    assert m.planner_config == {**leap["planner"], **PLANNER_OFF}
    assert m.hparams.planner == leap["planner"]  # the checkpoint keeps both as given
    p = build_planner(m)
    assert (p.config.iterations, p.config.argmax, p.config.execute) == (10, True, "horizon")
    assert (p.config.energy, p.config.n_samples, p.config.oracle_pick, p.config.reach_memory) == (
        "window", 1, "episode", False)
    assert planner_settings(m, overrides={"oracle_pick": "replan"})["oracle_pick"] == "replan"
    assert make_module(planner={"iterations": 3}).planner_config == {"iterations": 3}  # none: as before


# ------------------------------------------------------------------ the losses under the profile
def _grad_norms(m, batch) -> dict:
    from adaptformer.training.losses import policy_loss

    torch.manual_seed(3)
    losses = m._masked_losses(batch, training=True)
    loss = policy_loss(m.hparams, losses)
    for plugin in m.training_plugins():
        term, _ = plugin.loss(m, batch, losses)
        loss = loss if term is None else loss + term
    m.zero_grad()
    loss.backward()
    heads = {"action": m.model.action_mean_head[-1], "x": m.model.x_head, "dir": m.model.dir_head,
             "togo": m.model.togo_head}
    return {k: float(h.weight.grad.abs().sum()) if h.weight.grad is not None else 0.0 for k, h in heads.items()}


def test_under_the_profile_the_policy_loss_trains_no_state_or_steps_to_go_head_but_through_l_gen(data_root):
    """state, steps-to-go and plan-start weights 0: the action head learns; without the discriminator
    (LEAP) the state and steps-to-go heads get no gradient, with it the state heads get L_gen's alone."""
    batch = fixed_batch(make_datamodule(data_root))
    weights = {k: v for k, v in MODEL_OFF.items() if k in ("plan_loss_weight", "state_loss_weight", "togo_loss_weight",
                                                           "subgoal_dropout", "masked_copies")}
    torch.manual_seed(0)
    leap = make_module(plugins={}, goal_source="oracle", use_subgoal=False, policy_head="categorical", **weights)
    g = _grad_norms(leap, batch)
    assert g["action"] > 0 and g["x"] == g["dir"] == g["togo"] == 0.0
    torch.manual_seed(0)
    full = make_module(**weights)
    g = _grad_norms(full, batch)
    assert g["action"] > 0 and g["x"] > 0 and g["dir"] > 0 and g["togo"] == 0.0
    losses = full._masked_losses(batch, training=True)
    assert "plan_nll" not in losses and "togo_nll" in losses  # no plan-start pass; the head's NLL apart


def test_a_weight_of_its_own_for_the_steps_to_go_head_splits_the_state_nll(data_root):
    """togo_loss_weight None (the default) keeps the head's NLL inside state_nll, as every run before;
    set, it is togo_nll (and plan_togo_nll), and equal weights give the same loss to rounding."""
    from adaptformer.training.losses import policy_loss

    batch = fixed_batch(make_datamodule(data_root))
    torch.manual_seed(0)
    tied = make_module(plugins={}, goal_source="none", subgoal_dropout=0.0)
    apart = make_module(plugins={}, goal_source="none", subgoal_dropout=0.0, togo_loss_weight=1.0)
    apart.load_state_dict(tied.state_dict())

    def losses(m):
        torch.manual_seed(1)
        with torch.no_grad():
            out = m._masked_losses(batch, training=True)
            return out, policy_loss(m.hparams, out)

    (a, loss_a), (b, loss_b) = losses(tied), losses(apart)
    assert "togo_nll" not in a and "plan_togo_nll" not in a
    assert torch.allclose(a["state_nll"], b["state_nll"] + b["togo_nll"], rtol=1e-5)
    assert torch.allclose(a["plan_state_nll"], b["plan_state_nll"] + b["plan_togo_nll"], rtol=1e-5)
    assert torch.allclose(loss_a, loss_b, rtol=1e-5) and torch.equal(a["nll"], b["nll"])


# ------------------------------------------------------------------ the reach memory and the oracle's pick
def _state(x, y, d, mission="go to the red ball and go to the blue key"):
    grid = np.zeros((8, 8, 3), dtype=np.uint8)
    grid[:, :, 0] = 1
    grid[0, :, 0] = grid[-1, :, 0] = grid[:, 0, 0] = grid[:, -1, 0] = 2
    grid[5, 5] = (6, 0, 0)  # a ball
    grid[x, y] = (10, 0, d)
    return {"grid": grid, "pos": np.array([x, y]), "direction": d, "carrying": 0, "mission": mission}


def test_goal_tokens_without_the_reach_memory_are_the_proposals_as_given():
    from adaptformer.planner.goals import EpisodeMemory, goal_tokens

    proposals = (np.array([[[4, 5], [2, 2], [-1, -1]]]), np.array([[4, 5]]))  # the agent stands on (4, 5)
    on_it = _state(4, 5, 0)
    m = EpisodeMemory(0)
    goals, sub = goal_tokens("augmentation", [on_it], [m], 4, proposals, reach_memory=False)
    assert goals[0].tolist() == [[4, 5], [2, 2], [-1, -1], [-1, -1]] and sub[0].tolist() == [4, 5]
    assert m.reached == set()
    goals, sub = goal_tokens("augmentation", [on_it], [EpisodeMemory(0)], 4, proposals)  # the default
    assert goals[0].tolist() == [[2, 2], [-1, -1], [-1, -1], [-1, -1]] and sub[0].tolist() == [-1, -1]


def test_the_oracle_goal_kept_per_episode_is_the_euclidean_nearest_until_no_longer_listed():
    from adaptformer.planner.goals import kept_oracle_goal, nearest_goal

    listed = np.array([[4, 1], [3, 3], [-1, -1]])
    assert nearest_goal(listed, (1, 1), 2)[0].tolist() == [4, 1]  # Manhattan: 3 against 4
    goals, kept = kept_oracle_goal(listed, (1, 1), None, 2)  # Euclidean: 3 against 2.83
    assert goals.tolist() == [[3, 3], [-1, -1]] and kept == (3, 3)
    assert kept_oracle_goal(listed, (4, 2), kept, 2)[1] == (3, 3)  # kept while listed
    assert kept_oracle_goal(np.array([[4, 1], [1, 4]]), (3, 3), kept, 2)[1] == (4, 1)  # gone: nearest, first on a tie
    goals, kept = kept_oracle_goal(np.zeros((0, 2)), (3, 3), kept, 2)  # the mission done: no goal
    assert goals.tolist() == [[-1, -1], [-1, -1]] and kept is None


# ------------------------------------------------------------------ bad values: one line each
@pytest.mark.parametrize("kwargs,needle", [
    ({"togo_loss_weight": -1.0}, "togo_loss_weight is a loss weight >= 0"),
    ({"planner_overrides": {"energyy": "window"}}, "model.planner_overrides: unknown planner key 'energyy'"),
    ({"planner_overrides": {"reach_memory": "no"}}, "model.planner_overrides: planner reach_memory must be true or false"),
    ({"planner_overrides": {"oracle_pick": "once"}},
     "model.planner_overrides: planner oracle_pick must be one of ('replan', 'episode'), got 'once'"),
    ({"planner_overrides": ["energy=window"]}, "model.planner_overrides is a mapping of planner settings"),
])
def test_bad_profile_values_are_one_line(kwargs, needle):
    with pytest.raises(ValueError) as err:
        make_module(**kwargs)
    assert needle in str(err.value) and "\n" not in str(err.value), str(err.value)


def test_bad_planner_switch_values_are_one_line():
    from adaptformer.planner.config import PlannerConfig, parse_overrides
    from adaptformer.planner.goals import goal_tokens

    for kwargs, needle in (({"reach_memory": "yes"}, "planner reach_memory must be true or false, got 'yes'"),
                           ({"oracle_pick": "once"}, "planner oracle_pick must be one of ('replan', 'episode')")):
        with pytest.raises(ValueError, match=needle.replace("(", r"\(").replace(")", r"\)")):
            PlannerConfig(**kwargs)
    with pytest.raises(ValueError, match="oracle_pick must be one of"):
        parse_overrides(["oracle_pick=first"])
    with pytest.raises(ValueError, match="oracle_pick must be one of"):
        goal_tokens("oracle", [], [], 2, oracle_goals=[], oracle_pick="first")


# ------------------------------------------------------------------ end to end
@pytest.mark.slow
def test_a_tiny_fit_and_planning_episodes_under_the_profile(data_root, tmp_path):
    """`adaptformer fit --config TINY --config configs/profiles/paper.yaml` trains (no plan-start pass
    logged, the steps-to-go NLL apart), its checkpoint plans with the profile's planner, and an episode
    runs with the goal augmentation and with the oracle picked once per episode."""
    from adaptformer.planner.build import build_planner
    from adaptformer.planner.rollout import run_episodes
    from adaptformer.training.checkpoint import load_module

    run = tmp_path / "run"
    cfg = tiny_config(run, data_root, callbacks=[checkpoint_callback(run / "ckpt")])
    path = write_config(run / "tiny.yaml", cfg)
    proc = subprocess.run([PYTHON, "-m", "adaptformer.cli", "fit", "--config", str(path), "--config", str(PROFILE)],
                          capture_output=True, text=True, timeout=300, cwd=REPO)
    assert proc.returncode == 0, proc.stderr[-3000:]
    metrics = (run / "tiny" / "version_0" / "metrics.csv").read_text().splitlines()[0].split(",")
    assert "train/togo_nll_step" in metrics and "train/nll_step" in metrics
    assert not any(c.startswith("train/plan_") for c in metrics)
    module = load_module(run / "ckpt" / "last.ckpt")
    assert module.hparams.masked_copies is None and module.hparams.state_loss_weight == 0.0
    assert module.planner_config == {**cfg["model"]["planner"], **PLANNER_OFF}
    for overrides in ({}, {"goal_source": "oracle"}):
        planner = build_planner(module, overrides=overrides)
        assert (planner.config.iterations, planner.config.n_samples, planner.config.plan_length,
                planner.config.reach_memory, planner.config.oracle_pick, planner.config.plugins) == (
            1, 1, "horizon", False, "episode", {})
        res = run_episodes(planner, "GoToLocalS8N7G2", [(1_000_000, 0)], progress=False, optimal=False,
                           env_kwargs={"max_steps": 6})
        assert len(res) == 1 and 1 <= res[0].length <= 6


@pytest.mark.slow
@pytest.mark.parametrize("extra,needle", [
    (["--model.planner_overrides", "{oracle_pick: once}"],
     "model.planner_overrides: planner oracle_pick must be one of ('replan', 'episode'), got 'once'"),
    (["--model.togo_loss_weight", "-2"], "togo_loss_weight is a loss weight >= 0"),
])
def test_a_bad_value_over_the_profile_ends_the_fit_in_one_line(tmp_path, extra, needle):
    path = write_config(tmp_path / "tiny.yaml", tiny_config(tmp_path, tmp_path / "data", logger=False))
    proc = subprocess.run([PYTHON, "-m", "adaptformer.cli", "fit", "--config", str(path), "--config", str(PROFILE),
                           *extra], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("adaptformer: error:")]
    assert proc.returncode == 2 and len(errors) == 1 and needle in errors[0], proc.stderr
    assert not (tmp_path / "data").exists()  # nothing made before the check
