"""Level classes of the suite: BabyAI/MiniGrid layouts with goal counts, door and blocker options.

Every class here mixes in :class:`SuiteLevelMixin`, which

* silences level generation ("Sampling rejected: ..." is printed by BabyAI's rejection sampling),
* supports ``reset(seed=s, options={"start_index": k})``: the same map with the k-th start pose
  (k = 0 is the level's own start; see :func:`sample_start`),
* records ``mission_done`` (True once the mission was completed with positive reward).
"""

from __future__ import annotations

import contextlib
import io

import numpy as np
from minigrid.envs.babyai.core.roomgrid_level import RejectSampling, RoomGridLevel
from minigrid.envs.babyai.core.verifier import AndInstr, BeforeInstr, GoToInstr, ObjDesc
from minigrid.envs.babyai.goto import GoToSeq
from minigrid.envs.babyai.other import KeyCorridor
from minigrid.envs.multiroom import MultiRoomEnv

OBJ_KINDS = ("ball", "box", "key")


def sample_start(env, seed: int | None, start_index: int):
    """Deterministic start pose ``((x, y), dir)`` for ``(seed, start_index)``, ``start_index >= 1``.

    Candidates are empty floor cells (no object, not the level's own start) reachable from the
    level's start through empty cells and unlocked doors (open or closed), so the same mission
    stays solvable. Returns None when no candidate exists.
    """
    u = env.unwrapped
    start = (int(u.agent_pos[0]), int(u.agent_pos[1]))
    seen = {start}
    stack = [start]
    free = []
    while stack:
        x, y = stack.pop()
        for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            n = (x + dx, y + dy)
            if n in seen or not (0 <= n[0] < u.width and 0 <= n[1] < u.height):
                continue
            c = u.grid.get(*n)
            if c is None:
                seen.add(n)
                stack.append(n)
                free.append(n)
            elif c.type == "door" and not c.is_locked:
                seen.add(n)
                stack.append(n)
    if not free:
        return None
    free.sort()
    rng = np.random.default_rng([0 if seed is None else int(seed), int(start_index)])
    pos = free[int(rng.integers(len(free)))]
    return pos, int(rng.integers(4))


class SuiteLevelMixin:
    """Quiet generation, start-pose option and a ``mission_done`` flag (see module doc)."""

    mission_done: bool = False

    def reset(self, *, seed=None, options=None):
        with contextlib.redirect_stdout(io.StringIO()):
            obs, info = super().reset(seed=seed, options=options)
        self.mission_done = False
        self.start_index = 0
        k = int((options or {}).get("start_index", 0))
        if k < 0:
            raise ValueError(f"start_index must be >= 0, got {k}")
        if k > 0:
            pose = sample_start(self, seed, k)
            if pose is not None:
                self.agent_pos = np.array(pose[0])
                self.agent_dir = pose[1]
                self.start_index = k
                if hasattr(self, "instrs"):
                    self.instrs.reset_verifier(self)
                obs = self.gen_obs()
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        if terminated and reward > 0:
            self.mission_done = True
        return obs, reward, terminated, truncated, info


def compose_goto(descs):
    """An instruction visiting all descriptions: 1 -> GoTo, 2 -> And, 3 -> Before(And, GoTo),
    4 -> Before(And, And). (BabyAI cannot nest And-instructions.)"""
    gos = [GoToInstr(d) for d in descs]
    if len(gos) == 1:
        return gos[0]
    if len(gos) == 2:
        return AndInstr(gos[0], gos[1])
    if len(gos) == 3:
        return BeforeInstr(AndInstr(gos[0], gos[1]), gos[2])
    if len(gos) == 4:
        return BeforeInstr(AndInstr(gos[0], gos[1]), AndInstr(gos[2], gos[3]))
    raise ValueError(f"num_goals must be in 1..4, got {len(gos)}")


class _GoalMixin:
    """Goal selection and blocker placement shared by the GoTo families."""

    def _pick_goals(self, objs):
        if self.num_goals == 1:
            return [self._rand_elem(objs)]
        goals = []
        for _ in range(self.num_goals):
            cands = [o for o in objs if all((o.type, o.color) != (g.type, g.color) for g in goals)]
            if not cands:
                raise RejectSampling("not enough distinct objects for the goals")
            goals.append(self._rand_elem(cands))
        return goals

    def _place_blockers(self):
        """Put ``self.blockers`` objects on the shortest path so that, without moving them, the
        plan gets longer or infeasible. Cells in front of doors come first, then the cell next to
        the goal, then the rest of the path."""
        from adaptformer.envs.search import agent_path, plan_env

        self.blocker_positions = []
        goal_descs = {(g.type, g.color) for g in self.goal_objs}
        for _ in range(self.blockers):
            base = plan_env(self, movable=False, max_expansions=50_000)
            if base is None:
                raise RejectSampling("no path before placing a blocker")
            cells, _front = agent_path(self, base)
            path = [c for c in cells[1:] if self.grid.get(*c) is None]
            near_door = [
                c
                for c in path
                if any(
                    (n := self.grid.get(c[0] + dx, c[1] + dy)) is not None and n.type == "door"
                    for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1))
                )
            ]
            order = near_door + [c for c in path[-1:] if c not in near_door]
            order += [c for c in path if c not in order]
            kinds = [(t, c) for t in OBJ_KINDS for c in ("red", "green", "blue", "purple", "yellow", "grey")]
            kinds = [k for k in kinds if k not in goal_descs]
            kind = self._rand_elem(kinds)
            from minigrid.core.world_object import Ball, Box, Key

            cls = {"ball": Ball, "box": Box, "key": Key}[kind[0]]
            placed = False
            for cell in order:
                obj = cls(kind[1])
                self.grid.set(*cell, obj)
                obj.init_pos = cell
                obj.cur_pos = cell
                new = plan_env(self, movable=False, max_expansions=50_000)
                if new is None or len(new) > len(base):
                    self.blocker_positions.append(cell)
                    placed = True
                    break
                self.grid.set(*cell, None)
            if not placed:
                raise RejectSampling("no cell on the shortest path blocks it")


class GoToLocalLevel(SuiteLevelMixin, _GoalMixin, RoomGridLevel):
    """BabyAI GoToLocal (one room, ``num_dists`` objects) with ``num_goals`` targets among them.

    With ``num_goals=1`` and no blockers the maps and missions are those of BabyAI
    ``GoToLocalS{room_size}N{num_dists}`` for the same seed.
    """

    def __init__(self, room_size=8, num_dists=7, num_goals=1, blockers=0, **kwargs):
        self.num_dists = num_dists
        self.num_goals = int(num_goals)
        self.blockers = int(blockers)
        if not 1 <= self.num_goals <= 4:
            raise ValueError(f"num_goals must be in 1..4, got {num_goals}")
        super().__init__(num_rows=1, num_cols=1, room_size=room_size, **kwargs)

    def gen_mission(self):
        self.place_agent()
        objs = self.add_distractors(num_distractors=self.num_dists, all_unique=False)
        self.check_objs_reachable()
        self.goal_objs = self._pick_goals(objs)
        self.instrs = compose_goto([ObjDesc(o.type, o.color) for o in self.goal_objs])
        self.instrs.reset_verifier(self)
        self.blocker_positions = []
        if self.blockers:
            self._place_blockers()


class GoToObjMazeLevel(SuiteLevelMixin, _GoalMixin, RoomGridLevel):
    """BabyAI GoToObjMaze (3x3 rooms of ``room_size``) with ``num_goals`` targets, optional open
    doors and ``blockers`` objects placed on the shortest path (in front of a door or next to
    the goal).

    ``num_dists`` defaults to ``num_goals`` (BabyAI GoToObjMazeS4 has one object, the target);
    with ``num_goals=1``, ``blockers=0`` the maps are those of BabyAI ``GoToObjMazeS4`` (with the
    doors opened when ``doors_open``).
    """

    def __init__(
        self,
        room_size=4,
        num_rows=3,
        num_cols=3,
        num_dists=None,
        num_goals=1,
        doors_open=False,
        blockers=0,
        **kwargs,
    ):
        self.num_goals = int(num_goals)
        if not 1 <= self.num_goals <= 4:
            raise ValueError(f"num_goals must be in 1..4, got {num_goals}")
        self.num_dists = self.num_goals if num_dists is None else int(num_dists)
        self.doors_open = doors_open
        self.blockers = int(blockers)
        super().__init__(num_rows=num_rows, num_cols=num_cols, room_size=room_size, **kwargs)

    def gen_mission(self):
        self.place_agent()
        self.connect_all()
        objs = self.add_distractors(num_distractors=self.num_dists, all_unique=self.num_goals > 1)
        self.check_objs_reachable()
        self.goal_objs = self._pick_goals(objs)
        self.instrs = compose_goto([ObjDesc(o.type, o.color) for o in self.goal_objs])
        if self.doors_open:
            self.open_all_doors()
        self.instrs.reset_verifier(self)
        self.blocker_positions = []
        if self.blockers:
            self._place_blockers()


class GoToSeqLevel(SuiteLevelMixin, GoToSeq):
    """BabyAI GoToSeq (unchanged generation)."""


class KeyCorridorLevel(SuiteLevelMixin, KeyCorridor):
    """BabyAI KeyCorridor (unchanged generation)."""


class MultiRoomLevel(SuiteLevelMixin, MultiRoomEnv):
    """MiniGrid MultiRoom (unchanged generation)."""
