"""Planner plug-ins (behaviours beyond Algorithm 2): what each does, through the planner's hooks."""

import numpy as np
import pytest
import torch

from adaptformer.envs.cells import local_situation, situation
from adaptformer.planner import EpisodeMemory, PlannerConfig
from plugins.planner import NoopMemory, WarmStart
from test_planner import STATES, fake_state, make_planner as core_planner
from test_planner import ga, model, one_thread  # noqa: F401  (the same fixtures: tiny model, one thread)


def make_planner(model, ga=None, plugins=None, **kw):
    return core_planner(model, ga, plugins=plugins or {}, **kw)


def noops(mem: EpisodeMemory, name: str = "noop_explore") -> NoopMemory:
    return mem.plugins[name]


def test_warm_start_shifts_the_previous_plan_into_chain_0_only():
    T, S = 4, 2
    ws = WarmStart()
    ws.setup(PlannerConfig(horizon=T, n_samples=S))
    batch = {"actions": torch.full((S, T), 9), "pos": torch.full((S, T, 2), 9), "direction": torch.full((S, T), 9)}
    m = EpisodeMemory(key=0)
    m.plan = (np.array([2, 0, 2, 1]), np.array([[1, 1], [2, 1], [2, 1], [2, 0]]), np.array([0, 0, 3, 3]), 4)
    ws.seed_chains(batch, 0, S, {"pos": np.array([2, 1]), "direction": 0}, m, None)
    assert batch["actions"][0].tolist() == [0, 2, 1, 9]  # shifted, the last step keeps the fresh proposal
    assert batch["pos"][0, 1:3].tolist() == [[2, 1], [2, 0]] and batch["pos"][0, 0].tolist() == [9, 9]
    assert batch["direction"][0].tolist() == [9, 3, 3, 9]
    assert (batch["actions"][1] == 9).all()  # chain 1 stays fresh
    # the agent is not where the plan said (noisy action): no warm start
    batch2 = {k: torch.full_like(v, 9) for k, v in batch.items()}
    ws.seed_chains(batch2, 0, S, {"pos": np.array([1, 1]), "direction": 1}, m, None)
    assert (batch2["actions"] == 9).all()
    # the shifted plan would start with an action a plug-in banned here: no warm start either
    ws.seed_chains(batch2, 0, S, {"pos": np.array([2, 1]), "direction": 0}, m, torch.tensor([True] + [False] * 5))
    assert (batch2["actions"] == 9).all()


def test_a_plan_replaced_by_a_plug_in_action_is_not_warm_started_from(model, ga):
    """The planner drops memory.plan when a plug-in's action replaces the plan, so warm start (or any
    other plug-in) never continues a plan that was not followed."""
    p = make_planner(model, ga, {"warm_start": {}, "noop_explore": {}})
    mem = p.new_episode(0)
    p.act([STATES[0]], [mem])
    assert mem.plan is not None
    p.act([STATES[0]], [mem])  # the state did not change: the planned action failed, exploration acts
    assert mem.plan is None and mem.queue == []


def test_noop_explore_with_nothing_recorded_keeps_plans_unchanged(model, ga):
    a = make_planner(model, ga).plan(STATES, [EpisodeMemory(i) for i in range(len(STATES))])
    p = make_planner(model, ga, {"noop_explore": {}})
    b = p.plan(STATES, [p.new_episode(i) for i in range(len(STATES))])
    assert torch.equal(a.actions, b.actions)


def test_noop_situation_includes_the_cell_ahead():
    """Forward into a closed door fails; once the door ahead is open it is a new situation."""
    closed = fake_state(3, 3, 0)
    closed["grid"][4, 3] = (4, 0, 2)  # a locked/closed door ahead (+x)
    mem = NoopMemory()
    mem.last = (closed, 2)  # forward was executed and nothing changed
    assert mem.note_noop(closed) and mem.banned(closed) == [2]
    opened = {**closed, "grid": closed["grid"].copy()}
    opened["grid"][4, 3] = (4, 0, 0)  # the same door, open
    assert mem.banned(opened) == []


def test_noop_explore_draws_uniformly_from_actions_not_seen_to_fail(model, ga):
    """Where an action failed, the executed action is a uniform draw from the others (no replan),
    keyed by the episode so runs repeat."""
    st = STATES[0]

    def run(key, n):
        p = make_planner(model, ga, {"warm_start": {}, "noop_explore": {}})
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
    counts = np.bincount([run(k, 1)[1][0] for k in range(60)], minlength=6)
    assert (counts > 0).sum() >= 5  # spread over the five actions left, not the plan's favourite
    with pytest.raises(ValueError, match="turns_last must be true or false"):
        PlannerConfig(plugins={"noop_explore": {"turns_last": 1}})


def test_no_ops_are_judged_from_the_observed_states_alone(model, ga):
    """In a noisy env the executed action may differ from the chosen one; the planner sees only the
    next state, as a real agent does: a state that did not change makes the chosen action a no-op, and
    a changed grid (a door opened) is not a no-op."""
    p = make_planner(model, ga, {"noop_explore": {}})
    st = STATES[0]
    mem = p.new_episode(0)
    chosen = int(p.act([st], [mem])[0])
    p.act([st], [mem])  # the state did not change (whatever the wrapper executed)
    assert noops(mem).banned(st) == [chosen]
    assert noops(mem).banned(STATES[1]) == []  # another pose is not affected
    moved = {**st, "grid": st["grid"].copy()}
    moved["grid"][5, 5] = (1, 0, 0)  # the same pose with a changed grid: not a no-op
    mem2 = p.new_episode(0)
    p.act([st], [mem2])
    p.act([moved], [mem2])
    assert noops(mem2).noops == set()


def test_noop_explore_tries_each_action_once_before_repeating(model, ga):
    """Coming back to a situation where forward failed, exploration picks an action not yet executed
    there, so five visits try the five other actions."""
    p = make_planner(model, ga, {"noop_explore": {}})
    a, b = STATES[0], STATES[1]
    mem = p.new_episode(3)
    noops(mem, "noop_explore").noops.add(situation(a) + (2,))  # forward did nothing here
    at_a = []
    for _ in range(5):
        at_a.append(int(p.act([a], [mem])[0]))
        p.act([b], [mem])  # the state changed: nothing recorded as a no-op
    assert sorted(at_a) == [0, 1, 3, 4, 5]
    assert int(p.act([a], [mem])[0]) in (0, 1, 3, 4, 5)  # all tried: uniform over the five again


def test_turns_last_explores_the_other_non_turn_actions_before_turning(model, ga):
    """turns_last: where forward failed, the first three explored actions are pick up, drop and toggle
    (in a keyed order), then the two turns; without it a turn can come first."""
    a = STATES[0]

    def explored(key, **kw):
        p = make_planner(model, ga, {"noop_explore": kw})
        mem = p.new_episode(key)
        noops(mem, "noop_explore").noops.add(situation(a) + (2,))  # forward did nothing here
        out = []
        for _ in range(5):
            out.append(int(p.act([a], [mem])[0]))
            p.act([STATES[1]], [mem])  # the state changed: nothing recorded as a no-op
        return out

    for key in range(8):
        got = explored(key, turns_last=True)
        assert sorted(got[:3]) == [3, 4, 5] and sorted(got[3:]) == [0, 1]
    assert any(explored(k)[0] in (0, 1) for k in range(8))  # uniform: a turn is drawn first somewhere


def _loop(mem: NoopMemory, last, state) -> bool:
    mem.last = last
    return mem.note_loop(state)


def test_turn_loops_records_the_turns_that_led_back_to_a_faced_direction():
    """Facing again, by turns alone, a direction already faced in the cell closes a loop whose turns
    become no-ops where they were taken; a step that moves (or changes the grid) starts over, an
    action that did nothing does not."""
    east, south, west = fake_state(3, 3, 0), fake_state(3, 3, 1), fake_state(3, 3, 2)
    mem = NoopMemory()
    assert not _loop(mem, (east, 1), south)  # right: a new direction
    assert not _loop(mem, (south, 2), south)  # forward did nothing: the spin goes on
    assert _loop(mem, (south, 0), east)  # left: east again
    assert mem.noops == {situation(east) + (1,), situation(south) + (0,)}

    # a loop that closes one direction after the first one faced: right, right, left (south again);
    # the turn before the loop is none of its turns
    mem = NoopMemory()
    assert not _loop(mem, (east, 1), south) and not _loop(mem, (south, 1), west)
    assert _loop(mem, (west, 0), south)
    assert mem.noops == {situation(south) + (1,), situation(west) + (0,)}

    mem = NoopMemory()
    assert not _loop(mem, (east, 1), south) and not _loop(mem, (south, 1), west)
    assert not _loop(mem, (west, 2), fake_state(2, 3, 2))  # forward moved: a new place
    assert not _loop(mem, (fake_state(2, 3, 2), 1), fake_state(2, 3, 3))  # right: north
    assert _loop(mem, (fake_state(2, 3, 3), 0), fake_state(2, 3, 2))  # left: west again in the new cell
    assert mem.noops == {situation(fake_state(2, 3, 2)) + (1,), situation(fake_state(2, 3, 3)) + (0,)}

    mem = NoopMemory()
    gone = fake_state(3, 3, 0)
    gone["grid"][5, 5] = (1, 0, 0)  # the ball was picked up meanwhile: not the same place
    assert not _loop(mem, (east, 1), south) and not _loop(mem, (south, 0), gone)
    assert mem.noops == set()


def test_turn_loops_explore_where_the_agent_turned_full_circle(model, ga):
    """With turn_loops, after turning back to a direction it faced in the same cell the agent explores
    there (no replan) with an untried non-turn action (turns_last); without it the planner replans."""
    a = STATES[0]  # (1, 1) facing east
    right = fake_state(1, 1, 1, a["mission"])
    for loops in ("loop", None):
        p = make_planner(model, ga, {"noop_explore": {"turns_last": True, "turn_loops": loops}})
        mem = p.new_episode(0)
        noops(mem, "noop_explore").last = (a, 1)
        p.act([right], [mem])  # after a right turn; the planner acts from "right"
        noops(mem, "noop_explore").last = (right, 0)  # ... and a left turn brings it back to a
        before = mem.replans
        got = int(p.act([a], [mem])[0])
        if loops:
            assert mem.replans == before and got in (2, 3, 4, 5)
        else:
            assert mem.replans == before + 1
    for bad in ("room", "cell"):
        with pytest.raises(ValueError, match="turn_loops must be null or 'loop'"):
            PlannerConfig(plugins={"noop_explore": {"turn_loops": bad}})
    assert PlannerConfig(plugins={"noop_explore": {"turn_loops": True}})  # true is "loop"


def test_enter_cleared_steps_into_a_cell_an_exploration_step_made_enterable(model, ga):
    """After forward failed at a closed door and an explored toggle opened it, the next action is
    forward (without the setting it is planned); an exploration step facing an open cell enters it
    before anything else."""
    closed = fake_state(3, 3, 0)
    closed["grid"][4, 3] = (4, 0, 1)  # a closed door ahead (+x)
    opened = fake_state(3, 3, 0)
    opened["grid"][4, 3] = (4, 0, 0)  # ... open
    planned = {}
    for flag in (True, False):
        for key in range(6):
            p = make_planner(model, ga, {"noop_explore": {"turns_last": True, "enter_cleared": flag}})
            mem = p.new_episode(key)
            noops(mem, "noop_explore").noops.add(situation(closed) + (2,))  # forward did nothing here
            while True:  # explore at the door until the draw is toggle
                a = int(p.act([closed], [mem])[0])
                if a == 5:
                    break
                noops(mem, "noop_explore").last = None  # (no state change to record)
            before = mem.replans
            got = int(p.act([opened], [mem])[0])
            if flag:
                assert got == 2 and mem.replans == before  # forward, not planned
            else:
                planned[key] = (got, mem.replans == before + 1)
    assert all(replanned for _, replanned in planned.values())

    free = fake_state(3, 3, 0)  # floor ahead
    for key in range(6):
        p = make_planner(model, ga, {"noop_explore": {"turns_last": True, "enter_cleared": True}})
        mem = p.new_episode(key)
        noops(mem, "noop_explore").noops.add(situation(free) + (3,))  # pick up did nothing here: explore
        assert int(p.act([free], [mem])[0]) == 2


def test_scope_local_shares_noops_across_cells_with_the_same_cell_ahead(model, ga):
    """scope "local": toggle seen to do nothing against a wall is banned against any wall (same
    carried object); "situation" keeps it to the cell and direction where it failed."""
    a, c = fake_state(3, 3, 0), fake_state(6, 6, 0)
    a["grid"][4, 3] = (2, 5, 0)  # a wall ahead (+x)
    c["grid"][7, 6] = (2, 5, 0)  # another wall, elsewhere
    mem = NoopMemory()
    mem.last = (a, 5)  # toggle executed, nothing changed
    assert mem.note_noop(a)
    assert mem.banned(c, "local") == [5] and mem.banned(c) == []
    assert mem.banned({**c, "carrying": 7}, "local") == []  # another carried object: another local key

    # noop_explore + local: where the plan would repeat a known no-op, an exploration draw replaces it
    p0 = make_planner(model, ga, {"noop_explore": {}})
    first = int(p0.act([c], [p0.new_episode(1)])[0])
    for scope, expect_first in (("situation", True), ("local", False)):
        p = make_planner(model, ga, {"noop_explore": {"scope": scope}})
        m = p.new_episode(1)
        noops(m, "noop_explore").local_noops.add(local_situation(c) + (first,))
        got = int(p.act([c], [m])[0])
        assert m.replans == 1  # a plan was made in both cases
        assert (got == first) == expect_first
    with pytest.raises(ValueError, match="scope must be one of"):
        PlannerConfig(plugins={"noop_explore": {"scope": "global"}})
