"""DDP on 2 CPU processes (gloo) vs 1 process with the same global batch; sharded PlannerCallback rollouts."""

from __future__ import annotations

import csv
import os
import subprocess

import pytest
import torch

from conftest import PYTHON, checkpoint_callback, tiny_config, write_config

CLI = [PYTHON, "-m", "adaptformer.cli"]  # Lightning re-launches rank 1 with the same argv (no -c)
# Losses are means over each rank's masked valid steps; DDP averages the two ranks' gradients, so a global
# batch whose halves hold different numbers of valid steps weighs them slightly differently than one process.
# Float reduction order differs too. Measured max |diff| after 4 batches: ~1e-7 (weights); tolerance below.
ATOL = 1e-4
GA_ATOL = 1e-3


def _fit(run, data_root, devices, batch_size, strategy):
    planner_cb = {"class_path": "adaptformer.training.planner_callback.PlannerCallback",
                  "init_args": {"env_ids": ["GoToLocalS8N7G2"], "n_maps": 4, "batch_envs": 4,
                                "planner": {"iterations": 1, "n_samples": 1}}}
    # No random draws in the losses, so both runs see the same computation: all H masked copies (not a random
    # subset), a categorical head (no reparameterised logit samples), no discriminator (Gumbel samples), no
    # sub-goal dropout (one draw per window).
    # Each rank's global RNG is seeded alike, so random draws would differ between 1x16 and 2x8 by design.
    cfg = tiny_config(run, data_root, callbacks=[planner_cb, checkpoint_callback(run / "ckpt")],
                      plugins={"goal_augmentation": {}, "discriminator": False, "entropy": {"beta": 1.0}},
                      model={"masked_copies": None, "policy_head": "categorical", "subgoal_dropout": 0.0},
                      data={"batch_size": batch_size},
                      trainer={"devices": devices, "strategy": strategy, "limit_train_batches": 2,
                               "limit_val_batches": 1})
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.run([*CLI, "fit", "--config", str(write_config(run / "cfg.yaml", cfg))],
                          capture_output=True, text=True, timeout=400, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    ckpt = torch.load(run / "ckpt" / "last.ckpt", map_location="cpu", weights_only=True)
    rows = list(csv.DictReader(open(next(run.rglob("metrics.csv")))))
    return ckpt, rows


def _last(rows, key):
    vals = [float(r[key]) for r in rows if r.get(key)]
    assert vals, key
    return vals[-1]


@pytest.mark.slow
def test_ddp_two_cpu_processes_match_one(data_root, tmp_path):
    one, rows1 = _fit(tmp_path / "one", data_root, 1, 16, "auto")
    two, rows2 = _fit(tmp_path / "two", data_root, 2, 8, "ddp_find_unused_parameters_true")
    diffs = {k: (one["state_dict"][k].float() - two["state_dict"][k].float()).abs().max().item()
             for k in one["state_dict"] if one["state_dict"][k].is_floating_point()}
    policy = {k: v for k, v in diffs.items() if k.startswith("model.")}
    ga = {k: v for k, v in diffs.items() if k.startswith("plugins.goal_augmentation.")}
    worst = max(policy, key=policy.get)
    print(f"max |w1 - w2|: policy {policy[worst]:.3g} ({worst}), goal augmentation {max(ga.values()):.3g}")
    assert policy[worst] <= ATOL, (worst, policy[worst])
    assert max(ga.values()) <= GA_ATOL
    assert one["state_dict"]["plugins.entropy.lambda1"].item() == pytest.approx(
        two["state_dict"]["plugins.entropy.lambda1"].item(), abs=ATOL)
    # train/* metrics are rank 0's own (not synced); val/* are synced means of the ranks' means (each rank
    # normalises by its own valid steps), so they agree closely but not exactly
    assert _last(rows1, "val/nll") == pytest.approx(_last(rows2, "val/nll"), rel=0.02)
    print("val/nll", _last(rows1, "val/nll"), _last(rows2, "val/nll"), "val/success",
          _last(rows1, "val/success"), _last(rows2, "val/success"))
    # rollouts: 4 maps split over 2 ranks; the synced mean equals the single-process figure exactly when
    # the weights agree to the planner's sampling resolution (same seeds per episode)
    assert _last(rows1, "val/success") == _last(rows2, "val/success")  # 0 == 0 at this size: see the shard test
    assert _last(rows1, "val/episode_len") == _last(rows2, "val/episode_len")


def test_planner_callback_shards_cover_maps_once():
    from adaptformer.training.planner_callback import PlannerCallback

    cb = PlannerCallback(env_ids=["GoToLocalS8N7G2"], n_maps=5, n_starts=2)
    one = cb.shard(0, 1)
    two = cb.shard(0, 2) + cb.shard(1, 2)
    assert sorted(one) == sorted(two) and len(set(two)) == len(two) == 10


@pytest.mark.slow
def test_sharded_rollouts_equal_single_process_episode_for_episode():
    """Per-episode planner randomness is keyed by the episode, so the union of two ranks' shards gives the
    single-process results exactly (hence the synced val/success mean equals the 1-process figure)."""
    import contextlib
    import io

    from adaptformer.planner.rollout import run_episodes
    from adaptformer.training.planner_callback import PlannerCallback, build_planner
    from conftest import make_module

    torch.manual_seed(0)
    m = make_module(goal_source="oracle", plugins={"goal_augmentation": False, "discriminator": False,
                                                   "entropy": {"beta": 1.0}}).eval()
    cb = PlannerCallback(env_ids=["GoToLocalS8N7G2"], n_maps=4)
    planner = build_planner(m, iterations=1, n_samples=1)
    with torch.no_grad(), contextlib.redirect_stdout(io.StringIO()):
        one = run_episodes(planner, "GoToLocalS8N7G2", cb.shard(0, 1), batch_envs=4, progress=False, optimal=False,
                           env_kwargs={"max_steps": 24})
        two = [r for rank in (0, 1) for r in run_episodes(build_planner(m, iterations=1, n_samples=1),
               "GoToLocalS8N7G2", cb.shard(rank, 2), batch_envs=2, progress=False, optimal=False,
               env_kwargs={"max_steps": 24})]
    key = lambda r: r.seed
    a, b = sorted(one, key=key), sorted(two, key=key)
    assert [(r.seed, r.success, r.length) for r in a] == [(r.seed, r.success, r.length) for r in b]
    assert sum(r.success for r in a) / len(a) == sum(r.success for r in b) / len(b)
    print("successes", [r.success for r in a], "lengths", [r.length for r in a])


def test_test_shards_cover_maps_once_and_keep_starts_together():
    from adaptformer.evaluation.protocol import protocol_specs, shard_specs

    specs = protocol_specs("GoToLocalS8N7G2", n_maps=5, n_starts=3)
    parts = [shard_specs(specs, r, 2) for r in (0, 1)]
    assert sorted(parts[0] + parts[1]) == list(range(15))
    assert {specs[i].seed for i in parts[0]}.isdisjoint({specs[i].seed for i in parts[1]})
    assert len(parts[0]) == 9 and len(parts[1]) == 6  # maps 0, 2, 4 and 1, 3, each with its 3 starts
    assert shard_specs(specs, 0, 1) == list(range(15))
    assert shard_specs(specs[:1], 3, 4) == []  # more ranks than maps: an empty shard
    with pytest.raises(ValueError, match="outside a world"):
        shard_specs(specs, 2, 2)


@pytest.fixture(scope="module")
def trained_tiny(data_root, tmp_path_factory):
    """A tiny oracle-goal model fitted through the CLI for 2 epochs: its success on GoToLocalS8N7 is neither
    0 nor 1, so equalities of success between 1 and 2 processes say something."""
    run = tmp_path_factory.mktemp("trained")
    rollouts = {"class_path": "adaptformer.training.planner_callback.PlannerCallback",
                "init_args": {"env_ids": ["GoToLocalS8N7"], "n_maps": 8, "n_starts": 2, "batch_envs": 8,
                              "planner": {"iterations": 1, "n_samples": 1}}}
    cfg = tiny_config(run, data_root, callbacks=[rollouts, checkpoint_callback(run / "ckpt")],
                      model={"goal_source": "oracle"}, trainer={"max_epochs": 2, "limit_train_batches": 8})
    cfg_path = write_config(run / "cfg.yaml", cfg)
    proc = subprocess.run([*CLI, "fit", "--config", str(cfg_path)], capture_output=True, text=True, timeout=400,
                          env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert proc.returncode == 0, proc.stderr[-3000:]
    return run, cfg_path, run / "ckpt" / "last.ckpt"


@pytest.mark.slow
def test_test_command_on_two_processes_equals_one(trained_tiny, tmp_path):
    """`adaptformer test --devices 2` (Fabric, gloo) reports exactly the single-process figures, episode for
    episode."""
    import json

    _, _, ckpt = trained_tiny
    outs = []
    for devices in (1, 2):
        out = tmp_path / f"devices{devices}"
        proc = subprocess.run([*CLI, "test", "--ckpt", str(ckpt), "--env", "GoToLocalS8N7", "--episodes", "8",
                               "--starts", "2", "--devices", str(devices), "--threads", "1", "--no-progress",
                               "--out", str(out)],
                              capture_output=True, text=True, timeout=400, env={**os.environ, "OMP_NUM_THREADS": "1"})
        assert proc.returncode == 0, proc.stderr[-3000:]
        data = json.loads((out / "results.json").read_text())
        assert data["meta"]["world_size"] == devices
        outs.append(data)
    one, two = outs
    assert one["episodes"] == two["episodes"]  # seeds, actions, lengths, successes
    assert one["summaries"] == two["summaries"]
    success = one["summaries"]["GoToLocalS8N7"]["success_mean"]
    print("test success (1 and 2 processes):", success, two["summaries"]["GoToLocalS8N7"]["success_mean"])
    assert 0.0 < success < 1.0


@pytest.mark.slow
def test_planner_callback_under_ddp_equals_one_process(trained_tiny, tmp_path):
    """`adaptformer validate` of the trained checkpoint on 1 process and on 2 DDP processes: the
    PlannerCallback's sharded, synced val/success equals the single-process figure exactly."""
    _, cfg_path, ckpt = trained_tiny
    figures = []
    for devices in (1, 2):
        run = tmp_path / f"validate{devices}"
        proc = subprocess.run([*CLI, "validate", "--config", str(cfg_path), "--ckpt_path", str(ckpt),
                               "--trainer.devices", str(devices), "--trainer.default_root_dir", str(run),
                               "--trainer.logger.init_args.save_dir", str(run),
                               *(["--trainer.strategy", "ddp"] if devices > 1 else [])],
                              capture_output=True, text=True, timeout=400, env={**os.environ, "OMP_NUM_THREADS": "1"})
        assert proc.returncode == 0, proc.stderr[-3000:]
        rows = list(csv.DictReader(open(next(run.rglob("metrics.csv")))))
        figures.append((_last(rows, "val/success"), _last(rows, "val/episode_len")))
    print("val/success, val/episode_len (1 and 2 processes):", figures)
    assert figures[0] == figures[1]
    assert 0.0 < figures[0][0] < 1.0
