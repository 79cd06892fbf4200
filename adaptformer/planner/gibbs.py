"""Batched Gibbs-sampling planner (the paper's Algorithm 2) over many environments at once.

One replan for N environments with S chains each works on B = N * S windows of T = horizon steps:

* step 0 holds the current state (pose, carrying); steps 1..T-1 start masked;
* the map token is the current grid (agent included), the goal tokens come from the goal source;
* an initial pass samples every step, then K iterations each mask random indices I of every chain
  (all envs x samples at once), run ONE forward pass, sample actions and states at I, score the
  proposal with the model energy (``energy(batch, entropy_weight=lambda1)``, the paper's
  E = sum_t [-log pi(a_t | tau\\t) - lambda1 H_t]) and keep, per chain, the lower-energy plan;
* the lowest-energy chain of each env is its plan.

Randomness is counter-based: every draw is a hash of (planner seed, episode key, replan index,
iteration, purpose, lane). So a plan depends only on its own episode, never on which other episodes
share the batch: planning N envs together gives the same actions as planning each alone (up to
floating-point differences of batched matrix products), and rollouts can be sharded exactly.

No Lightning here; the planner knows no environment either: callers pass states as the dicts of
``adaptformer.envs.extract_state`` and, for the LEAP baseline only, the oracle's remaining goals.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, fields

import numpy as np
import torch
import torch.nn.functional as F

from adaptformer import FORWARD, N_ACTIONS, TURN_ACTIONS
from adaptformer.model.transformer import take_rows

# MiniGrid direction vectors: 0 = +x, 1 = +y, 2 = -x, 3 = -y.
DIR_VEC = np.array([(1, 0), (0, 1), (-1, 0), (0, -1)], dtype=np.int64)
# Grid cells the agent stands on rather than faces (MiniGrid OBJECT_TO_IDX empty, floor, goal, lava;
# an open door is a door, 4, in state 0): a goal proposed there is reached by stepping onto it.
STAND_ON_TYPES = (1, 3, 8, 9)
DOOR_TYPE, DOOR_OPEN = 4, 0
GOAL_SOURCES = ("augmentation", "oracle", "none")
EXECUTE_MODES = ("first", "horizon")
NOOP_SCOPES = ("situation", "local")
LOOP_SCOPES = ("loop", "cell")
REACH_RULES = ("mission", "arrival", "leave")

# Hash purposes (one stream each, so changing one draw never shifts another).
_P_MASK, _P_EPS1, _P_EPS2, _P_ACT, _P_X, _P_Y, _P_DIR, _P_EXPLORE = range(8)


@dataclass
class PlannerConfig:
    # T: steps per planned window; must not exceed the model's trained horizon (time embedding).
    horizon: int = 8
    # K: Gibbs refinement iterations per replan; DESIGN.md measured K=0/10/20 -> 65/69/74% success.
    iterations: int = 10
    # |I|: steps masked and resampled per iteration; small so each proposal is a local move.
    n_mask: int = 2
    # S: parallel chains per env; the lowest-energy one is executed. All chains share one pass.
    n_samples: int = 4
    # "first": execute a_0 and replan every step (Adaptformer); "horizon": run the plan open-loop (LEAP).
    execute: str = "first"
    # False: sample actions/states (stochastic policy, the paper); True: greedy argmax (LEAP).
    argmax: bool = False
    # Softmax temperature of the sampled actions and states; 1 = the model's own distribution.
    temperature: float = 1.0
    # "augmentation" (learned proposals, no oracle), "oracle" (LEAP), "none" (LEAP without GC).
    goal_source: str = "augmentation"
    # K of goal_augmentation.propose: more than training shows so multi-goal missions fit.
    n_goals: int = 4
    # Which proposed goal fills slot 0 (the goal the state tokens measure their offset to):
    # "proposal": the goal augmentation's order (the first clause's goal first); "nearest": the
    # proposal nearest to the agent (Manhattan), kept until it is reached or no longer proposed.
    goal_order: str = "proposal"
    # execute "first": start chain 0 of a replan from the previous plan shifted by the executed step
    # (when the agent is where that plan predicted), the other chains fresh; the energy picks. Keeps
    # successive replans consistent instead of re-deciding each turn (left, right, left, ...).
    warm_start: bool = False
    # Remember, per episode, each (cell, direction, carried object, action) whose execution left the
    # observed state unchanged (forward into a closed door or an object, pick up with nothing ahead)
    # and never choose that action again in the same state: step 0 of every proposal excludes it.
    # The energy alone cannot see that a planned step failed (plans are imagined by the model).
    avoid_noops: bool = False
    # In a situation (cell, direction, carried object, cell ahead) where an action was seen to do
    # nothing, execute an action drawn uniformly from the others instead of the plan, from those not
    # yet executed there while there are any (an explicit exploration step; implies avoid_noops).
    # The energy ranks plans by the demonstrations' action likelihoods, so an action absent from
    # them (toggle at a door that demonstrations found open) is never the lowest-energy plan; this
    # lets the agent try it where the planned action failed.
    explore_noops: bool = False
    # Which past no-ops ban an action (avoid_noops, explore_noops): "situation" those of the same
    # cell, direction, carried object and cell ahead; "local" those of the same carried object and
    # cell ahead anywhere in the episode (toggle against a wall, once seen to do nothing, is not
    # tried against another wall). Exploration still starts only where the exact situation failed.
    noop_scope: str = "situation"
    # explore_noops: where an exploration step draws from the actions not yet executed in the
    # situation, draw those that are not turns (forward, pick up, drop, toggle) before the turns.
    # Turns always act and are what the plan itself proposes; what exploration is for are the actions
    # the demonstrations never showed acting there (toggle at a closed door after forward failed).
    turns_last: bool = False
    # explore_noops: when the agent faces again, by turns alone, a direction it already faced in the
    # same cell (nothing else changed: a full circle, or left then right), each turn of that loop
    # counts as a no-op where it was taken, so exploration starts there as where an action did
    # nothing. Turning in place changes nothing the planner can act on; plans that keep doing it (in
    # front of the goal square or a closed door the demonstrations never entered) would otherwise
    # loop to the step limit.
    turn_loops: bool = False
    # turn_loops: which turns a closed loop records as no-ops: "loop" those of the loop; "cell" every
    # turn taken in the cell since the agent arrived. Facing the goal square, turning away and
    # circling back closes the loop one direction after the goal; with "loop" the turn away from the
    # goal stays allowed, and the next plan often takes it again.
    loop_scope: str = "loop"
    # explore_noops: after an exploration step made the cell ahead enterable without moving the agent
    # (toggle opened the door, pick up took the object in the way), step forward into it; and an
    # exploration step facing an enterable cell not yet entered from there enters it before trying
    # anything else. Exploration is there to find a way past what blocks the agent; the model, which
    # never saw such a cell enterable (a door always closed in the demonstrations, a goal square never
    # reached), would often turn away from it instead.
    enter_cleared: bool = False
    # When a proposed goal or sub-goal counts as reached (and is dropped from the goal tokens):
    # "mission": on arrival (facing an object, standing on a square) for go-to missions; where the
    # mission acts on objects (pick up, open, put), a goal once its cell changed and a sub-goal once
    # the agent stood on it and left it (EpisodeMemory.observe). "arrival": on arrival for every mission.
    # "leave": as "mission", and a sub-goal once stood on and left in go-to missions too.
    reach: str = "mission"
    # "model": the model's steps-to-go at the current state sizes each plan (length L <= horizon,
    # return-to-go R_t = 1 - (L - 1 - t)), as demonstration windows end where the mission ends;
    # "horizon": every plan spans the horizon with the fixed target_return below.
    plan_length: str = "model"
    # Return-to-go at step 0 for plan_length "horizon" (rtg_t = R0 + t, capped at 1); None means
    # 2 - horizon, the return of reaching the goal at the window's last step.
    target_return: float | None = None
    # Seed of the counter-based random streams; with the episode key it fixes every draw.
    seed: int = 0
    # Most sequences per model call: the batch of one iteration is split into calls of at most this
    # many rows (the energy pass counts its T masked copies). On a 2-core CPU the per-sequence cost
    # is lowest near 200 rows and rises ~1.6x at 1,600 (benchmarks/planner.py); None = one call.
    max_rows: int | None = 256
    # Accumulate wall-clock time of model calls in GibbsPlanner.stats (benchmark; syncs CUDA).
    timing: bool = False

    def __post_init__(self):
        if self.goal_source not in GOAL_SOURCES:
            raise ValueError(f"goal_source must be one of {GOAL_SOURCES}, got {self.goal_source!r}")
        if self.plan_length not in ("model", "horizon"):
            raise ValueError(f"plan_length must be 'model' or 'horizon', got {self.plan_length!r}")
        if self.goal_order not in ("proposal", "nearest"):
            raise ValueError(f"goal_order must be 'proposal' or 'nearest', got {self.goal_order!r}")
        if self.noop_scope not in NOOP_SCOPES:
            raise ValueError(f"noop_scope must be one of {NOOP_SCOPES}, got {self.noop_scope!r}")
        if self.loop_scope not in LOOP_SCOPES:
            raise ValueError(f"loop_scope must be one of {LOOP_SCOPES}, got {self.loop_scope!r}")
        if self.loop_scope != "loop" and not self.turn_loops:
            raise ValueError(f"loop_scope={self.loop_scope} says which turns turn_loops records: "
                             "set turn_loops=true too")
        if self.reach not in REACH_RULES:
            raise ValueError(f"reach must be one of {REACH_RULES}, got {self.reach!r}")
        if self.execute not in EXECUTE_MODES:
            raise ValueError(f"execute must be one of {EXECUTE_MODES}, got {self.execute!r}")
        for name in ("argmax", "warm_start", "avoid_noops", "explore_noops", "turns_last", "turn_loops",
                     "enter_cleared", "timing"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ValueError(f"{name} must be true or false, got {getattr(self, name)!r}")
        for name, verb in (("turns_last", "orders"), ("turn_loops", "starts"), ("enter_cleared", "follows")):
            if getattr(self, name) and not self.explore_noops:
                raise ValueError(f"{name} {verb} explore_noops steps: set explore_noops=true too")
        if self.horizon < 1 or self.n_samples < 1 or self.iterations < 0 or self.n_mask < 1:
            raise ValueError("horizon, n_samples, n_mask must be >= 1 and iterations >= 0")

    @property
    def tracks_noops(self) -> bool:
        """Whether episodes record the actions that did nothing (avoid_noops, explore_noops)."""
        return self.avoid_noops or self.explore_noops

    @classmethod
    def from_dict(cls, d: dict | None) -> "PlannerConfig":
        d = dict(d or {})
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"unknown planner config key(s) {unknown}; known keys: {sorted(known)}")
        return cls(**d)


# ------------------------------------------------------------------ counter-based random numbers
_M32 = 0xFFFFFFFF


def _mul32(x: torch.Tensor, c: int) -> torch.Tensor:
    """(x * c) mod 2^32 for int64 x in [0, 2^32) without signed overflow."""
    lo, hi = c & 0x7FFFFFFF, c >> 31
    return (x * lo + ((x & 1) << 31) * hi) & _M32


def _mix(x: torch.Tensor) -> torch.Tensor:
    """A 32-bit integer finaliser (lowbias32): good avalanche, pure int64 tensor ops."""
    x = x ^ (x >> 16)
    x = _mul32(x, 0x7FEB352D)
    x = x ^ (x >> 15)
    x = _mul32(x, 0x846CA68B)
    return x ^ (x >> 16)


def hash_uniform_torch(*parts) -> torch.Tensor:
    """``hash_uniform`` in int64 torch ops, on the parts' device (the reference implementation)."""
    h = None
    for p in parts:
        p = torch.as_tensor(p, dtype=torch.long) & _M32
        h = _mix(p ^ 0x9E3779B9) if h is None else _mix(p ^ _mul32((h + 0x9E3779B9) & _M32, 0x85EBCA6B))
    return ((h >> 8).double() + 0.5) / float(1 << 24)


_U = np.uint32


def _mix_np(x: np.ndarray) -> np.ndarray:
    """``_mix`` in uint32 numpy arithmetic (products wrap mod 2^32 natively)."""
    x = x ^ (x >> _U(16))
    x = x * _U(0x7FEB352D)
    x = x ^ (x >> _U(15))
    x = x * _U(0x846CA68B)
    return x ^ (x >> _U(16))


def _hash_uniform_np(parts) -> torch.Tensor:
    with np.errstate(over="ignore"):  # 0-d operands are numpy scalars, which warn when a product wraps
        h = None
        for p in parts:
            a = p.numpy() if torch.is_tensor(p) else p
            p = (np.asarray(a, dtype=np.int64) & _M32).astype(np.uint32)
            h = _mix_np(p ^ _U(0x9E3779B9)) if h is None else _mix_np(p ^ ((h + _U(0x9E3779B9)) * _U(0x85EBCA6B)))
        return torch.from_numpy(np.asarray(((h >> _U(8)).astype(np.float64) + 0.5) / float(1 << 24)))


def hash_uniform(*parts) -> torch.Tensor:
    """Uniform (0, 1) float64 from broadcastable int64 tensors / ints: a keyed counter-based RNG.

    On the CPU it runs in uint32 numpy arithmetic, several times faster than the int64 torch ops it
    equals bit for bit (``hash_uniform_torch``, used for tensors on other devices;
    ``benchmarks/hash_uniform.py`` measures both)."""
    if any(torch.is_tensor(p) and p.device.type != "cpu" for p in parts):
        return hash_uniform_torch(*parts)
    return _hash_uniform_np(parts)


# ------------------------------------------------------------------ per-episode bookkeeping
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
    committed: tuple | None = None  # goal_order "nearest": the goal kept in slot 0 until reached
    prev_plan: tuple | None = None  # warm_start: (actions (T,), pos (T, 2), dir (T,), length) of the last plan
    noops: set = field(default_factory=set)  # avoid_noops: (situation, action) seen to do nothing
    local_noops: set = field(default_factory=set)  # the same no-ops as (carried, cell ahead, action)
    last: tuple | None = None  # avoid_noops: (state before the last action, the action)
    tried: set = field(default_factory=set)  # explore_noops: (situation, action) executed so far
    faced: dict = field(default_factory=dict)  # missions that act on objects: faced goal -> its cell then
    arrived: set = field(default_factory=set)  # reach rule on leaving: sub-goals stood on, not yet left
    spin: list = field(default_factory=list)  # turn_loops: (situation, action) since the agent last moved
    spin_place: tuple | None = None  # turn_loops: (pos, carried, grid bytes) the spin entries share
    explored_in: dict | None = None  # enter_cleared: the state of the last exploration step

    def note_noop(self, state: dict) -> bool:
        """avoid_noops: record the last action as a no-op when the state did not change; True if so."""
        if self.last is None:
            return False
        before, action = self.last
        self.last = None
        if not same_state(before, state):
            return False
        self.noops.add(_situation(state) + (action,))
        self.local_noops.add(_local(state) + (action,))
        return True

    def note_loop(self, last: tuple | None, state: dict, scope: str = "loop") -> bool:
        """turn_loops: with `last` the (state, action) before `state`: when the agent faces a direction
        it already faced in this cell and only its direction changed since (every action in between
        turned it or did nothing), record each action of that loop (scope "loop"), or every action
        taken in the cell since the agent arrived (scope "cell"), as a no-op in the situation it was
        taken in; True if a loop closed."""
        if last is None:
            return False
        before, action = last
        if same_state(before, state):  # did nothing: note_noop's case; the spin goes on
            return False
        place = _place(before)
        if place != _place(state):  # moved, picked up, toggled: a new place
            self.spin, self.spin_place = [], None
            return False
        if place != self.spin_place:
            self.spin, self.spin_place = [], place
        self.spin.append((_situation(before), int(action)))
        here = _situation(state)
        for k, (situation, _) in enumerate(self.spin):
            if situation == here:  # back to a direction faced before: each turn since led here
                self.noops.update(s + (a,) for s, a in self.spin[k if scope == "loop" else 0:])
                self.spin = []
                return True
        return False

    def cleared(self, state: dict) -> bool:
        """enter_cleared: whether the last step explored and, without moving or turning the agent, made
        the cell ahead one it can stand on (a door opened, an object picked up)."""
        before, self.explored_in = self.explored_in, None
        return (before is not None and _pose(before)[:3] == _pose(state)[:3]
                and not _stand_on(_ahead(before)) and _stand_on(_ahead(state)))

    def executed(self, action: int) -> None:
        """The environment executed another action than the one chosen (a stochastic env's
        replacement): the no-op check must be about the executed one."""
        if self.last is not None:
            self.last = (self.last[0], int(action))

    def banned(self, state: dict, n_actions: int, scope: str = "situation") -> list[int]:
        """Actions recorded as no-ops in this situation ("situation"), or anywhere with the same
        carried object and cell ahead ("local")."""
        if scope == "local":
            key, seen = _local(state), self.local_noops
        else:
            key, seen = _situation(state), self.noops
        return [a for a in range(n_actions) if key + (a,) in seen]

    def observe(self, state: dict, reach: str = "mission") -> None:
        """Mark last proposals as reached when the agent stands on them or faces them; a goal on a
        cell one stands on (MultiRoom's goal square) only by standing on it: facing it is not there yet.

        Where the mission acts on objects (pick up, open, put: :func:`acts_on_objects`), the last steps
        at a place act there (drop what is carried, pick up, toggle), so arriving is not doing:
        a goal is reached once the cell it faced has changed (the object picked up, the door opened)
        or by standing on it, and the sub-goal (a cell to stand on) once the agent has stood on it and
        left it. Demonstration windows that end with the pick-up have the agent's own cell as sub-goal
        and the object as goal; dropping either on arrival leaves the model a context it never saw
        (KeyCorridor: in the doorway facing the ball, it planned to walk away instead of picking up).
        reach "arrival": every mission as a go-to mission; "leave": sub-goals as where the mission acts
        on objects, in every mission."""
        goals = set()
        if self.goals is not None:
            goals = {tuple(int(v) for v in g) for g in self.goals if g[0] >= 0}
        pos = tuple(int(v) for v in state["pos"])
        for c, before in list(self.faced.items()):  # goals faced before: has their cell changed?
            if _cell(state["grid"], c) != before:
                self.reached.add(c)
                del self.faced[c]
        for c in [c for c in self.arrived if c != pos]:  # sub-goals stood on and now left
            self.reached.add(c)
            self.arrived.discard(c)
        cells = set(goals)
        acts = reach != "arrival" and acts_on_objects(state.get("mission", ""))
        if self.subgoal is not None and self.subgoal[0] >= 0:
            sub = tuple(int(v) for v in self.subgoal)
            if (acts or reach == "leave") and sub not in goals:
                if sub == pos:
                    self.arrived.add(sub)  # reached when the agent leaves it (above)
            else:
                cells.add(sub)
        if not cells:
            return
        front = _front(state)
        ahead = _ahead(state)
        if front in goals and _stand_on(ahead):
            cells.discard(front)  # a goal square (also when it is the sub-goal too) is reached on it
        if front in goals and ahead and front not in self.reached and acts:
            cells.discard(front)  # reached when the faced cell changes (above), not on sight
            self.faced.setdefault(front, ahead)
        for c in cells:
            if c == pos or c == front:
                self.reached.add(c)


_OBJECT_VERBS = ("pick up", "open", "put ")


def acts_on_objects(mission: str) -> bool:
    """Whether a BabyAI mission asks to act on an object (pick up, open, put next to) rather than only
    to go to it: then facing a goal does not complete it."""
    m = mission.lower()
    return any(v in m for v in _OBJECT_VERBS)


def _stand_on(cell: tuple) -> bool:
    """Whether a grid encoding (type, colour, state) is a cell the agent can stand on."""
    return bool(cell) and (cell[0] in STAND_ON_TYPES or (cell[0] == DOOR_TYPE and cell[2] == DOOR_OPEN))


def _pose(state: dict) -> tuple:
    return (int(state["pos"][0]), int(state["pos"][1]), int(state["direction"]), int(state.get("carrying", 0)))


def _place(state: dict) -> tuple:
    """Cell, carried object and grid: everything but the direction (which the grid also holds at
    the agent's cell)."""
    x, y = int(state["pos"][0]), int(state["pos"][1])
    grid = np.array(state["grid"])
    grid[x, y] = 0
    return (x, y, int(state.get("carrying", 0)), grid.tobytes())


def _front(state: dict) -> tuple:
    """(x, y) of the cell the agent faces."""
    return tuple(int(v) for v in np.asarray(state["pos"]) + DIR_VEC[int(state["direction"])])


def _ahead(state: dict) -> tuple:
    """The grid encoding of the cell the agent faces; () off the grid."""
    return _cell(state["grid"], _front(state))


def _cell(grid: np.ndarray, xy: tuple) -> tuple:
    """The grid encoding (type, colour, state) of cell xy; () off the grid."""
    x, y = xy
    return tuple(int(v) for v in grid[x, y]) if 0 <= x < grid.shape[0] and 0 <= y < grid.shape[1] else ()


def _situation(state: dict) -> tuple:
    """Pose, carried object and the contents of the cell ahead: what decides whether an action acts
    (forward into a door that was opened since is a new situation)."""
    return _pose(state) + _ahead(state)


def _local(state: dict) -> tuple:
    """Carried object and the contents of the cell ahead, wherever the agent stands."""
    return (int(state.get("carrying", 0)),) + _ahead(state)


def same_state(a: dict, b: dict) -> bool:
    """Two ``extract_state`` dicts with the same pose, carried object and grid (an action did nothing)."""
    return _pose(a) == _pose(b) and np.array_equal(a["grid"], b["grid"])


def drop_reached(goals: np.ndarray, subgoal: np.ndarray, reached: set, max_goals: int):
    """Remove reached cells from proposals (B-free, one env): goals (K, 2) -> (max_goals, 2), subgoal (2,)."""
    kept = [g for g in np.asarray(goals).reshape(-1, 2) if g[0] >= 0 and (int(g[0]), int(g[1])) not in reached]
    # de-duplicate, keep the proposal order
    uniq, seen = [], set()
    for g in kept:
        t = (int(g[0]), int(g[1]))
        if t not in seen:
            seen.add(t)
            uniq.append(t)
    out = np.full((max_goals, 2), -1, dtype=np.int64)
    if uniq:
        out[: min(len(uniq), max_goals)] = np.array(uniq[:max_goals], dtype=np.int64)
    sg = np.asarray(subgoal, dtype=np.int64).reshape(2).copy()
    if sg[0] >= 0 and (int(sg[0]), int(sg[1])) in reached:
        sg[:] = -1
    return out, sg


def commit_nearest(goals: np.ndarray, pos, committed: tuple | None):
    """Goals (G, 2), -1 padded, reordered so slot 0 holds the committed goal while it is still proposed,
    else the one nearest to pos (Manhattan), which becomes the committed goal. -> (goals, committed)."""
    valid = [(int(g[0]), int(g[1])) for g in np.asarray(goals).reshape(-1, 2) if g[0] >= 0]
    out = np.full_like(np.asarray(goals, dtype=np.int64).reshape(-1, 2), -1)
    if not valid:
        return out, None
    if committed not in valid:
        px, py = int(pos[0]), int(pos[1])
        committed = min(valid, key=lambda g: abs(g[0] - px) + abs(g[1] - py))  # ties: proposal order
    ordered = [committed] + [g for g in valid if g != committed]
    out[: len(ordered)] = np.array(ordered, dtype=np.int64)
    return out, committed


def nearest_goal(goals: np.ndarray, pos, max_goals: int) -> np.ndarray:
    """The oracle's nearest remaining goal (Manhattan) in slot 0 of a (max_goals, 2) -1 padded array."""
    out = np.full((max_goals, 2), -1, dtype=np.int64)
    goals = np.asarray(goals, dtype=np.int64).reshape(-1, 2)
    goals = goals[goals[:, 0] >= 0]
    if len(goals):
        d = np.abs(goals - np.asarray(pos, dtype=np.int64)[None]).sum(1)  # (G,)
        out[0] = goals[int(np.argmin(d))]
    return out


@dataclass
class Plan:
    """Plans of N envs: the best chain of each."""

    actions: torch.Tensor  # (N, T) long
    pos: torch.Tensor  # (N, T, 2) long, step 0 = current position
    direction: torch.Tensor  # (N, T) long
    energy: torch.Tensor  # (N,) energy of the kept plan
    energy_trace: torch.Tensor  # (N, S, K + 1) kept energy of every chain after init and each iteration
    goals: torch.Tensor  # (N, G, 2) goal tokens used
    subgoal: torch.Tensor  # (N, 2)
    length: torch.Tensor  # (N,) planned steps (the valid prefix of actions)


def _current_state(mask: torch.Tensor) -> torch.Tensor:
    """(B, T) bool, True at step 0: the observed current state stays visible when its action is masked."""
    keep = torch.zeros_like(mask)
    keep[:, 0] = True
    return keep


class GibbsPlanner:
    """Algorithm 2 batched over environments and chains; see the module docstring.

    model: an ``EnergyTransformer`` (forward, action_log_prob, energy, encode_context, config).
    goal_augmentation: plug-in with ``propose(context, k) -> (goals (B, K, 2), subgoal (B, 2))``,
    needed for goal_source "augmentation". lambda1: entropy weight of the energy (the entropy
    plug-in's buffer; a float or a module with a ``lambda1`` buffer, read at every replan).
    use_subgoal: False for a model trained without the sub-goal token (``use_subgoal: false``): the
    augmentation's sub-goal proposal is dropped, so the model sees "no sub-goal" as in training.
    """

    # Score only the chains whose proposal changed something (the others keep their energy). The
    # plans are the same either way; False scores every chain, as tests and benchmarks compare.
    skip_unchanged = True

    def __init__(self, model, config: PlannerConfig | dict | None = None, goal_augmentation=None,
                 goal_source: str | None = None, lambda1=0.0, tokenizer=None, use_subgoal: bool = True):
        if isinstance(config, dict) or config is None:
            config = PlannerConfig.from_dict(config)
        if goal_source is not None and goal_source != config.goal_source:
            config = PlannerConfig(**{**config.__dict__, "goal_source": goal_source})
        self.config = config
        self.model = model
        self.goal_augmentation = goal_augmentation
        self._lambda1 = lambda1
        self.use_subgoal = bool(use_subgoal)
        if tokenizer is None:
            from adaptformer.data.tokenizer import MissionTokenizer

            tokenizer = MissionTokenizer()
        self.tokenizer = tokenizer
        mcfg = model.config
        if config.horizon > mcfg.horizon:
            raise ValueError(f"planner horizon {config.horizon} exceeds the model's trained horizon {mcfg.horizon}")
        if config.goal_source == "augmentation" and goal_augmentation is None and getattr(
                mcfg, "use_goal_conditioning", True):
            raise ValueError("goal_source 'augmentation' needs the goal_augmentation plug-in")
        self.max_goals = int(getattr(mcfg, "max_goals", 4))
        self._ban = None  # avoid_noops: (B, A) step-0 actions excluded in the current replan
        self._cache_static = False  # during plan(): encode the map and mission once per replan
        self._static = None  # model.encode_static of the current replan's chain rows (see _chunked)
        self.stats = {"plan_s": 0.0, "forward_s": 0.0, "energy_s": 0.0, "context_s": 0.0,
                      "n_plans": 0, "n_forward_rows": 0, "n_energy_rows": 0, "n_energy_skipped": 0}
        self._mission_cache: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    # ------------------------------------------------------------------ public API
    @property
    def goal_source(self) -> str:
        return self.config.goal_source

    @property
    def lambda1(self) -> float:
        lam = self._lambda1
        if hasattr(lam, "lambda1"):
            lam = lam.lambda1
        return float(lam)

    def new_episode(self, key: int) -> EpisodeMemory:
        """Fresh bookkeeping for one episode; key picks its random streams (e.g. seed * 1000 + start)."""
        return EpisodeMemory(key=int(key))

    @torch.no_grad()
    def act(self, states: list[dict], memories: list[EpisodeMemory], oracle_goals=None) -> np.ndarray:
        """One action per env (N,) int64. Replans, in one batched call, the envs whose queue is empty.

        states: ``extract_state`` dicts; oracle_goals: list of (G, 2) arrays, only for goal_source
        "oracle" (never read otherwise).
        """
        cfg = self.config
        track = cfg.tracks_noops
        explore = {}  # env index -> action drawn uniformly from those not seen to fail here
        for i, (st, mem) in enumerate(zip(states, memories)):
            mem.observe(st, cfg.reach)
            if cfg.turn_loops:
                mem.note_loop(mem.last, st, cfg.loop_scope)
            if track and mem.note_noop(st):
                mem.queue = []  # an open-loop plan that already failed a step: replan
            if (cfg.enter_cleared and mem.cleared(st)
                    and FORWARD not in mem.banned(st, N_ACTIONS, cfg.noop_scope)):
                explore[i] = FORWARD  # exploration cleared the way ahead: go through
                mem.queue, mem.prev_plan = [], None
            elif cfg.explore_noops and mem.banned(st, N_ACTIONS):
                self._explore(i, st, mem, explore)
        need = [i for i, m in enumerate(memories) if not m.queue and i not in explore]
        if need:
            plan = self.plan([states[i] for i in need], [memories[i] for i in need],
                             None if oracle_goals is None else [oracle_goals[i] for i in need])
            acts = plan.actions.cpu().numpy()  # (n, T)
            lengths = plan.length.cpu().numpy()  # (n,)
            for j, i in enumerate(need):
                n_exec = 1 if self.config.execute == "first" else max(1, int(lengths[j]))
                memories[i].queue = [int(a) for a in acts[j, :n_exec]]
                if (cfg.explore_noops and cfg.noop_scope == "local"
                        and memories[i].queue[0] in memories[i].banned(states[i], N_ACTIONS, "local")):
                    self._explore(i, states[i], memories[i], explore)  # the plan repeats a known no-op
        out = np.empty(len(memories), dtype=np.int64)
        for i, m in enumerate(memories):
            out[i] = explore[i] if i in explore else m.queue.pop(0)
            m.steps += 1
            if track:
                m.last = (states[i], int(out[i]))
                if cfg.explore_noops:
                    m.tried.add(_situation(states[i]) + (int(out[i]),))
        return out

    def _explore(self, i: int, state: dict, mem: EpisodeMemory, explore: dict) -> None:
        """explore_noops: set explore[i] to a uniform draw from the actions not recorded as no-ops
        (noop_scope), those not yet executed in this situation first (with turns_last, the other
        non-turn actions before the turns); nothing if none is left."""
        cfg = self.config
        banned = mem.banned(state, N_ACTIONS, cfg.noop_scope)  # "local" holds every "situation" no-op
        allowed = [a for a in range(N_ACTIONS) if a not in banned]
        key = _situation(state)
        untried = [a for a in allowed if key + (a,) not in mem.tried]
        if cfg.turns_last:
            untried = [a for a in untried if a not in TURN_ACTIONS] or untried
        allowed = untried or allowed  # each action once before any is repeated
        if not allowed:
            return
        if cfg.enter_cleared and FORWARD in untried and _stand_on(_ahead(state)):
            explore[i] = FORWARD  # the cell ahead can be entered and never was from here
        else:
            u = float(hash_uniform(cfg.seed, mem.key, mem.steps, _P_EXPLORE))
            explore[i] = allowed[min(int(u * len(allowed)), len(allowed) - 1)]
        if cfg.enter_cleared:
            mem.explored_in = state
        mem.queue, mem.prev_plan = [], None  # the plan is not followed: no warm start from it

    @torch.no_grad()
    def plan(self, states: list[dict], memories: list[EpisodeMemory], oracle_goals=None) -> Plan:
        """Plan a window for each of N envs (one replan each); advances each memory's replan counter."""
        self._cache_static = True
        try:
            return self._plan(states, memories, oracle_goals)
        finally:
            self._cache_static, self._static = False, None

    def _plan(self, states, memories, oracle_goals) -> Plan:
        t_start = self._now()
        cfg, T, S = self.config, self.config.horizon, self.config.n_samples
        N = len(states)
        dev = self._device()
        base = self._base_batch(states, dev)  # N rows
        goals, subgoal = self._goal_tokens(base, states, memories, oracle_goals, dev)  # (N, G, 2), (N, 2)
        base["goals"], base["subgoal"] = goals, subgoal
        for i, m in enumerate(memories):
            m.goals, m.subgoal = goals[i].cpu().numpy(), subgoal[i].cpu().numpy()

        # chain rows: b = n * S + s
        batch = {k: v.repeat_interleave(S, 0) for k, v in base.items()}
        B = N * S
        keys = torch.tensor([[cfg.seed, m.key, m.replans] for m in memories], dtype=torch.long, device=dev)
        keys = keys.repeat_interleave(S, 0)  # (B, 3)
        chain = torch.arange(S, device=dev).repeat(N)  # (B,) sample index s of each row
        for m in memories:
            m.replans += 1
        # the map and the mission are the same in every pass of this replan: encode them once (each
        # row's encoding does not depend on the rows beside it, so chunks and subsets slice it)
        self._static = (self.model.encode_static(batch) if self._cache_static and hasattr(self.model, "encode_static")
                        else None)

        self._ban = None
        if cfg.tracks_noops:
            ban = torch.zeros(N, N_ACTIONS, dtype=torch.bool, device=dev)
            # with explore_noops a known no-op is left in the plan: act() explores where it comes first
            scope = "situation" if cfg.explore_noops else cfg.noop_scope
            for i, (st, m) in enumerate(zip(states, memories)):
                ban[i, m.banned(st, N_ACTIONS, scope)] = True
            ban[ban.all(1)] = False  # every action failed here: nothing left to exclude
            self._ban = ban.repeat_interleave(S, 0) if bool(ban.any()) else None  # (B, A)

        lam = self.lambda1
        # initial proposal tau^0 = (s_0, [M], ..., [M]): every action masked, the current state visible
        all_mask = torch.ones(B, T, dtype=torch.bool, device=dev)  # (B, T)
        out = self._propose(batch, all_mask, keys, chain, 0)
        if cfg.plan_length == "model":
            self._size_plans(batch, out)
        if cfg.warm_start and cfg.execute == "first":
            self._warm_start(batch, states, memories, S)
        energy = self._energy(batch, lam)  # (B,)
        trace = [energy]
        for it in range(1, cfg.iterations + 1):
            mask = self._random_mask(keys, chain, it, B, T, dev, batch["valid"]) & batch["valid"]  # (B, T)
            prop = dict(batch)
            prop["actions"], prop["pos"], prop["direction"] = (
                batch["actions"].clone(), batch["pos"].clone(), batch["direction"].clone())
            self._propose(prop, mask, keys, chain, it)
            # a chain whose proposal resampled exactly what it had keeps its energy: scoring the
            # same trajectory again would give the same number, and an equal energy never replaces
            changed = ((prop["actions"] != batch["actions"]).any(1) | (prop["direction"] != batch["direction"]).any(1)
                       | (prop["pos"] != batch["pos"]).flatten(1).any(1))  # (B,)
            if bool(changed.all()) or not self.skip_unchanged:
                e_new = self._energy(prop, lam)  # (B,)
            else:
                rows = changed.nonzero()[:, 0]
                e_new = energy.clone()
                if rows.numel():
                    e_new[rows] = self._energy(prop, lam, rows)
                self.stats["n_energy_skipped"] += B - int(rows.numel())
            better = e_new < energy  # (B,) keep the lower-energy trajectory
            for k in ("actions", "pos", "direction"):
                sel = better.view(B, *([1] * (batch[k].dim() - 1)))
                batch[k] = torch.where(sel, prop[k], batch[k])
            energy = torch.where(better, e_new, energy)
            trace.append(energy)

        e = energy.view(N, S)  # (N, S)
        best = e.argmin(1)  # (N,) lowest index wins ties: deterministic
        rows = torch.arange(N, device=dev) * S + best  # (N,)
        plan = Plan(
            actions=batch["actions"][rows], pos=batch["pos"][rows], direction=batch["direction"][rows],
            energy=energy[rows], energy_trace=torch.stack(trace, 1).view(N, S, -1),
            goals=goals, subgoal=subgoal, length=batch["valid"][rows].sum(1),
        )
        for i, m in enumerate(memories):
            m.last_energy = float(plan.energy[i])
        if cfg.warm_start:
            acts, pos, dirs, lens = (plan.actions.cpu().numpy(), plan.pos.cpu().numpy(),
                                     plan.direction.cpu().numpy(), plan.length.cpu().numpy())
            for i, m in enumerate(memories):
                m.prev_plan = (acts[i], pos[i], dirs[i], int(lens[i]))
        self.stats["plan_s"] += self._now() - t_start
        self.stats["n_plans"] += N
        return plan

    # ------------------------------------------------------------------ internals
    def _device(self):
        try:
            return next(self.model.parameters()).device
        except (StopIteration, AttributeError):
            return torch.device("cpu")

    def _now(self) -> float:
        if self.config.timing and torch.cuda.is_available():
            torch.cuda.synchronize()
        return time.perf_counter()

    def _mission_tokens(self, mission: str):
        if mission not in self._mission_cache:
            mcfg = self.model.config
            L, C = int(mcfg.max_mission_len), int(mcfg.max_clauses)
            self._mission_cache[mission] = (
                np.asarray(self.tokenizer.encode(mission, L), dtype=np.int64),  # (L,)
                np.asarray(self.tokenizer.encode_clauses(mission, C, L), dtype=np.int64),  # (C, L)
            )
        return self._mission_cache[mission]

    def _base_batch(self, states: list[dict], dev) -> dict:
        """One window per env (N rows); steps >= 1 hold step 0's pose until sampled."""
        T = self.config.horizon
        N = len(states)
        grid = torch.as_tensor(np.stack([s["grid"] for s in states]), dtype=torch.long, device=dev)  # (N, W, H, 3)
        pos0 = torch.as_tensor(np.stack([np.asarray(s["pos"]) for s in states]), dtype=torch.long, device=dev)  # (N, 2)
        dir0 = torch.tensor([int(s["direction"]) for s in states], dtype=torch.long, device=dev)  # (N,)
        carry0 = torch.tensor([int(s.get("carrying", 0)) for s in states], dtype=torch.long, device=dev)  # (N,)
        toks = [self._mission_tokens(s["mission"]) for s in states]
        r0 = self.config.target_return if self.config.target_return is not None else 2.0 - T
        rtg = (r0 + torch.arange(T, device=dev, dtype=torch.float32)).clamp(max=1.0)  # (T,)
        return {
            "grid": grid,
            "pos": pos0[:, None].expand(N, T, 2).clone(),  # (N, T, 2)
            "direction": dir0[:, None].expand(N, T).clone(),  # (N, T)
            "carrying": carry0[:, None].expand(N, T).clone(),  # (N, T) copied from step 0
            "actions": torch.zeros(N, T, dtype=torch.long, device=dev),  # (N, T) overwritten by sampling
            "rtg": rtg[None].expand(N, T).clone(),  # (N, T)
            "valid": torch.ones(N, T, dtype=torch.bool, device=dev),  # (N, T)
            "mission": torch.as_tensor(np.stack([t[0] for t in toks]), device=dev),  # (N, L)
            "mission_clauses": torch.as_tensor(np.stack([t[1] for t in toks]), device=dev),  # (N, C, L)
        }

    def _warm_start(self, batch: dict, states, memories, S: int) -> None:
        """Chain 0 of env n <- its previous plan shifted by one step, where the agent stands where that
        plan's step 1 predicted; the last step keeps the fresh proposal. Other chains stay fresh."""
        T = self.config.horizon
        for n, (st, m) in enumerate(zip(states, memories)):
            if m.prev_plan is None:
                continue
            acts, pos, dirs, length = m.prev_plan
            if length < 2 or tuple(int(v) for v in pos[1]) != tuple(int(v) for v in st["pos"]) \
                    or int(dirs[1]) != int(st["direction"]):
                continue
            b = n * S
            ban = getattr(self, "_ban", None)
            if ban is not None and bool(ban[b, int(acts[1])]):
                continue  # the shifted plan would start with an action seen to fail here
            batch["actions"][b, : T - 1] = torch.as_tensor(acts[1:], device=batch["actions"].device)
            batch["pos"][b, 1 : T - 1] = torch.as_tensor(pos[2:], device=batch["pos"].device)
            batch["direction"][b, 1 : T - 1] = torch.as_tensor(dirs[2:], device=batch["direction"].device)

    def _size_plans(self, batch: dict, out) -> None:
        """Set each chain's plan length and return-to-go from the steps-to-go predicted at s_0.

        Demonstration windows stop where the mission is completed (padding after it) and their
        return-to-go counts down to +1 there; a plan of the predicted length is in that distribution.
        """
        T = self.config.horizon
        k = out.togo_logits[:, 0].argmax(-1)  # (B,) steps after this one until the mission ends
        steps = torch.arange(T, device=k.device)
        batch["valid"] = steps[None] <= k[:, None]  # (B, T): L = k + 1 steps, at most T
        batch["rtg"] = (1 - k[:, None] + steps[None]).clamp(max=1).float()  # (B, T) R_t = 1 - (k - t)

    def _goal_tokens(self, base, states, memories, oracle_goals, dev):
        G, N = self.max_goals, len(states)
        goals = np.full((N, G, 2), -1, dtype=np.int64)
        subgoal = np.full((N, 2), -1, dtype=np.int64)
        src = self.config.goal_source
        if src == "augmentation" and self.goal_augmentation is not None:
            t0 = self._now()
            ctx_batch = dict(base, goals=torch.full((N, G, 2), -1, dtype=torch.long, device=dev),
                             subgoal=torch.full((N, 2), -1, dtype=torch.long, device=dev))
            context = self.model.encode_context(ctx_batch)
            prop_goals, prop_sub = self.goal_augmentation.propose(context, self.config.n_goals)  # (N, K, 2), (N, 2)
            prop_goals, prop_sub = prop_goals.cpu().numpy(), prop_sub.cpu().numpy()
            if not self.use_subgoal:  # the model was trained with the sub-goal token hidden
                prop_sub = np.full_like(prop_sub, -1)
            for i, m in enumerate(memories):
                # a proposal the agent is on / facing right now counts as reached before conditioning
                m.goals, m.subgoal = prop_goals[i], prop_sub[i]
                m.observe(states[i], self.config.reach)
                goals[i], subgoal[i] = drop_reached(prop_goals[i], prop_sub[i], m.reached, G)
                if self.config.goal_order == "nearest":
                    goals[i], m.committed = commit_nearest(goals[i], states[i]["pos"], m.committed)
            self.stats["context_s"] += self._now() - t0
        elif src == "oracle":
            if oracle_goals is None:
                raise ValueError("goal_source 'oracle' needs oracle_goals (remaining_goals of each env)")
            for i, st in enumerate(states):
                goals[i] = nearest_goal(oracle_goals[i], st["pos"], G)
        return torch.as_tensor(goals, device=dev), torch.as_tensor(subgoal, device=dev)

    def _random_mask(self, keys, chain, it, B, T, dev, valid=None) -> torch.Tensor:
        """n_mask distinct random steps per chain -> (B, T) bool."""
        k = min(self.config.n_mask, T)
        lane = torch.arange(T, device=dev)
        u = hash_uniform(keys[:, :1], keys[:, 1:2], keys[:, 2:3], chain[:, None], it, _P_MASK, lane[None])  # (B, T)
        if valid is not None:
            u = u + valid.to(u.dtype)  # planned steps first: a short plan is not refined at its padding
        idx = u.topk(k, dim=1).indices  # (B, k)
        return F.one_hot(idx, T).sum(1).bool()  # (B, T)

    def _gumbel_pick(self, logits, keys, chain, it, purpose):
        """Sample (or argmax) over the last dim of logits (B, T, D) -> (B, T) long."""
        cfg = self.config
        if cfg.argmax:
            return logits.argmax(-1)
        B, T, D = logits.shape
        lane = torch.arange(T * D, device=logits.device).view(1, T, D)
        u = hash_uniform(keys[:, 0, None, None], keys[:, 1, None, None], keys[:, 2, None, None],
                         chain[:, None, None], it, purpose, lane)  # (B, T, D)
        g = -torch.log(-torch.log(u))  # Gumbel(0, 1)
        return (logits.double() / cfg.temperature + g).argmax(-1)

    def _propose(self, batch, mask, keys, chain, it) -> None:
        """One forward pass with `mask` steps masked; writes sampled actions/states at masked steps in place."""
        t0 = self._now()
        out = self._chunked(lambda b, m, st: self.model(b, m, state_visible=_current_state(m), static=st),
                            batch, mask, 1)
        self.stats["forward_s"] += self._now() - t0
        self.stats["n_forward_rows"] += mask.shape[0]
        z = out.action_mean  # (B, T, 6)
        logvar = getattr(out, "action_logvar", None)
        if logvar is not None and not self.config.argmax:
            # Gaussian policy over logits: z ~ N(mu, sigma^2), then a ~ softmax(z) (model.sample_actions)
            B, T, D = z.shape
            lane = torch.arange(T * D, device=z.device).view(1, T, D)
            k0, k1, k2 = keys[:, 0, None, None], keys[:, 1, None, None], keys[:, 2, None, None]
            u1 = hash_uniform(k0, k1, k2, chain[:, None, None], it, _P_EPS1, lane)
            u2 = hash_uniform(k0, k1, k2, chain[:, None, None], it, _P_EPS2, lane)
            eps = torch.sqrt(-2.0 * torch.log(u1)) * torch.cos(2 * np.pi * u2)  # (B, T, 6) N(0, 1), Box-Muller
            z = z.double() + (0.5 * logvar.double()).exp() * eps
        z = z[..., :N_ACTIONS]
        if self._ban is not None:  # avoid_noops: step 0 never proposes an action seen to fail here
            z = z.clone()
            z[:, 0] = z[:, 0].masked_fill(self._ban, float("-inf"))
        a = self._gumbel_pick(z, keys, chain, it, _P_ACT)  # (B, T)
        x = self._gumbel_pick(out.x_logits, keys, chain, it, _P_X)  # (B, T)
        y = self._gumbel_pick(out.y_logits, keys, chain, it, _P_Y)  # (B, T)
        d = self._gumbel_pick(out.dir_logits, keys, chain, it, _P_DIR)  # (B, T)
        state_mask = mask.clone()
        state_mask[:, 0] = False  # step 0 is the observed current state: never overwritten
        batch["actions"] = torch.where(mask, a, batch["actions"])
        batch["pos"] = torch.where(state_mask[..., None], torch.stack([x, y], -1), batch["pos"])
        batch["direction"] = torch.where(state_mask, d, batch["direction"])
        return out

    def _chunked(self, fn, batch, mask, rows_per_item, rows=None):
        """fn(rows, mask, static) over row chunks of at most max_rows sequences; outputs concatenated
        along dim 0. ``rows``: only these rows of the batch (an index tensor). ``static`` is the chunk's
        slice of this replan's ``model.encode_static`` (None outside ``plan()``: fn encodes)."""
        B = batch["valid"].shape[0]
        static = self._static
        if rows is not None:
            batch = take_rows(batch, B, rows)
            mask = None if mask is None else mask[rows]
            static = None if static is None else tuple(t[rows] for t in static)
            B = int(rows.numel())
        step = B if not self.config.max_rows else max(1, self.config.max_rows // rows_per_item)
        outs = []
        for i in range(0, B, step):
            whole = i == 0 and step >= B
            part = batch if whole else take_rows(batch, B, slice(i, i + step))
            st = static if static is None or whole else tuple(t[i:i + step] for t in static)
            outs.append(fn(part, mask if mask is None or whole else mask[i:i + step], st))
        if len(outs) == 1:
            return outs[0]
        if torch.is_tensor(outs[0]):
            return torch.cat(outs, 0)
        first = outs[0]
        return type(first)(**{f.name: None if getattr(first, f.name) is None
                              else torch.cat([getattr(o, f.name) for o in outs], 0) for f in fields(first)})

    def _energy(self, batch, lam, rows=None) -> torch.Tensor:
        """Energy of each chain (B,), or of the chains ``rows`` only (len(rows),)."""
        t0 = self._now()
        T = batch["valid"].shape[1]
        measure = getattr(self._lambda1, "measure", "gaussian")  # the entropy plug-in's, when it is one
        e = self._chunked(lambda b, _, st: self.model.energy(b, lam, measure, static=st), batch, None, T, rows)
        self.stats["energy_s"] += self._now() - t0
        valid = batch["valid"] if rows is None else batch["valid"][rows]
        self.stats["n_energy_rows"] += int(valid.sum())  # model.energy runs one copy per planned step
        return e.double()
