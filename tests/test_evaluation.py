"""Evaluation: metrics on hand-made numbers, protocol episodes, atomic reports, PlannerCallback."""

import json
import os

import numpy as np
import pytest
import torch

from adaptformer.evaluation.metrics import group_mean_std, spl, stalling_actions, summarize, wasted_turns
from adaptformer.evaluation.protocol import VAL_SEED_BASE, protocol_specs
from adaptformer.evaluation.report import save_gif, write_report
from adaptformer.planner.rollout import EpisodeResult


def ep(success, length, optimal, group, stalls=0):
    return EpisodeResult(env_id="X", seed=group, start_index=0, group=group, success=success, length=length,
                         optimal_length=optimal, stalls=stalls, noops=stalls, turns_wasted=0, reward=float(success),
                         mission="m")


def test_spl_hand_made():
    # (1 * 5/10 + 1 * 10/10 + 0) / 3; the unknown optimum is left out
    assert spl([1, 1, 0, 1], [5, 10, 4, None], [10, 10, 4, 7]) == pytest.approx(0.5)
    assert spl([1], [6], [4]) == pytest.approx(1.0)  # shorter than the "optimum" is capped at 1
    assert np.isnan(spl([1], [None], [3]))


def test_success_mean_and_std_over_groups():
    mean, std, means = group_mean_std([1, 0, 1, 1, 0, 0], [0, 0, 1, 1, 2, 2])
    assert means == [0.5, 1.0, 0.0]
    assert mean == pytest.approx(0.5) and std == pytest.approx(np.std([0.5, 1.0, 0.0]))


def test_summary_row():
    res = [ep(True, 10, 5, 0, stalls=2), ep(False, 20, 4, 0, stalls=10), ep(True, 6, 6, 1), ep(True, 8, 4, 1)]
    s = summarize(res)
    assert s["success_mean"] == pytest.approx((0.5 + 1.0) / 2)
    assert s["success_std"] == pytest.approx(0.25)
    assert s["mean_length_success"] == pytest.approx(8.0)
    assert s["mean_optimal_success"] == pytest.approx(5.0)
    assert s["length_over_optimal"] == pytest.approx((2 + 1 + 2) / 3)
    assert s["spl"] == pytest.approx((0.5 + 0 + 1 + 0.5) / 4)
    assert s["stall_rate"] == pytest.approx(12 / 44)


def test_stalling_counts_noops_and_wasted_turns():
    assert wasted_turns([0, 1, 2]) == 2  # left then right: both wasted
    assert wasted_turns([0, 0, 0, 2]) == 2  # three lefts = one right
    assert wasted_turns([0, 0, 2]) == 0  # a half turn needs two
    assert wasted_turns([1, 2, 0, 2, 1, 1, 1, 1]) == 4  # a full spin at the end
    assert stalling_actions([2, 2, 0, 1], [False, True, False, False]) == 3


def test_protocol_episodes():
    traj = protocol_specs("GoToLocalS8N7G2")
    assert len(traj) == 250 and len({s.group for s in traj}) == 50
    assert {s.start_index for s in traj} == set(range(5))
    instr = protocol_specs("GoToSeqS5R2")
    assert len(instr) == 150 and len({s.group for s in instr}) == 3 and len({s.seed for s in instr}) == 150
    assert len(protocol_specs("GoToLocalS8N7G2", n_maps=3, n_starts=2)) == 6
    runs = protocol_specs("MultiRoomN2S4")  # the paper's 150 runs, each from the level's own start
    assert len(runs) == 150 and {s.start_index for s in runs} == {0} and len({s.seed for s in runs}) == 150
    from adaptformer.envs import EVAL_SEED_BASE

    assert min(s.seed for s in traj + instr) >= EVAL_SEED_BASE > VAL_SEED_BASE


def test_report_written_atomically(tmp_path, monkeypatch):
    paths = write_report({"row A": [ep(True, 5, 5, 0), ep(False, 9, 3, 1)]}, tmp_path, meta={"k": 1})
    data = json.loads(paths["json"].read_text())
    assert data["summaries"]["row A"]["episodes"] == 2 and len(data["episodes"]["row A"]) == 2
    assert "| row A | 2 | 50.0 ± 50.0 |" in paths["markdown"].read_text()
    before = paths["json"].read_text()

    def fail(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(OSError):
        write_report({"row B": [ep(True, 1, 1, 0)]}, tmp_path)
    assert paths["json"].read_text() == before  # the old report survives a failed write
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.json", "results.md"]  # no temp left


def test_save_gif(tmp_path):
    frames = [np.full((8, 8, 3), i * 40, dtype=np.uint8) for i in range(3)]
    p = save_gif(frames, tmp_path / "a.gif")
    from PIL import Image

    assert Image.open(p).n_frames == 3


def test_rollout_records_frames_and_optimum():
    from adaptformer.planner.rollout import run_episodes
    from adaptformer.model.transformer import EnergyTransformer, ModelConfig
    from adaptformer.planner import GibbsPlanner, PlannerConfig

    torch.manual_seed(0)
    m = EnergyTransformer(ModelConfig(vocab_size=128, d_model=32, n_layers=1, n_heads=2, horizon=4,
                                      cnn_channels=8)).eval()
    p = GibbsPlanner(m, PlannerConfig(horizon=4, iterations=1, n_samples=1, goal_source="none"))
    res = run_episodes(p, "GoToLocalS8N7", [(1_000_000, 0), (1_000_001, 0)], record=1, progress=False,
                       env_kwargs={"max_steps": 5})
    assert res[0].frames is not None and len(res[0].frames) == res[0].length + 1 and res[1].frames is None
    assert all(r.optimal_length is not None and r.optimal_length >= 1 for r in res)


# ------------------------------------------------------------------ PlannerCallback
def test_planner_callback_logs_success_and_skips_sanity_check(tmp_path):
    import lightning as L

    from adaptformer.model.transformer import EnergyTransformer, ModelConfig
    from adaptformer.training.planner_callback import PlannerCallback
    from plugins.goal_augmentation import GoalAugmentation

    class Tiny(L.LightningModule):
        """Only the attributes PlannerCallback reads (no make_planner: exercises the fallback)."""

        def __init__(self):
            super().__init__()
            self.model = EnergyTransformer(ModelConfig(vocab_size=128, d_model=32, n_layers=1, n_heads=2,
                                                       horizon=4, cnn_channels=8))
            self.plugins = torch.nn.ModuleDict({"goal_augmentation": GoalAugmentation(d_model=32, hidden=32)})
            self.goal_source = "augmentation"
            self.planner_config = {"horizon": 4, "iterations": 1, "n_samples": 1}
            self.w = torch.nn.Parameter(torch.zeros(1))

        def training_step(self, batch, i):
            return (self.w - batch[0]).pow(2).sum()

        def validation_step(self, batch, i):
            pass

        def configure_optimizers(self):
            return torch.optim.SGD(self.parameters(), lr=0.1)

    data = torch.utils.data.DataLoader(torch.utils.data.TensorDataset(torch.zeros(2, 1)), batch_size=2)
    cb = PlannerCallback(env_ids=["GoToLocalS8N7"], n_maps=2, max_steps=4)
    trainer = L.Trainer(max_epochs=1, limit_train_batches=1, limit_val_batches=1, num_sanity_val_steps=1,
                        callbacks=[cb], logger=False, enable_checkpointing=False, enable_progress_bar=False,
                        enable_model_summary=False, default_root_dir=tmp_path, accelerator="cpu")
    trainer.fit(Tiny(), data, data)
    assert cb.runs == 1  # the sanity check did not run rollouts
    assert 0.0 <= float(trainer.callback_metrics["val/success"]) <= 1.0
    assert 1.0 <= float(trainer.callback_metrics["val/episode_len"]) <= 4.0
    assert cb.shard(1, 2) == [(VAL_SEED_BASE + 1, 0, 1)]


def test_the_optimum_is_of_the_level_the_episode_ran_and_search_failures_are_counted(monkeypatch):
    """run_episodes(env_kwargs={"num_goals": 3}) measures SPL against the 3-goal map's optimum, not
    the level's default; a search that raises leaves the episode without an optimum, counted and
    reported, never silently dropped."""
    import adaptformer.envs as envs
    from adaptformer.planner import rollout
    from adaptformer.evaluation.metrics import summarize
    from adaptformer.evaluation.report import markdown_table

    class Still:  # a planner that turns left forever: the optimum is all that is measured here
        goal_source = "none"

        def new_episode(self, key):
            return None

        def act(self, states, memories, oracle=None):
            return np.zeros(len(states), dtype=np.int64)

    specs = [(1_000_000 + i, 0) for i in range(4)]
    kw = dict(progress=False, env_kwargs={"num_goals": 3, "max_steps": 2})
    three = rollout.run_episodes(Still(), "GoToObjMazeS4G2", specs, **kw)
    want = [envs.bfs_optimal_length("GoToObjMazeS4G2", s, k, {"num_goals": 3}) for s, k in specs]
    two = [envs.bfs_optimal_length("GoToObjMazeS4G2", s, k) for s, k in specs]
    assert [r.optimal_length for r in three] == want and want != two
    rollout._OPTIMAL_CACHE.clear()

    def boom(*a, **k):
        raise RuntimeError("no plan for this mission")

    monkeypatch.setattr(envs, "bfs_optimal_length", boom)
    res = rollout.run_episodes(Still(), "GoToObjMazeS4G2", specs[:2], progress=False, env_kwargs={"max_steps": 2})
    assert [r.optimal_error for r in res] == ["RuntimeError: no plan for this mission"] * 2
    s = summarize(res)
    assert s["optimal_failed"] == 2 and s["optimal_unknown"] == 2
    assert "the shortest-path search failed on 2 episode(s)" in markdown_table({"row": s})
    rollout._OPTIMAL_CACHE.clear()


def test_reports_and_gifs_get_the_mode_the_umask_gives_a_new_file(tmp_path):
    from adaptformer.evaluation.report import atomic_write_text

    old = os.umask(0o022)
    try:
        atomic_write_text(tmp_path / "results.json", "{}")
        save_gif([np.zeros((4, 4, 3), dtype=np.uint8)] * 2, tmp_path / "a.gif")
    finally:
        os.umask(old)
    for name in ("results.json", "a.gif"):
        assert (tmp_path / name).stat().st_mode & 0o777 == 0o644  # not mkstemp's 0600


# ------------------------------------------------------------------ adaptformer test
def test_the_test_command_builds_its_planner_in_the_planner_layer(tmp_path, monkeypatch, capsys):
    """`adaptformer test` goes cli -> evaluation -> planner.build (the training layer's make_planner is
    not called); a preset may be a file's path."""
    from pathlib import Path

    from adaptformer.evaluation.test_command import test_main
    from adaptformer.training.module import AdaptformerModule

    def refuse(self, **overrides):
        raise AssertionError("adaptformer test called the training layer's make_planner")

    monkeypatch.setattr(AdaptformerModule, "make_planner", refuse)
    preset = tmp_path / "quick.yaml"
    preset.write_text("iterations: 1\nn_samples: 1\nenergy: window\naccept: always\nplugins: {warm_start: {}}\n")
    ckpt = Path(__file__).parent / "data" / "maze_tiny.pt"
    test_main(["--ckpt", str(ckpt), "--env", "GoToObjMazeS4G2", "--episodes", "1", "--starts", "1", "--preset",
               str(preset), "--planner", "iterations=2", "--no-progress", "--out", str(tmp_path / "out")])
    meta = json.loads((tmp_path / "out" / "results.json").read_text())["meta"]
    assert meta["preset"] == str(preset) and meta["planner"]["iterations"] == 2 and meta["planner"]["n_samples"] == 1
    assert meta["planner"]["plugins"] == {"warm_start": {}} and meta["goal_source"] == "augmentation"
    capsys.readouterr()
