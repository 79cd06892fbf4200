"""Optimal-length planning over the full MiniGrid state (numpy/pure Python, no torch).

The planner is an A* search (with an admissible Manhattan heuristic, so the first plan found is
a shortest one) over states ``(x, y, dir, carried object, object positions, door states,
mission progress)``. It models MiniGrid's dynamics for the six model actions:

* ``forward`` enters empty cells, open doors and goal squares;
* ``toggle`` opens closed doors, and locked doors when the matching key is carried (closing a
  door and toggling boxes, which destroys them, are never planned);
* ``pickup``/``drop`` move objects (keys, balls, boxes), so blockers can be carried away or
  dropped off the path; objects that are mission targets are never moved unless the mission
  asks to pick them up.

Missions are flattened into *stages* executed in order (``BeforeInstr``/``AfterInstr``); each
stage is a set of clauses completed in any order (``AndInstr``). A clause is one of
``("goto", cells)`` (face any of the cells), ``("reach", cells)`` (stand on a cell, MiniGrid goal
squares), ``("pickup", object ids)`` or ``("open", door ids)``.
"""

from __future__ import annotations

import heapq
import itertools
from dataclasses import dataclass

from minigrid.core.constants import DIR_TO_VEC

LEFT, RIGHT, FORWARD, PICKUP, DROP, TOGGLE = range(6)

_DIRS = [tuple(int(v) for v in d) for d in DIR_TO_VEC]


class UnsupportedMission(ValueError):
    """The mission contains an instruction the planner does not model (e.g. PutNext)."""


@dataclass
class Problem:
    width: int
    height: int
    walls: frozenset  # cells that are never passable (walls, lava)
    goal_squares: frozenset  # passable goal tiles
    objects: list  # [(type, color)] movable objects (index = object id)
    obj_pos: tuple  # initial positions of objects ((x, y) or None when carried)
    fixed_objs: dict  # cell -> (type, color) of objects the planner never moves
    doors: list  # [(x, y, color)]
    door_state: tuple  # 0 open, 1 closed, 2 locked
    carried: int  # object id carried at start, -1 if none
    stages: list  # list of lists of clauses
    start: tuple  # (x, y, dir)


def _flatten(instr, env, objects_index, door_index):
    """Return a list of stages (each a list of clauses) for a BabyAI instruction tree; the parts of an
    And / Before / After its verifier has marked done are left out (a plan from mid-episode plans
    what is left of the mission)."""
    from minigrid.envs.babyai.core.verifier import (
        AfterInstr,
        AndInstr,
        BeforeInstr,
        GoToInstr,
        OpenInstr,
        PickupInstr,
    )

    if isinstance(instr, GoToInstr):
        return [[("goto", frozenset(tuple(int(c) for c in p) for p in instr.desc.obj_poss))]]
    if isinstance(instr, PickupInstr):
        ids = frozenset(objects_index[id(o)] for o in instr.desc.obj_set if id(o) in objects_index)
        return [[("pickup", ids)]]
    if isinstance(instr, OpenInstr):
        ids = frozenset(door_index[id(o)] for o in instr.desc.obj_set if id(o) in door_index)
        return [[("open", ids)]]

    def part(sub, done):  # the stages of a sub-instruction, none once the verifier marked it done
        return [] if done == "success" else _flatten(sub, env, objects_index, door_index)

    a_done, b_done = getattr(instr, "a_done", False), getattr(instr, "b_done", False)
    if isinstance(instr, AndInstr):
        a, b = part(instr.instr_a, a_done), part(instr.instr_b, b_done)
        return [(a[0] if a else []) + (b[0] if b else [])]
    if isinstance(instr, BeforeInstr):
        return part(instr.instr_a, a_done) + part(instr.instr_b, b_done)
    if isinstance(instr, AfterInstr):
        return part(instr.instr_b, b_done) + part(instr.instr_a, a_done)
    raise UnsupportedMission(f"planner does not model instruction {type(instr).__name__}")


def _pinned_objects(instr):
    """ids of world objects that are GoTo/PutNext targets (never moved by the planner)."""
    out = set()
    stack = [instr]
    while stack:
        i = stack.pop()
        for attr in ("instr_a", "instr_b"):
            if hasattr(i, attr):
                stack.append(getattr(i, attr))
        if type(i).__name__ in ("GoToInstr", "PutNextInstr"):
            for attr in ("desc", "desc_fixed"):
                if hasattr(i, attr):
                    out.update(id(o) for o in getattr(i, attr).obj_set)
    return out


def build_problem(env, movable: bool = True, ignore_cells=()) -> Problem:
    """Read the current state of ``env`` into a planning problem.

    ``movable=False`` treats every object as a fixed obstacle (no pickup/drop planned).
    ``ignore_cells`` lists cells whose object is removed from the problem (as if absent).
    """
    u = env.unwrapped
    ignore = {tuple(c) for c in ignore_cells}
    walls, goals, objects, obj_pos, fixed, doors, dstate = set(), set(), [], [], {}, [], []
    objects_index, door_index = {}, {}
    instr = getattr(u, "instrs", None)
    pinned = _pinned_objects(instr) if instr is not None else set()
    for x in range(u.width):
        for y in range(u.height):
            c = u.grid.get(x, y)
            if c is None or (x, y) in ignore:
                continue
            if c.type in ("wall", "lava"):
                walls.add((x, y))
            elif c.type == "goal":
                goals.add((x, y))
            elif c.type == "floor":
                pass
            elif c.type == "door":
                door_index[id(c)] = len(doors)
                doors.append((x, y, c.color))
                dstate.append(0 if c.is_open else (2 if c.is_locked else 1))
            elif c.can_pickup() and movable and id(c) not in pinned:
                objects_index[id(c)] = len(objects)
                objects.append((c.type, c.color))
                obj_pos.append((x, y))
            else:
                if c.can_pickup() and id(c) not in pinned:
                    pass
                objects_index.setdefault(id(c), None)
                fixed[(x, y)] = (c.type, c.color)
    carried = -1
    if u.carrying is not None:
        objects_index[id(u.carrying)] = len(objects)
        carried = len(objects)
        objects.append((u.carrying.type, u.carrying.color))
        obj_pos.append(None)
    # pickup targets that are pinned as fixed must be pickable: make them movable
    if instr is not None:
        stages = _flatten(instr, env, {k: v for k, v in objects_index.items() if v is not None}, door_index)
        # A Pickup target that was classified fixed (not movable): add it as movable
        need = []
        stack = [instr]
        while stack:
            i = stack.pop()
            for attr in ("instr_a", "instr_b"):
                if hasattr(i, attr):
                    stack.append(getattr(i, attr))
            if type(i).__name__ == "PickupInstr":
                need.extend(i.desc.obj_set)
        changed = False
        for o in need:
            if objects_index.get(id(o)) is None and o.cur_pos is not None:
                pos = tuple(int(v) for v in o.cur_pos)
                if pos in fixed:
                    del fixed[pos]
                    objects_index[id(o)] = len(objects)
                    objects.append((o.type, o.color))
                    obj_pos.append(pos)
                    changed = True
        if changed:
            stages = _flatten(instr, env, {k: v for k, v in objects_index.items() if v is not None}, door_index)
    else:
        if not goals:
            raise UnsupportedMission("environment has neither a BabyAI instruction nor a goal square")
        stages = [[("reach", frozenset(goals))]]
    return Problem(
        width=u.width,
        height=u.height,
        walls=frozenset(walls),
        goal_squares=frozenset(goals),
        objects=objects,
        obj_pos=tuple(obj_pos),
        fixed_objs=fixed,
        doors=doors,
        door_state=tuple(dstate),
        carried=carried,
        stages=stages,
        start=(int(u.agent_pos[0]), int(u.agent_pos[1]), int(u.agent_dir)),
    )


def _clause_done(clause, x, y, d, fx, fy, carried, prev_carried, action, door_state, door_at):
    kind, targets = clause
    if kind == "goto":
        return (fx, fy) in targets
    if kind == "reach":
        return (x, y) in targets
    if kind == "pickup":
        return action == PICKUP and prev_carried == -1 and carried in targets
    if kind == "open":
        di = door_at.get((fx, fy))
        return action == TOGGLE and di is not None and di in targets and door_state[di] == 0
    raise UnsupportedMission(kind)


def _clause_h(clause, x, y, objpos):
    kind, targets = clause
    if kind in ("goto",):
        return min((max(0, abs(x - tx) + abs(y - ty) - 1) for tx, ty in targets), default=0)
    if kind == "reach":
        return min((abs(x - tx) + abs(y - ty) for tx, ty in targets), default=0)
    if kind == "pickup":
        best = 0
        vals = [abs(x - p[0]) + abs(y - p[1]) for i in targets if (p := objpos[i]) is not None]
        best = min(vals) if vals else 0
        return best  # at least best-1 moves + 1 pickup
    return 0


def plan(problem: Problem, max_expansions: int = 1_000_000):
    """Shortest action sequence (list of ints in 0..5) completing the mission, or None."""
    pr = problem
    walls = pr.walls
    fixed = pr.fixed_objs
    door_at = {(x, y): i for i, (x, y, _c) in enumerate(pr.doors)}
    n_stages = len(pr.stages)
    full_masks = [(1 << len(s)) - 1 for s in pr.stages]
    W, H = pr.width, pr.height

    def heur(x, y, objpos, stage, mask):
        if stage >= n_stages:
            return 0
        # every open clause (this stage and later ones) must still be done from here: the
        # largest single lower bound is admissible
        cl = pr.stages[stage]
        h = max(_clause_h(c, x, y, objpos) for i, c in enumerate(cl) if not mask >> i & 1)
        for later in pr.stages[stage + 1 :]:
            for c in later:
                h = max(h, _clause_h(c, x, y, objpos))
        return h

    start = (pr.start[0], pr.start[1], pr.start[2], pr.carried, pr.obj_pos, pr.door_state, 0, 0)
    counter = itertools.count()
    openq = [(heur(start[0], start[1], start[4], 0, 0), 0, next(counter), start)]
    parent = {start: None}
    gbest = {start: 0}
    expansions = 0
    while openq:
        f, g, _, s = heapq.heappop(openq)
        if gbest.get(s, 1 << 30) < g:
            continue
        x, y, d, carried, objpos, dstate, stage, mask = s
        if stage >= n_stages:
            actions = []
            while parent[s] is not None:
                s, a = parent[s]
                actions.append(a)
            return actions[::-1]
        expansions += 1
        if expansions > max_expansions:
            return None
        dx, dy = _DIRS[d]
        fx, fy = x + dx, y + dy
        obj_cells = {p: i for i, p in enumerate(objpos) if p is not None}
        for a in (LEFT, RIGHT, FORWARD, PICKUP, DROP, TOGGLE):
            nx, ny, nd, nc, nop, nds = x, y, d, carried, objpos, dstate
            if a == LEFT:
                nd = (d - 1) % 4
            elif a == RIGHT:
                nd = (d + 1) % 4
            elif a == FORWARD:
                if not (0 <= fx < W and 0 <= fy < H) or (fx, fy) in walls or (fx, fy) in fixed:
                    continue
                if (fx, fy) in obj_cells:
                    continue
                di = door_at.get((fx, fy))
                if di is not None and dstate[di] != 0:
                    continue
                nx, ny = fx, fy
            elif a == PICKUP:
                oi = obj_cells.get((fx, fy))
                if oi is None or carried != -1:
                    continue
                nc = oi
                lst = list(objpos)
                lst[oi] = None
                nop = tuple(lst)
            elif a == DROP:
                if carried == -1:
                    continue
                if (fx, fy) in walls or (fx, fy) in fixed or (fx, fy) in obj_cells:
                    continue
                if (fx, fy) in door_at or (fx, fy) in pr.goal_squares:
                    continue
                if not (0 <= fx < W and 0 <= fy < H):
                    continue
                lst = list(objpos)
                lst[carried] = (fx, fy)
                nop = tuple(lst)
                nc = -1
            elif a == TOGGLE:
                di = door_at.get((fx, fy))
                if di is None or dstate[di] == 0:
                    continue
                if dstate[di] == 2:
                    if carried == -1 or pr.objects[carried] != ("key", pr.doors[di][2]):
                        continue
                lst = list(dstate)
                lst[di] = 0
                nds = tuple(lst)
            # mission progress after the action (BabyAI checks after every step)
            nstage, nmask = stage, mask
            ndx, ndy = _DIRS[nd]
            nfx, nfy = nx + ndx, ny + ndy
            while nstage < n_stages:
                cl = pr.stages[nstage]
                for i, c in enumerate(cl):
                    if not nmask >> i & 1 and _clause_done(
                        c, nx, ny, nd, nfx, nfy, nc, carried, a, nds, door_at
                    ):
                        nmask |= 1 << i
                if nmask == full_masks[nstage]:
                    nstage += 1
                    nmask = 0
                else:
                    break
            ns = (nx, ny, nd, nc, nop, nds, nstage, nmask)
            ng = g + 1
            if ng < gbest.get(ns, 1 << 30):
                gbest[ns] = ng
                parent[ns] = (s, a)
                heapq.heappush(openq, (ng + heur(nx, ny, nop, nstage, nmask), ng, next(counter), ns))
    return None


def plan_env(env, movable: bool = True, ignore_cells=(), max_expansions: int = 1_000_000):
    """Shortest plan from the env's current state (see :func:`plan`)."""
    return plan(build_problem(env, movable=movable, ignore_cells=ignore_cells), max_expansions)


def agent_path(env, actions):
    """Cells the agent visits when ``actions`` are simulated from the current state (no env step)."""
    u = env.unwrapped
    x, y, d = int(u.agent_pos[0]), int(u.agent_pos[1]), int(u.agent_dir)
    cells = [(x, y)]
    for a in actions:
        if a == LEFT:
            d = (d - 1) % 4
        elif a == RIGHT:
            d = (d + 1) % 4
        elif a == FORWARD:
            x, y = x + _DIRS[d][0], y + _DIRS[d][1]
            cells.append((x, y))
    return cells, (x + _DIRS[d][0], y + _DIRS[d][1])
