"""Tests of the environment suite (no torch)."""

from __future__ import annotations

import sys

import gymnasium as gym
import numpy as np
import pytest

import adaptformer.envs as E
from adaptformer.envs import (
    ENV_INFO,
    G_MAX,
    StochasticActionWrapper,
    UnknownEnvError,
    expert_episode,
    extract_state,
    list_envs,
    make_env,
    remaining_goals,
    reset_with_start,
)
from adaptformer.envs.search import plan_env

TRAIN = [n for n in list_envs() if ENV_INFO[n].split == "train"]
TEST = [n for n in list_envs() if ENV_INFO[n].split == "test"]


def test_no_torch_import():
    import adaptformer.envs.experts as ex
    import adaptformer.envs.levels as lv
    import adaptformer.envs.search as se
    import adaptformer.envs.state as st

    import adaptformer.envs.registry as rg
    import adaptformer.envs.wrappers as wr

    for mod in (E, ex, lv, se, st, rg, wr):
        assert "import torch" not in open(mod.__file__).read()


def test_names_and_table():
    assert set(list_envs()) == {
        "GoToLocalS8N7", "GoToObjMazeS4", "GoToObjMazeS4Close", "GoToSeqS5R2", "KeyCorridorS3R3", "GoToLocalS8N7G2",
        "GoToObjMazeS4G1", "GoToObjMazeS4G2", "GoToObjMazeS4G2Close", "MultiRoomN2S4",
    }
    for n in list_envs():
        i = ENV_INFO[n]
        assert i.protocol == ("instruction" if i.family in ("GoToSeq", "KeyCorridor") else
                              "runs" if i.family == "MultiRoom" else "trajectory")
        assert i.expert == ("bfs" if i.family == "MultiRoom" else "bot")
        assert i.train_level in TRAIN or n == "MultiRoomN2S4"
        assert f"Adaptformer/{n}-v0" in gym.registry


@pytest.mark.parametrize("name", list_envs())
def test_make_reset_step(name, capsys):
    for env_id in (name, f"Adaptformer/{name}-v0"):
        env = make_env(env_id)
        env.reset(seed=3)
        for a in (0, 1, 2, 2, 5, 3):
            env.step(a)
        st = extract_state(env)
        u = env.unwrapped
        assert st["grid"].shape == (u.width, u.height, 3) and st["grid"].dtype == np.uint8
        x, y = st["pos"]
        assert tuple(st["grid"][x, y]) == (10, 0, st["direction"])
        assert st["pos"].dtype == np.int64 and isinstance(st["mission"], str)
    # level generation never prints ("Sampling rejected: ...")
    for s in range(30):
        make_env(name).reset(seed=s)
    assert capsys.readouterr().out == ""


def test_unknown_id_message():
    with pytest.raises(UnknownEnvError) as e:
        make_env("GoToLocalS8N7G3")
    msg = str(e.value)
    assert "GoToLocalS8N7G3" in msg and "GoToLocalS8N7G2" in msg and "adaptformer envs" in msg
    assert "\n" not in msg and isinstance(e.value, ValueError)
    with pytest.raises(UnknownEnvError, match="did you mean"):
        make_env("gotoobjmazes4g2close")


@pytest.mark.parametrize("p", [-0.1, 1.5])
def test_stochastic_range(p):
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        make_env("GoToLocalS8N7", stochastic=p)


def test_stochastic_wrapper_rates():
    env = make_env("GoToLocalS8N7", stochastic=0.2)
    assert isinstance(env, StochasticActionWrapper)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    other_replaced = 0
    for _ in range(10_000):
        a = int(rng.integers(6))
        _, _, term, trunc, info = env.step(a)
        if a not in (0, 1):
            other_replaced += info["action_replaced"] or info["executed_action"] != a
        if term or trunc:
            env.reset()
    assert other_replaced == 0
    share = env.n_replaced / env.n_turns
    assert 0.18 <= share <= 0.22, share
    assert env.n_changed < env.n_replaced  # a uniform pick sometimes equals the original


def test_stochastic_wrapper_seeded():
    def run():
        env = make_env("GoToLocalS8N7", stochastic=0.5)
        env.reset(seed=7)
        return [env.step(a % 2)[4]["executed_action"] for a in range(50)]

    assert run() == run()


def test_two_goal_missions_and_remaining_goals():
    env = make_env("GoToLocalS8N7G2")
    for seed in range(5):
        env.reset(seed=seed)
        m = env.unwrapped.mission
        assert m.count("go to") == 2 and " and " in m
        g0 = remaining_goals(env)
        assert g0.dtype == np.int64 and g0.shape[1] == 2 and len(g0) >= 2
        rec = expert_episode("GoToLocalS8N7G2", seed, "bfs")
        counts = [int((row[:, 0] >= 0).sum()) for row in rec.goals]
        assert counts[0] == min(len(g0), G_MAX)
        assert counts[-1] == 0 and rec.success
        assert any(counts[i + 1] < counts[i] for i in range(len(counts) - 2))  # first goal reached


def test_remaining_goals_all_matches():
    # a mission "go to a X" counts every matching object
    env = make_env("GoToLocalS8N7")
    for seed in range(40):
        env.reset(seed=seed)
        if env.unwrapped.mission.startswith("go to a "):
            desc = env.unwrapped.instrs.desc
            assert len(remaining_goals(env)) == len(desc.obj_poss) > 1
            return
    pytest.fail("no ambiguous mission in 40 seeds")


def test_next_goals_follow_the_mission_s_clause_order():
    """"X after you Y": only Y's targets until Y is done, then X's; "and": both sides; a mission without
    sequence clauses: every remaining goal."""
    import contextlib
    import io

    from adaptformer.envs import next_goals

    env = make_env("GoToSeqS5R2")
    found = {}
    for seed in range(40):
        with contextlib.redirect_stdout(io.StringIO()):
            env.reset(seed=seed)
        m = env.unwrapped.mission
        if " after you " in m and " and " not in m:
            found["after"] = seed
            rest, now = remaining_goals(env), next_goals(env)
            first = env.unwrapped.instrs.instr_b.desc.obj_poss  # the clause done first
            assert {tuple(c) for c in now.tolist()} == {tuple(int(v) for v in p) for p in first}
            assert len(now) < len(rest) and all(c in rest.tolist() for c in now.tolist())
            env.unwrapped.instrs.b_done = "success"  # the first clause done: the other one is next
            later = env.unwrapped.instrs.instr_a.desc.obj_poss
            assert {tuple(c) for c in next_goals(env).tolist()} == {tuple(int(v) for v in p) for p in later}
        elif " and " in m and ", then " not in m and " after you " not in m:
            found["and"] = seed
            assert next_goals(env).tolist() == remaining_goals(env).tolist()
        if len(found) == 2:
            break
    assert len(found) == 2, found
    env = make_env("MultiRoomN2S4")
    env.reset(seed=1)
    assert next_goals(env).tolist() == remaining_goals(env).tolist()


def test_remaining_goals_multiroom():
    env = make_env("MultiRoomN2S4")
    env.reset(seed=1)
    g = remaining_goals(env)
    assert g.shape == (1, 2)
    assert env.unwrapped.grid.get(*g[0]).type == "goal"


def test_three_goals():
    env = make_env("GoToLocalS8N7", num_goals=3)
    env.reset(seed=0)
    assert env.unwrapped.mission.count("go to") == 3
    assert plan_env(env) is not None
    assert len(remaining_goals(env)) >= 3
    from minigrid.utils.baby_ai_bot import BabyAIBot

    bot = BabyAIBot(env)
    for _ in range(env.unwrapped.max_steps):
        _, r, term, trunc, _ = env.step(bot.replan())
        if term or trunc:
            break
    assert term and r > 0 and len(remaining_goals(env)) == 0


@pytest.mark.parametrize("name", ["GoToObjMazeS4G1"])
def test_blockers_on_shortest_path(name):
    env = make_env(name)
    for seed in range(8):
        env.reset(seed=seed)
        u = env.unwrapped
        assert len(u.blocker_positions) == 1
        free = plan_env(env, movable=True, ignore_cells=u.blocker_positions)
        stuck = plan_env(env, movable=False)
        assert stuck is None or len(stuck) > len(free)
        assert plan_env(env) is not None


def test_train_levels_match_babyai():
    import minigrid  # noqa: F401

    for ours, theirs, kw in [
        ("GoToLocalS8N7", "BabyAI-GoToLocalS8N7-v0", {}),
        ("GoToObjMazeS4", "BabyAI-GoToObjMazeS4-v0", {}),
    ]:
        for seed in range(5):
            a = make_env(ours)
            a.reset(seed=seed)
            b = gym.make(theirs, **kw)
            b.reset(seed=seed)
            assert a.unwrapped.mission == b.unwrapped.mission
            ga, gb = a.unwrapped.grid.encode(), b.unwrapped.grid.encode()
            ga[..., 2] = 0  # doors are opened in ours
            gb[..., 2] = 0
            assert (ga == gb).all()


@pytest.mark.parametrize("name", TRAIN)
def test_bot_solves_train_levels(name):
    for seed in range(3):
        rec = expert_episode(name, seed, "bot")
        assert rec is not None and rec.success
        assert set(rec.actions.tolist()) <= set(range(6))


@pytest.mark.parametrize("name", TEST)
def test_bfs_solves_test_levels(name):
    for seed in range(E.EVAL_SEED_BASE, E.EVAL_SEED_BASE + 3):
        rec = expert_episode(name, seed, "bfs")
        assert rec is not None and rec.success
        T = len(rec.actions)
        assert rec.grid.shape[0] == T + 1 and rec.goals.shape == (T + 1, G_MAX, 2)
        assert rec.rewards.dtype == np.float32 and rec.rewards[-1] > 0
        assert E.bfs_optimal_length(name, seed) == T


def test_bfs_is_not_longer_than_bot():
    for name in ("GoToObjMazeS4G2Close", "GoToObjMazeS4G1", "GoToLocalS8N7G2"):
        for seed in range(3):
            a, b = expert_episode(name, seed, "bfs"), expert_episode(name, seed, "bot")
            assert b is None or len(a) <= len(b)


def test_bot_rejects_multiroom():
    with pytest.raises(E.ExpertError, match="bfs"):
        expert_episode("MultiRoomN2S4", 0, "bot")


def test_random_walk():
    rec = expert_episode("MultiRoomN2S4", 0, "random")
    assert len(rec.actions) == 100 and set(rec.actions.tolist()) <= {0, 1, 2}
    assert len(rec.pos) == 101 and not rec.success  # the closed door stops a walk without toggle


def test_records_deterministic():
    for name, ex in [("GoToLocalS8N7", "bot"), ("GoToObjMazeS4G2Close", "bfs"), ("MultiRoomN2S4", "random")]:
        a, b = expert_episode(name, 5, ex), expert_episode(name, 5, ex)
        for f in ("grid", "pos", "direction", "carrying", "goals", "actions", "rewards"):
            assert np.array_equal(getattr(a, f), getattr(b, f)), f
        assert a.mission == b.mission and a.success == b.success


def test_start_index_changes_start_not_map():
    env = make_env("GoToObjMazeS4G2")
    reset_with_start(env, 11, 0)
    s0 = extract_state(env)
    starts = set()
    for k in range(1, 5):
        reset_with_start(env, 11, k)
        s = extract_state(env)
        g0, g = s0["grid"].copy(), s["grid"].copy()
        for st, gr in ((s0, g0), (s, g)):
            gr[tuple(st["pos"])] = (1, 0, 0)  # blank the agent cell
        assert (g0 == g).all() and s["mission"] == s0["mission"]
        starts.add((tuple(s["pos"]), s["direction"]))
        reset_with_start(env, 11, k)
        assert (tuple(extract_state(env)["pos"]), extract_state(env)["direction"]) in starts
    assert len(starts) >= 3 and all(p != tuple(s0["pos"]) for p, _d in starts)
    assert expert_episode("GoToObjMazeS4G2", 11, "bfs", start_index=2) is not None


def test_seed_ranges():
    assert E.TRAIN_SEED_BASE == 0 and E.EVAL_SEED_BASE == 1_000_000


def test_gymnasium_make_takes_stochastic():
    """gymnasium.make on a suite id takes stochastic=p as make_env does (the noisy-action wrapper
    inside gymnasium's own wrappers), and the same map as make_env for the same seed."""
    import gymnasium as gym

    from adaptformer.envs import StochasticActionWrapper, make_env

    env = gym.make("Adaptformer/GoToObjMazeS4G2-v0", stochastic=0.2)
    inner = env
    while not isinstance(inner, StochasticActionWrapper) and hasattr(inner, "env"):
        inner = inner.env
    assert isinstance(inner, StochasticActionWrapper) and inner.p == 0.2
    plain = gym.make("Adaptformer/GoToObjMazeS4G2-v0")
    a, _ = env.reset(seed=1_000_003)
    b, _ = make_env("GoToObjMazeS4G2", stochastic=0.2).reset(seed=1_000_003)
    c, _ = plain.reset(seed=1_000_003)
    assert (a["image"] == b["image"]).all() and (a["image"] == c["image"]).all() and a["mission"] == c["mission"]
    with pytest.raises(ValueError, match="stochastic must be in"):
        gym.make("Adaptformer/GoToObjMazeS4G2-v0", stochastic=2)


def test_a_perturbed_expert_recovers_from_random_actions_and_is_seeded():
    """bot_noiseP / bfs_noiseP: random turns or steps with probability P, from which the expert goes
    on to complete the mission; the same (seed, start) gives the same episode; bad names are one line."""
    from adaptformer.envs.experts import ExpertError, expert_episode, parse_expert

    assert parse_expert("bot") == ("bot", 0.0) and parse_expert("bfs_noise0.25") == ("bfs", 0.25)
    for bad in ("bot_noise0", "bot_noise1.5", "random_noise0.1", "bot_noiseX", "robot"):
        with pytest.raises(ExpertError, match="expert"):
            parse_expert(bad)
    for expert in ("bot", "bfs"):
        plain = [expert_episode("GoToObjMazeS4", s, expert) for s in range(6)]
        noisy = [expert_episode("GoToObjMazeS4", s, f"{expert}_noise0.3") for s in range(6)]
        assert all(r is not None and r.success for r in plain + noisy)
        # random actions off the expert's path make the episodes longer on the whole
        assert sum(len(n.actions) for n in noisy) > sum(len(p.actions) for p in plain)
        again = expert_episode("GoToObjMazeS4", 3, f"{expert}_noise0.3")
        assert np.array_equal(again.actions, noisy[3].actions)
        assert np.array_equal(again.expert_action, noisy[3].expert_action)
        # each executed action is flagged: the expert's own, or the random one that replaced it
        assert all(r.expert_action.dtype == bool and r.expert_action.shape == r.actions.shape for r in plain + noisy)
        assert all(r.expert_action.all() for r in plain)
        own = np.concatenate([r.expert_action for r in noisy])
        assert 0.05 < 1 - own.mean() < 0.35  # P = 0.3, minus the draws equal to the expert's action
        random_steps = np.concatenate([r.actions for r in noisy])[~own]
        assert set(random_steps.tolist()) <= {0, 1, 2}  # left, right, forward


def test_a_perturbed_experts_dataset_is_named_without_dots():
    from adaptformer.data.storage import dataset_name

    assert dataset_name("GoToObjMazeS4", "bot_noise0.2", 500, 0) == "GoToObjMazeS4-bot_noise0p2-500-s0-v0"
    assert dataset_name("GoToObjMazeS4", "bot", 500, 0) == "GoToObjMazeS4-bot-500-s0-v0"
