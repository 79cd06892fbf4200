"""Planner: monotone kept energy, determinism, batch invariance, oracle isolation, goal bookkeeping."""

import numpy as np
import pytest
import torch

from adaptformer.data.tokenizer import MissionTokenizer
from adaptformer.model.transformer import EnergyTransformer, ModelConfig
from adaptformer.planner import EpisodeMemory, GibbsPlanner, PlannerConfig, drop_reached, hash_uniform
from plugins.goal_augmentation import GoalAugmentation

ENV = "GoToLocalS8N7G2"


@pytest.fixture(scope="module", autouse=True)
def one_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)  # tiny models: threads only add overhead (and contention on 2 cores)
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="module")
def model():
    torch.manual_seed(0)
    cfg = ModelConfig(vocab_size=MissionTokenizer().vocab_size, d_model=32, n_layers=1, n_heads=2,
                      horizon=4, cnn_channels=8)
    return EnergyTransformer(cfg).eval()


@pytest.fixture(scope="module")
def ga():
    torch.manual_seed(1)
    return GoalAugmentation(d_model=32, hidden=32).eval()


def make_planner(model, ga=None, **kw):
    cfg = dict(horizon=4, iterations=3, n_samples=2, n_mask=1)
    cfg.update(kw)
    return GibbsPlanner(model, PlannerConfig(**cfg), goal_augmentation=ga, lambda1=0.1)


def fake_state(x, y, d, mission="go to the red ball and go to the blue key"):
    grid = np.zeros((8, 8, 3), dtype=np.uint8)
    grid[:, :, 0] = 1  # empty floor
    grid[0, :, 0] = grid[-1, :, 0] = grid[:, 0, 0] = grid[:, -1, 0] = 2  # walls
    grid[5, 5] = (6, 0, 0)  # a ball
    grid[x, y] = (10, 0, d)
    return {"grid": grid, "pos": np.array([x, y]), "direction": d, "carrying": 0, "mission": mission}


STATES = [fake_state(1 + i % 5, 1 + (2 * i) % 5, i % 4) for i in range(5)]


def test_hash_uniform_in_range_and_keyed():
    u = hash_uniform(7, 3, torch.arange(10000))
    assert float(u.min()) > 0 and float(u.max()) < 1 and abs(float(u.mean()) - 0.5) < 0.02
    assert not torch.equal(u, hash_uniform(8, 3, torch.arange(10000)))
    assert torch.equal(u, hash_uniform(7, 3, torch.arange(10000)))


def test_hash_uniform_equals_its_torch_reference_bit_for_bit():
    """The CPU (numpy uint32) path gives exactly the int64 torch path's numbers, so plans, and the
    committed results, do not depend on which one ran."""
    from adaptformer.planner.gibbs import hash_uniform_torch

    g = torch.Generator().manual_seed(0)
    for keys, lane in (((50, 1, 1), (1, 8, 22)), ((7, 1), (1, 8)), ((), ())):
        k0 = torch.randint(-2 ** 40, 2 ** 40, keys, generator=g)
        k1 = torch.randint(0, 2 ** 33, keys, generator=g)
        n = 1
        for d in lane:
            n *= d
        ln = torch.arange(n).view(lane)
        a, b = hash_uniform_torch(k0, k1, 5, -3, ln), hash_uniform(k0, k1, 5, -3, ln)
        assert a.dtype == b.dtype == torch.float64 and a.shape == b.shape and torch.equal(a, b)
    assert float(hash_uniform(1, 2, 3)) == float(hash_uniform_torch(1, 2, 3))


def test_kept_energy_never_rises(model, ga):
    p = make_planner(model, ga, iterations=8)
    plan = p.plan(STATES, [p.new_episode(i) for i in range(len(STATES))])
    trace = plan.energy_trace  # (N, S, K + 1)
    assert trace.shape == (5, 2, 9)
    assert bool((trace[..., 1:] <= trace[..., :-1]).all())
    assert bool((trace[..., 1:] < trace[..., :-1]).any())  # some proposals were accepted
    assert torch.allclose(plan.energy, trace[..., -1].min(1).values)


def test_plan_keeps_step0_state_and_uses_six_actions(model, ga):
    p = make_planner(model, ga)
    plan = p.plan(STATES, [p.new_episode(i) for i in range(len(STATES))])
    assert plan.actions.shape == (5, 4) and int(plan.actions.max()) < 6
    assert np.array_equal(plan.pos[:, 0].numpy(), np.stack([s["pos"] for s in STATES]))
    assert plan.direction[:, 0].tolist() == [s["direction"] for s in STATES]


def test_same_seed_same_plan_other_seed_differs(model, ga):
    a = make_planner(model, ga).plan(STATES, [EpisodeMemory(i) for i in range(5)])
    b = make_planner(model, ga).plan(STATES, [EpisodeMemory(i) for i in range(5)])
    c = make_planner(model, ga, seed=1).plan(STATES, [EpisodeMemory(i) for i in range(5)])
    assert torch.equal(a.actions, b.actions) and torch.equal(a.energy, b.energy)
    assert not torch.equal(a.actions, c.actions)


@pytest.mark.parametrize("max_rows", [256, 8])
def test_map_and_mission_encoded_once_per_replan_with_the_same_plan(model, ga, monkeypatch, max_rows):
    """A replan encodes the map and the mission once per row chunk, not in each of its 2 (K + 1)
    passes, and plans exactly what encoding them in every pass plans (chunked or not)."""
    calls = []
    real = model.encode_static
    monkeypatch.setattr(model, "encode_static", lambda b: (calls.append(b["grid"].shape[0]), real(b))[1])
    cached = make_planner(model, ga, max_rows=max_rows).plan(STATES, [EpisodeMemory(i) for i in range(5)])
    # B = 5 envs x 2 samples = 10 rows, encoded once; chunks of the passes slice that encoding
    assert calls == [10]

    def uncached(self, s, m, o=None):
        with torch.no_grad():
            return self._plan(s, m, o)

    monkeypatch.setattr(GibbsPlanner, "plan", uncached)
    calls.clear()
    fresh = make_planner(model, ga, max_rows=max_rows).plan(STATES, [EpisodeMemory(i) for i in range(5)])
    assert len(calls) == (8 if max_rows == 256 else 4 * 2 + 4 * 5)  # 4 proposal + 4 energy passes, per chunk
    assert torch.equal(cached.actions, fresh.actions) and torch.equal(cached.energy, fresh.energy)
    assert torch.equal(cached.energy_trace, fresh.energy_trace)


def test_batched_plan_equals_one_env_at_a_time(model, ga):
    p = make_planner(model, ga)
    batched = p.plan(STATES, [EpisodeMemory(i) for i in range(5)]).actions
    alone = torch.cat([p.plan([s], [EpisodeMemory(i)]).actions for i, s in enumerate(STATES)])
    assert torch.equal(batched, alone)


def test_argmax_mode_is_greedy(model):
    p = make_planner(model, goal_source="none", argmax=True, iterations=0, n_samples=1)
    actions = p.plan(STATES, [EpisodeMemory(i) for i in range(5)]).actions
    batch = p._base_batch(STATES, torch.device("cpu"))
    batch["goals"], batch["subgoal"] = torch.full((5, 4, 2), -1), torch.full((5, 2), -1)
    mask = torch.ones(5, 4, dtype=torch.bool)
    current = torch.zeros_like(mask)
    current[:, 0] = True  # the first proposal sees the current state, with every action masked
    with torch.no_grad():
        out = model(batch, mask, state_visible=current)
    assert torch.equal(actions, out.action_mean.argmax(-1))


def test_model_sized_plans_queue_their_own_length(model):
    p = make_planner(model, goal_source="none", execute="horizon", plan_length="model")
    mems = [EpisodeMemory(i) for i in range(5)]
    plan = p.plan(STATES, [EpisodeMemory(i) for i in range(5)])
    assert ((plan.length >= 1) & (plan.length <= p.config.horizon)).all()
    p.act(STATES, mems)
    assert [len(m.queue) + 1 for m in mems] == plan.length.tolist()


def test_horizon_execution_queues_the_plan(model):
    p = make_planner(model, goal_source="none", execute="horizon", plan_length="horizon")
    mems = [EpisodeMemory(0)]
    p.act([STATES[0]], mems)
    assert len(mems[0].queue) == 3 and mems[0].replans == 1
    p.act([STATES[0]], mems)
    assert len(mems[0].queue) == 2 and mems[0].replans == 1


class FixedProposals(torch.nn.Module):
    """Always proposes the same goals and sub-goal (to test the planner's bookkeeping)."""

    def __init__(self, goals, subgoal):
        super().__init__()
        self.goals, self.subgoal = torch.tensor(goals), torch.tensor(subgoal)

    def propose(self, context, k=None):
        B = context["map"].shape[0]
        return self.goals[None].expand(B, -1, -1), self.subgoal[None].expand(B, -1)


def test_reached_proposals_are_dropped(model):
    p = make_planner(model, FixedProposals([[3, 2], [5, 5]], [3, 2]))
    mem = p.new_episode(0)
    plan = p.plan([fake_state(1, 2, 0)], [mem])  # far from both
    assert plan.goals[0, :2].tolist() == [[3, 2], [5, 5]] and plan.subgoal[0].tolist() == [3, 2]
    facing = fake_state(2, 2, 0)
    facing["grid"][3, 2] = (5, 1, 0)  # a key at (3, 2)
    plan = p.plan([facing], [mem])  # facing the key at (3, 2): reached
    assert (3, 2) in mem.reached
    assert plan.goals[0].tolist() == [[5, 5], [-1, -1], [-1, -1], [-1, -1]]
    assert plan.subgoal[0].tolist() == [-1, -1]
    plan = p.plan([fake_state(1, 2, 2)], [mem])  # walked away: still dropped
    assert plan.goals[0, 0].tolist() == [5, 5] and plan.subgoal[0].tolist() == [-1, -1]
    # standing on a cell also counts
    mem.goals = np.array([[5, 5]])
    mem.observe(fake_state(5, 5, 1))
    assert (5, 5) in mem.reached


def test_a_goal_square_is_reached_by_standing_on_it_not_by_facing_it():
    """MultiRoom's goal is a square to step onto: facing it (or a floor cell proposed as goal) is
    not reaching it, even when it is the sub-goal too; facing an object goal is."""
    from minigrid.core.constants import OBJECT_TO_IDX, STATE_TO_IDX

    from adaptformer.planner import gibbs

    assert gibbs.STAND_ON_TYPES == tuple(OBJECT_TO_IDX[k] for k in ("empty", "floor", "goal", "lava"))
    assert (gibbs.DOOR_TYPE, gibbs.DOOR_OPEN) == (OBJECT_TO_IDX["door"], STATE_TO_IDX["open"])
    st = fake_state(2, 2, 0)
    st["grid"][3, 2] = (8, 1, 0)  # the goal square ahead
    mem = EpisodeMemory(0, goals=np.array([[3, 2], [5, 5]]), subgoal=np.array([3, 2]))
    mem.observe(st)
    assert mem.reached == set()
    mem.observe(fake_state(3, 2, 0))  # on it
    assert (3, 2) in mem.reached
    ball = fake_state(4, 5, 0)  # facing the ball at (5, 5)
    mem.observe(ball)
    assert (5, 5) in mem.reached
    mem2 = EpisodeMemory(0, goals=np.array([[5, 5]]), subgoal=np.array([3, 2]))
    mem2.observe(st)  # facing a sub-goal that is no goal: reached as before
    assert mem2.reached == {(3, 2)}


def test_a_goal_to_pick_up_is_reached_when_its_cell_changes_not_on_sight():
    """In a mission that acts on objects (pick up, open, put), facing the goal keeps it as a goal (the
    agent may still have to drop what it carries first, as in KeyCorridor); it is reached once the faced
    cell changes. Go-to missions still reach a goal by facing it."""
    from adaptformer.planner.gibbs import acts_on_objects

    assert acts_on_objects("pick up the ball") and acts_on_objects("open the red door")
    assert acts_on_objects("put the red ball next to the blue key")
    assert not acts_on_objects("go to the red ball, then go to a blue key")
    assert not acts_on_objects("traverse the rooms to get to the goal")
    facing = fake_state(4, 5, 0, mission="pick up the ball")  # the ball at (5, 5) ahead
    mem = EpisodeMemory(0, goals=np.array([[5, 5]]), subgoal=np.array([5, 5]))
    mem.observe(facing)
    assert mem.reached == set()
    turned = fake_state(4, 5, 1, mission="pick up the ball")  # turned away (to drop the key): still a goal
    mem.observe(turned)
    assert mem.reached == set()
    picked = fake_state(4, 5, 0, mission="pick up the ball")
    picked["grid"][5, 5] = (1, 0, 0)  # the ball is gone from its cell
    mem.observe(picked)
    assert mem.reached == {(5, 5)}
    g, s = drop_reached(mem.goals, mem.subgoal, mem.reached, 2)
    assert g.tolist() == [[-1, -1], [-1, -1]] and s.tolist() == [-1, -1]
    go_to = EpisodeMemory(0, goals=np.array([[5, 5]]))
    go_to.observe(fake_state(4, 5, 0))  # "go to the red ball and ...": facing it is reaching it
    assert go_to.reached == {(5, 5)}


def test_a_sub_goal_of_a_pick_up_mission_is_reached_when_the_agent_leaves_it():
    """Pick-up windows end with the agent's own cell as sub-goal: standing on it (dropping the key,
    picking up) keeps it; facing it or leaving it after standing on it reaches it. Go-to missions reach
    a sub-goal on arrival, as before."""
    mission = "pick up the ball"
    mem = EpisodeMemory(0, goals=np.array([[5, 5]]), subgoal=np.array([4, 5]))
    mem.observe(fake_state(3, 5, 0, mission=mission))  # facing the sub-goal cell: not there yet
    assert mem.reached == set()
    mem.observe(fake_state(4, 5, 0, mission=mission))  # on it, facing the ball
    mem.observe(fake_state(4, 5, 1, mission=mission))  # turned on the spot: still on it
    assert mem.reached == set()
    g, s = drop_reached(mem.goals, mem.subgoal, mem.reached, 1)
    assert g.tolist() == [[5, 5]] and s.tolist() == [4, 5]
    mem.observe(fake_state(4, 6, 1, mission=mission))  # left it
    assert mem.reached == {(4, 5)}
    go_to = EpisodeMemory(0, goals=np.array([[5, 5]]), subgoal=np.array([4, 5]))
    go_to.observe(fake_state(4, 5, 1))
    assert go_to.reached == {(4, 5)}
    arrival = EpisodeMemory(0, goals=np.array([[5, 5]]), subgoal=np.array([4, 5]))
    arrival.observe(fake_state(4, 5, 0, mission=mission), reach="arrival")  # the go-to rule for every mission
    assert arrival.reached == {(4, 5), (5, 5)}
    leave = EpisodeMemory(0, goals=np.array([[5, 5]]), subgoal=np.array([2, 2]))
    leave.observe(fake_state(2, 2, 1), reach="leave")  # a go-to mission: the sub-goal waits for leaving
    assert leave.reached == set()
    leave.observe(fake_state(2, 3, 1), reach="leave")
    assert leave.reached == {(2, 2)}
    with pytest.raises(ValueError, match="reach must be one of"):
        PlannerConfig(reach="never")


def test_drop_reached_pads_and_dedups():
    g, s = drop_reached(np.array([[1, 1], [1, 1], [-1, -1], [2, 2]]), np.array([2, 2]), {(2, 2)}, 3)
    assert g.tolist() == [[1, 1], [-1, -1], [-1, -1]] and s.tolist() == [-1, -1]


def test_oracle_source_uses_nearest_goal(model):
    p = make_planner(model, goal_source="oracle")
    plan = p.plan([fake_state(1, 1, 0)], [EpisodeMemory(0)], [np.array([[6, 6], [2, 1]])])
    assert plan.goals[0, 0].tolist() == [2, 1] and plan.goals[0, 1].tolist() == [-1, -1]
    with pytest.raises(ValueError):
        p.plan([fake_state(1, 1, 0)], [EpisodeMemory(0)])


def test_config_validation():
    with pytest.raises(ValueError):
        PlannerConfig(goal_source="bot")
    with pytest.raises(ValueError):
        PlannerConfig.from_dict({"horizn": 3})
    with pytest.raises(ValueError, match="avoid_noops must be true or false, got 'maybe'"):
        PlannerConfig.from_dict({"avoid_noops": "maybe"})  # a string would be truthy
    with pytest.raises(ValueError, match="warm_start must be true or false"):
        PlannerConfig(warm_start=1)


# ------------------------------------------------------------------ rollouts in the real envs
def test_augmentation_rollout_never_reads_the_oracle(model, ga, monkeypatch):
    import adaptformer.envs as envs
    import adaptformer.envs.state as state
    from adaptformer.evaluation.rollout import run_episodes

    def boom(env):
        raise AssertionError("the Adaptformer path read the oracle")

    monkeypatch.setattr(envs, "remaining_goals", boom)
    monkeypatch.setattr(state, "remaining_goals", boom)
    res = run_episodes(make_planner(model, ga), ENV, [(1_000_000, 0), (1_000_001, 1)], batch_envs=2,
                       progress=False, optimal=False, env_kwargs={"max_steps": 8})
    assert [r.length <= 8 for r in res] == [True, True]


def test_oracle_rollout_reads_the_oracle(model, monkeypatch):
    import adaptformer.envs as envs
    from adaptformer.evaluation.rollout import run_episodes

    calls = []
    real = envs.remaining_goals
    monkeypatch.setattr(envs, "remaining_goals", lambda env: calls.append(1) or real(env))
    run_episodes(make_planner(model, goal_source="oracle"), ENV, [(1_000_000, 0)], progress=False,
                 optimal=False, env_kwargs={"max_steps": 4})
    assert len(calls) >= 1


def test_rollouts_deterministic_and_batch_invariant(model, ga):
    from adaptformer.evaluation.rollout import run_episodes

    specs = [(1_000_000 + i, i % 2) for i in range(3)]
    kw = dict(progress=False, optimal=False, env_kwargs={"max_steps": 10})
    a = run_episodes(make_planner(model, ga), ENV, specs, batch_envs=3, **kw)
    b = run_episodes(make_planner(model, ga), ENV, specs, batch_envs=3, **kw)
    c = run_episodes(make_planner(model, ga), ENV, specs, batch_envs=1, **kw)
    assert [r.actions for r in a] == [r.actions for r in b] == [r.actions for r in c]
    assert [(r.seed, r.start_index) for r in a] == [(s, k) for s, k in specs]


def test_chunked_model_calls_match_one_call(model, ga):
    one = make_planner(model, ga, max_rows=None).plan(STATES, [EpisodeMemory(i) for i in range(5)])
    chunked = make_planner(model, ga, max_rows=8).plan(STATES, [EpisodeMemory(i) for i in range(5)])
    assert torch.equal(one.actions, chunked.actions)
    assert torch.allclose(one.energy, chunked.energy, atol=1e-4)


def test_commit_nearest_keeps_its_goal_until_reached():
    import numpy as np

    from adaptformer.planner.gibbs import PlannerConfig, commit_nearest

    goals = np.array([[7, 1], [2, 2], [-1, -1]])
    out, c = commit_nearest(goals, (1, 1), None)
    assert c == (2, 2) and out.tolist() == [[2, 2], [7, 1], [-1, -1]]
    out, c = commit_nearest(goals, (7, 2), c)  # now nearer to (7, 1): the commitment holds
    assert c == (2, 2) and out[0].tolist() == [2, 2]
    out, c = commit_nearest(np.array([[7, 1], [-1, -1], [-1, -1]]), (1, 1), c)  # (2, 2) reached / dropped
    assert c == (7, 1) and out.tolist() == [[7, 1], [-1, -1], [-1, -1]]
    out, c = commit_nearest(np.full((3, 2), -1), (1, 1), c)
    assert c is None and (out == -1).all()
    import pytest

    with pytest.raises(ValueError, match="goal_order"):
        PlannerConfig(goal_order="far")


def test_test_command_planner_overrides():
    import pytest

    from adaptformer.evaluation.test_command import parse_planner_overrides

    assert parse_planner_overrides(["goal_order=nearest", "iterations=2", "temperature=0.5"]) == {
        "goal_order": "nearest", "iterations": 2, "temperature": 0.5}
    with pytest.raises(ValueError, match="unknown planner key 'bogus'"):
        parse_planner_overrides(["bogus=1"])
    with pytest.raises(ValueError, match="KEY=VALUE"):
        parse_planner_overrides(["iterations"])


def test_warm_start_shifts_the_previous_plan_into_chain_0_only():
    import numpy as np
    import torch

    from adaptformer.planner.gibbs import EpisodeMemory, GibbsPlanner, PlannerConfig

    T, S = 4, 2
    pl = GibbsPlanner.__new__(GibbsPlanner)
    pl.config = PlannerConfig(horizon=T, n_samples=S, warm_start=True)
    batch = {"actions": torch.full((S, T), 9), "pos": torch.full((S, T, 2), 9), "direction": torch.full((S, T), 9)}
    m = EpisodeMemory(key=0)
    m.prev_plan = (np.array([2, 0, 2, 1]), np.array([[1, 1], [2, 1], [2, 1], [2, 0]]), np.array([0, 0, 3, 3]), 4)
    pl._warm_start(batch, [{"pos": np.array([2, 1]), "direction": 0}], [m], S)
    assert batch["actions"][0].tolist() == [0, 2, 1, 9]  # shifted, the last step keeps the fresh proposal
    assert batch["pos"][0, 1:3].tolist() == [[2, 1], [2, 0]] and batch["pos"][0, 0].tolist() == [9, 9]
    assert batch["direction"][0].tolist() == [9, 3, 3, 9]
    assert (batch["actions"][1] == 9).all()  # chain 1 stays fresh
    # the agent is not where the plan said (noisy action): no warm start
    batch2 = {k: torch.full_like(v, 9) for k, v in batch.items()}
    pl._warm_start(batch2, [{"pos": np.array([1, 1]), "direction": 1}], [m], S)
    assert (batch2["actions"] == 9).all()


def test_make_planner_honours_a_goal_source_override():
    from conftest import make_module

    m = make_module()
    assert m.make_planner().goal_source == "augmentation"
    assert m.make_planner(goal_source="oracle").goal_source == "oracle"


def test_a_model_trained_without_sub_goals_is_planned_without_them(model):
    """use_subgoal: false hides the sub-goal token in training; the planner then drops the
    augmentation's sub-goal proposal, so the model never sees a token it was not trained on."""
    from conftest import make_module

    props = FixedProposals([[3, 2], [5, 5]], [4, 4])
    p = GibbsPlanner(model, PlannerConfig(horizon=4, n_samples=2, iterations=1, n_mask=1), goal_augmentation=props,
                     use_subgoal=False)
    plan = p.plan([fake_state(1, 2, 0)], [p.new_episode(0)])
    assert plan.goals[0, :2].tolist() == [[3, 2], [5, 5]] and plan.subgoal[0].tolist() == [-1, -1]
    assert make_module(use_subgoal=False).make_planner().use_subgoal is False
    assert make_module().make_planner().use_subgoal is True


def test_avoid_noops_records_failed_actions_and_never_proposes_them(model, ga):
    """An action after which the state did not change is never chosen again in that state; the
    other actions stay available, and a changed grid (a door opened) is not a no-op."""
    p = make_planner(model, ga, avoid_noops=True, iterations=3, warm_start=True)
    st = STATES[0]
    mem = p.new_episode(0)
    seen = []
    for _ in range(5):  # the environment never changes: every executed action is a no-op here
        seen.append(int(p.act([st], [mem])[0]))
    assert len(set(seen)) == 5  # each replan excludes every action that already failed
    assert sorted(mem.banned(st, 6)) == sorted(seen[:4])  # the fifth is recorded at the next observation
    p.act([st], [mem])
    assert sorted(mem.banned(st, 6)) == sorted(seen)
    # all six failed: nothing is excluded any more (the planner still acts)
    for _ in range(3):
        assert 0 <= int(p.act([st], [mem])[0]) < 6
    # another pose, or the same pose with a changed grid, is not affected
    assert mem.banned(STATES[1], 6) == []
    moved = {**st, "grid": st["grid"].copy()}
    moved["grid"][5, 5] = (1, 0, 0)
    mem2 = p.new_episode(0)
    p.act([st], [mem2])
    p.act([moved], [mem2])
    assert mem2.noops == set()


def test_avoid_noops_off_keeps_plans_unchanged(model, ga):
    mems_a = [EpisodeMemory(i) for i in range(len(STATES))]
    mems_b = [EpisodeMemory(i) for i in range(len(STATES))]
    a = make_planner(model, ga).plan(STATES, mems_a)
    b = make_planner(model, ga, avoid_noops=True).plan(STATES, mems_b)  # nothing recorded yet
    assert torch.equal(a.actions, b.actions)


def test_noop_situation_includes_the_cell_ahead(model, ga):
    """Forward into a closed door fails; once the door ahead is open it is a new situation."""
    p = make_planner(model, ga, avoid_noops=True)
    closed = fake_state(3, 3, 0)
    closed["grid"][4, 3] = (4, 0, 2)  # a locked/closed door ahead (+x)
    mem = p.new_episode(0)
    mem.last = (closed, 2)  # forward was executed and nothing changed
    assert mem.note_noop(closed) and mem.banned(closed, 6) == [2]
    opened = {**closed, "grid": closed["grid"].copy()}
    opened["grid"][4, 3] = (4, 0, 0)  # the same door, open
    assert mem.banned(opened, 6) == []


def test_explore_noops_draws_uniformly_from_actions_not_seen_to_fail(model, ga):
    """Where an action failed, the executed action is a uniform draw from the others (no replan),
    keyed by the episode so runs repeat; elsewhere the planner acts as with avoid_noops."""
    st = STATES[0]

    def run(key, n):
        p = make_planner(model, ga, explore_noops=True, warm_start=True)
        mem = p.new_episode(key)
        first = int(p.act([st], [mem])[0])  # planned; the state never changes, so it fails
        replans = mem.replans
        acts = [int(p.act([st], [mem])[0]) for _ in range(n)]
        return first, acts, mem, replans

    first, acts, mem, replans = run(0, 4)
    assert acts[0] != first and first not in acts  # the failed action is excluded
    assert mem.replans == replans  # explored steps do not plan
    assert len(set(acts)) == len(acts)  # each explored action failed in turn and is excluded next
    assert run(0, 4)[1] == acts  # same episode key, same draws
    draws = [run(k, 1)[1][0] for k in range(60)]
    counts = np.bincount(draws, minlength=6)
    assert (counts > 0).sum() >= 5  # spread over the five actions left, not the plan's favourite
    with pytest.raises(ValueError, match="explore_noops must be true or false"):
        PlannerConfig.from_dict({"explore_noops": 1})


def test_noop_record_follows_the_executed_action(model, ga):
    """In a stochastic env the executed action may differ from the chosen one: the no-op recorded
    is the executed action's, so a replaced action does not ban the planned one."""
    p = make_planner(model, ga, avoid_noops=True)
    st = STATES[0]
    mem = p.new_episode(0)
    chosen = int(p.act([st], [mem])[0])
    other = (chosen + 1) % 6
    mem.executed(other)
    p.act([st], [mem])  # the state did not change: the executed action was a no-op
    assert other in mem.banned(st, 6) and chosen not in mem.banned(st, 6)


def test_explore_noops_tries_each_action_once_before_repeating(model, ga):
    """Coming back to a situation where forward failed, exploration picks an action not yet executed
    there (left, then pickup, ...), so five visits try the five other actions."""
    p = make_planner(model, ga, explore_noops=True)
    a, b = STATES[0], STATES[1]
    from adaptformer.planner.gibbs import _situation

    mem = p.new_episode(3)
    mem.noops.add(_situation(a) + (2,))  # forward did nothing here
    at_a = []
    for _ in range(5):
        at_a.append(int(p.act([a], [mem])[0]))
        p.act([b], [mem])  # the state changed: nothing recorded as a no-op
    assert sorted(at_a) == [0, 1, 3, 4, 5]
    assert int(p.act([a], [mem])[0]) in (0, 1, 3, 4, 5)  # all tried: uniform over the five again


def test_turns_last_explores_the_other_non_turn_actions_before_turning(model, ga):
    """turns_last: where forward failed, the first three explored actions are pick up, drop and toggle
    (in a keyed order), then the two turns; without it a turn can come first."""
    from adaptformer.planner.gibbs import _situation

    a = STATES[0]

    def explored(key, **kw):
        p = make_planner(model, ga, explore_noops=True, **kw)
        mem = p.new_episode(key)
        mem.noops.add(_situation(a) + (2,))  # forward did nothing here
        out = []
        for _ in range(5):
            out.append(int(p.act([a], [mem])[0]))
            p.act([STATES[1]], [mem])  # the state changed: nothing recorded as a no-op
        return out

    for key in range(8):
        got = explored(key, turns_last=True)
        assert sorted(got[:3]) == [3, 4, 5] and sorted(got[3:]) == [0, 1]
    assert any(explored(k)[0] in (0, 1) for k in range(8))  # uniform: a turn is drawn first somewhere
    with pytest.raises(ValueError, match="set explore_noops=true too"):
        PlannerConfig.from_dict({"turns_last": True})


def test_turn_loops_records_the_turns_that_led_back_to_a_faced_direction():
    """turn_loops: facing again, by turns alone, a direction already faced in the cell closes a loop
    whose turns become no-ops where they were taken; a step that moves (or changes the grid) starts
    over, an action that did nothing does not."""
    from adaptformer.planner.gibbs import _situation

    east, south, west = fake_state(3, 3, 0), fake_state(3, 3, 1), fake_state(3, 3, 2)
    mem = EpisodeMemory(0)
    assert not mem.note_loop((east, 1), south)  # right: a new direction
    assert not mem.note_loop((south, 2), south)  # forward did nothing: the spin goes on
    assert mem.note_loop((south, 0), east)  # left: east again
    assert mem.noops == {_situation(east) + (1,), _situation(south) + (0,)}

    # a loop that closes one direction after the first one faced: right, right, left (south again)
    for scope, turn_before in (("loop", False), ("cell", True)):
        mem = EpisodeMemory(0)
        assert not mem.note_loop((east, 1), south, scope) and not mem.note_loop((south, 1), west, scope)
        assert mem.note_loop((west, 0), south, scope)
        loop = {_situation(south) + (1,), _situation(west) + (0,)}
        assert mem.noops == (loop | {_situation(east) + (1,)} if turn_before else loop)

    mem = EpisodeMemory(0)
    assert not mem.note_loop((east, 1), south) and not mem.note_loop((south, 1), west)
    assert not mem.note_loop((west, 2), fake_state(2, 3, 2))  # forward moved: a new place
    assert not mem.note_loop((fake_state(2, 3, 2), 1), fake_state(2, 3, 3))  # right: north
    assert mem.note_loop((fake_state(2, 3, 3), 0), fake_state(2, 3, 2))  # left: west again in the new cell
    assert mem.noops == {_situation(fake_state(2, 3, 2)) + (1,), _situation(fake_state(2, 3, 3)) + (0,)}

    mem = EpisodeMemory(0)
    gone = fake_state(3, 3, 0)
    gone["grid"][5, 5] = (1, 0, 0)  # the ball was picked up meanwhile: not the same place
    assert not mem.note_loop((east, 1), south) and not mem.note_loop((south, 0), gone)
    assert mem.noops == set()


def test_turn_loops_explore_where_the_agent_turned_full_circle(model, ga):
    """With turn_loops, after turning back to a direction it faced in the same cell the agent explores
    there (no replan) with an untried non-turn action (turns_last); without it the planner replans."""
    a = STATES[0]  # (1, 1) facing east
    right = fake_state(1, 1, 1, a["mission"])
    for loops in (True, False):
        p = make_planner(model, ga, explore_noops=True, turns_last=True, turn_loops=loops)
        mem = p.new_episode(0)
        mem.last = (a, 1)
        p.act([right], [mem])  # after a right turn; the planner acts from "right"
        mem.last = (right, 0)  # ... and a left turn brings it back to a
        before = mem.replans
        got = int(p.act([a], [mem])[0])
        if loops:
            assert mem.replans == before and got in (2, 3, 4, 5)
        else:
            assert mem.replans == before + 1
    with pytest.raises(ValueError, match="turn_loops starts explore_noops steps"):
        PlannerConfig.from_dict({"turn_loops": True})
    with pytest.raises(ValueError, match="loop_scope=cell says which turns turn_loops records"):
        PlannerConfig.from_dict({"explore_noops": True, "loop_scope": "cell"})
    with pytest.raises(ValueError, match="loop_scope must be one of"):
        PlannerConfig.from_dict({"explore_noops": True, "turn_loops": True, "loop_scope": "room"})


def test_enter_cleared_steps_into_a_cell_an_exploration_step_made_enterable(model, ga):
    """enter_cleared: after forward failed at a closed door and an explored toggle opened it, the next
    action is forward (without the setting it is planned); an exploration step facing an open cell
    enters it before anything else."""
    from adaptformer.planner.gibbs import _situation

    closed = fake_state(3, 3, 0)
    closed["grid"][4, 3] = (4, 0, 1)  # a closed door ahead (+x)
    opened = fake_state(3, 3, 0)
    opened["grid"][4, 3] = (4, 0, 0)  # ... open
    planned = {}
    for flag in (True, False):
        for key in range(6):
            p = make_planner(model, ga, explore_noops=True, turns_last=True, enter_cleared=flag)
            mem = p.new_episode(key)
            mem.noops.add(_situation(closed) + (2,))  # forward did nothing here
            while True:  # explore at the door until the draw is toggle
                a = int(p.act([closed], [mem])[0])
                if a == 5:
                    break
                mem.last = None  # (no state change to record)
            before = mem.replans
            got = int(p.act([opened], [mem])[0])
            if flag:
                assert got == 2 and mem.replans == before  # forward, not planned
            else:
                planned[key] = (got, mem.replans == before + 1)
    assert all(replanned for _, replanned in planned.values())

    free = fake_state(3, 3, 0)  # floor ahead
    for key in range(6):
        p = make_planner(model, ga, explore_noops=True, turns_last=True, enter_cleared=True)
        mem = p.new_episode(key)
        mem.noops.add(_situation(free) + (3,))  # pick up did nothing here: explore
        assert int(p.act([free], [mem])[0]) == 2
    with pytest.raises(ValueError, match="enter_cleared follows explore_noops steps"):
        PlannerConfig.from_dict({"enter_cleared": True})


def test_noop_scope_local_shares_noops_across_cells_with_the_same_cell_ahead(model, ga):
    """noop_scope "local": toggle seen to do nothing against a wall is banned against any wall (same
    carried object); "situation" keeps it to the cell and direction where it failed."""
    from adaptformer.planner.gibbs import _local

    a, c = fake_state(3, 3, 0), fake_state(6, 6, 0)
    a["grid"][4, 3] = (2, 5, 0)  # a wall ahead (+x)
    c["grid"][7, 6] = (2, 5, 0)  # another wall, elsewhere
    mem = EpisodeMemory(0)
    mem.last = (a, 5)  # toggle executed, nothing changed
    assert mem.note_noop(a)
    assert mem.banned(c, 6, "local") == [5] and mem.banned(c, 6) == []
    carrying = {**c, "carrying": 7}
    assert mem.banned(carrying, 6, "local") == []  # another carried object: another local key

    # explore_noops + local: where the plan would repeat a known no-op, an exploration draw replaces it
    first = int(make_planner(model, ga, explore_noops=True).act([c], [EpisodeMemory(1)])[0])
    for scope, expect_first in (("situation", True), ("local", False)):
        p = make_planner(model, ga, explore_noops=True, noop_scope=scope)
        m = EpisodeMemory(1)
        m.local_noops.add(_local(c) + (first,))
        got = int(p.act([c], [m])[0])
        assert m.replans == 1  # a plan was made in both cases
        assert (got == first) == expect_first
    with pytest.raises(ValueError, match="noop_scope must be one of"):
        PlannerConfig.from_dict({"noop_scope": "global"})


def reference_planner(model, ga, monkeypatch, **kw) -> GibbsPlanner:
    """The planner that scores all T copies of every chain at every iteration (padding included)."""
    planner = make_planner(model, ga, **kw)
    planner.skip_unchanged = False
    real = model.energy
    monkeypatch.setattr(model, "energy", lambda *a, **k: real(*a, **k, all_copies=True))
    return planner


@pytest.mark.parametrize("kw", [dict(), dict(argmax=True, iterations=6), dict(max_rows=8, n_samples=3)])
def test_plans_equal_the_planner_that_scores_every_copy_of_every_chain(model, ga, monkeypatch, kw):
    """Skipping the energy of unchanged proposals and of padding steps changes no plan, energy or
    energy trace: the reference scores all T copies of every chain at every iteration."""
    states = [fake_state(1 + i % 5, 1 + (3 * i) % 5, i % 4) for i in range(6)]
    fast_p = make_planner(model, ga, **kw)
    fast = fast_p.plan(states, [EpisodeMemory(i) for i in range(6)])
    ref_p = reference_planner(model, ga, monkeypatch, **kw)
    ref = ref_p.plan(states, [EpisodeMemory(i) for i in range(6)])
    assert torch.equal(fast.actions, ref.actions) and torch.equal(fast.pos, ref.pos)
    assert torch.equal(fast.energy, ref.energy) and torch.equal(fast.energy_trace, ref.energy_trace)
    # both savings were exercised: short plans (padding copies not run) and unchanged proposals
    assert int(fast.length.min()) < 4 and fast_p.stats["n_energy_skipped"] > 0


def test_rollouts_equal_the_planner_that_scores_every_copy(model, ga, monkeypatch):
    """The same episodes, action for action, with the exploration settings of Table 1's rows."""
    from adaptformer.evaluation.rollout import run_episodes

    specs = [(1_000_000 + i, 0) for i in range(3)]
    kw = dict(progress=False, optimal=False, env_kwargs={"max_steps": 12})
    settings = dict(warm_start=True, explore_noops=True, noop_scope="local", turns_last=True, turn_loops=True,
                    enter_cleared=True)
    fast = run_episodes(make_planner(model, ga, **settings), ENV, specs, batch_envs=3, **kw)
    ref = run_episodes(reference_planner(model, ga, monkeypatch, **settings), ENV, specs, batch_envs=3, **kw)
    assert [r.actions for r in fast] == [r.actions for r in ref]
