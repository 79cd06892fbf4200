"""A limited field of view (envs/view.py): the belief of what the agent has seen, in data, training and planning."""

from __future__ import annotations

import contextlib
import io
import json
import warnings

import numpy as np
import pytest
import torch

from conftest import ENV, EPISODES, make_datamodule, run_cli, tiny_config, write_config

from adaptformer.data.external import open_dataset, write_babyai_dataset
from adaptformer.data.storage import DatasetError, dataset_path, load_dataset
from adaptformer.envs import Observer, extract_state, make_env
from adaptformer.envs.state import AGENT_IDX
from adaptformer.envs.view import UNSEEN_IDX, seen_mask

FIELDS = ("grid", "pos", "direction", "carrying", "goals", "actions", "rewards")


@pytest.fixture(scope="module")
def agent_data(data_root):
    """The session's 12 bot episodes of GoToLocalS8N7 recorded again under the agent's view."""
    from adaptformer.data.demos import ensure_dataset

    return ensure_dataset(ENV, EPISODES, "bot", 0, data_root, workers=1, progress=False, view="agent")


def _in_view_now(env) -> np.ndarray:
    """(W, H) bool: the cells MiniGrid's own agent view shows now, found the other way round from
    envs/view.py: every grid cell taken to view coordinates (``get_view_coords``) and looked up in
    ``gen_obs_grid``'s visibility mask."""
    u = env.unwrapped
    assert not u.see_through_walls  # the levels below occlude, as the belief always does
    _, mask = u.gen_obs_grid()
    vs = u.agent_view_size
    out = np.zeros((u.width, u.height), dtype=bool)
    for x in range(u.width):
        for y in range(u.height):
            if u.in_view(x, y):
                vx, vy = u.get_view_coords(x, y)
                out[x, y] = 0 <= vx < vs and 0 <= vy < vs and bool(mask[vx, vy])
    return out


@pytest.mark.parametrize("level", ["GoToObjMazeS4Close", "GoToObjMazeS4", "MultiRoomN2S4", "KeyCorridorS3R3"])
def test_belief_holds_only_cells_that_were_in_a_view(level):
    """Property over random episodes (every action, so doors open and objects move): the belief holds
    exactly the cells seen so far, each as it was when last in view; a cell in view now is as the full
    grid has it; the agent's cell is the agent; nothing is ever seen that no view showed."""
    rng = np.random.default_rng(7)
    for episode in range(3):
        env = make_env(level)
        with contextlib.redirect_stdout(io.StringIO()):
            env.reset(seed=int(rng.integers(10_000)))
        observer, seen, last = Observer("agent"), None, None
        observer.reset()
        for step in range(60):
            state = observer.state(env)
            full = extract_state(env)
            now = _in_view_now(env)
            seen = now if seen is None else seen | now
            if last is None:
                last = np.zeros_like(full["grid"])
            last[now] = full["grid"][now]
            x, y = full["pos"]
            assert np.array_equal(seen_mask(state["grid"]), seen), (level, episode, step)
            assert (state["grid"][~seen][..., 0] == UNSEEN_IDX).all()
            assert tuple(state["grid"][x, y]) == (AGENT_IDX, 0, full["direction"])
            keep = seen.copy()
            keep[x, y] = False
            # the agent's old cells were drawn with the agent in the full grid; the belief holds what lies there
            not_agent = last[..., 0] != AGENT_IDX
            assert np.array_equal(state["grid"][keep & not_agent], last[keep & not_agent]), (level, episode, step)
            for key in ("pos", "direction", "carrying", "mission"):
                assert np.array_equal(state[key], full[key])
            _, _, term, trunc, _ = env.step(int(rng.integers(6)))
            if term or trunc:
                break
        env.close()


def test_full_view_observer_is_extract_state():
    env = make_env(ENV)
    env.reset(seed=3)
    a, b = Observer("full").state(env), extract_state(env)
    assert all(np.array_equal(a[k], b[k]) for k in b)
    with pytest.raises(ValueError, match="unknown view 'partial'"):
        Observer("partial")


def _windows(dm):
    out = []
    for split in ("train_set", "val_set"):
        ds = getattr(dm, split)
        out.append(ds.batch(torch.arange(len(ds))))
    return out


def test_both_layouts_and_own_demos_give_the_same_windows(data_root, agent_data, tmp_path):
    """The same bot episodes three ways, all under the agent's view: the own demonstrations recorded with
    the belief, the community's full-grid layout replayed from its first grid, and its partial-view layout
    (optimal-v0) replayed on the level from its seeds: the same records, field for field, and the same
    training windows."""
    ours = make_datamodule(data_root, view="agent")
    own, meta = load_dataset(dataset_path(ENV, "bot", EPISODES, 0, data_root, "agent"))
    assert meta["view"] == "agent" and "agentview" in str(ours.dataset_path)
    assert any((r.grid[..., 0] == UNSEEN_IDX).any() for r in own)  # the view is limited in this level
    seeds = [r.seed for r in own]
    full = write_babyai_dataset("BabyAI-GoToLocalS8N7-v0", seeds, tmp_path / "full")
    partial = write_babyai_dataset("BabyAI-GoToLocalS8N7-v0", seeds, tmp_path / "partial", full=False)
    for path, kind in ((full, "fullobs"), (partial, "partial")):
        source = open_dataset(path, "agent")
        assert (source.kind, source.view) == (kind, "agent")
        records, _ = source.load()
        assert len(records) == len(own)
        for a, b in zip(own, records):
            assert [k for k in FIELDS if not np.array_equal(getattr(a, k), getattr(b, k))] == [], (kind, a.seed)
        dm = make_datamodule(data_root, dataset=str(path), view="agent")
        for wa, wb in zip(_windows(ours), _windows(dm)):
            assert all(torch.equal(wa[k], wb[k]) for k in wa), kind
    # the full view of the same episodes differs (the belief hides cells)
    full_view, _ = load_dataset(dataset_path(ENV, "bot", EPISODES, 0, data_root))
    assert any(not np.array_equal(a.grid, b.grid) for a, b in zip(own, full_view))
    assert all(np.array_equal(a.actions, b.actions) for a, b in zip(own, full_view))


def _partial(tmp_path, seeds=(0, 1)):
    return write_babyai_dataset("BabyAI-GoToLocalS8N7-v0", list(seeds), tmp_path / "p", full=False)


def _rewrite(path, tmp_path, change):
    """A copy of a partial-view dataset with ``change(episode dict)`` applied, written by Minari."""
    import gymnasium as gym
    from minari.data_collector.episode_buffer import EpisodeBuffer
    from minari.dataset.minari_storage import MinariStorage

    from adaptformer.data.layout import _minari_root

    storage = MinariStorage.read(path / "data")
    seeds = [m.get("seed") for m in storage.get_episode_metadata(range(storage.total_episodes))]
    bufs = []
    for i, (seed, ep) in enumerate(zip(seeds, storage.get_episodes(range(storage.total_episodes)))):
        e = {"observations": {k: (list(v) if k == "mission" else np.asarray(v)) for k, v in ep["observations"].items()},
             "actions": np.asarray(ep["actions"]), "rewards": np.asarray(ep["rewards"]),
             "terminations": np.asarray(ep["terminations"]), "truncations": np.asarray(ep["truncations"]), "seed": seed}
        change(e)
        bufs.append(EpisodeBuffer(id=i, seed=e["seed"], observations=e["observations"], actions=e["actions"],
                                  rewards=e["rewards"], terminations=e["terminations"], truncations=e["truncations"], infos={}))
    import minari

    root = tmp_path / "changed"
    with _minari_root(root), contextlib.redirect_stdout(io.StringIO()), warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # no eval env: not applicable
        minari.create_dataset_from_buffers(dataset_id="tests/changed-v0", buffer=bufs, env=storage.metadata["env_spec"] and
                                           gym.spec(json.loads(storage.metadata["env_spec"])["id"]),
                                           action_space=storage.action_space, observation_space=storage.observation_space,
                                           algorithm_name="test", author="t", code_permalink="https://example.org",
                                           author_email="t@example.org", description="changed")
    return root / "tests" / "changed-v0"


def _flip(e):
    e["actions"] = e["actions"].copy()
    e["actions"][0] = (int(e["actions"][0]) + 1) % 3


def _no_seed(e):
    e["seed"] = None


@pytest.mark.parametrize("case, needle", [
    ("partial_as_full", "train on it with --data.view agent"),
    ("own_agent_as_full", "holds states of the agent view; this run trains on the full view"),
    ("own_full_as_agent", "holds states of the full view; this run trains on the agent view"),
    ("changed_action", "does not give its recorded view: the pose cannot be derived by replay"),
    ("no_seed", "records no seed: its level cannot be replayed"),
])
def test_view_hostile_input_one_line(case, needle, data_root, agent_data, tmp_path):
    if case == "partial_as_full":
        call = lambda: open_dataset(_partial(tmp_path), "full")  # noqa: E731
    elif case == "own_agent_as_full":
        call = lambda: open_dataset(agent_data, "full")  # noqa: E731
    elif case == "own_full_as_agent":
        call = lambda: open_dataset(dataset_path(ENV, "bot", EPISODES, 0, data_root), "agent")  # noqa: E731
    else:
        changed = _rewrite(_partial(tmp_path), tmp_path, _flip if case == "changed_action" else _no_seed)
        call = lambda: open_dataset(changed, "agent").load()  # noqa: E731
    with pytest.raises(DatasetError) as err:
        call()
    assert "\n" not in str(err.value) and needle in str(err.value), str(err.value)


def test_unknown_view_one_line(data_root):
    with pytest.raises(ValueError, match="data.view must be full"):
        make_datamodule(data_root, view="egocentric")


def test_fit_and_test_under_the_agent_view_through_the_cli(data_root, agent_data, tmp_path, capsys):
    """`adaptformer fit --data.view agent` then `adaptformer test --view agent`: the checkpoint keeps its view,
    the planner plans from the belief (its traced states hold unseen cells, and the seen cells only grow),
    and the full view on it is one line."""
    from adaptformer.planner.build import build_planner
    from adaptformer.planner.rollout import run_episodes
    from adaptformer.training.checkpoint import load_module

    run = tmp_path / "run"
    cfg = write_config(tmp_path / "cfg.yaml", tiny_config(run, data_root, data={"view": "agent"}))
    code, _, err = run_cli(["fit", "--config", str(cfg)], capsys)
    assert code == 0, err
    ckpt = next(run.rglob("*.ckpt"))
    assert torch.load(ckpt, weights_only=False)["adaptformer_view"] == "agent"
    out = tmp_path / "eval"
    code, stdout, err = run_cli(["test", "--ckpt", str(ckpt), "--env", "GoToLocalS8N7G2", "--episodes", "2", "--starts", "1",
                                 "--view", "agent", "--no-progress", "--out", str(out), "--preset", "paper"], capsys)
    assert code == 0, err
    assert json.loads((out / "results.json").read_text())["meta"]["view"] == "agent"
    code, _, err = run_cli(["test", "--ckpt", str(ckpt), "--env", "GoToLocalS8N7G2", "--episodes", "1", "--view", "full",
                            "--no-progress", "--out", str(tmp_path / "eval2")], capsys)
    lines = [ln for ln in err.splitlines() if "error" in ln]
    assert code == 2 and len(lines) == 1 and "trained on the agent view" in lines[0] and "--view agent" in lines[0], err
    assert not (tmp_path / "eval2" / "results.json").exists()

    planner = build_planner(load_module(ckpt), overrides={"iterations": 1, "n_samples": 1})
    assert planner.config.view == "agent"
    (result,) = run_episodes(planner, "GoToLocalS8N7G2", [(1_000_000, 0)], progress=False, optimal=False, trace=True,
                             env_kwargs={"max_steps": 12})
    seen = seen_mask(result.trace.grid)
    assert (~seen[0]).any()
    assert all((seen[t] <= seen[t + 1]).all() for t in range(len(seen) - 1))


def test_fit_on_the_partial_view_layout_then_test_through_the_cli(data_root, tmp_path, capsys):
    """`adaptformer fit --data.dataset <an optimal-v0 set> --data.view agent` trains on the community's
    partial-view layout (replayed from its seeds) and `adaptformer test --view agent` plans on its level."""
    partial = _partial(tmp_path, seeds=range(6))
    run = tmp_path / "run"
    cfg = write_config(tmp_path / "cfg.yaml", tiny_config(run, data_root, data={"dataset": str(partial), "view": "agent"}))
    code, _, err = run_cli(["fit", "--config", str(cfg)], capsys)
    assert code == 0, err
    ckpt = next(run.rglob("*.ckpt"))
    raw = torch.load(ckpt, weights_only=False)
    assert raw["adaptformer_view"] == "agent" and raw["adaptformer_train_env"] == "BabyAI-GoToLocalS8N7-v0"
    out = tmp_path / "eval"
    code, _, err = run_cli(["test", "--ckpt", str(ckpt), "--episodes", "1", "--starts", "1", "--view", "agent",
                            "--no-progress", "--out", str(out), "--preset", "paper"], capsys)
    assert code == 0, err
    result = json.loads((out / "results.json").read_text())
    assert result["meta"]["view"] == "agent" and result["summaries"]
