"""Training: plug-in toggles, the λ1 dual step through the module, the CLI fit, checkpoint round trips."""

from __future__ import annotations

import itertools
import math
import os
import subprocess
from pathlib import Path

import pytest
import torch

from conftest import (ENV, PYTHON, TINY_PLUGINS, checkpoint_callback, fixed_batch, make_datamodule, make_module,
                      make_trainer, run_cli, tiny_config, write_config)

REPO = Path(__file__).resolve().parents[1]

PLUGIN_NAMES = ("goal_augmentation", "discriminator", "entropy")


class _Record:
    """Collects the logged training metrics of every step."""

    def __init__(self):
        import lightning.pytorch as pl

        rec = self

        class CB(pl.Callback):
            def on_train_batch_end(self, trainer, module, outputs, batch, batch_idx):
                rec.steps.append({k: float(v) for k, v in trainer.callback_metrics.items() if k.startswith("train/")})

        self.steps: list[dict] = []
        self.callback = CB()


def _fit(data_root, plugins, trainer_kw=None, **module_kw):
    dm = make_datamodule(data_root)
    if plugins.get("goal_augmentation") is False and "goal_source" not in module_kw:
        module_kw["goal_source"] = "oracle"
    m = make_module(plugins=plugins, vocab_size=dm.vocab_size, **module_kw)
    m.initial_state = {k: v.clone() for k, v in m.state_dict().items()}
    rec = _Record()
    trainer = make_trainer(callbacks=[rec.callback], **(trainer_kw or {}))
    trainer.fit(m, datamodule=dm)
    return m, trainer, rec.steps


# all on, each one off and all off run always; the other three combinations are marked slow
_FAST = {(True, True, True), (False, True, True), (True, False, True), (True, True, False), (False, False, False)}


@pytest.mark.parametrize("toggles", [t if t in _FAST else pytest.param(t, marks=pytest.mark.slow)
                                     for t in itertools.product([True, False], repeat=3)],
                         ids=lambda t: "-".join(n[:4] if on else "no" + n[:4] for n, on in zip(PLUGIN_NAMES, t)))
def test_plugin_toggles_train(data_root, toggles):
    plugins = {n: (TINY_PLUGINS[n] if on else False) for n, on in zip(PLUGIN_NAMES, toggles)}
    ga, disc, ent = toggles
    m, trainer, steps = _fit(data_root, plugins)
    assert len(steps) == 3 and all(math.isfinite(s["train/loss_step"]) for s in steps)
    assert len(trainer.optimizers) == (2 if disc else 1)
    assert trainer.global_step == 3 * (2 if disc else 1)  # every optimizer step counts
    assert int(m.batches_seen) == 3
    assert ("train/lambda1_step" in steps[0]) == ent
    assert ("train/d_loss_step" in steps[0]) == disc
    assert ("train/ga_loss_step" in steps[0]) == ga
    assert set(m.plugins.keys()) == {n for n, on in zip(PLUGIN_NAMES, toggles) if on}
    # the policy weights moved; so did the discriminator's when it is on (its own optimizer stepped)
    after, before = m.state_dict(), m.initial_state
    moved = {k.split(".")[0] + "." + k.split(".")[1] for k in before if before[k].is_floating_point()
             and not torch.equal(before[k], after[k])}
    assert "model." + next(k.split(".")[1] for k in before if k.startswith("model.")) in moved or any(
        k.startswith("model.") for k in moved)
    assert ("plugins.discriminator" in moved) == disc
    assert ("plugins.goal_augmentation" in moved) == ga
    assert all(torch.isfinite(v).all() for v in after.values() if v.is_floating_point())


@pytest.mark.parametrize("beta,direction,measure", [(50.0, "up", "gaussian"), (0.0, "down", "gaussian"),
                                                    (50.0, "up", "policy")])
def test_lambda1_dual_step_through_module(data_root, beta, direction, measure):
    """H(π) of six actions is at most ln 6 < 50 (λ1 must rise) and always > 0 (λ1 must fall to 0)."""
    plugins = {**TINY_PLUGINS, "entropy": {"beta": beta, "lr": 0.5, "init_lambda": 1.0, "measure": measure}}
    m, _, steps = _fit(data_root, plugins, trainer_kw={"limit_train_batches": 4, "max_epochs": 2})
    lam = [s["train/lambda1_step"] for s in steps]
    ent = [s["train/entropy_step"] for s in steps]
    if measure == "policy":  # the action distribution's entropy: at most ln 6
        assert all(0 < h <= math.log(6) + 1e-5 for h in ent)
    if direction == "up":
        assert all(h < beta for h in ent)
        assert all(b > a for a, b in zip([1.0] + lam, lam))  # strictly rising each step
        assert lam[0] == pytest.approx(1.0 + 0.5 * (beta - ent[0]), rel=1e-5)
    else:
        assert all(h > 0 for h in ent)
        assert lam[-1] == 0.0 and m.lambda1 == 0.0
        assert all(b <= a for a, b in zip([1.0] + lam, lam))
    assert m.lambda1 == pytest.approx(lam[-1])


# ------------------------------------------------------------------ the real CLI


def _cli(argv, capsys, monkeypatch=None):
    return run_cli(argv, capsys)


@pytest.fixture(scope="module")
def cli_run(data_root, tmp_path_factory):
    """One tiny `adaptformer fit` through the real entry point (in a subprocess: a clean Lightning state)."""
    run = tmp_path_factory.mktemp("cli_run")
    cfg = tiny_config(run, data_root, callbacks=[checkpoint_callback(run / "ckpt")])
    path = write_config(run / "tiny.yaml", cfg)
    proc = subprocess.run([PYTHON, "-c", "from adaptformer.cli import main; main()", "fit", "--config", str(path)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    # the fit ends by saying where its checkpoints and logs are
    assert f"checkpoints: {run / 'ckpt'}" in proc.stderr and f"logs: {run / 'tiny' / 'version_0'}" in proc.stderr
    return run, path


def _plain(x) -> bool:
    if isinstance(x, dict):
        return all(isinstance(k, str) and _plain(v) for k, v in x.items())
    if isinstance(x, (list, tuple)):
        return all(_plain(v) for v in x)
    return x is None or type(x) in (int, float, str, bool)


def test_cli_fit_writes_a_safe_checkpoint(cli_run):
    run, _ = cli_run
    last = run / "ckpt" / "last.ckpt"
    assert last.is_file()
    raw = torch.load(last, map_location="cpu", weights_only=True)
    assert raw["adaptformer_schema_version"] == 1
    assert _plain(raw["hyper_parameters"]) and _plain(raw["datamodule_hyper_parameters"])
    assert raw["hyper_parameters"]["grid_size"] == 8 and raw["hyper_parameters"]["d_model"] == 32
    assert raw["adaptformer_train_env"] == ENV
    assert (run / "tiny" / "version_0" / "metrics.csv").is_file()


def test_print_config(cli_run, capsys):
    _, path = cli_run
    code, out, err = _cli(["fit", "--config", str(path), "--print_config"], capsys)
    assert code == 0
    cfg = __import__("yaml").safe_load(out)
    assert cfg["model"]["d_model"] == 32 and cfg["data"]["env"] == ENV and cfg["model"]["plugins"]["entropy"]


@pytest.mark.parametrize("extra,needle", [
    (["--model.not_a_key", "1"], "not_a_key"),
    (["--model.plugins", "{nope: {}}"], "nope"),
    (["--model.d_model", "wide"], "d_model"),
    (["--data.batch_size", "[1, 2]"], "batch_size"),
])
def test_cli_bad_config_one_line_exit_2(cli_run, capsys, extra, needle):
    _, path = cli_run
    code, _, err = _cli(["fit", "--config", str(path), *extra], capsys)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2 and len(lines) == 1, err
    assert lines[0].startswith("adaptformer: error:") and needle in lines[0]


def test_unknown_key_in_config_file_one_line(cli_run, capsys, tmp_path):
    _, path = cli_run
    cfg = __import__("yaml").safe_load(path.read_text())
    cfg["model"]["widht"] = 3
    bad = write_config(tmp_path / "bad.yaml", cfg)
    code, _, err = _cli(["fit", "--config", str(bad)], capsys)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2 and len(lines) == 1 and "widht" in lines[0], err


def test_checkpoint_round_trip_identical(cli_run, data_root):
    from adaptformer.training.checkpoint import load_module

    run, _ = cli_run
    last = run / "ckpt" / "last.ckpt"
    raw = torch.load(last, map_location="cpu", weights_only=True)
    m = load_module(last)
    for k, v in raw["state_dict"].items():  # every weight and buffer (λ1, discriminator) exactly
        assert torch.equal(m.state_dict()[k], v), k
    assert m.lambda1 == float(raw["state_dict"]["plugins.entropy.lambda1"])
    assert any(k.startswith("plugins.discriminator.") for k in raw["state_dict"])
    m2 = load_module(last)
    batch = fixed_batch(make_datamodule(data_root))
    with torch.no_grad():
        mask = torch.zeros(batch["actions"].shape, dtype=torch.bool)
        mask[:, 1] = True
        o1, o2 = m.model(batch, mask), m2.model(batch, mask)
        assert torch.equal(o1.action_mean, o2.action_mean) and torch.equal(o1.x_logits, o2.x_logits)
        e1, e2 = m.model.energy(batch), m2.model.energy(batch)
        assert torch.equal(e1, e2) and torch.isfinite(e1).all()
    assert m.tokenizer.to_dict() == raw["adaptformer_tokenizer"] and m.train_env == ENV


def test_checkpoint_of_another_grid_size_one_line(cli_run):
    """Trained on GoToLocalS8N7 (8x8), tested on GoToObjMazeS4G2 (10x10): a clear line and exit 2."""
    run, _ = cli_run
    proc = subprocess.run([PYTHON, "-c", "from adaptformer.cli import main; main()", "test", "--ckpt",
                           str(run / "ckpt" / "last.ckpt"), "--env", "GoToObjMazeS4G2", "--episodes", "1",
                           "--starts", "1", "--no-progress", "--out", str(run / "test_out")],
                          capture_output=True, text=True, timeout=120)
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert "8x8" in lines[0] and "10x10" in lines[0] and "GoToObjMazeS4G2" in lines[0]
    assert not (run / "test_out").exists()


FALLING_SUCCESS = '''
import lightning.pytorch as pl

class FallingSuccess(pl.Callback):
    """Logs val/success = 1 / (epoch + 1): the best epoch is the first, so later epochs never improve."""
    def on_validation_epoch_end(self, trainer, module):
        module.log("val/success", 1.0 / (trainer.current_epoch + 1))
'''


def test_shipped_checkpoint_callbacks_keep_the_last_epoch(data_root, tmp_path):
    """The row configs' ModelCheckpoints: best-{epoch} by val/success, and last.ckpt at every epoch even
    when val/success did not improve (a resume from `last` must not go back to the best epoch)."""
    import yaml

    row = yaml.safe_load((REPO / "configs" / "maze.yaml").read_text())
    ckpts = [c for c in row["trainer"]["callbacks"] if c["class_path"].endswith("ModelCheckpoint")]
    assert len(ckpts) == 2
    for c in ckpts:
        c["init_args"] = {**c["init_args"], "dirpath": str(tmp_path / "ckpt"), "every_n_epochs": 1}
    (tmp_path / "falling.py").write_text(FALLING_SUCCESS)
    cfg = tiny_config(tmp_path, data_root, logger=False, trainer={"max_epochs": 3, "limit_train_batches": 2},
                      callbacks=[{"class_path": "falling.FallingSuccess"}, *ckpts])
    path = write_config(tmp_path / "cfg.yaml", cfg)
    proc = subprocess.run([PYTHON, "-c", "from adaptformer.cli import main; main()", "fit", "--config", str(path)],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path,
                          env={**os.environ, "PYTHONPATH": f"{tmp_path}{os.pathsep}{REPO}"})
    assert proc.returncode == 0, proc.stderr[-3000:]
    names = sorted(p.name for p in (tmp_path / "ckpt").iterdir())
    assert names == ["best-epoch=0.ckpt", "last.ckpt"], names
    epoch = lambda name: torch.load(tmp_path / "ckpt" / name, map_location="cpu", weights_only=True)["epoch"]  # noqa: E731
    assert epoch("last.ckpt") == 2 and epoch("best-epoch=0.ckpt") == 0
    # resumed to 5 epochs from last: last.ckpt keeps following the newest epoch
    cfg["trainer"]["max_epochs"] = 5
    write_config(path, cfg)
    proc = subprocess.run([PYTHON, "-c", "from adaptformer.cli import main; main()", "fit", "--config", str(path),
                           "--ckpt_path", str(tmp_path / "ckpt" / "last.ckpt")],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path,
                          env={**os.environ, "PYTHONPATH": f"{tmp_path}{os.pathsep}{REPO}"})
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert sorted(p.name for p in (tmp_path / "ckpt").iterdir()) == ["best-epoch=0.ckpt", "last.ckpt"]
    assert epoch("last.ckpt") == 4


def test_planner_callback_without_validation_batches_picks_the_checkpoint(data_root, tmp_path):
    """With data.val_fraction 0 Lightning runs no validation loop: PlannerCallback rolls out at the end of
    the training epoch, and a ModelCheckpoint monitoring val/success saves its best epoch from that."""
    from lightning.pytorch.callbacks import ModelCheckpoint

    from adaptformer.training.planner_callback import PlannerCallback

    dm = make_datamodule(data_root, val_fraction=0.0)
    m = make_module(vocab_size=dm.vocab_size)
    rollouts = PlannerCallback(env_ids=["GoToLocalS8N7G2"], n_maps=1, every_n_epochs=2, max_steps=4)
    best = ModelCheckpoint(dirpath=tmp_path, monitor="val/success", mode="max", filename="best-{epoch}",
                           every_n_epochs=2)
    trainer = make_trainer(callbacks=[rollouts, best], max_epochs=4, limit_train_batches=1, enable_checkpointing=True)
    trainer.fit(m, datamodule=dm)
    assert sum(trainer.num_val_batches) == 0
    assert rollouts.runs == 2  # epochs 2 and 4 (every_n_epochs=2), none at 1 and 3
    assert "val/success" in trainer.callback_metrics
    assert best.best_model_path and Path(best.best_model_path).name.startswith("best-epoch=")
    assert torch.load(best.best_model_path, map_location="cpu", weights_only=True)["epoch"] in (1, 3)


def test_planner_callback_start_epoch_skips_early_rounds_quietly(data_root, tmp_path):
    """start_epoch=3: rounds at epochs 3 and 4 only; the monitoring ModelCheckpoint saves nothing before
    them and does not warn about the missing val/success at epochs 1 and 2."""
    import warnings

    from lightning.pytorch.callbacks import ModelCheckpoint

    from adaptformer.training.planner_callback import PlannerCallback

    dm = make_datamodule(data_root, val_fraction=0.0)
    m = make_module(vocab_size=dm.vocab_size)
    rollouts = PlannerCallback(env_ids=["GoToLocalS8N7G2"], n_maps=1, start_epoch=3, max_steps=4)
    assert [e for e in range(6) if rollouts.due(e)] == [2, 3, 4, 5]
    best = ModelCheckpoint(dirpath=tmp_path, monitor="val/success", mode="max", filename="best-{epoch}")
    trainer = make_trainer(callbacks=[rollouts, best], max_epochs=4, limit_train_batches=1, enable_checkpointing=True)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        trainer.fit(m, datamodule=dm)
    assert rollouts.runs == 2
    assert not [w for w in caught if "could not find the monitored key" in str(w.message)]
    assert torch.load(best.best_model_path, map_location="cpu", weights_only=True)["epoch"] in (2, 3)


def test_planner_callback_start_epoch_with_validation_loop_fails_in_one_line(data_root, tmp_path):
    """With validation batches Lightning's ModelCheckpoint raises where val/success is missing: the
    callback stops first, naming start_epoch and the fix."""
    from lightning.pytorch.callbacks import ModelCheckpoint

    from adaptformer.training.planner_callback import PlannerCallback

    dm = make_datamodule(data_root)
    m = make_module(vocab_size=dm.vocab_size)
    rollouts = PlannerCallback(env_ids=["GoToLocalS8N7G2"], n_maps=1, start_epoch=3, max_steps=4)
    best = ModelCheckpoint(dirpath=tmp_path, monitor="val/success", mode="max")
    trainer = make_trainer(callbacks=[rollouts, best], max_epochs=4, limit_train_batches=1, enable_checkpointing=True)
    with pytest.raises(ValueError, match=r"start_epoch=3\) logs no val/success at epoch 1.*val_fraction: 0"):
        trainer.fit(m, datamodule=dm)
    assert rollouts.runs == 0 and not list(tmp_path.glob("*.ckpt"))


def test_planner_callback_with_validation_rolls_out_once_an_epoch(data_root):
    """With validation batches the rollouts run at validation end only: one round per epoch, not two."""
    from adaptformer.training.planner_callback import PlannerCallback

    dm = make_datamodule(data_root)
    m = make_module(vocab_size=dm.vocab_size)
    rollouts = PlannerCallback(env_ids=["GoToLocalS8N7G2"], n_maps=1, max_steps=4)
    trainer = make_trainer(callbacks=[rollouts], max_epochs=2, limit_train_batches=1)
    trainer.fit(m, datamodule=dm)
    assert sum(trainer.num_val_batches) > 0
    assert rollouts.runs == 2 and "val/success" in trainer.callback_metrics


def test_subgoal_dropout_hides_the_sub_goal_of_training_windows_only(data_root):
    """subgoal_dropout 1 trains exactly as use_subgoal false; validation keeps every sub-goal; 0.5
    hides some windows' sub-goals; a value outside [0, 1] is refused."""
    batch = fixed_batch(make_datamodule(data_root))
    assert (batch["subgoal"][:, 0] >= 0).all()
    torch.manual_seed(0)
    ref = make_module(subgoal_dropout=0.0)
    variants = {"none": make_module(use_subgoal=False), "all": make_module(subgoal_dropout=1.0),
                "half": make_module(subgoal_dropout=0.5)}
    for m in variants.values():
        m.load_state_dict(ref.state_dict())

    def nll(m, training, draws=False):
        torch.manual_seed(1)
        if draws:  # the dropout draws one number per window before the masks: the same masks follow
            torch.rand(batch["subgoal"].shape[0])
        with torch.no_grad():
            return m._masked_losses(batch, training=training)["nll"]

    assert torch.equal(nll(variants["all"], True), nll(variants["none"], True, draws=True))
    assert not torch.equal(nll(variants["all"], True), nll(ref, True, draws=True))
    assert torch.equal(nll(variants["all"], False), nll(ref, False))  # validation: sub-goals kept
    half = nll(variants["half"], True)
    assert not torch.equal(half, nll(ref, True, draws=True))
    assert not torch.equal(half, nll(variants["none"], True, draws=True))
    with pytest.raises(ValueError, match="subgoal_dropout"):
        make_module(subgoal_dropout=1.5)


def test_the_action_loss_skips_the_steps_that_are_not_expert_targets(data_root):
    """batch["expert"] False (a perturbed expert's random action) takes the step out of both action
    losses: all True is the loss without the key; in the planner's pass (every token masked) a
    non-target step's action changes nothing, a target step's does."""
    batch = fixed_batch(make_datamodule(data_root))
    assert torch.equal(batch["expert"], batch["valid"])  # the bot's own actions throughout
    torch.manual_seed(0)
    m = make_module()

    def losses(b):
        torch.manual_seed(1)
        with torch.no_grad():
            return m._masked_losses(b, training=False)["nll"], m._plan_losses(b, training=False)["plan_nll"]

    plain = {k: v for k, v in batch.items() if k != "expert"}
    assert all(torch.equal(a, b) for a, b in zip(losses(batch), losses(plain)))
    nll, plan = losses({**batch, "expert": torch.zeros_like(batch["valid"])})
    assert nll == 0 and plan == 0
    off = batch["valid"].clone()
    off[:, 1] = False
    flagged = {**batch, "expert": off}
    other = batch["actions"].clone()
    other[:, 1] = (other[:, 1] + 1) % 3
    _, plan_off = losses(flagged)
    assert torch.equal(plan_off, losses({**flagged, "actions": other})[1])
    assert not torch.equal(losses(batch)[1], losses({**batch, "actions": other})[1])


def test_value_supervision_regresses_the_value_maps_onto_the_demonstrations_steps_to_go(data_root):
    """model.value_supervision > 0: a Huber loss of the value map at the agent's cell against
    -(steps to the next goal) / rtg_scale (first goal, where known) and -(steps to the window's last
    valid step) / rtg_scale (sub-goal, where shown); checked against a loop over a known value map.
    Off by default; on without value maps is one clear error; its gradient reaches the value module."""
    import torch.nn.functional as F

    batch = fixed_batch(make_datamodule(data_root))
    batch["subgoal"][0] = -1  # a hidden sub-goal: no sub-goal terms for row 0
    batch["goal_togo"][1, :] = -1  # unknown steps to go: no first-goal terms for row 1
    torch.manual_seed(0)
    m = make_module(value_iteration=4, value_supervision=1.0, subgoal_dropout=0.0)
    assert "value_loss" not in make_module(value_iteration=4, subgoal_dropout=0.0)._masked_losses(batch, False)
    B, W, H = batch["grid"].shape[:3]
    vmap = torch.arange(2 * W * H, dtype=torch.float).reshape(1, 2, W, H) / -50.0
    m.model.value_maps = lambda b: vmap.expand(b["grid"].shape[0], -1, -1, -1)
    with torch.no_grad():
        got = m._masked_losses(batch, training=False)["value_loss"]
    total, n = 0.0, 0
    for b in range(B):
        valid = batch["valid"][b]
        last = int(valid.sum()) - 1
        for t in range(int(valid.shape[0])):
            if not valid[t]:
                continue
            x, y = batch["pos"][b, t].tolist()
            pairs = []
            if batch["goal_togo"][b, t] >= 0 and batch["goals"][b, 0, 0] >= 0:
                pairs.append((vmap[0, 0, x, y], -batch["goal_togo"][b, t] / 10.0))
            if batch["subgoal"][b, 0] >= 0:
                pairs.append((vmap[0, 1, x, y], torch.tensor(-(last - t) / 10.0)))
            for v, target in pairs:
                total, n = total + float(F.smooth_l1_loss(v, target)), n + 1
    assert n > 0 and float(got) == pytest.approx(total / n, rel=1e-5)  # float sums in another order
    # the real module: the loss trains the value iteration
    m = make_module(value_iteration=4, value_supervision=1.0, subgoal_dropout=0.0)
    m._masked_losses(batch, training=False)["value_loss"].backward()
    assert m.model.value_iteration.cost[0].weight.grad.abs().sum() > 0
    with pytest.raises(ValueError, match="value_iteration"):
        make_module(value_supervision=1.0)
    with pytest.raises(ValueError, match="value_supervision"):
        make_module(value_iteration=4, value_supervision=-1.0)


def test_value_maps_computed_once_per_batch_for_every_loss_with_the_same_losses_and_gradients(data_root):
    """With value maps on, a batch's map, mission and value maps are computed once and shared by the
    masked copies, the value losses and the plan pass; the losses and the gradients are what
    computing them in each gives (to rounding: the gradients sum through one node instead of three)."""
    batch = fixed_batch(make_datamodule(data_root))
    names = ("nll", "state_nll", "value_loss", "plan_nll", "plan_state_nll")

    def run(share):
        torch.manual_seed(0)
        m = make_module(value_iteration=4, value_supervision=1.0, subgoal_dropout=0.0)
        m.share_value_maps = share
        calls = []
        real = m.model.value_maps
        m.model.value_maps = lambda b: (calls.append(1), real(b))[1]
        torch.manual_seed(1)  # the same masked copies
        losses = m._masked_losses(batch, training=False)
        sum(losses[k] for k in names).backward()
        grads = {k: p.grad.clone() for k, p in m.model.named_parameters() if p.grad is not None}
        return {k: float(losses[k].detach()) for k in names}, grads, len(calls)

    shared, g_shared, n_shared = run(True)
    each, g_each, n_each = run(False)
    assert n_shared == 1 and n_each == 3  # masked copies, value losses, plan pass
    assert shared == pytest.approx(each, rel=1e-5)
    assert g_shared.keys() == g_each.keys() and "value_iteration.cost.0.weight" in g_shared
    for k in g_each:
        assert torch.allclose(g_shared[k], g_each[k], rtol=1e-4, atol=1e-6), k


def test_subgoal_dropout_is_the_default_and_draws_nothing_without_goal_tokens(data_root):
    """Adaptformer hides half the training windows' sub-goals by default; a model without goal
    tokens (LEAP without GC, the "w/o GC" ablation) draws no dropout numbers, so it trains exactly as
    with dropout 0, and so does a model with the sub-goal switched off (LEAP)."""
    batch = fixed_batch(make_datamodule(data_root))
    assert make_module().hparams.subgoal_dropout == 0.5

    def nlls(**kw):
        """Training NLL of the same weights and masks with dropout 0 and with the default."""
        torch.manual_seed(0)
        plain, default = make_module(subgoal_dropout=0.0, **kw), make_module(**kw)
        default.load_state_dict(plain.state_dict())
        out = []
        for m in (plain, default):
            torch.manual_seed(1)
            with torch.no_grad():
                out.append(m._masked_losses(batch, training=True)["nll"])
        return out

    for kw in ({"use_goal_conditioning": False, "goal_source": "none"}, {"use_subgoal": False}):
        assert torch.equal(*nlls(**kw)), kw
    assert not torch.equal(*nlls())  # with goal tokens the default does hide sub-goals


@pytest.mark.parametrize("plan_loss_weight", [1.0, 0.0])
def test_plan_fakes_train_the_discriminator_on_the_planners_pass(data_root, plan_loss_weight):
    """discriminator {fakes: plan} trains (both optimizers step, D moves) with and without the plan
    loss: without it the planner's pass still runs, for the fakes alone."""
    plugins = {**TINY_PLUGINS, "discriminator": {**TINY_PLUGINS["discriminator"], "fakes": "plan"}}
    m, trainer, steps = _fit(data_root, plugins, plan_loss_weight=plan_loss_weight)
    assert len(steps) == 3 and trainer.global_step == 6
    assert all(math.isfinite(s["train/g_loss_step"]) and math.isfinite(s["train/d_loss_step"]) for s in steps)
    after, before = m.state_dict(), m.initial_state
    assert any(not torch.equal(before[k], after[k]) for k in before if k.startswith("plugins.discriminator"))


def _ckpt(path: Path, mtime: float | None = None) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"")  # resolve_checkpoint picks a file; it does not read it
    if mtime is not None:
        os.utime(path, (mtime, mtime))
    return path


def test_ckpt_folder_of_one_run_resolves_to_its_last_or_newest_checkpoint(tmp_path):
    """--ckpt RUN: the one folder holding checkpoints at or below it (the run itself, checkpoints/,
    version_N/checkpoints/); its newest last.ckpt / last-vN.ckpt there, else its newest .ckpt."""
    from adaptformer.training.checkpoint import resolve_checkpoint

    run = tmp_path / "runs" / "maze" / "adaptformer" / "version_0"
    last = _ckpt(run / "checkpoints" / "last.ckpt", 100)
    _ckpt(run / "checkpoints" / "best-epoch=9.ckpt", 200)
    for folder in (run / "checkpoints", run, tmp_path / "runs"):
        assert resolve_checkpoint(folder) == last
    newer = _ckpt(run / "checkpoints" / "last-v1.ckpt", 150)  # a resumed fit's, beside a last.ckpt not its own
    assert resolve_checkpoint(run) == newer
    newer.unlink()
    last.unlink()
    _ckpt(run / "checkpoints" / "best-epoch=19.ckpt", 300)
    assert resolve_checkpoint(run) == run / "checkpoints" / "best-epoch=19.ckpt"
    own = _ckpt(tmp_path / "plain" / "model.ckpt")  # a folder holding the file itself
    assert resolve_checkpoint(tmp_path / "plain") == own == resolve_checkpoint(own)


def test_ckpt_folder_of_several_runs_is_one_line_naming_them(tmp_path):
    """A parent of several runs (or logger versions) is not resolved to one of them by name or date:
    one line lists the candidates and says to pass the file or the run's folder."""
    from adaptformer.training.checkpoint import CheckpointError, resolve_checkpoint

    runs = tmp_path / "runs"
    _ckpt(runs / "maze" / "checkpoints" / "last.ckpt")
    _ckpt(runs / "seq" / "checkpoints" / "last.ckpt")
    with pytest.raises(CheckpointError) as err:
        resolve_checkpoint(runs)
    msg = str(err.value)
    assert "\n" not in msg and "2 runs" in msg and "pass the .ckpt file or the folder of the run" in msg
    assert str(runs / "maze" / "checkpoints") in msg and str(runs / "seq" / "checkpoints") in msg
    assert resolve_checkpoint(runs / "seq") == runs / "seq" / "checkpoints" / "last.ckpt"
    for n in range(1, 4):  # versions of one logger: several runs too; the list is cut after three
        _ckpt(runs / "seq" / "adaptformer" / f"version_{n}" / "checkpoints" / "last.ckpt")
    with pytest.raises(CheckpointError) as err:
        resolve_checkpoint(runs / "seq")
    assert "4 runs" in str(err.value) and "and 1 more" in str(err.value) and "\n" not in str(err.value)
    (tmp_path / "empty").mkdir()
    with pytest.raises(CheckpointError, match="no .ckpt file under"):
        resolve_checkpoint(tmp_path / "empty")


# ------------------------------------------------------------------ one definition per model option
def test_model_options_have_one_default_and_reach_the_model_by_name():
    """The module's arguments named as ModelConfig fields default to ModelConfig's defaults and reach
    the model's config by name: a value given for any of them is the config's, none copied by hand."""
    import dataclasses
    import inspect

    from adaptformer.model import ModelConfig
    from adaptformer.training.module import AdaptformerModule

    params = inspect.signature(AdaptformerModule.__init__).parameters
    shared = [f for f in dataclasses.fields(ModelConfig) if f.name in params]
    assert {f.name for f in shared} >= {"grid_size", "vocab_size", "horizon", "d_model", "n_layers", "n_heads",
                                        "dropout", "policy_head", "max_goals", "value_iteration"}
    for f in shared:
        assert params[f.name].default == f.default, f.name
    assert AdaptformerModule().config == ModelConfig()
    given = {"grid_size": 9, "vocab_size": 40, "max_mission_len": 20, "max_clauses": 3, "horizon": 5,
             "d_model": 48, "n_layers": 2, "n_heads": 3, "dropout": 0.1, "policy_head": "categorical",
             "use_action_rtg_tokens": False, "use_goal_conditioning": False, "state_features": False, "max_goals": 3,
             "value_iteration": 6, "n_logit_samples": 2}
    assert set(given) == {f.name for f in shared}  # every shared option is checked here
    m = AdaptformerModule(**given, plugins={}, goal_source="none")
    assert m.config == ModelConfig(**given)
    assert ModelConfig.from_hparams({**given, "lr": 1.0, "plugins": {}}) == ModelConfig(**given)


# ------------------------------------------------------------------ the value map and its retired options
def test_value_map_overlay_sets_the_measured_combination(cli_run, capsys):
    """configs/variants/value_map.yaml sets value_iteration 20 and value_supervision 1 on top of a row
    config; the module it builds has the shortest-path value map and its supervision loss."""
    import yaml

    from adaptformer.model.value_map import ShortestPathValues

    overlay = REPO / "configs" / "variants" / "value_map.yaml"
    assert yaml.safe_load(overlay.read_text()) == {"model": {"value_iteration": 20, "value_supervision": 1.0}}
    assert "adaptformer fit --config configs/maze.yaml --config configs/variants/value_map.yaml" in overlay.read_text()
    _, path = cli_run
    code, out, err = _cli(["fit", "--config", str(path), "--config", str(overlay), "--print_config"], capsys)
    assert code == 0, err
    model = yaml.safe_load(out)["model"]
    assert model["value_iteration"] == 20 and model["value_supervision"] == 1.0 and model["d_model"] == 32
    maze = yaml.safe_load((REPO / "configs" / "maze.yaml").read_text())["model"]
    m = make_module(**{**maze, **yaml.safe_load(overlay.read_text())["model"], "d_model": 32, "n_heads": 2})
    assert isinstance(m.model.value_iteration, ShortestPathValues) and m.model.value_iteration.iterations == 20
    assert m.hparams.value_supervision == 1.0 and m.model.value_proj.in_features == 10


def _checkpoint_with(tmp_path, name, module, **hparams):
    """``module``'s checkpoint as a fit writes it, its hyperparameters with ``hparams`` added."""
    import lightning

    path = tmp_path / f"{name}.ckpt"
    torch.save({"state_dict": module.state_dict(), "hyper_parameters": {**dict(module.hparams), **hparams},
                "adaptformer_schema_version": 1, "adaptformer_tokenizer": module.tokenizer.to_dict(),
                "pytorch-lightning_version": lightning.__version__}, path)
    return path


def test_checkpoints_with_retired_value_map_options_load_or_name_the_commit(tmp_path):
    """Checkpoints written before the value-map options were retired: an option that changed nothing
    (its old default with the maps off, or the setting the code still computes) is dropped and the
    checkpoint loads with its weights; one that was really used is one line naming the option and the
    last commit that reads it, whichever way the checkpoint is loaded."""
    from adaptformer.training.checkpoint import CheckpointError, load_module
    from adaptformer.training.module import AdaptformerModule
    from adaptformer.training.retired import LAST_COMMIT

    old_defaults = {"value_iteration_kind": "vin", "value_features": "values", "value_move_supervision": 0.0}
    plain = make_module()
    m = load_module(_checkpoint_with(tmp_path, "plain", plain, **old_defaults))
    assert "value_iteration_kind" not in m.hparams and m.model.value_iteration is None
    torch.manual_seed(0)
    maps = make_module(value_iteration=4, value_supervision=1.0)
    kept = {"value_iteration_kind": "shortest_path", "value_features": "relative", "value_move_supervision": 0.0}
    m = load_module(_checkpoint_with(tmp_path, "kept", maps, **kept))
    assert all(torch.equal(v, m.state_dict()[k]) for k, v in maps.state_dict().items())
    no_gc = make_module(value_iteration=4, use_goal_conditioning=False, goal_source="none",
                        plugins={"discriminator": {}, "entropy": {}})
    load_module(_checkpoint_with(tmp_path, "no_gc", no_gc, value_iteration_kind="vin", value_features="values"))
    for option, value in (("value_iteration_kind", "vin"), ("value_features", "values"),
                          ("value_move_supervision", 1.0)):
        path = _checkpoint_with(tmp_path, option, maps, **{**kept, option: value})
        with pytest.raises(CheckpointError) as err:
            load_module(path)
        line = str(err.value)
        assert "\n" not in line and line.startswith(str(path)), line
        assert f"model.{option}={value!r} is retired" in line and LAST_COMMIT in line and "docs/retired.md" in line
        with pytest.raises(ValueError, match=f"model.{option}=.* is retired .*{LAST_COMMIT}"):
            AdaptformerModule.load_from_checkpoint(path, map_location="cpu")


def test_checkpoints_with_the_retired_goal_order_load_or_name_the_commit(tmp_path):
    """A checkpoint written with goal_augmentation {order: clause} (the kept order, the old default)
    loads with its weights; one trained with {order: next} is one line naming the option, docs/retired.md
    and the last commit that reads it, whichever way it is loaded."""
    from conftest import TINY_PLUGINS

    from adaptformer.training.checkpoint import CheckpointError, load_module
    from adaptformer.training.module import AdaptformerModule

    plain = make_module()
    plugins = dict(plain.hparams["plugins"] or TINY_PLUGINS)
    assert "goal_augmentation" in plugins
    clause = {**plugins, "goal_augmentation": {**(plugins["goal_augmentation"] or {}), "order": "clause"}}
    m = load_module(_checkpoint_with(tmp_path, "clause", plain, plugins=clause))
    assert all(torch.equal(v, m.state_dict()[k]) for k, v in plain.state_dict().items())
    nxt = {**plugins, "goal_augmentation": {**(plugins["goal_augmentation"] or {}), "order": "next"}}
    path = _checkpoint_with(tmp_path, "next", plain, plugins=nxt)
    with pytest.raises(CheckpointError) as err:
        load_module(path)
    line = str(err.value)
    assert "\n" not in line and line.startswith(str(path)), line
    assert "argument order='next' is retired" in line and "docs/retired.md" in line and "6b415fa" in line
    with pytest.raises(ValueError, match="order='next' is retired .*6b415fa"):
        AdaptformerModule.load_from_checkpoint(path, map_location="cpu")
