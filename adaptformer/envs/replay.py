"""Replaying recorded MiniGrid episodes: BabyAI missions read back from their text, and a level rebuilt
from a full grid encoding (what ``FullyObsWrapper`` observes), so that recorded actions can be stepped
through MiniGrid's own dynamics and BabyAI's own verifier.

A dataset that holds only grids, missions and actions is labelled this way with the code that labels
the suite's demonstrations (``extract_state``, ``padded_goals``): the replayed level has the objects,
the carried object and the instruction those functions read.
"""

from __future__ import annotations

import re

import numpy as np
from minigrid.core.constants import COLOR_NAMES
from minigrid.core.grid import Grid
from minigrid.core.mission import MissionSpace
from minigrid.core.roomgrid import Room
from minigrid.envs.babyai.core.verifier import (
    AfterInstr,
    AndInstr,
    BeforeInstr,
    GoToInstr,
    ObjDesc,
    OpenInstr,
    PickupInstr,
    PutNextInstr,
)
from minigrid.minigrid_env import MiniGridEnv

from adaptformer.envs.state import AGENT_IDX

_LOCS = {"on your left": "left", "on your right": "right", "in front of you": "front", "behind you": "behind"}
_DESC = re.compile(
    r"(?:the|a) (?:(?P<color>" + "|".join(COLOR_NAMES) + r") )?(?P<type>box|ball|key|door|object)"
    r"(?: (?P<loc>" + "|".join(_LOCS) + r"))?"
)


class MissionParseError(ValueError):
    """A mission that is not a sentence of the BabyAI language."""


def _desc(text: str) -> ObjDesc:
    m = _DESC.fullmatch(text)
    if m is None:
        raise MissionParseError(f"{text!r} is not a BabyAI object description")
    kind = None if m["type"] == "object" else m["type"]
    return ObjDesc(kind, m["color"], _LOCS.get(m["loc"]) if m["loc"] else None)


def _action(text: str):
    if text.startswith("go to "):
        return GoToInstr(_desc(text[6:]))
    if text.startswith("open "):
        desc = _desc(text[5:])
        if desc.type != "door":
            raise MissionParseError(f"{text!r} opens something that is not a door")
        return OpenInstr(desc)
    if text.startswith("pick up "):
        desc = _desc(text[8:])
        if desc.type == "door":
            raise MissionParseError(f"{text!r} picks up a door")
        return PickupInstr(desc)
    if text.startswith("put ") and " next to " in text:
        move, fixed = text[4:].split(" next to ", 1)
        desc = _desc(move)
        if desc.type == "door":
            raise MissionParseError(f"{text!r} moves a door")
        return PutNextInstr(desc, _desc(fixed))
    raise MissionParseError(f"{text!r} is not a BabyAI go to / open / pick up / put next to clause")


def _conjunction(text: str):
    parts = text.split(" and ")
    if len(parts) == 1:
        return _action(parts[0])
    if len(parts) == 2:
        return AndInstr(_action(parts[0]), _action(parts[1]))
    raise MissionParseError(f"{text!r} joins more than two clauses with 'and' (BabyAI nests no And)")


def parse_mission(mission: str):
    """The BabyAI instruction a mission text is the surface of (``Instr.surface`` inverted).

    ``"A, then B"`` -> ``BeforeInstr``, ``"A after you B"`` -> ``AfterInstr``, ``"A and B"`` ->
    ``AndInstr``; clauses are go to / open / pick up / put next to an object description
    (``the|a [colour] type [on your left|on your right|in front of you|behind you]``). Raises
    :class:`MissionParseError` for any other text.
    """
    text = " ".join(str(mission).lower().split()).rstrip(".")
    if ", then " in text:
        a, b = text.split(", then ", 1)
        return BeforeInstr(_conjunction(a), _conjunction(b))
    if " after you " in text:
        a, b = text.split(" after you ", 1)
        return AfterInstr(_conjunction(a), _conjunction(b))
    return _conjunction(text)


def _descs(instr):
    """Every object description of an instruction tree."""
    if hasattr(instr, "instr_a"):
        return _descs(instr.instr_a) + _descs(instr.instr_b)
    return [getattr(instr, k) for k in ("desc", "desc_move", "desc_fixed") if hasattr(instr, k)]


def _update_objs_poss(instr) -> None:
    """RoomGridLevel.update_objs_poss: after a drop, the tracked objects' positions are read again."""
    if isinstance(instr, (AndInstr, BeforeInstr, AfterInstr)):
        _update_objs_poss(instr.instr_a)
        _update_objs_poss(instr.instr_b)
    else:
        instr.update_objs_poss()


class ReplayLevel(MiniGridEnv):
    """A MiniGrid level whose reset rebuilds one recorded start state: the grid of a full grid encoding
    ``(W, H, 3)`` (the agent's cell ``(10, colour, direction)``, as ``FullyObsWrapper`` and
    ``extract_state`` write it), the agent's pose read from that cell, nothing carried, and ``mission``.

    ``instrs``: the BabyAI instruction to verify steps against, as ``RoomGridLevel.step`` does (None:
    MiniGrid's own rewards, e.g. reaching a goal square). ``mission_done`` is set on a step that ends
    the episode with a positive reward, as the suite's levels set it.
    """

    def __init__(self, grid_encoding: np.ndarray, mission: str, instrs=None):
        enc = np.asarray(grid_encoding)
        if enc.ndim != 3 or enc.shape[2] != 3:
            raise ValueError(f"a grid encoding has shape (W, H, 3), got {enc.shape}")
        agent = np.argwhere(enc[..., 0] == AGENT_IDX)
        if len(agent) != 1:
            raise ValueError(f"a full grid encoding holds one agent cell (type {AGENT_IDX}), this one {len(agent)}")
        x, y = (int(v) for v in agent[0])
        self._encoding = enc.astype(np.uint8)
        self._start = (x, y, int(enc[x, y, 2]) % 4)
        self._mission = str(mission)
        self.instrs = instrs
        self.mission_done = False
        super().__init__(mission_space=MissionSpace(mission_func=lambda: self._mission), width=int(enc.shape[0]),
                         height=int(enc.shape[1]), max_steps=2**31 - 1, see_through_walls=True)

    def _gen_grid(self, width, height):
        x, y, d = self._start
        enc = self._encoding.copy()
        enc[x, y] = (1, 0, 0)  # the cell under the agent: empty at a start state
        self.grid, _ = Grid.decode(enc)
        for i in range(width):
            for j in range(height):
                obj = self.grid.get(i, j)
                if obj is not None and obj.type != "wall":  # placed objects know their cell (put_obj)
                    obj.init_pos = obj.cur_pos = (i, j)
        self.agent_pos = np.array((x, y))
        self.agent_dir = d
        self.mission = self._mission

    def reset(self, *, seed=None, options=None):
        obs, info = super().reset(seed=seed, options=options)
        self.mission_done = False
        if self.instrs is not None:
            self.instrs.reset_verifier(self)
        return obs, info

    def unmatched(self) -> list[str]:
        """The instruction's object descriptions that no object of the grid matches (after reset)."""
        return [repr(d).replace("None ", "").replace(" None", "").strip() or "object"
                for d in (_descs(self.instrs) if self.instrs is not None else []) if not d.obj_poss]

    def room_from_pos(self, x: int, y: int) -> Room:
        """The room around a cell: the walls' bounding box of the cells reachable from it without crossing a
        wall or a door (BabyAI's RoomGrid rooms for BabyAI levels; the verifier's "on your left" needs it)."""
        seen, stack = {(x, y)}, [(x, y)]
        while stack:
            cx, cy = stack.pop()
            for nx, ny in ((cx + 1, cy), (cx - 1, cy), (cx, cy + 1), (cx, cy - 1)):
                if (nx, ny) in seen or not (0 <= nx < self.width and 0 <= ny < self.height):
                    continue
                c = self.grid.get(nx, ny)
                if c is None or c.type not in ("wall", "door"):
                    seen.add((nx, ny))
                    stack.append((nx, ny))
        xs, ys = [p[0] for p in seen], [p[1] for p in seen]
        return Room((min(xs) - 1, min(ys) - 1), (max(xs) - min(xs) + 3, max(ys) - min(ys) + 3))

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        if self.instrs is not None:
            if action == self.actions.drop:
                _update_objs_poss(self.instrs)
            status = self.instrs.verify(action)
            if status == "success":
                terminated, reward = True, self._reward()
            elif status == "failure":
                terminated, reward = True, 0
        if terminated and reward > 0:
            self.mission_done = True
        return obs, reward, terminated, truncated, info


__all__ = ["MissionParseError", "ReplayLevel", "parse_mission"]
