"""Where the planner's goal tokens come from, and when a goal counts as reached.

Sources: "augmentation" (the goal-augmentation plug-in's proposals: Adaptformer, no oracle), "oracle"
(the environment's nearest remaining goal: LEAP) and "none" (no goal tokens: LEAP without goal
conditioning). Proposals the agent has reached are remembered per episode and never conditioned on
again, or the planner would stall at the first goal. The reach rule is here, in ``observe``; the planner's
``reach_memory: false`` switches that memory off (every replan conditions on the proposals as given).
The oracle's goal is picked again at every replan (``oracle_pick: replan``) or, as LEAP's code does,
kept once picked (``oracle_pick: episode``, :func:`kept_oracle_goal`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from adaptformer.envs.cells import ahead, cell, front, stand_on

GOAL_SOURCES = ("augmentation", "oracle", "none")
ORACLE_PICKS = ("replan", "episode")  # when the oracle's goal is picked: every replan, or kept per episode
_OBJECT_VERBS = ("pick up", "open", "put ")


@dataclass
class EpisodeMemory:
    """What the planner remembers about one episode between steps."""

    key: int  # identifies the episode's random streams (e.g. from map seed and start index)
    replans: int = 0  # replans so far: the counter of the random streams
    steps: int = 0  # act() calls so far
    queue: list = field(default_factory=list)  # remaining open-loop actions (execute="horizon")
    reached: set = field(default_factory=set)  # proposal cells already reached: never proposed again
    goals: np.ndarray | None = None  # (G, 2) goals conditioned on at the last replan, -1 padded
    subgoal: np.ndarray | None = None  # (2,) sub-goal of the last replan, -1 when none
    last_energy: float = float("nan")  # energy of the executed plan of the last replan
    faced: dict = field(default_factory=dict)  # missions that act on objects: faced goal -> its cell then
    arrived: set = field(default_factory=set)  # sub-goals stood on and not yet left (missions acting on objects)
    oracle_goal: tuple | None = None  # oracle_pick "episode": the oracle goal picked, kept while the oracle lists it
    # the last replan's plan (actions (T,), pos (T, 2), direction (T,), length) while its actions are
    # executed; None once a plug-in executed another action instead
    plan: tuple | None = None
    plugins: dict = field(default_factory=dict)  # planner plug-in name -> its per-episode state

    def observe(self, state: dict) -> None:
        """Mark the last proposals reached when the agent stands on them or faces them; a goal on a
        cell one stands on (MultiRoom's goal square) only by standing on it: facing it is not there yet.

        Where the mission acts on objects (pick up, open, put: :func:`acts_on_objects`), the last steps
        at a place act there (drop what is carried, pick up, toggle), so arriving is not doing:
        a goal is reached once the cell it faced has changed (the object picked up, the door opened)
        or by standing on it, and the sub-goal (a cell to stand on) once the agent has stood on it and
        left it. Demonstration windows that end with the pick-up have the agent's own cell as sub-goal
        and the object as goal; dropping either on arrival leaves the model a context it never saw
        (KeyCorridor: in the doorway facing the ball, it planned to walk away instead of picking up).
        In go-to missions a goal or the sub-goal is reached on arrival (facing an object, standing on
        a square)."""
        goals = set()
        if self.goals is not None:
            goals = {tuple(int(v) for v in g) for g in self.goals if g[0] >= 0}
        pos = tuple(int(v) for v in state["pos"])
        for c, before in list(self.faced.items()):  # goals faced before: has their cell changed?
            if cell(state["grid"], c) != before:
                self.reached.add(c)
                del self.faced[c]
        for c in [c for c in self.arrived if c != pos]:  # sub-goals stood on and now left
            self.reached.add(c)
            self.arrived.discard(c)
        cells = set(goals)
        acts = acts_on_objects(state.get("mission", ""))
        if self.subgoal is not None and self.subgoal[0] >= 0:
            sub = tuple(int(v) for v in self.subgoal)
            if acts and sub not in goals:
                if sub == pos:
                    self.arrived.add(sub)  # reached when the agent leaves it (above)
            else:
                cells.add(sub)
        if not cells:
            return
        faced, there = front(state), ahead(state)
        if faced in goals and stand_on(there):
            cells.discard(faced)  # a goal square (also when it is the sub-goal too) is reached on it
        if faced in goals and there and faced not in self.reached and acts:
            cells.discard(faced)  # reached when the faced cell changes (above), not on sight
            self.faced.setdefault(faced, there)
        for c in cells:
            if c == pos or c == faced:
                self.reached.add(c)


def acts_on_objects(mission: str) -> bool:
    """Whether a BabyAI mission asks to act on an object (pick up, open, put next to) rather than only
    to go to it: then facing a goal does not complete it."""
    m = mission.lower()
    return any(v in m for v in _OBJECT_VERBS)


def drop_reached(goals: np.ndarray, subgoal: np.ndarray, reached: set, max_goals: int):
    """Remove reached cells from proposals (one env): goals (K, 2) -> (max_goals, 2), subgoal (2,);
    duplicates dropped, the proposal order kept."""
    uniq = []
    for g in np.asarray(goals).reshape(-1, 2):
        t = (int(g[0]), int(g[1]))
        if g[0] >= 0 and t not in reached and t not in uniq:
            uniq.append(t)
    out = np.full((max_goals, 2), -1, dtype=np.int64)
    if uniq:
        out[: min(len(uniq), max_goals)] = np.array(uniq[:max_goals], dtype=np.int64)
    sg = np.asarray(subgoal, dtype=np.int64).reshape(2).copy()
    if sg[0] >= 0 and (int(sg[0]), int(sg[1])) in reached:
        sg[:] = -1
    return out, sg


def nearest_goal(goals: np.ndarray, pos, max_goals: int) -> np.ndarray:
    """The oracle's nearest remaining goal (Manhattan) in slot 0 of a (max_goals, 2) -1 padded array."""
    out = np.full((max_goals, 2), -1, dtype=np.int64)
    goals = np.asarray(goals, dtype=np.int64).reshape(-1, 2)
    goals = goals[goals[:, 0] >= 0]
    if len(goals):
        d = np.abs(goals - np.asarray(pos, dtype=np.int64)[None]).sum(1)  # (G,)
        out[0] = goals[int(np.argmin(d))]
    return out


def kept_oracle_goal(goals: np.ndarray, pos, kept: tuple | None, max_goals: int):
    """``oracle_pick: episode``, the oracle goal of LEAP's code -> (goals (max_goals, 2) -1 padded with the
    goal in slot 0, the goal kept): ``kept`` while ``goals`` (the oracle's remaining goals) still lists it,
    otherwise the nearest of them by Euclidean distance from ``pos`` (the first listed on a tie, as LEAP's
    strict comparison), None when there is none.

    LEAP's code picks the goal once, at the episode's start, and its levels have one goal, so there it is
    also the goal until the episode ends. For a mission of several goals "once per episode" reads as once
    per goal: the goal stays picked until the oracle no longer lists it (that goal, or the clause it
    belongs to, done; another object matching the same clause reached counts too), and only then is the
    nearest remaining goal picked, from where the agent is at that replan. A goal the mission does not
    count yet (a "then" clause's second side, with ``oracle_goals: remaining``) stays listed, so it stays
    picked."""
    out = np.full((max_goals, 2), -1, dtype=np.int64)
    goals = np.asarray(goals, dtype=np.int64).reshape(-1, 2)
    goals = goals[goals[:, 0] >= 0]
    listed = [(int(g[0]), int(g[1])) for g in goals]
    if kept is None or tuple(kept) not in listed:
        kept = None
        if listed:
            d2 = ((goals - np.asarray(pos, dtype=np.int64)[None]) ** 2).sum(1)  # (G,) squared: the same order
            kept = listed[int(np.argmin(d2))]
    if kept is not None:
        out[0] = kept
    return out, (None if kept is None else tuple(kept))


def propose_goals(model, goal_augmentation, base: dict, max_goals: int, n_goals: int, use_subgoal: bool = True,
                  static=None):
    """The augmentation's proposals for N windows -> (goals (N, K, 2), subgoal (N, 2)) numpy arrays; the
    context is encoded with no goal tokens (``static``: the windows' ``encode_static``, when at hand).
    A model trained without the sub-goal token gets none."""
    import torch

    N, dev = base["grid"].shape[0], base["grid"].device
    context = model.encode_context(dict(base, goals=torch.full((N, max_goals, 2), -1, dtype=torch.long, device=dev),
                                        subgoal=torch.full((N, 2), -1, dtype=torch.long, device=dev)), static)
    goals, sub = goal_augmentation.propose(context, n_goals)  # (N, K, 2), (N, 2)
    goals, sub = goals.cpu().numpy(), sub.cpu().numpy()
    if not use_subgoal:  # the model was trained with the sub-goal token hidden
        sub = np.full_like(sub, -1)
    return goals, sub


def goal_tokens(source: str, states, memories, max_goals: int, proposals=None, oracle_goals=None,
                reach_memory: bool = True, oracle_pick: str = "replan"):
    """Goal and sub-goal tokens of N envs -> (goals (N, G, 2), subgoal (N, 2)) int64, -1 padded.

    proposals: (goals (N, K, 2), subgoal (N, 2)) numpy arrays of the augmentation source; oracle_goals:
    the environments' remaining goals of the oracle source. reach_memory (augmentation): False conditions
    on the proposals as given (no cell is marked reached, none is dropped). oracle_pick (oracle): "replan",
    the nearest goal (Manhattan) at every replan; "episode", the goal kept by :func:`kept_oracle_goal`."""
    if oracle_pick not in ORACLE_PICKS:
        raise ValueError(f"oracle_pick must be one of {ORACLE_PICKS}, got {oracle_pick!r}")
    N = len(states)
    goals = np.full((N, max_goals, 2), -1, dtype=np.int64)
    subgoal = np.full((N, 2), -1, dtype=np.int64)
    if source == "augmentation" and proposals is not None:
        prop_goals, prop_sub = proposals
        for i, m in enumerate(memories):
            # a proposal the agent is on / facing right now counts as reached before conditioning
            m.goals, m.subgoal = prop_goals[i], prop_sub[i]
            if reach_memory:
                m.observe(states[i])
            goals[i], subgoal[i] = drop_reached(prop_goals[i], prop_sub[i], m.reached if reach_memory else set(),
                                                max_goals)
    elif source == "oracle":
        if oracle_goals is None:
            raise ValueError("goal_source 'oracle' needs oracle_goals (remaining_goals of each env)")
        for i, (st, m) in enumerate(zip(states, memories)):
            if oracle_pick == "episode":
                goals[i], m.oracle_goal = kept_oracle_goal(oracle_goals[i], st["pos"], m.oracle_goal, max_goals)
            else:
                goals[i] = nearest_goal(oracle_goals[i], st["pos"], max_goals)
    for i, m in enumerate(memories):
        m.goals, m.subgoal = goals[i], subgoal[i]
    return goals, subgoal
