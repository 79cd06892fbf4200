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
    # the per-step energy and keep-if-lower unless a test says otherwise: the update with the most passes
    # (T masked copies per chain, an energy every iteration), whose savings these tests check
    cfg = dict(horizon=4, iterations=3, n_samples=2, n_mask=1, energy="per_step", accept="lower")
    cfg.update(kw)
    return GibbsPlanner(model, PlannerConfig(**cfg), goal_augmentation=ga, lambda1=0.1)


def close(a: torch.Tensor, b: torch.Tensor) -> bool:
    """Energies of the same plans computed in other row chunks or batch shapes: float32 matrix
    products may sum in another order there (CPU kernels pick their blocking by shape), so they
    agree to rounding, not bit for bit."""
    return torch.allclose(a, b, rtol=1e-5, atol=1e-5)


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
    from adaptformer.streams import hash_uniform_torch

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
    """A replan encodes the map and the mission once per env, for the goal proposals and every chain's
    pass, not in each of its 2 (K + 1) passes, and plans exactly what encoding them in every pass
    plans (chunked or not)."""
    calls = []
    real = model.encode_static
    monkeypatch.setattr(model, "encode_static", lambda b: (calls.append(b["grid"].shape[0]), real(b))[1])
    cached = make_planner(model, ga, max_rows=max_rows).plan(STATES, [EpisodeMemory(i) for i in range(5)])
    # 5 envs, encoded once; the B = 5 envs x 2 samples = 10 rows and their chunks repeat that encoding
    assert calls == [5]

    def uncached(self, s, m, o=None):
        with torch.no_grad():
            return self._plan(s, m, o)

    monkeypatch.setattr(GibbsPlanner, "plan", uncached)
    calls.clear()
    fresh = make_planner(model, ga, max_rows=max_rows).plan(STATES, [EpisodeMemory(i) for i in range(5)])
    # the goal proposals' context, then 4 proposal + 4 energy passes, per chunk
    assert len(calls) == 1 + (8 if max_rows == 256 else 4 * 2 + 4 * 5)
    assert torch.equal(cached.actions, fresh.actions)
    assert close(cached.energy, fresh.energy) and close(cached.energy_trace, fresh.energy_trace)


def test_value_maps_computed_once_per_replan_with_the_same_plan(ga, monkeypatch):
    """With value maps on, a replan computes them once per env once its goal tokens are set, not in
    each pass, and plans what computing them in every pass plans: the maps depend on the map and the
    goals alone, which a replan's passes never change."""
    torch.manual_seed(0)
    cfg = ModelConfig(vocab_size=MissionTokenizer().vocab_size, d_model=32, n_layers=1, n_heads=2, horizon=4,
                      cnn_channels=8, value_iteration=3)
    vmodel = EnergyTransformer(cfg).eval()
    calls = []
    real = vmodel.value_maps
    monkeypatch.setattr(vmodel, "value_maps", lambda b: (calls.append(b["grid"].shape[0]), real(b))[1])
    cached = make_planner(vmodel, ga, max_rows=8).plan(STATES, [EpisodeMemory(i) for i in range(5)])
    assert calls == [5]  # 5 envs, once; the proposals' context reads no value maps (it sees no goals)

    def uncached(self, s, m, o=None):
        with torch.no_grad():
            return self._plan(s, m, o)

    monkeypatch.setattr(GibbsPlanner, "plan", uncached)
    calls.clear()
    fresh = make_planner(vmodel, ga, max_rows=8).plan(STATES, [EpisodeMemory(i) for i in range(5)])
    # every pass: 4 proposal passes over 2 chunks, then the energy passes (chunks of only the chains
    # whose proposal changed something: how many depends on what was sampled)
    assert len(calls) > 4 * 2 and calls[0] == 8
    assert torch.equal(cached.actions, fresh.actions)
    assert close(cached.energy, fresh.energy) and close(cached.energy_trace, fresh.energy_trace)


OPTIONS = [dict(energy="per_step", accept="lower"), dict(energy="per_step", accept="always"),
           dict(energy="window", accept="lower"), dict(energy="window", accept="always")]


@pytest.mark.parametrize("options", OPTIONS, ids=lambda o: f"{o['energy']}-{o['accept']}")
def test_batched_plan_equals_one_env_at_a_time(model, ga, options):
    """Algorithm 2 alone (no planner plug-in): a batch of episodes plans exactly what each plans alone."""
    p = make_planner(model, ga, **options)
    assert p.plugins == []
    batched = p.plan(STATES, [EpisodeMemory(i) for i in range(5)])
    alone = [p.plan([s], [EpisodeMemory(i)]) for i, s in enumerate(STATES)]
    assert torch.equal(batched.actions, torch.cat([a.actions for a in alone]))
    assert close(batched.energy, torch.cat([a.energy for a in alone]))


def count_passes(model, monkeypatch):
    calls = {"forward": 0, "energy": 0}
    forward, energy = model.forward, model.energy
    monkeypatch.setattr(model, "forward", lambda *a, **k: (calls.__setitem__("forward", calls["forward"] + 1),
                                                           forward(*a, **k))[1])
    monkeypatch.setattr(model, "energy", lambda *a, **k: (calls.__setitem__("energy", calls["energy"] + 1),
                                                          energy(*a, **k))[1])
    return calls


@pytest.mark.parametrize("options, energy_calls", [(OPTIONS[0], 4), (OPTIONS[1], 1), (OPTIONS[2], 0), (OPTIONS[3], 0)])
def test_the_energy_is_evaluated_only_where_a_decision_needs_it(model, ga, monkeypatch, options, energy_calls):
    """K = 3 iterations, S = 2 chains: keep-if-lower with the per-step energy scores after the first
    pass and every iteration; Algorithm 2's update scores once, to pick the chain; the window energy
    is read off the proposing passes (K + 1 forward passes and no energy pass)."""
    p = make_planner(model, ga, max_rows=None, **options)
    p.skip_unchanged = False
    calls = count_passes(model, monkeypatch)
    plan = p.plan(STATES, [EpisodeMemory(i) for i in range(5)])
    assert calls["energy"] == energy_calls
    assert calls["forward"] == 4 + (0 if options["energy"] == "window" else energy_calls)  # energy runs forward
    assert plan.energy_trace.shape == (5, 2, 4 if options["accept"] == "lower" else 1)
    assert bool(torch.isfinite(plan.energy).all())


def test_one_chain_needs_no_energy_to_be_picked(model, monkeypatch):
    p = make_planner(model, goal_source="none", n_samples=1, accept="always", energy="per_step", max_rows=None)
    calls = count_passes(model, monkeypatch)
    plan = p.plan(STATES, [EpisodeMemory(i) for i in range(5)])
    assert calls == {"forward": 4, "energy": 0} and bool(plan.energy.isnan().all())


def test_window_energy_is_the_masked_nll_of_the_pass_given_tau_without_i(model, ga):
    """With no iteration, I is every step: E = sum_t [-log pi(a_t | s_0) - lambda1 H_t] of the first pass."""
    from adaptformer.planner.window import base_batch, current_state

    p = make_planner(model, goal_source="none", iterations=0, energy="window", plan_length="horizon")
    plan = p.plan(STATES, [EpisodeMemory(i) for i in range(5)])
    batch = base_batch(STATES, 4, p.missions, torch.device("cpu"))
    batch["goals"], batch["subgoal"] = torch.full((5, 4, 2), -1), torch.full((5, 2), -1)
    mask = torch.ones(5, 4, dtype=torch.bool)
    with torch.no_grad():
        out = model(batch, mask, state_visible=current_state(mask))
    logp = torch.log_softmax(out.action_mean, -1).gather(-1, plan.actions[..., None])[..., 0]  # (5, 4)
    expect = (-logp - 0.1 * model.action_entropy(out)).sum(1).double()
    assert close(plan.energy, expect)


def test_argmax_mode_is_greedy(model):
    p = make_planner(model, goal_source="none", argmax=True, iterations=0, n_samples=1)
    actions = p.plan(STATES, [EpisodeMemory(i) for i in range(5)]).actions
    from adaptformer.planner.window import base_batch

    batch = base_batch(STATES, 4, p.missions, torch.device("cpu"))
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

    from adaptformer.envs import cells

    assert cells.STAND_ON_TYPES == tuple(OBJECT_TO_IDX[k] for k in ("empty", "floor", "goal", "lava"))
    assert (cells.DOOR_TYPE, cells.DOOR_OPEN) == (OBJECT_TO_IDX["door"], STATE_TO_IDX["open"])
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
    from adaptformer.planner.goals import acts_on_objects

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
    with pytest.raises(ValueError, match="goal_source must be one of"):
        PlannerConfig(goal_source="bot")
    with pytest.raises(ValueError, match=r"oracle_goals must be one of \('remaining', 'next'\)"):
        PlannerConfig(oracle_goals="first")
    with pytest.raises(ValueError, match="unknown planner key 'horizn'"):
        PlannerConfig.from_dict({"horizn": 3})
    with pytest.raises(ValueError, match="argmax must be true or false, got 'maybe'"):
        PlannerConfig.from_dict({"argmax": "maybe"})  # a string would be truthy
    for key, value in (("energy", "joint"), ("accept", "sometimes")):
        with pytest.raises(ValueError, match=f"{key} must be one of"):
            PlannerConfig.from_dict({key: value})
    with pytest.raises(ValueError, match="unknown planner plug-in 'warm'; registered planner plug-ins: noop_explore, "
                                         "warm_start"):
        PlannerConfig(plugins={"warm": {}})
    with pytest.raises(ValueError, match="planner plug-in 'noop_explore' has no argument"):
        PlannerConfig(plugins={"noop_explore": {"scpoe": "local"}})
    assert PlannerConfig(plugins=["warm_start"]).plugins == {"warm_start": {}}


# ------------------------------------------------------------------ rollouts in the real envs
def test_augmentation_rollout_never_reads_the_oracle(model, ga, monkeypatch):
    import adaptformer.envs as envs
    import adaptformer.envs.state as state
    from adaptformer.planner.rollout import run_episodes

    def boom(env):
        raise AssertionError("the Adaptformer path read the oracle")

    monkeypatch.setattr(envs, "remaining_goals", boom)
    monkeypatch.setattr(state, "remaining_goals", boom)
    res = run_episodes(make_planner(model, ga), ENV, [(1_000_000, 0), (1_000_001, 1)], batch_envs=2,
                       progress=False, optimal=False, env_kwargs={"max_steps": 8})
    assert [r.length <= 8 for r in res] == [True, True]


def test_oracle_rollout_reads_the_oracle(model, monkeypatch):
    import adaptformer.envs as envs
    from adaptformer.planner.rollout import run_episodes

    calls = []
    real = envs.remaining_goals
    monkeypatch.setattr(envs, "remaining_goals", lambda env: calls.append(1) or real(env))
    run_episodes(make_planner(model, goal_source="oracle"), ENV, [(1_000_000, 0)], progress=False,
                 optimal=False, env_kwargs={"max_steps": 4})
    assert len(calls) >= 1
    nexts = []
    real_next = envs.next_goals
    monkeypatch.setattr(envs, "next_goals", lambda env: nexts.append(1) or real_next(env))
    calls.clear()
    run_episodes(make_planner(model, goal_source="oracle", oracle_goals="next"), ENV, [(1_000_000, 0)],
                 progress=False, optimal=False, env_kwargs={"max_steps": 4})
    assert len(nexts) >= 1 and not calls  # the mission's next clauses only, not every remaining goal


def test_rollouts_deterministic_and_batch_invariant(model, ga):
    from adaptformer.planner.rollout import run_episodes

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


def test_test_command_planner_overrides():
    from adaptformer.planner import apply_overrides
    from adaptformer.planner.config import parse_overrides

    got = parse_overrides(["accept=always", "iterations=2", "temperature=0.5", "plugins.warm_start={}",
                           "plugins.noop_explore.scope=local"])
    assert got == {"accept": "always", "iterations": 2, "temperature": 0.5, "plugins.warm_start": {},
                   "plugins.noop_explore.scope": "local"}
    base = {"iterations": 4, "plugins": {"noop_explore": {"turns_last": True}}}
    assert apply_overrides(base, got) == {
        "iterations": 2, "accept": "always", "temperature": 0.5,
        "plugins": {"noop_explore": {"turns_last": True, "scope": "local"}, "warm_start": {}}}
    assert apply_overrides(base, parse_overrides(["plugins={}"]))["plugins"] == {}  # the whole field replaced
    assert base["plugins"]["noop_explore"] == {"turns_last": True}  # the config given is left as it was
    with pytest.raises(ValueError, match="unknown planner key 'bogus'"):
        parse_overrides(["bogus=1"])
    with pytest.raises(ValueError, match="KEY=VALUE"):
        parse_overrides(["iterations"])
    with pytest.raises(ValueError, match="unknown planner plug-in 'warmstart'"):
        parse_overrides(["plugins.warmstart={}"])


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
    assert close(fast.energy, ref.energy) and close(fast.energy_trace, ref.energy_trace)
    # both savings were exercised: short plans (padding copies not run) and unchanged proposals
    assert int(fast.length.min()) < 4 and fast_p.stats["n_energy_skipped"] > 0


def test_rollouts_equal_the_planner_that_scores_every_copy(model, ga, monkeypatch):
    """The same episodes, action for action, with the exploration settings of Table 1's rows."""
    from adaptformer.planner.rollout import run_episodes

    specs = [(1_000_000 + i, 0) for i in range(3)]
    kw = dict(progress=False, optimal=False, env_kwargs={"max_steps": 12})
    settings = dict(plugins={"warm_start": {}, "noop_explore": {"scope": "local", "turns_last": True,
                                                                "turn_loops": "loop", "enter_cleared": True}})
    fast = run_episodes(make_planner(model, ga, **settings), ENV, specs, batch_envs=3, **kw)
    ref = run_episodes(reference_planner(model, ga, monkeypatch, **settings), ENV, specs, batch_envs=3, **kw)
    assert [r.actions for r in fast] == [r.actions for r in ref]


def _with_logvar(model, value: float):
    """A copy of ``model`` whose Gaussian policy has log sigma^2 = value at every step (its last layer's
    weights zeroed, its bias set)."""
    import copy

    m = copy.deepcopy(model)
    last = [mod for mod in m.action_logvar_head.modules() if isinstance(mod, torch.nn.Linear)][-1]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.fill_(value)
    return m


def test_sampled_actions_follow_the_gaussian_policys_logit_noise(model):
    """The paper's stochastic policy samples logits z ~ N(mu, sigma^2), then a ~ softmax(z): a wide
    sigma plans other actions than a narrow one."""
    narrow, wide = _with_logvar(model, -9.0), _with_logvar(model, 3.0)
    states, mems = STATES, lambda: [EpisodeMemory(i) for i in range(5)]

    def actions(m, **kw):
        return make_planner(m, goal_source="none", **kw).plan(states, mems()).actions

    assert not torch.equal(actions(narrow), actions(wide))


def test_size_plans_sets_each_chains_length_and_return_to_go_from_the_steps_to_go_head():
    """size_plans: a chain predicted k more steps plans L = k + 1 steps with R_t = 1 - (k - t); where
    the head says "the horizon or more" (its last class), R_0 = 1 - T."""
    from adaptformer.planner.window import size_plans

    T = 4
    togo = torch.full((2, T, T + 1), -5.0)
    togo[0, 0, T] = 5.0  # chain 0: clipped ("4 or more")
    togo[1, 0, 2] = 5.0  # chain 1: two more steps
    batch = {"valid": torch.ones(2, T, dtype=torch.bool), "rtg": torch.zeros(2, T)}
    size_plans(batch, togo)
    assert batch["rtg"].tolist() == [[-3, -2, -1, 0], [-1, 0, 1, 1]]
    assert batch["valid"].tolist() == [[True] * 4, [True, True, True, False]]


# ------------------------------------------------------------------ reach memory and the oracle's pick
def test_without_the_reach_memory_every_replan_conditions_on_the_proposals_as_given(model):
    """reach_memory: false: facing or standing on a proposal marks nothing reached, so the next replan
    conditions on the same goals and sub-goal the goal augmentation proposes (the default drops them)."""
    ga = FixedProposals([[3, 2], [5, 5]], [3, 2])
    facing = fake_state(2, 2, 0)
    facing["grid"][3, 2] = (5, 1, 0)  # a key at (3, 2), faced
    on = fake_state(3, 2, 0)  # standing on the sub-goal
    with_memory, without = make_planner(model, ga), make_planner(model, ga, reach_memory=False)
    kept = with_memory.new_episode(0)
    with_memory.plan([facing], [kept])
    assert kept.reached == {(3, 2)}
    mem = without.new_episode(0)
    for st in (fake_state(1, 2, 0), facing, on, fake_state(1, 2, 2)):
        without.act([st], [mem])  # act() observes before planning where the memory is on
        plan = without.plan([st], [mem])
        assert plan.goals[0].tolist() == [[3, 2], [5, 5], [-1, -1], [-1, -1]]
        assert plan.subgoal[0].tolist() == [3, 2]
        assert mem.reached == set() and mem.faced == {} and mem.arrived == set()


def test_the_oracle_goal_is_picked_per_replan_or_kept_per_episode(model):
    """oracle_pick: replan takes the nearest goal (Manhattan) at every replan; episode takes the
    nearest by Euclidean distance at the first replan and keeps it while the oracle lists it, then the
    nearest remaining one from where the agent is."""
    goals = np.array([[4, 1], [3, 3]])  # from (1, 1): Manhattan 3 and 4, Euclidean 3 and 2.83
    per_replan = make_planner(model, goal_source="oracle", n_samples=1)
    per_episode = make_planner(model, goal_source="oracle", n_samples=1, oracle_pick="episode")
    m_r, m_e = per_replan.new_episode(0), per_episode.new_episode(0)
    start = fake_state(1, 1, 0)

    def slot0(p, m, st, listed):
        return p.plan([st], [m], [listed]).goals[0, 0].tolist()

    assert slot0(per_replan, m_r, start, goals) == [4, 1]
    assert slot0(per_episode, m_e, start, goals) == [3, 3] and m_e.oracle_goal == (3, 3)
    near_other = fake_state(4, 2, 0)  # now (4, 1) is the nearer one either way
    assert slot0(per_replan, m_r, near_other, goals) == [4, 1]
    assert slot0(per_episode, m_e, near_other, goals) == [3, 3]  # kept: still listed
    assert slot0(per_episode, m_e, near_other, goals[::-1]) == [3, 3]  # whatever the oracle's order
    assert slot0(per_episode, m_e, fake_state(3, 3, 0), np.array([[4, 1], [6, 6]])) == [4, 1]  # reached: next
    assert m_e.oracle_goal == (4, 1)
    assert slot0(per_episode, m_e, start, np.zeros((0, 2), dtype=np.int64)) == [-1, -1]  # the mission done
    assert m_e.oracle_goal is None
    assert per_episode.new_episode(1).oracle_goal is None  # a new episode picks again
