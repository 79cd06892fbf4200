"""No-op memory and exploration: where an action was seen to do nothing, the agent explores past it.

The energy ranks plans by the demonstrations' action likelihoods and cannot see that a planned step
failed (plans are imagined by the model), so an agent facing a closed door the demonstrations
always found open pushes forward forever. The plug-in remembers, per episode, each action whose
execution left the observed state unchanged, judged from the observed states alone.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from adaptformer import FORWARD, N_ACTIONS, TURN_ACTIONS
from adaptformer.envs.cells import ahead, local_situation, place, pose, same_state, situation, stand_on
from adaptformer.planner.plugin import PlannerPlugin, register_planner_plugin
from adaptformer.streams import P_EXPLORE, hash_uniform

SCOPES = ("situation", "local")


@dataclass
class NoopMemory:
    """One episode's no-ops and exploration history."""

    noops: set = field(default_factory=set)  # (situation, action) seen to do nothing
    local_noops: set = field(default_factory=set)  # the same no-ops as (carried, cell ahead, action)
    last: tuple | None = None  # (state before the last action, the action)
    tried: set = field(default_factory=set)  # (situation, action) executed so far
    spin: list = field(default_factory=list)  # turn loops: (situation, action) since the agent last moved
    spin_place: tuple | None = None  # turn loops: the place (pos, carried, grid) the spin entries share
    explored_in: dict | None = None  # enter_cleared: the state of the last exploration step

    def note_noop(self, state: dict) -> bool:
        """Record the last action as a no-op when the state did not change; True if so."""
        if self.last is None:
            return False
        before, action = self.last
        self.last = None
        if not same_state(before, state):
            return False
        self.noops.add(situation(state) + (action,))
        self.local_noops.add(local_situation(state) + (action,))
        return True

    def note_loop(self, state: dict) -> bool:
        """When the agent faces a direction it already faced in this cell and only its direction changed
        since (every action in between turned it or did nothing), record each action of that loop as a
        no-op in the situation it was taken in; True if a loop closed."""
        if self.last is None:
            return False
        before, action = self.last
        if same_state(before, state):  # did nothing: note_noop's case; the spin goes on
            return False
        here_place = place(before)
        if here_place != place(state):  # moved, picked up, toggled: a new place
            self.spin, self.spin_place = [], None
            return False
        if here_place != self.spin_place:
            self.spin, self.spin_place = [], here_place
        self.spin.append((situation(before), int(action)))
        here = situation(state)
        for k, (sit, _) in enumerate(self.spin):
            if sit == here:  # back to a direction faced before: each turn since led here
                self.noops.update(s + (a,) for s, a in self.spin[k:])
                self.spin = []
                return True
        return False

    def cleared(self, state: dict) -> bool:
        """Whether the last step explored and, without moving or turning the agent, made the cell
        ahead one it can stand on (a door opened, an object picked up)."""
        before, self.explored_in = self.explored_in, None
        return (before is not None and pose(before)[:3] == pose(state)[:3]
                and not stand_on(ahead(before)) and stand_on(ahead(state)))

    def banned(self, state: dict, scope: str = "situation") -> list[int]:
        """Actions recorded as no-ops in this situation ("situation"), or anywhere with the same
        carried object and cell ahead ("local")."""
        if scope == "local":
            key, seen = local_situation(state), self.local_noops
        else:
            key, seen = situation(state), self.noops
        return [a for a in range(N_ACTIONS) if key + (a,) in seen]


@register_planner_plugin("noop_explore")
class NoopExplore(PlannerPlugin):
    """Where an action was seen to do nothing, execute an untried other action instead of the plan."""

    # The energy ranks plans by the demonstrations' action likelihoods, so an action absent from them
    # (toggle at a door that demonstrations found open) is never the lowest-energy plan; this lets
    # the agent try it where the planned action failed. Arguments:
    #   scope: which past no-ops ban an action: "situation", those of the same cell, direction, carried
    #     object and cell ahead; "local", those of the same carried object and cell ahead anywhere in
    #     the episode (toggle against a wall, once seen to do nothing, is not tried against another
    #     wall). Exploration still starts only where the exact situation failed, and with "local" also
    #     where the plan repeats a known no-op;
    #   turns_last: draw the untried actions that are not turns (forward, pick up, drop, toggle) first;
    #   turn_loops: None or "loop": facing again, by turns alone, a direction already faced in the same
    #     cell makes the turns of that loop no-ops, so exploration starts there too (a plan circling in
    #     place loops forever);
    #   enter_cleared: after an exploration step made the cell ahead enterable (a door opened, an
    #     object picked up), step into it; facing an enterable cell not yet entered, enter it first.

    def __init__(self, scope: str = "situation", turns_last: bool = False, turn_loops: str | bool | None = None,
                 enter_cleared: bool = False):
        if scope not in SCOPES:
            raise ValueError(f"{self.name} plug-in: scope must be one of {SCOPES}, got {scope!r}")
        if turn_loops is True:
            turn_loops = "loop"
        if turn_loops is False:
            turn_loops = None
        if turn_loops not in (None, "loop"):
            raise ValueError(f"noop_explore plug-in: turn_loops must be null or 'loop', got {turn_loops!r}")
        for flag, value in (("turns_last", turns_last), ("enter_cleared", enter_cleared)):
            if not isinstance(value, bool):
                raise ValueError(f"noop_explore plug-in: {flag} must be true or false, got {value!r}")
        self.scope, self.turns_last, self.turn_loops, self.enter_cleared = scope, turns_last, turn_loops, enter_cleared

    def new_episode(self, memory) -> None:
        memory.plugins[self.name] = NoopMemory()

    def observe(self, state, memory):
        mem = memory.plugins[self.name]
        if self.turn_loops:
            mem.note_loop(state)
        if mem.note_noop(state):
            memory.queue = []  # an open-loop plan that already failed a step: replan
        if self.enter_cleared and mem.cleared(state) and FORWARD not in mem.banned(state, self.scope):
            return FORWARD  # exploration cleared the way ahead: go through
        if mem.banned(state):
            return self._explore(state, memory)
        return None

    def banned(self, state, memory):
        # a known no-op stays in the plan where the situation differs: observe() explores where it failed
        return memory.plugins[self.name].banned(state, "situation")

    def planned(self, state, memory):
        mem = memory.plugins[self.name]
        if self.scope == "local" and memory.queue and memory.queue[0] in mem.banned(state, "local"):
            return self._explore(state, memory)  # the plan repeats a known no-op
        return None

    def chosen(self, state, memory, action) -> None:
        mem = memory.plugins[self.name]
        mem.last = (state, int(action))
        mem.tried.add(situation(state) + (int(action),))

    def _explore(self, state, memory) -> int | None:
        """A uniform draw from the actions not recorded as no-ops (scope), those not yet executed in
        this situation first (with turns_last, the non-turn ones before the turns); None if none."""
        mem = memory.plugins[self.name]
        banned = mem.banned(state, self.scope)  # "local" holds every "situation" no-op
        allowed = [a for a in range(N_ACTIONS) if a not in banned]
        key = situation(state)
        untried = [a for a in allowed if key + (a,) not in mem.tried]
        if self.turns_last:
            untried = [a for a in untried if a not in TURN_ACTIONS] or untried
        allowed = untried or allowed  # each action once before any is repeated
        if not allowed:
            return None
        if self.enter_cleared and FORWARD in untried and stand_on(ahead(state)):
            action = FORWARD  # the cell ahead can be entered and never was from here
        else:
            u = float(hash_uniform(self.config.seed, memory.key, memory.steps, P_EXPLORE))
            action = allowed[min(int(u * len(allowed)), len(allowed) - 1)]
        if self.enter_cleared:
            mem.explored_in = state
        return action
