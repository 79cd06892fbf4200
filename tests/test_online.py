"""Online fine-tuning with hindsight replay (adaptformer/online/): relabelling on hand-made episodes,
the buffer's format, the maps' seeds, the batches' mix, and `adaptformer finetune` end to end (resume
after SIGTERM gives the weights of an unstopped run; bad input ends in one line)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from conftest import ENV, PYTHON, checkpoint_callback, make_datamodule, make_module, tiny_config, write_config

from adaptformer.envs.experts import EpisodeRecord
from adaptformer.online.hindsight import relabel

G = 4


def _episode(pos, direction, success=False, goal=(5, 5), goal_type=6, actions=None):
    """A hand-made episode on an empty 7x7 grid with one goal object of ``goal_type`` at ``goal``."""
    pos = np.asarray(pos, np.int64)
    T = len(pos) - 1
    grid = np.zeros((T + 1, 7, 7, 3), np.uint8)
    grid[:, :, :, 0] = 1  # empty
    grid[:, goal[0], goal[1], 0] = goal_type
    goals = np.full((T + 1, G, 2), -1, np.int64)
    goals[:, 0] = goal
    if success:
        goals[-1] = -1
    return EpisodeRecord(grid=grid, pos=pos, direction=np.asarray(direction, np.int64), carrying=np.zeros(T + 1, np.int64),
                         goals=goals, actions=np.asarray(actions if actions is not None else [2] * T, np.int64),
                         rewards=np.zeros(T, np.float32), mission="go to the red ball", env_id="GoToLocalS8N7", seed=3,
                         success=success)


def test_a_success_is_kept_as_it_ran():
    ep = _episode([[1, 1], [2, 1], [3, 1]], [0, 0, 0], success=True)
    assert relabel(ep) is ep


def test_a_failure_is_relabelled_to_the_farthest_cell_first_reached_facing_it():
    # right, right, down, back left, left: farthest from (1, 1) is (3, 2), first reached at step 3
    pos = [[1, 1], [2, 1], [3, 1], [3, 2], [2, 2], [1, 2]]
    direction = [0, 0, 1, 1, 2, 2]
    ep = _episode(pos, direction, actions=[2, 2, 1, 1, 2])
    r = relabel(ep)
    assert r.hindsight and r.success and not ep.hindsight
    assert len(r.actions) == 3 and r.actions.tolist() == [2, 2, 1]
    assert r.pos.shape == (4, 2) and r.grid.shape[0] == 4 and r.goals.shape == (4, G, 2)
    # a BabyAI object is a goal the agent faces: the cell in front of (3, 2) facing down (dir 1) is (3, 3)
    assert r.goals[:3, 0].tolist() == [[3, 3]] * 3 and (r.goals[:3, 1:] == -1).all()
    assert (r.goals[3] == -1).all()  # the relabelled mission is complete in the last state
    assert r.rewards.tolist() == [0.0, 0.0, 1.0]
    # the windows of the relabelled episode: a success, returns-to-go from the steps it took
    from adaptformer.data.windows import episode_rtg

    assert episode_rtg(len(r.actions), r.success).tolist() == [-1.0, 0.0, 1.0]


def test_a_goal_square_is_a_goal_the_agent_stands_on():
    from adaptformer.online.hindsight import GOAL_SQUARE

    ep = _episode([[1, 1], [2, 1], [2, 2]], [0, 1, 1], goal_type=GOAL_SQUARE)
    r = relabel(ep)
    assert r.goals[0, 0].tolist() == [2, 2]


def test_the_goals_a_failure_reached_are_counted_and_it_is_still_relabelled_to_its_farthest_cell():
    # a two-goal mission: (5, 5) and (1, 3); the agent reaches (5, 5) at step 2 (its remaining goals
    # drop to one), then wanders farther away and fails
    from adaptformer.online.hindsight import reached_goals_step

    pos = [[3, 5], [4, 5], [4, 5], [4, 4], [4, 3], [4, 2], [4, 1]]
    ep = _episode(pos, [0, 0, 0, 3, 3, 3, 3])
    goals = np.full((len(pos), G, 2), -1, np.int64)
    goals[:2, :2] = [[5, 5], [1, 3]]
    goals[2:, 0] = [1, 3]
    ep = EpisodeRecord(**{**ep.__dict__, "goals": goals})
    assert reached_goals_step(ep) == 2 and reached_goals_step(_episode(pos, [0] * 7)) == 0
    # the farthest cell from (3, 5) is (4, 1), first reached at step 6, facing up: the goal (4, 0)
    far = relabel(ep)
    assert len(far.actions) == 6 and far.goals[0, 0].tolist() == [4, 0]


def test_a_run_recorded_with_a_retired_setting_is_refused_in_one_line(tmp_path):
    from adaptformer.online.runfiles import FinetuneError, FinetuneSettings, open_run

    ckpt = tmp_path / "model.ckpt"
    ckpt.write_bytes(b"weights")
    settings = FinetuneSettings(env="GoToObjMazeS4G2Close")
    record = open_run(tmp_path / "run", ckpt, settings, 0, {})
    record["settings"]["relabel"] = "goals"
    (tmp_path / "run" / "finetune.json").write_text(json.dumps(record))
    with pytest.raises(FinetuneError, match="relabel='goals', a retired setting .*commit 2cfc718"):
        open_run(tmp_path / "run", ckpt, settings, 0, {})
    record["settings"]["relabel"] = "farthest"  # what every other run did: it resumes
    (tmp_path / "run" / "finetune.json").write_text(json.dumps(record))
    open_run(tmp_path / "run", ckpt, settings, 0, {})


def test_a_run_recorded_before_a_setting_was_added_resumes_with_its_old_value(tmp_path):
    from adaptformer.online.runfiles import FinetuneError, FinetuneSettings, open_run

    ckpt = tmp_path / "model.ckpt"
    ckpt.write_bytes(b"weights")
    record = open_run(tmp_path / "run", ckpt, FinetuneSettings(env="GoToObjMazeS4G2Close"), 0, {})
    del record["settings"]["cut_loops"]  # a run recorded before --cut-loops existed kept its loops
    (tmp_path / "run" / "finetune.json").write_text(json.dumps(record))
    open_run(tmp_path / "run", ckpt, FinetuneSettings(env="GoToObjMazeS4G2Close", cut_loops=False), 0, {})
    with pytest.raises(FinetuneError, match="cut_loops=False, not True"):  # today's default cuts them
        open_run(tmp_path / "run", ckpt, FinetuneSettings(env="GoToObjMazeS4G2Close"), 0, {})
    from adaptformer.online.report import variant_label

    assert variant_label(record["settings"]) == "online (cut_loops=False)"
    assert variant_label({**record["settings"], "cut_loops": True}) == "online"


def test_an_agent_that_never_left_its_cell_reached_nothing():
    assert relabel(_episode([[1, 1], [1, 1], [1, 1]], [0, 1, 2], actions=[1, 1])) is None


def test_cut_loops_leaves_out_the_steps_between_a_states_first_and_last_visit():
    from adaptformer.online.hindsight import cut_loops, loop_free_steps, state_keys

    # forward, four left turns in place (back to the same pose), forward, then right and left (a second
    # loop), forward onto the goal: 3 forward steps remain
    pos = [[1, 1], [2, 1], [2, 1], [2, 1], [2, 1], [2, 1], [3, 1], [3, 1], [3, 1], [4, 1]]
    direction = [0, 0, 3, 2, 1, 0, 0, 1, 0, 0]
    actions = [2, 0, 0, 0, 0, 2, 1, 0, 2]
    ep = _episode(pos, direction, success=True, actions=actions)
    ep = EpisodeRecord(**{**ep.__dict__, "rewards": np.asarray([0] * 8 + [1], np.float32),
                          "expert_action": np.asarray([True, False] * 4 + [True])})
    assert loop_free_steps(ep) == [0, 5, 8]
    cut = cut_loops(ep)
    assert cut.actions.tolist() == [2, 2, 2] and cut.pos.tolist() == [[1, 1], [2, 1], [3, 1], [4, 1]]
    assert cut.direction.tolist() == [0, 0, 0, 0] and cut.rewards.tolist() == [0, 0, 1]
    assert cut.expert_action.tolist() == [True, False, True] and cut.success and not cut.hindsight
    assert cut.grid.shape[0] == cut.goals.shape[0] == 4 and (cut.goals[-1] == -1).all()
    assert len(set(state_keys(cut))) == 4 and cut_loops(cut) is cut  # loop-free: nothing more to cut
    assert relabel(ep, cut=True).actions.tolist() == [2, 2, 2] and relabel(ep) is ep


def test_cut_loops_keeps_a_pose_revisited_in_another_state():
    from adaptformer.online.hindsight import cut_loops

    # back at (2, 1) facing right after four turns, but a cell changed in between (a door toggled):
    # not the same state, nothing is cut; the same with a goal reached in between
    pos = [[1, 1], [2, 1], [2, 1], [2, 1], [2, 1], [2, 1]]
    ep = _episode(pos, [0, 0, 3, 2, 1, 0], actions=[2, 0, 0, 0, 0])
    grid = ep.grid.copy()
    grid[3:, 5, 1] = (4, 0, 0)  # MiniGrid's open door from step 3 on
    assert cut_loops(EpisodeRecord(**{**ep.__dict__, "grid": grid})).actions.tolist() == [2, 0, 0, 0, 0]
    goals = ep.goals.copy()
    goals[4:, 1] = -1
    goals[:4, 1] = [1, 5]
    assert len(cut_loops(EpisodeRecord(**{**ep.__dict__, "goals": goals}))) == 5
    assert len(cut_loops(ep)) == 1


@pytest.mark.parametrize("env_id, expert", [("GoToObjMazeS4Close", "bot_noise0.3"), ("KeyCorridorS3R3", "bot_noise0.3"),
                                            ("GoToLocalS8N7G2", "random")])
def test_an_episode_without_its_loops_replays_in_its_level(env_id, expert):
    """The steps that remain are real: replayed from the episode's seed in its level, they pass through
    exactly the recorded states (door openings, pick-ups and the bot's noisy detours included)."""
    from adaptformer.envs.experts import expert_episode
    from adaptformer.envs.registry import make_env
    from adaptformer.envs.state import extract_state
    from adaptformer.online.hindsight import cut_loops, state_keys

    shorter = 0
    for seed in range(6):
        ep = expert_episode(env_id, seed, expert)
        if ep is None:
            continue
        cut = cut_loops(relabel(ep) or ep)
        assert len(set(state_keys(cut))) == len(cut) + 1
        shorter += len(cut) < len(relabel(ep) or ep)
        env = make_env(env_id)
        env.reset(seed=ep.seed, options={"start_index": 0})
        for t, a in enumerate(cut.actions.tolist()):
            s = extract_state(env)
            assert (s["grid"] == cut.grid[t]).all() and s["pos"].tolist() == cut.pos[t].tolist()
            assert (s["direction"], s["carrying"]) == (cut.direction[t], cut.carrying[t])
            env.step(a)
        s = extract_state(env)
        assert (s["grid"] == cut.grid[-1]).all() and s["pos"].tolist() == cut.pos[-1].tolist()
        env.close()
    assert shorter  # the episodes had loops to cut


def test_relabelled_episodes_keep_their_flag_through_the_dataset_and_hide_their_goals_from_goal_augmentation(tmp_path):
    from adaptformer.data.storage import load_dataset, write_dataset
    from adaptformer.data.tokenizer import MissionTokenizer
    from adaptformer.data.windows import WindowDataset
    from adaptformer.training.module import _mission_goals

    ok = _episode([[1, 1], [2, 1], [3, 1]], [0, 0, 0], success=True)
    fail = relabel(_episode([[1, 1], [2, 1], [3, 1], [3, 2]], [0, 0, 1, 1]))
    path = write_dataset([ok, fail], tmp_path / "GoToLocalS8N7-online-r001-v0", tokenizer=MissionTokenizer())
    back, _ = load_dataset(path)
    assert [e.hindsight for e in back] == [False, True]
    tok = MissionTokenizer()
    plain = WindowDataset([back[0]], horizon=4, tokenizer=tok, max_mission_len=8, max_clauses=2)
    assert "hindsight" not in plain.batch([0])  # demonstration batches keep their format
    ds = WindowDataset(back, horizon=4, tokenizer=tok, max_mission_len=8, max_clauses=2)
    batch = ds.batch(torch.arange(len(ds)))
    assert batch["hindsight"].tolist() == [False, False, True, True, True]
    seen = _mission_goals(batch)
    assert (seen["goals"][batch["hindsight"]] == -1).all()
    assert torch.equal(seen["goals"][~batch["hindsight"]], batch["goals"][~batch["hindsight"]])
    assert torch.equal(seen["subgoal"], batch["subgoal"])  # sub-goals are what the episode reached: kept


def test_online_maps_are_disjoint_from_validation_test_and_demonstration_seeds():
    from adaptformer.envs import ENV_INFO, ONLINE_SEED_BASE
    from adaptformer.envs.registry import VAL_SEED_BASE
    from adaptformer.evaluation.protocol import protocol_specs
    from adaptformer.online.runfiles import FinetuneError, FinetuneSettings

    big = FinetuneSettings(env="GoToObjMazeS4G2Close", rounds=20, episodes=100)
    big.check()
    online = {s for r in range(1, 21) for s in big.online_seeds(r)}
    assert len(online) == 2000 and min(online) == ONLINE_SEED_BASE
    assert max(online) < 100_000 + ONLINE_SEED_BASE  # far above any demonstration seed (0 + episode index)
    for env in ENV_INFO:
        for base in (VAL_SEED_BASE, 1_000_000):
            assert not online & {s.seed for s in protocol_specs(env, seed_base=base)}, env
    with pytest.raises(FinetuneError, match="validation maps"):
        FinetuneSettings(env="x", rounds=1000, episodes=1000).check()


def test_mixed_batches_take_their_share_from_the_buffer_and_repeat_with_the_seed():
    from adaptformer.online.finetune import MixedBatches

    b = list(MixedBatches(n_demo=100, n_online=20, batch_size=16, fraction=0.25, steps=5, seed=3))
    assert len(b) == 5 and all(len(x) == 16 for x in b)
    assert all(int((x >= 100).sum()) == 4 for x in b) and all(int(x.max()) < 120 for x in b)
    again = list(MixedBatches(100, 20, 16, 0.25, 5, 3))
    assert all(torch.equal(x, y) for x, y in zip(b, again))
    assert all(int((x >= 100).sum()) == 0 for x in MixedBatches(100, 0, 16, 0.25, 2, 3))  # no buffer yet


def test_training_on_hindsight_windows_runs_and_moves_the_weights(data_root):
    """One training step of the module on a batch with relabelled windows (goal augmentation's goal loss
    sees only the demonstrations' goals)."""
    from conftest import make_trainer
    from torch.utils.data import DataLoader

    from adaptformer.data.datamodule import _Batched
    from adaptformer.data.storage import load_dataset
    from adaptformer.data.windows import WindowDataset

    dm = make_datamodule(data_root)
    episodes, _ = load_dataset(dm.dataset_path)
    fail = relabel(EpisodeRecord(**{**episodes[0].__dict__, "success": False}))
    assert fail is not None and fail.hindsight
    ds = WindowDataset(episodes[:3] + [fail], horizon=4, tokenizer=dm.tokenizer, max_mission_len=32, max_clauses=4,
                       grid_size=dm.grid_shape)
    module = make_module()
    before = [p.detach().clone() for p in module.parameters()]
    loader = DataLoader(_Batched(ds), batch_size=None, sampler=[torch.arange(len(ds))[-8:]])
    make_trainer(limit_train_batches=1).fit(module, train_dataloaders=loader)
    assert any(not torch.equal(a, b) for a, b in zip(before, module.parameters()))


# ----------------------------------------------------------------------------- end to end


@pytest.fixture(scope="module")
def tiny_ckpt(tmp_path_factory, data_root) -> Path:
    run = tmp_path_factory.mktemp("online_fit")
    cfg = tiny_config(run, data_root, callbacks=[checkpoint_callback(run / "ck")])
    path = write_config(run / "cfg.yaml", cfg)
    done = subprocess.run([PYTHON, "-m", "adaptformer.cli", "fit", "--config", str(path)], capture_output=True,
                          text=True, env={**os.environ, "OMP_NUM_THREADS": "1"}, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    return run / "ck" / "last.ckpt"


def _finetune_cmd(ckpt, out, *extra):
    return [PYTHON, "-m", "adaptformer.cli", "finetune", "--ckpt", str(ckpt), "--env", "GoToLocalS8N7G2", "--out",
            str(out), "--episodes", "4", "--steps", "40", "--batch-size", "8", "--max-steps", "16", "--no-progress",
            "--threads", "1", *extra]


def _run(cmd, **kw):
    return subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "OMP_NUM_THREADS": "1"},
                          timeout=300, **kw)


def _weights(path):
    return torch.load(path, map_location="cpu", weights_only=True)["state_dict"]


@pytest.mark.slow
def test_finetune_resumes_after_sigterm_with_the_weights_of_an_unstopped_run(tiny_ckpt, tmp_path):
    whole = tmp_path / "whole"
    # 300 batches a round (a few seconds): long enough that the stop below lands inside round 2
    done = _run(_finetune_cmd(tiny_ckpt, whole, "--rounds", "2", "--eval-every", "2", "--eval-episodes", "1",
                              "--eval-starts", "1", "--train-seed", "0", "--steps", "300"))
    assert done.returncode == 0, done.stderr[-2000:]
    state = json.loads((whole / "state.json").read_text())
    assert state["rounds_done"] == 2 and [r["online_episodes"] for r in state["rounds"]] == [4, 8]
    assert sorted(p.name for p in (whole / "buffer").iterdir()) == ["GoToLocalS8N7G2-online-r001-v0",
                                                                    "GoToLocalS8N7G2-online-r002-v0"]
    assert (whole / "eval" / "round-000" / "results.json").exists() and (whole / "eval" / "round-002" / "results.json").exists()
    # a row added to the evaluations later is evaluated and merged in; the rows there are kept as they were
    first = json.loads((whole / "eval" / "round-002" / "results.json").read_text())
    more = _run(_finetune_cmd(tiny_ckpt, whole, "--rounds", "2", "--eval-every", "2", "--eval-episodes", "1",
                              "--eval-starts", "1", "--train-seed", "0", "--steps", "300",
                              "--eval-env", "GoToLocalS8N7G2", "--eval-env", "GoToLocalS8N7"))
    assert more.returncode == 0, more.stderr[-2000:]
    for r in (0, 2):
        merged = json.loads((whole / "eval" / f"round-00{r}" / "results.json").read_text())
        assert sorted(merged["summaries"]) == ["GoToLocalS8N7", "GoToLocalS8N7G2"]
        assert "| GoToLocalS8N7 |" in (whole / "eval" / f"round-00{r}" / "results.md").read_text()
    assert merged["summaries"]["GoToLocalS8N7G2"] == first["summaries"]["GoToLocalS8N7G2"]
    assert merged["episodes"]["GoToLocalS8N7G2"] == first["episodes"]["GoToLocalS8N7G2"]
    assert not list((whole / "eval").glob(".*"))
    # the checkpoint of a round is an ordinary one: `adaptformer test` plans with it
    from adaptformer.training.checkpoint import load_module

    assert load_module(whole / "checkpoints" / "round-002.ckpt").train_env.endswith("GoToLocalS8N7")

    stopped = tmp_path / "stopped"
    proc = subprocess.Popen(_finetune_cmd(tiny_ckpt, stopped, "--rounds", "2", "--steps", "300"), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
    deadline = time.time() + 240
    while not (stopped / "buffer" / "GoToLocalS8N7G2-online-r002-v0").exists() and proc.poll() is None:
        assert time.time() < deadline, "round 2 never started"
        time.sleep(0.01)
    proc.send_signal(signal.SIGTERM)  # round 2 is fine-tuning now
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err[-2000:]
    assert "the same command resumes" in err
    assert json.loads((stopped / "state.json").read_text())["rounds_done"] == 1
    assert not (stopped / "checkpoints" / "round-002.ckpt").exists()
    again = _run(_finetune_cmd(tiny_ckpt, stopped, "--rounds", "2", "--steps", "300"))
    assert again.returncode == 0, again.stderr[-2000:]
    a, b = _weights(whole / "checkpoints" / "round-002.ckpt"), _weights(stopped / "checkpoints" / "round-002.ckpt")
    # the same computation on both sides (one thread, the same seeds and data): equal bit for bit
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)

    # the curve of the finished run
    curve = tmp_path / "curve"
    rep = _run([PYTHON, "-m", "adaptformer.cli", "finetune", "report", str(whole), "--out", str(curve),
                "--no-figure"])
    assert rep.returncode == 0, rep.stderr[-2000:]
    rows = json.loads((curve / "curve.json").read_text())["rows"]
    assert sorted((r["round"], r["online_episodes"], r["train_seed"], r["env"]) for r in rows) == [
        (0, 0, 0, "GoToLocalS8N7"), (0, 0, 0, "GoToLocalS8N7G2"), (2, 8, 0, "GoToLocalS8N7"), (2, 8, 0, "GoToLocalS8N7G2")]
    assert {"env", "method", "planner", "train_seed", "success_mean", "spl", "online_episodes"} <= set(rows[0])
    assert "| GoToLocalS8N7G2 | adaptformer | gaussian | online " in (curve / "curve.md").read_text()


@pytest.mark.slow
def test_finetune_bad_input_is_one_line_and_keeps_what_was_saved(tiny_ckpt, tmp_path):
    out = tmp_path / "run"
    other_level = _run(_finetune_cmd(tiny_ckpt, out, "--rounds", "1")[:7] + ["GoToObjMazeS4G2", "--out", str(out)])
    assert other_level.returncode == 2 and "trained on" in other_level.stderr
    assert len(other_level.stderr.strip().splitlines()) == 1 and not out.exists()
    unknown = _run(_finetune_cmd(tiny_ckpt, out)[:7] + ["NoSuchRow", "--out", str(out)])
    assert unknown.returncode == 2 and "unknown environment" in unknown.stderr and not out.exists()
    done = _run(_finetune_cmd(tiny_ckpt, out, "--rounds", "1", "--steps", "2"))
    assert done.returncode == 0, done.stderr[-2000:]
    before = (out / "checkpoints" / "round-001.ckpt").read_bytes()
    other_run = _run(_finetune_cmd(tiny_ckpt, out, "--rounds", "1", "--steps", "3"))
    assert other_run.returncode == 2 and "holds a run with steps=2" in other_run.stderr
    assert (out / "checkpoints" / "round-001.ckpt").read_bytes() == before
    not_a_run = tmp_path / "notarun"
    not_a_run.mkdir()
    (not_a_run / "keep.txt").write_text("mine")
    refused = _run(_finetune_cmd(tiny_ckpt, not_a_run, "--rounds", "1"))
    assert refused.returncode == 2 and "not a fine-tuning run" in refused.stderr
    assert sorted(p.name for p in not_a_run.iterdir()) == ["keep.txt"]


def test_the_curve_pairs_each_switch_with_the_run_without_it():
    from adaptformer.online.report import markdown

    def row(switches, seed, n, success):
        return {"env": "KeyCorridorS3R3", "method": "adaptformer", "start_entropy": "policy", "split": "test",
                "variant": "online" + (f" ({'; '.join(switches)})" if switches else ""), "switches": switches,
                "train_seed": seed, "online_episodes": n, "success_mean": success, "spl": 0.2,
                "length_over_optimal": 5.0}

    rows = [row([], s, n, v) for s, n, v in [(0, 0, 0.9), (1, 0, 0.8), (0, 800, 0.7), (1, 800, 0.6), (2, 800, 0.1)]]
    rows += [row(["cut_loops=True"], s, n, v) for s, n, v in [(0, 0, 0.9), (1, 0, 0.8), (0, 800, 0.9), (1, 800, 0.9)]]
    rows += [row(["cut_loops=True", "temperature=1.5"], 0, 800, 0.95)]
    md = markdown(rows, [], "cmd")
    table = md.split("Switches, paired")[1]
    # seeds 0 and 1 ran both (seed 2 only one): (0.9 - 0.7 + 0.9 - 0.6) / 2 = 25 points, SE 5
    assert "| KeyCorridorS3R3 | adaptformer | policy | cut_loops=True | - | 800 | 0, 1 | 90.0 | 65.0 | 25.0 ± 5.0 |" in table
    # the two-switch run against each run whose switches are part of its own; round 0 is never paired
    assert "| temperature=1.5 | cut_loops=True | 800 | 0 | 95.0 | 90.0 | 5.0 |" in table
    assert "| cut_loops=True; temperature=1.5 | - | 800 | 0 | 95.0 | 70.0 | 25.0 |" in table
    assert "| 0 | 0, 1 |" not in table


def test_finetune_refuses_a_checkpoint_trained_with_the_retired_random_action_targets(tmp_path):
    """data.random_action_targets is retired (docs/retired.md): a checkpoint that set it true is one line
    naming the commit that has it; one that recorded it false loads its data as before."""
    from adaptformer.online.finetune import offline_episodes
    from adaptformer.online.runfiles import FinetuneError

    raw = {"datamodule_hyper_parameters": {"env": "GoToLocalS8N7G2", "random_action_targets": True}}
    with pytest.raises(FinetuneError, match=r"random_action_targets=true, a retired option .*git checkout 2cff537"):
        offline_episodes(tmp_path / "x.ckpt", raw, progress=False)
    raw = {"datamodule_hyper_parameters": {"env": "GoToLocalS8N7G2", "episodes": 4, "random_action_targets": False,
                                           "data_root": str(tmp_path / "data")}}
    episodes, grid = offline_episodes(tmp_path / "x.ckpt", raw, progress=False)
    assert episodes and grid == (8, 8)
