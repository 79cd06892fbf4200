"""Tests of adaptformer.data: tokenizer, Minari storage, demos generation, windows, DataModule."""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from adaptformer import PAD_ACTION
from adaptformer.data.demos import DemosError, demos_main, ensure_dataset, generate_demos
from adaptformer.data.storage import (
    SIDECAR,
    DatasetError,
    dataset_path,
    is_complete,
    load_dataset,
    write_dataset,
)
from adaptformer.data.tokenizer import MissionTokenizer, split_clauses
from adaptformer.data.windows import WindowDataset, episode_rtg, goal_steps_to_go, split_episodes
from adaptformer.envs import EpisodeRecord, UnknownEnvError, expert_episode
from conftest import live_processes

ENV = "GoToLocalS8N7"


def _records(n=6, env=ENV, seed=0):
    out, s = [], seed
    while len(out) < n:
        r = expert_episode(env, s, "bot")
        s += 1
        if r is not None:
            out.append(r)
    return out


@pytest.fixture(scope="module")
def records():
    return _records(6)


def _synthetic(T: int, success: bool = True, mission: str = "go to the red ball") -> EpisodeRecord:
    rng = np.random.default_rng(T)
    goals = -np.ones((T + 1, 4, 2), np.int64)
    goals[:, 0] = (3, 4)
    return EpisodeRecord(
        grid=rng.integers(0, 11, (T + 1, 6, 5, 3)).astype(np.uint8),
        pos=np.stack([np.arange(T + 1), np.arange(T + 1) + 10], 1).astype(np.int64),
        direction=(np.arange(T + 1) % 4).astype(np.int64),
        carrying=np.zeros(T + 1, np.int64),
        goals=goals,
        actions=(np.arange(T) % 3).astype(np.int64),
        rewards=np.r_[np.zeros(T - 1), 0.5].astype(np.float32),
        mission=mission,
        env_id=ENV,
        seed=T,
        success=success,
    )


# ----------------------------------------------------------------------------- tokenizer


def test_tokenizer_round_trip_and_dict():
    tok = MissionTokenizer()
    for m in ["go to the red ball and go to the blue key", "traverse the rooms to get to the goal",
              "pick up the ball", "put the grey box next to a purple key", "open the yellow door on your left"]:
        ids = tok.encode(m, 24)
        assert ids.dtype == np.int64 and ids.shape == (24,)
        assert tok.unk_id not in ids.tolist()
        assert tok.decode(ids) == m
    assert tok.encode("go to a zebra", 6).tolist() == [tok.stoi["go"], tok.stoi["to"], tok.stoi["a"], 1, 0, 0]
    assert tok.encode("go to the red ball", 2).tolist() == [tok.stoi["go"], tok.stoi["to"]]
    tok2 = MissionTokenizer.from_dict(json.loads(json.dumps(tok.to_dict())))
    assert tok2 == tok and tok2.vocab_size == tok.vocab_size and tok.stoi["<pad>"] == 0


def test_clause_split():
    tok = MissionTokenizer()
    assert split_clauses("go to the red ball and go to the blue key") == ["go to the red ball", "go to the blue key"]
    assert split_clauses("open the red door after you pick up a ball") == ["pick up a ball", "open the red door"]
    assert split_clauses("go to a box and go to the key after you open a door and pick up the ball") == [
        "open a door", "pick up the ball", "go to a box", "go to the key"]
    assert split_clauses("go to the red ball, then open a door") == ["go to the red ball", "open a door"]
    assert split_clauses("use the key to open the door and then get to the goal") == [
        "use the key to open the door", "get to the goal"]
    c = tok.encode_clauses("go to the red ball and go to the blue key", max_clauses=3, max_len=6)
    assert c.shape == (3, 6) and c.dtype == np.int64
    assert tok.decode(c[0]) == "go to the red ball" and tok.decode(c[1]) == "go to the blue key"
    assert (c[2] == 0).all()


# ----------------------------------------------------------------------------- storage


def test_write_read_round_trip_bit_exact(tmp_path, records):
    out = tmp_path / "adaptformer" / "GoToLocalS8N7-bot-6-s0-v0"
    p = write_dataset(records, out, expert="bot", seed=0)
    assert is_complete(p) and not list(p.parent.glob(".*tmp*"))
    eps, meta = load_dataset(p, ENV)
    assert meta["schema_version"] == 1 and meta["env_id"] == ENV and meta["episodes"] == 6
    assert MissionTokenizer.from_dict(meta["tokenizer"]) == MissionTokenizer()
    for a, b in zip(records, eps):
        assert b.grid.dtype == np.uint8 and np.array_equal(a.grid, b.grid)
        for k in ("pos", "direction", "carrying", "goals", "actions", "rewards"):
            assert np.array_equal(getattr(a, k), getattr(b, k)), k
        assert (a.mission, a.seed, a.success) == (b.mission, b.seed, b.success)
    # Readable by Minari itself.
    import minari

    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(tmp_path)
    try:
        ds = minari.load_dataset("adaptformer/GoToLocalS8N7-bot-6-s0-v0")
        ep = next(ds.iterate_episodes())
        assert np.array_equal(ep.observations["grid"], records[0].grid)
        md = ds.storage.metadata
        assert md["author"] == {"adaptformer"} and md["code_permalink"] and md["description"]
    finally:
        if old is None:
            os.environ.pop("MINARI_DATASETS_PATH")
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


def test_interrupted_write_leaves_nothing_and_keeps_existing(tmp_path, records):
    out = tmp_path / "adaptformer" / "X-bot-6-s0-v0"
    with pytest.raises(RuntimeError):
        write_dataset(records, out, _fail_after_minari=True)
    assert not out.exists() and not list(out.parent.iterdir())
    write_dataset(records[:3], out)
    with pytest.raises(RuntimeError):
        write_dataset(records, out, overwrite=True, _fail_after_minari=True)
    eps, meta = load_dataset(out)
    assert len(eps) == 3 and meta["episodes"] == 3
    with pytest.raises(DatasetError):
        write_dataset(records, out)  # no silent overwrite
    write_dataset(records, out, overwrite=True)
    assert load_dataset(out)[1]["episodes"] == 6
    assert sorted(p.name for p in out.parent.iterdir()) == [out.name]


def _one_line(excinfo):
    msg = str(excinfo.value)
    assert "\n" not in msg and msg
    return msg


def test_dataset_errors(tmp_path, records):
    missing = tmp_path / "adaptformer" / "nope"
    with pytest.raises(DatasetError) as e:
        load_dataset(missing, ENV, expected={"episodes": 5, "expert": "bot", "seed": 0})
    assert "adaptformer demos --env GoToLocalS8N7 --episodes 5" in _one_line(e)

    p = write_dataset(records, tmp_path / "adaptformer" / "ok-v0")
    with pytest.raises(DatasetError) as e:
        load_dataset(p, "GoToObjMazeS4")
    assert "GoToObjMazeS4" in _one_line(e)

    side = p / SIDECAR
    meta = json.loads(side.read_text())
    side.write_text(json.dumps({**meta, "schema_version": 99}))
    with pytest.raises(DatasetError) as e:
        load_dataset(p, ENV)
    assert "version" in _one_line(e)
    side.write_text(json.dumps(meta))

    h5 = p / "data" / "main_data.hdf5"
    data = h5.read_bytes()
    h5.write_bytes(data[: len(data) // 3])  # truncated
    with pytest.raises(DatasetError) as e:
        load_dataset(p, ENV)
    assert "corrupt" in _one_line(e)
    h5.write_bytes(b"\0" * 1000)  # garbage
    with pytest.raises(DatasetError) as e:
        load_dataset(p, ENV)
    _one_line(e)


# ----------------------------------------------------------------------------- demos


def _episodes_equal(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert x.seed == y.seed and x.mission == y.mission
        for k in ("grid", "pos", "direction", "carrying", "goals", "actions", "rewards"):
            assert np.array_equal(getattr(x, k), getattr(y, k))


def test_same_seed_same_data_any_workers(tmp_path):
    p1 = generate_demos("GoToObjMazeS4", 12, "bot", 3, tmp_path / "w1", workers=1, progress=False)
    p2 = generate_demos("GoToObjMazeS4", 12, "bot", 3, tmp_path / "w2", workers=2, progress=False)
    e1, m1 = load_dataset(p1, "GoToObjMazeS4")
    e2, m2 = load_dataset(p2, "GoToObjMazeS4")
    _episodes_equal(e1, e2)
    assert [e.seed for e in e1][0] == 3 and m1["seeds_tried"] == m2["seeds_tried"]
    assert p1.name == "GoToObjMazeS4-bot-12-s3-v0"


def test_failed_seeds_skipped_deterministically(tmp_path, monkeypatch):
    import adaptformer.data.demos as demos

    real = demos._one

    def flaky(job):  # the "expert" fails on every third seed
        return None if job[1] % 3 == 0 else real(job)

    monkeypatch.setattr(demos, "_one", flaky)
    recs, tried = demos.collect_episodes(ENV, 5, "bot", 0, workers=1, progress=False)
    assert [r.seed for r in recs] == [1, 2, 4, 5, 7] and tried == 8


def _is_resource_tracker(pid: int) -> bool:
    """multiprocessing's resource tracker: one per process, started with the first spawned worker, it
    ends with that process."""
    try:
        return b"multiprocessing.resource_tracker" in Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return False


def _children() -> list[int]:
    """Live processes whose parent is this one (the resource tracker left out)."""
    return [pid for pid, ppid in live_processes().items() if ppid == os.getpid() and not _is_resource_tracker(pid)]


def _on_workers(action, n: int = 2, timeout: float = 120) -> threading.Thread:
    """A thread calling ``action(pids)`` as soon as ``n`` new child processes (the workers) run."""
    before = set(_children())

    def watch():
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            new = sorted(set(_children()) - before)
            if len(new) >= n:
                return action(new)
            time.sleep(0.02)

    t = threading.Thread(target=watch, daemon=True)
    t.start()
    return t


needs_proc = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")


@needs_proc
def test_worker_exception_reaches_the_parent_and_no_worker_is_left():
    """An expert error inside a worker is raised in the parent with its own type and message, and
    the workers are gone when it arrives."""
    from adaptformer.data.demos import collect_episodes
    from adaptformer.envs import ExpertError

    before = set(_children())
    with pytest.raises(ExpertError, match="needs a BabyAI level"):
        collect_episodes("MultiRoomN2S4", 3, "bot", 0, workers=2, progress=False)
    assert set(_children()) <= before


@needs_proc
def test_killed_worker_is_one_error_line_and_nothing_is_written(tmp_path, capsys):
    """A worker killed mid-run (SIGKILL, as the kernel's out-of-memory killer does) ends `adaptformer
    demos` with one line naming it and what to do; no worker is left and no dataset written."""
    before = set(_children())
    watcher = _on_workers(lambda pids: os.kill(pids[-1], signal.SIGKILL))
    rc = demos_main(["--env", ENV, "--episodes", "5000", "--workers", "2", "--out", str(tmp_path), "--no-progress"])
    watcher.join(5)
    err = capsys.readouterr().err
    assert rc == 2
    assert err == ("adaptformer demos: error: a demonstration worker process died (exit code -9); "
                   "rerun with --workers 1 to see the error\n")
    assert set(_children()) <= before
    assert not any(p.is_file() for p in tmp_path.rglob("*")), "nothing is written"


@needs_proc
def test_silent_workers_are_an_error_not_a_hang():
    from adaptformer.data.demos import WorkerError, collect_episodes

    def stop(pids):
        for pid in pids:
            os.kill(pid, signal.SIGSTOP)

    before = set(_children())
    watcher = _on_workers(stop)
    t = time.monotonic()
    with pytest.raises(WorkerError, match=r"^no demonstration worker answered for 1 s; rerun with --workers 1$"):
        collect_episodes(ENV, 50, "bot", 0, workers=2, progress=False, stall_timeout=1)
    watcher.join(5)
    assert time.monotonic() - t < 60
    assert set(_children()) <= before  # SIGKILL ends a stopped process too


def test_workers_do_not_rerun_an_unguarded_main_script(tmp_path):
    """A user's script without ``if __name__ == "__main__"`` can use workers (multiprocessing's spawn
    runs the main script again in each worker unless it is kept from them)."""
    import subprocess
    import sys

    script = tmp_path / "make_demos.py"
    script.write_text(
        "from adaptformer.data.demos import generate_demos\n"
        f"p = generate_demos({ENV!r}, 4, 'bot', 0, {str(tmp_path / 'd')!r}, workers=2, progress=False)\n"
        "print('made', p.name)\n"
    )
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.splitlines() == [f"made {ENV}-bot-4-s0-v0"], out.stdout


def test_demos_validation_and_cli(tmp_path, capsys):
    with pytest.raises(DemosError):
        generate_demos(ENV, 0, "bot", 0, tmp_path)
    with pytest.raises(DemosError):
        generate_demos(ENV, 3, "oracle", 0, tmp_path)
    with pytest.raises(UnknownEnvError):
        generate_demos("GoToLocalS8", 3, "bot", 0, tmp_path)
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(DemosError):
        generate_demos(ENV, 3, "bot", 0, blocker / "sub")
    for argv in (["--env", "NoSuchEnv", "--episodes", "3"], ["--env", ENV, "--episodes", "0"],
                 ["--env", ENV, "--episodes", "2", "--expert", "x"], ["--env", ENV, "--episodes", "x"],
                 ["--env", "MultiRoomN2S4", "--episodes", "2", "--expert", "bot", "--out", str(tmp_path), "--no-progress"]):
        try:
            rc = demos_main(argv)
        except SystemExit as e:  # argparse rejects the value itself
            rc = e.code
        assert rc != 0
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and "error" in err and "Traceback" not in err
    rc = demos_main(["--env", ENV, "--episodes", "4", "--out", str(tmp_path), "--workers", "1"])
    cap = capsys.readouterr()
    assert rc == 0 and cap.out.count("\n") == 1 and "4 episodes" in cap.out and "Sampling rejected" not in cap.out


def test_ensure_dataset_generates_then_checks(tmp_path):
    p = ensure_dataset(ENV, 3, "bot", 0, tmp_path, progress=False)
    assert p == dataset_path(ENV, "bot", 3, 0, tmp_path) and is_complete(p)
    mtime = (p / SIDECAR).stat().st_mtime_ns
    assert ensure_dataset(ENV, 3, "bot", 0, tmp_path) == p
    assert (p / SIDECAR).stat().st_mtime_ns == mtime  # not regenerated
    meta = json.loads((p / SIDECAR).read_text())
    (p / SIDECAR).write_text(json.dumps({**meta, "env_id": "GoToObjMazeS4"}))
    with pytest.raises(DatasetError):
        ensure_dataset(ENV, 3, "bot", 0, tmp_path)


def test_random_walk_keeps_all(tmp_path):
    p = generate_demos("MultiRoomN2S4", 2, "random", 0, tmp_path, workers=1, progress=False)
    eps, meta = load_dataset(p, "MultiRoomN2S4")
    assert [e.seed for e in eps] == [0, 1] and meta["grid_size"] == [25, 25]
    assert all(len(e.actions) <= 100 for e in eps)


# ----------------------------------------------------------------------------- windows


def test_rtg_values():
    assert episode_rtg(3, True).tolist() == [-1.0, 0.0, 1.0]
    assert episode_rtg(3, False).tolist() == [-3.0, -2.0, -1.0]
    assert episode_rtg(1, True).tolist() == [1.0]


def test_windows_padding_subgoal_and_rtg():
    tok = MissionTokenizer()
    e = _synthetic(5, mission="go to the red ball and go to the blue key")
    ds = WindowDataset([e], horizon=4, tokenizer=tok, max_mission_len=8, max_clauses=3, grid_size=(7, 7))
    assert len(ds) == 5
    w0, w3 = ds[0], ds[3]
    assert w0["valid"].tolist() == [True] * 4 and w3["valid"].tolist() == [True, True, False, False]
    assert w0["rtg"].tolist() == [-3.0, -2.0, -1.0, 0.0]
    assert w3["rtg"].tolist() == [0.0, 1.0, 0.0, 0.0]
    assert w3["actions"].tolist() == [e.actions[3], e.actions[4], PAD_ACTION, PAD_ACTION]
    assert w0["pos"][:, 0].tolist() == [0, 1, 2, 3]
    assert w3["pos"][:, 0].tolist() == [3, 4, 5, 5]  # past the end: final state repeated
    assert w0["subgoal"].tolist() == e.pos[3].tolist() and w3["subgoal"].tolist() == e.pos[4].tolist()
    assert w3["grid"].shape == (7, 7, 3) and w3["grid"].dtype == torch.long
    assert torch.equal(w3["grid"][:6, :5], torch.from_numpy(e.grid[3]).long()) and int(w3["grid"][6].abs().sum()) == 0
    assert w3["goals"].tolist()[0] == [3, 4] and w3["goals"].tolist()[1] == [-1, -1]
    assert w0["mission_clauses"].shape == (3, 8) and tok.decode(w0["mission_clauses"][1].tolist()) == "go to the blue key"
    b = ds.batch([0, 3])
    assert torch.equal(b["actions"][1], w3["actions"]) and b["grid"].shape == (2, 7, 7, 3)


def test_goal_steps_to_go_count_the_steps_to_the_next_goal_reached():
    """goal_togo at step t: steps until the remaining-goal set changes (a goal reached); to the episode's
    end for the last goal of a successful one (then it is 2 - rtg: actions left, this one included); -1
    where no goal is reached."""
    T = 6
    goals = -np.ones((T + 1, 4, 2), np.int64)
    goals[:, 0], goals[:, 1] = (3, 4), (1, 1)
    goals[3:, 0], goals[3:, 1] = (1, 1), -1  # the first goal is reached in state 3
    assert goal_steps_to_go(goals, success=True).tolist() == [3, 2, 1, 3, 2, 1]
    assert goal_steps_to_go(goals, success=False).tolist() == [3, 2, 1, -1, -1, -1]
    goals[T:] = -1  # the last goal leaves the set in the final state: reached, even without success
    assert goal_steps_to_go(goals, success=False).tolist() == [3, 2, 1, 3, 2, 1]
    e = _synthetic(5)
    ds = WindowDataset([e], horizon=4, tokenizer=MissionTokenizer(), max_mission_len=8, max_clauses=3)
    w0, w3 = ds[0], ds[3]
    assert w0["goal_togo"].tolist() == (2 - w0["rtg"]).tolist() == [5, 4, 3, 2]
    assert w3["goal_togo"].tolist() == [2, 1, -1, -1]  # padding: -1
    failed = WindowDataset([_synthetic(5, success=False)], horizon=4, tokenizer=MissionTokenizer(),
                           max_mission_len=8, max_clauses=3)
    assert (failed.goal_togo == -1).all()  # the goal is never reached


def test_split_by_episode():
    tr, va = split_episodes(50, 0.1, seed=0)
    assert len(va) == 5 and len(tr) == 45 and not set(tr) & set(va)
    assert np.array_equal(split_episodes(50, 0.1, seed=0)[1], va)
    assert not np.array_equal(split_episodes(50, 0.1, seed=1)[1], va)
    assert len(split_episodes(3, 0.0, 0)[1]) == 0


# ----------------------------------------------------------------------------- DataModule


def test_datamodule_batches(tmp_path):
    from adaptformer.data.datamodule import AdaptformerDataModule

    dm = AdaptformerDataModule(ENV, episodes=20, horizon=6, batch_size=16, val_fraction=0.2, data_root=str(tmp_path))
    assert dm.grid_size == 8 and dm.vocab_size == MissionTokenizer().vocab_size  # before any data exists
    assert (dm.max_clauses, dm.max_mission_len) == (4, 32)
    dm.prepare_data()
    dm.setup("fit")
    assert len(dm.train_episodes) == 16 and len(dm.val_episodes) == 4
    tr_seeds = set(dm.train_set.episode_index.tolist())
    assert len(tr_seeds) == 16
    b = next(iter(dm.train_dataloader()))
    B, T = 16, 6
    shapes = {"grid": (B, 8, 8, 3), "pos": (B, T, 2), "direction": (B, T), "carrying": (B, T), "actions": (B, T),
              "rtg": (B, T), "goal_togo": (B, T), "valid": (B, T), "expert": (B, T), "mission": (B, 32), "mission_clauses": (B, 4, 32),
              "goals": (B, 4, 2), "subgoal": (B, 2)}
    assert set(b) == set(shapes)
    for k, s in shapes.items():
        assert tuple(b[k].shape) == s, k
        want = torch.bool if k in ("valid", "expert") else torch.float32 if k in ("rtg", "goal_togo") else torch.long
        assert b[k].dtype == want, k
    assert ((b["actions"] == PAD_ACTION) == ~b["valid"]).all()
    assert b["valid"][:, 0].all()
    vb = list(dm.val_dataloader())
    assert sum(x["actions"].shape[0] for x in vb) == len(dm.val_set)


def test_temp_folders_of_killed_writes_are_removed_by_the_next_use(data_root, tmp_path):
    """A write killed by SIGKILL leaves a hidden `.<name>.tmp-<pid>-*` folder; the next use of the root
    (a write of any dataset, or loading one that exists) removes those whose process is gone and
    keeps those of live processes."""
    import shutil

    from adaptformer.data.demos import ensure_dataset
    from adaptformer.data.storage import dataset_path

    src = dataset_path("GoToLocalS8N7", "bot", 12, 0, data_root)
    dst = dataset_path("GoToLocalS8N7", "bot", 12, 0, tmp_path)
    shutil.copytree(src, dst)
    dead = dst.parent / ".Other-bot-5-s0-v0.tmp-999999999-abcd1234"  # no such process
    live = dst.parent / f".Other-bot-6-s0-v0.tmp-{os.getppid()}-abcd1234"  # a live process: in progress
    for d in (dead, live):
        (d / "data").mkdir(parents=True)
    assert ensure_dataset("GoToLocalS8N7", 12, "bot", 0, tmp_path, progress=False) == dst
    assert not dead.exists() and live.exists()


def test_recover_environment_observes_what_the_dataset_recorded(data_root, monkeypatch):
    """Minari's dataset.recover_environment() gives the suite env wrapped in SymbolicObservation:
    reset with an episode's seed, it observes exactly that episode's first recorded observation."""
    import minari

    from adaptformer.data.storage import dataset_path

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(data_root))
    path = dataset_path("GoToLocalS8N7", "bot", 12, 0, data_root)
    ds = minari.load_dataset(f"adaptformer/{path.name}")
    env = ds.recover_environment()
    ep = next(iter(ds.iterate_episodes([0])))
    seed = int(next(iter(ds.storage.get_episode_metadata([0])))["seed"])
    obs, _ = env.reset(seed=seed)
    assert env.observation_space == ds.observation_space
    for key in ("grid", "pos", "direction", "carrying", "goals"):
        assert np.array_equal(obs[key], np.asarray(ep.observations[key][0])), key
    assert obs["mission"] == ep.observations["mission"][0]


def test_a_perturbed_experts_random_actions_are_flagged_on_disk_and_left_out_of_the_targets(tmp_path):
    """bot_noiseP datasets keep each action's flag (the expert's own or a random one); windows mark the
    random actions as no target (batch["expert"] False); a perturbed
    dataset written without the flags is refused with the command that regenerates it."""
    import h5py

    from adaptformer.data.storage import DatasetError, _episode_metadata, _sha256, load_dataset

    path = ensure_dataset("GoToObjMazeS4", 8, "bot_noise0.3", seed=0, root=tmp_path, workers=1, progress=False)
    episodes, meta = load_dataset(path, "GoToObjMazeS4")
    flags = [e.expert_action for e in episodes]
    assert all(f is not None and f.shape == e.actions.shape for f, e in zip(flags, episodes))
    assert not np.concatenate(flags).all() and np.concatenate(flags).any()
    kw = dict(horizon=4, tokenizer=MissionTokenizer.from_dict(meta["tokenizer"]), max_mission_len=32, max_clauses=4)
    ds = WindowDataset(episodes, **kw)
    row = 0
    for e in episodes:  # window t0, slot t is episode step t0 + t: its flag where valid, False past the end
        T = len(e.actions)
        for t0 in range(T):
            want = np.array([e.expert_action[t0 + t] if t0 + t < T else False for t in range(4)])
            assert np.array_equal(ds.expert[row].numpy(), want)
            row += 1
    assert (ds.expert <= ds.valid).all()

    # the same dataset without its flags (as written before they were recorded) is refused in one line
    with h5py.File(path / "data" / "main_data.hdf5", "a") as f:
        for name in f:
            if "expert_action" in f[name].attrs:
                del f[name].attrs["expert_action"]
    side = json.loads((path / "adaptformer.json").read_text())
    side["data_sha256"] = _sha256(path / "data" / "main_data.hdf5")
    (path / "adaptformer.json").write_text(json.dumps(side))
    with pytest.raises(DatasetError, match=r"without its per-step expert flags.*--expert bot_noise0.3 .*--overwrite"):
        load_dataset(path, "GoToObjMazeS4")
    assert _episode_metadata(episodes[0])["expert_action"].dtype == np.uint8
