"""Minari datasets in the BabyAI / MiniGrid layout of the community's optimal-fullobs-v0 sets as training data,
and planning in registered BabyAI levels. The datasets are written as those sets were made: the BabyAI bot's
episodes with FullyObsWrapper observations, through Minari's create_dataset_from_buffers (no download)."""

from __future__ import annotations

import contextlib
import io
import json
import os
import subprocess
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

from conftest import ENV, EPISODES, PYTHON, checkpoint_callback, make_datamodule, tiny_config, write_config

from adaptformer.data.external import open_dataset, write_babyai_dataset
from adaptformer.data.storage import DatasetError, dataset_path
from adaptformer.envs import make_env, remaining_goals, reset_with_start
from adaptformer.envs.registry import UnknownEnvError, resolve_env

CLI = [PYTHON, "-c", "from adaptformer.cli import main; main()"]
LOCAL = "minigrid/BabyAI-GoToLocal/optimal-fullobs-v0"
FIELDS = ("grid", "pos", "direction", "carrying", "goals", "actions", "rewards")


@pytest.fixture(scope="module")
def minari_root(tmp_path_factory) -> Path:
    """A Minari root holding 12 bot episodes of BabyAI-GoToLocal-v0 in the full-grid layout and 3 in the partial view's."""
    root = tmp_path_factory.mktemp("minari")
    write_babyai_dataset("BabyAI-GoToLocal-v0", range(12), root)
    write_babyai_dataset("BabyAI-GoToLocal-v0", range(3), root, full=False)
    return root


def _live(env_id: str, seed: int):
    """The bot's episode on the live level, recorded as demonstrations are (envs.experts' recorder)."""
    from adaptformer.envs.experts import _bot_actions, _Recorder

    env = make_env(env_id)
    env.reset(seed=seed)
    rec, success = _Recorder(env), False
    for a in _bot_actions(env, env.unwrapped.max_steps):
        if a is None:
            break
        r, term, trunc = rec.step(a)
        if term or trunc:
            success = bool(term and r > 0)
            break
    env.close()
    return rec.record(env_id, seed, success)


def _same(a, b) -> list[str]:
    return [k for k in FIELDS if getattr(a, k).dtype != getattr(b, k).dtype or not np.array_equal(getattr(a, k), getattr(b, k))] \
        + [k for k in ("mission", "seed", "success") if getattr(a, k) != getattr(b, k)]


def test_standard_layout_of_suite_demos_gives_their_records(data_root, tmp_path):
    """The bot's GoToLocalS8N7 demonstrations written in the standard layout (BabyAI-GoToLocalS8N7-v0, the same
    seeds) read back as the suite's own records, field for field, and give the very same training windows."""
    from adaptformer.data.storage import load_dataset

    ours, _ = load_dataset(dataset_path(ENV, "bot", EPISODES, 0, data_root))
    path = write_babyai_dataset("BabyAI-GoToLocalS8N7-v0", [e.seed for e in ours], tmp_path)
    source = open_dataset(path)
    assert (source.kind, source.env_id, source.grid_shape) == ("fullobs", "BabyAI-GoToLocalS8N7-v0", (8, 8))
    theirs, meta = source.load()
    assert len(theirs) == len(ours) == EPISODES and meta["done_steps_dropped"] == 0
    for a, b in zip(ours, theirs):
        assert _same(a, b) == [], a.seed
    dm_ours = make_datamodule(data_root)
    dm_std = make_datamodule(data_root, dataset=str(path))
    assert dm_std.env == "BabyAI-GoToLocalS8N7-v0" and dm_std.grid_size == dm_ours.grid_size == 8
    for split in ("train_set", "val_set"):
        a, b = getattr(dm_ours, split), getattr(dm_std, split)
        idx = torch.arange(len(a))
        assert len(a) == len(b) > 0
        wa, wb = a.batch(idx), b.batch(idx)
        assert all(torch.equal(wa[k], wb[k]) for k in wa), split


def test_own_dataset_folder_as_data_dataset(data_root):
    dm = make_datamodule(data_root, dataset=str(dataset_path(ENV, "bot", EPISODES, 0, data_root)))
    ref = make_datamodule(data_root)
    assert dm.source.kind == "adaptformer" and dm.env == ENV
    assert torch.equal(dm.train_set.actions, ref.train_set.actions) and torch.equal(dm.val_set.goals, ref.val_set.goals)


@pytest.mark.parametrize("env_id", ["BabyAI-KeyCorridorS3R1-v0", "BabyAI-PutNextLocalS5N3-v0", "BabyAI-GoToSeqS5R2-v0",
                                    "BabyAI-OpenDoorLoc-v0", "BabyAI-UnlockPickup-v0"])
def test_replayed_labels_equal_the_live_ones(env_id, tmp_path):
    """Carried objects, doors, put-next, sequences and "on your left" descriptions: labels derived from the grids,
    missions and actions alone equal those recorded on the live level."""
    seeds = [0, 1]
    live = [_live(env_id, s) for s in seeds]
    replayed, _ = open_dataset(write_babyai_dataset(env_id, seeds, tmp_path)).load()
    assert len(replayed) == len(live)
    for a, b in zip(live, replayed):
        assert _same(a, b) == [], (env_id, a.seed)
    if env_id in ("BabyAI-KeyCorridorS3R1-v0", "BabyAI-UnlockPickup-v0"):
        assert any(r.carrying.max() > 0 for r in replayed)  # the carried object is derived, not assumed empty


def test_goal_square_level_labels_equal_the_live_ones(tmp_path):
    """A MiniGrid level whose mission is no BabyAI instruction (DoorKey: fetch the key, unlock, reach the goal
    square), run by the BFS planner and written in the full-grid layout: the replay labels it as recorded live."""
    import gymnasium as gym

    from adaptformer.envs import bfs_plan
    from adaptformer.envs.experts import _Recorder

    records = []
    for seed in (0, 1):
        env = make_env("MiniGrid-DoorKey-5x5-v0")
        env.reset(seed=seed)
        plan = bfs_plan(env)
        rec = _Recorder(env)
        for a in plan:
            rec.step(a)
        records.append(rec.record("MiniGrid-DoorKey-5x5-v0", seed, True))
    space = gym.spaces.Dict({"direction": gym.spaces.Discrete(4), "image": gym.spaces.Box(0, 255, (5, 5, 3), np.uint8),
                             "mission": gym.spaces.Text(128)})
    eps = [{"observations": {"image": r.grid, "direction": r.direction, "mission": [r.mission] * len(r.grid)},
            "actions": r.actions, "rewards": r.rewards, "terminations": np.r_[np.zeros(len(r.actions) - 1, bool), True],
            "truncations": np.zeros(len(r.actions), bool), "seed": r.seed} for r in records]
    replayed, _ = open_dataset(_write(tmp_path, "tests/doorkey-v0", space, eps)).load()
    assert all(r.carrying.max() > 0 and r.goals[0, 0, 0] >= 0 for r in replayed)
    for a, b in zip(records, replayed):
        assert _same(a, b) == [], a.seed


def test_dataset_by_minari_id_and_folder(minari_root, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(minari_root))
    by_id, by_folder = open_dataset(LOCAL), open_dataset(minari_root / LOCAL / "data")
    assert by_id.path == by_folder.path == (minari_root / LOCAL).absolute()
    assert (by_id.env_id, by_id.episodes, by_id.grid_shape) == ("BabyAI-GoToLocal-v0", 12, (8, 8))


def _write(root: Path, dataset_id: str, obs_space, episodes, action_space=None) -> Path:
    """A dataset written by Minari from raw episodes (dicts of observations, actions, rewards, ...)."""
    import gymnasium as gym
    import minari
    from minari.data_collector.episode_buffer import EpisodeBuffer

    from adaptformer.data.storage import _minari_root

    bufs = [EpisodeBuffer(id=i, seed=e.get("seed"), observations=e["observations"], actions=np.asarray(e["actions"]),
                          rewards=np.asarray(e["rewards"], np.float32), terminations=np.asarray(e["terminations"]),
                          truncations=np.asarray(e["truncations"]), infos={}) for i, e in enumerate(episodes)]
    with _minari_root(root), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        minari.create_dataset_from_buffers(dataset_id, bufs, action_space=action_space or gym.spaces.Discrete(7),
                                           observation_space=obs_space, author="t", code_permalink="t",
                                           algorithm_name="t", description="t", jpeg_encoding=False)
    return root / dataset_id


def _episodes(path: Path) -> tuple[list[dict], object]:
    from minari.dataset.minari_storage import MinariStorage

    storage = MinariStorage.read(path / "data")
    return [dict(ep) for ep in storage.get_episodes(range(storage.total_episodes))], storage.observation_space


def _tampered(minari_root: Path, tmp_path: Path, name: str, change) -> Path:
    eps, space = _episodes(minari_root / LOCAL)
    eps = [dict(e, observations=dict(e["observations"])) for e in eps[:2]]
    change(eps[0])
    return _write(tmp_path, f"tests/{name.replace('_', '-')}-v0", space, eps)


def _flip_first_action(e):
    a = np.array(e["actions"])
    a[0] = 1 if a[0] == 0 else 0  # a turn where there was none, or the other turn: the direction differs
    e["actions"] = a


def _mission(text):
    def change(e):
        e["observations"]["mission"] = [text] * len(e["observations"]["mission"])
    return change


def _no_success(e):
    e["terminations"] = np.zeros_like(e["terminations"])
    e["truncations"] = np.r_[np.zeros(len(e["truncations"]) - 1, bool), True]


@pytest.mark.parametrize("case, needle", [
    ("partial", "holds the agent's partial view"),
    ("box", "holds observations Box(7, 7, 3); adaptformer trains on the BabyAI/MiniGrid layout"),
    ("no_direction", "holds observations a Dict of image Box(8, 8, 3), mission Text"),
    ("rgb", "pixel values up to"),
    ("actions", "not MiniGrid's Discrete(7)"),
    ("own_keys", "adaptformer's observation keys but no adaptformer.json"),
    ("action_changed", "step 0 ("),
    ("absent_object", "names a red door, which its first grid does not hold"),
    ("unreadable_mission", "cannot label its goals"),
    ("success_flag", "recorded as no success, its replay"),
    ("metadata", "metadata.json is unreadable"),
    ("hdf5", "is corrupt or truncated (OSError); download it again"),
    ("empty", "data.dataset is empty"),
    ("missing_folder", "does not exist"),
    ("file", "is a file"),
    ("bare_folder", "is a folder but not a Minari dataset"),
    ("unknown_id", "download it with `minari download minigrid/BabyAI-Nope/optimal-fullobs-v0`"),
])
def test_dataset_hostile_input_one_line(case, needle, minari_root, tmp_path, monkeypatch):
    import gymnasium as gym

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(minari_root))
    ep = lambda obs, n=2: {"observations": obs, "actions": np.zeros(n, np.int64), "rewards": np.zeros(n),  # noqa: E731
                           "terminations": np.r_[np.zeros(n - 1, bool), True], "truncations": np.zeros(n, bool)}
    text = gym.spaces.Text(64)
    if case == "partial":
        arg = "minigrid/BabyAI-GoToLocal/optimal-v0"
    elif case == "box":
        arg = _write(tmp_path, "tests/box-v0", gym.spaces.Box(0, 255, (7, 7, 3), np.uint8),
                     [ep(np.zeros((3, 7, 7, 3), np.uint8))])
    elif case == "no_direction":
        space = gym.spaces.Dict({"image": gym.spaces.Box(0, 255, (8, 8, 3), np.uint8), "mission": text})
        arg = _write(tmp_path, "tests/nodir-v0", space, [ep({"image": np.zeros((3, 8, 8, 3), np.uint8), "mission": ["go"] * 3})])
    elif case in ("rgb", "actions", "own_keys"):
        keys = ("grid", "pos", "goals") if case == "own_keys" else ("image", "direction", "mission")
        space = gym.spaces.Dict({keys[0]: gym.spaces.Box(0, 255, (16, 16, 3), np.uint8), keys[1]: gym.spaces.Discrete(4),
                                 keys[2]: text})
        obs = {keys[0]: np.full((3, 16, 16, 3), 200, np.uint8), keys[1]: np.zeros(3, np.int64), keys[2]: ["go"] * 3}
        arg = _write(tmp_path, f"tests/{case.replace('_', '-')}-v0", space, [ep(obs)],
                     action_space=gym.spaces.Discrete(3) if case == "actions" else None)
    elif case == "action_changed":
        arg = _tampered(minari_root, tmp_path, case, _flip_first_action)
    elif case == "absent_object":
        arg = _tampered(minari_root, tmp_path, case, _mission("open the red door"))  # GoToLocal's room has no door
    elif case == "unreadable_mission":
        arg = _tampered(minari_root, tmp_path, case, _mission("dance"))
    elif case == "success_flag":
        arg = _tampered(minari_root, tmp_path, case, _no_success)
    elif case in ("metadata", "hdf5"):
        arg = tmp_path / "copy"
        import shutil

        shutil.copytree(minari_root / LOCAL, arg)
        name = "metadata.json" if case == "metadata" else "main_data.hdf5"
        (arg / "data" / name).write_bytes((arg / "data" / name).read_bytes()[:100])
    elif case == "empty":
        arg = " "
    elif case == "missing_folder":
        arg = tmp_path / "nowhere"
    elif case == "file":
        arg = tmp_path / "f.hdf5"
        arg.write_text("x")
    elif case == "bare_folder":
        arg = tmp_path
    else:
        arg = "minigrid/BabyAI-Nope/optimal-fullobs-v0"
    with pytest.raises(DatasetError) as err:
        open_dataset(str(arg)).load()
    msg = str(err.value)
    assert "\n" not in msg and needle in msg, msg


def test_partial_view_fit_ends_in_one_line_before_training(minari_root, tmp_path):
    cfg = tiny_config(tmp_path / "run", tmp_path, data={"dataset": "minigrid/BabyAI-GoToLocal/optimal-v0"})
    proc = subprocess.run([*CLI, "fit", "--config", str(write_config(tmp_path / "cfg.yaml", cfg))], capture_output=True,
                          text=True, timeout=300, env={**os.environ, "MINARI_DATASETS_PATH": str(minari_root)})
    lines = [ln for ln in proc.stderr.splitlines() if "error" in ln.lower()]
    assert proc.returncode == 2 and len(lines) == 1 and "partial view" in lines[0] and "Traceback" not in proc.stderr, proc.stderr
    assert not (tmp_path / "run").exists() or not list((tmp_path / "run").rglob("*.ckpt"))


@pytest.mark.slow
def test_fit_on_standard_dataset_then_plan_on_the_babyai_level(minari_root, tmp_path):
    """`adaptformer fit --data.dataset <Minari id>` trains a few batches; `adaptformer test --env BabyAI-GoToLocal-v0`
    (and with no --env: the checkpoint's level) plans and reports, with the BFS optimum of every episode."""
    run = tmp_path / "run"
    cfg = tiny_config(run, tmp_path, data={"dataset": LOCAL}, callbacks=[checkpoint_callback(run / "ckpt")],
                      trainer={"limit_train_batches": 3})
    env = {**os.environ, "MINARI_DATASETS_PATH": str(minari_root), "OMP_NUM_THREADS": "1"}
    proc = subprocess.run([*CLI, "fit", "--config", str(write_config(tmp_path / "cfg.yaml", cfg))], capture_output=True,
                          text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "training data: minigrid/BabyAI-GoToLocal/optimal-fullobs-v0: 12 episodes of BabyAI-GoToLocal-v0" in proc.stderr
    ckpt = run / "ckpt" / "last.ckpt"
    state = torch.load(ckpt, map_location="cpu", weights_only=True)  # plain hyperparameters
    assert state["adaptformer_train_env"] == state["datamodule_hyper_parameters"]["env"] == "BabyAI-GoToLocal-v0"
    for extra, protocol, n in (([], "trajectory", 4),  # no --env: the level the checkpoint was trained on
                               (["--env", "BabyAI-GoToLocal-v0", "--protocol", "instruction", "--seeds", "2"],
                                "instruction", 4)):
        out = tmp_path / f"test-{len(extra)}"
        proc = subprocess.run([*CLI, "test", "--ckpt", str(ckpt), *extra, "--episodes", "2", "--starts", "2",
                               "--no-progress", "--out", str(out)], capture_output=True, text=True, timeout=300, env=env)
        assert proc.returncode == 0, proc.stderr[-3000:]
        data = json.loads((out / "results.json").read_text())
        rows = data["episodes"]["BabyAI-GoToLocal-v0"]
        assert len(rows) == n and data["meta"]["protocols"] == {"BabyAI-GoToLocal-v0": protocol}
        assert all(isinstance(r["optimal_length"], int) and r["optimal_length"] > 0 for r in rows)
        groups = {r["group"] for r in rows}
        assert len(groups) == 2 and ({r["start_index"] for r in rows} == ({0} if protocol == "instruction" else {0, 1}))


def test_babyai_level_as_a_suite_level(capsys):
    """A registered BabyAI id: quiet resets, the k-th start pose on the same map, the goal oracle and mission_done."""
    from adaptformer.envs.experts import _bot_actions
    from adaptformer.envs.state import extract_state

    env = make_env("BabyAI-GoToLocal-v0", stochastic=0.0)
    reset_with_start(env, 7, 0)
    s0 = extract_state(env)
    goals = remaining_goals(env)
    poses = set()
    for k in range(1, 5):
        reset_with_start(env, 7, k)
        s = extract_state(env)
        a, b = s0["grid"].copy(), s["grid"].copy()
        for c in (tuple(s0["pos"]), tuple(s["pos"])):
            a[c] = b[c] = 0
        assert np.array_equal(a, b) and s["mission"] == s0["mission"]  # same map, another start
        assert np.array_equal(remaining_goals(env), goals)
        poses.add((tuple(s["pos"]), s["direction"]))
    assert len(poses) > 1 and (tuple(s0["pos"]), s0["direction"]) not in poses
    reset_with_start(env, 7, 0)
    for a in _bot_actions(env, 64):
        *_, term, _, _ = env.step(a)
        if term:
            break
    assert env.unwrapped.mission_done and remaining_goals(env).shape == (0, 2)
    assert capsys.readouterr().out == ""
    from adaptformer.envs import bfs_optimal_length

    assert 0 < bfs_optimal_length("BabyAI-GoToLocal-v0", 7, 2) <= 64
    noisy = make_env("BabyAI-GoToLocal-v0", stochastic=0.5)
    assert noisy.p == 0.5 and resolve_env("BabyAI-GoToLocal-v0") == "BabyAI-GoToLocal-v0"


def test_protocol_of_a_babyai_level():
    from adaptformer.evaluation.protocol import protocol_specs

    traj = protocol_specs("BabyAI-GoToLocal-v0")
    assert len(traj) == 250 and len({s.group for s in traj}) == 50
    instr = protocol_specs("BabyAI-GoToLocal-v0", protocol="instruction")
    assert len(instr) == 150 and len({s.group for s in instr}) == 3 and {s.start_index for s in instr} == {0}
    assert len(protocol_specs("GoToSeqS5R2", protocol="trajectory", n_maps=2, n_starts=3)) == 6


@pytest.mark.parametrize("call, needle", [
    (lambda: resolve_env("CartPole-v1"), "is a gymnasium id but not a MiniGrid / BabyAI level"),
    (lambda: resolve_env("BabyAI-GoToLocl-v0"), "did you mean BabyAI-GoToLocal-v0"),
    (lambda: resolve_env("Nope"), "or pass a registered BabyAI-* / MiniGrid-* gymnasium id"),
    (lambda: make_env("MiniGrid-Nope-v0"), "unknown environment 'MiniGrid-Nope-v0'"),
    (lambda: __import__("adaptformer.evaluation.protocol", fromlist=["x"]).protocol_specs("BabyAI-GoToLocal-v0",
                                                                                          protocol="maps"),
     "unknown protocol 'maps'"),
    (lambda: _test_cmd("BabyAI-GoToObjMaze-v0"), "model trained for 10x10 grids cannot plan on 22x22 grids"),
    (lambda: _test_cmd("MiniGrid-Empty-Random-6x6"), "unknown environment"),
])
def test_env_hostile_input_one_line(call, needle, tmp_path):
    with pytest.raises(ValueError) as err:
        with contextlib.redirect_stdout(io.StringIO()):
            call()
    msg = str(err.value)
    assert "\n" not in msg and needle in msg, msg
    if "gymnasium id" in needle or "did you mean" in needle:
        assert isinstance(err.value, UnknownEnvError)


def _test_cmd(env_id: str):
    """`adaptformer test` on the small maze checkpoint (a 10x10 model), stopped before any rollout."""
    import tempfile

    from adaptformer.evaluation.test_command import test_main

    with tempfile.TemporaryDirectory() as out:
        test_main(["--ckpt", str(Path(__file__).parent / "data" / "maze_tiny.pt"), "--env", env_id,
                   "--episodes", "1", "--starts", "1", "--out", out, "--no-progress"])


def test_a_babyai_level_that_fits_plans(tmp_path):
    """BabyAI-GoToObjMazeS4R2-v0 (7x7) fits the 10x10 maze checkpoint: one episode plans and is reported."""
    from adaptformer.evaluation.test_command import test_main

    with contextlib.redirect_stdout(io.StringIO()):
        out = test_main(["--ckpt", str(Path(__file__).parent / "data" / "maze_tiny.pt"), "--env",
                         "BabyAI-GoToObjMazeS4R2-v0", "--episodes", "1", "--starts", "1", "--threads", "1",
                         "--out", str(tmp_path / "out"), "--no-progress"])
    assert out["BabyAI-GoToObjMazeS4R2-v0"]["episodes"] == 1
