"""Gymnasium registration of the suite (namespace ``Adaptformer/``) and ``make_env``.

``make_env`` also makes registered gymnasium MiniGrid / BabyAI ids (``BabyAI-GoToLocal-v0``), with the
suite's start-pose option (``envs.external``); :func:`resolve_env` names either kind.

Seeds: training demonstrations use seeds ``TRAIN_SEED_BASE + i``; evaluation maps use
``EVAL_SEED_BASE + i`` (``EVAL_SEED_BASE = 1_000_000``), so the two ranges never overlap as
long as fewer than a million training maps are drawn.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass

import gymnasium as gym

from adaptformer.envs.wrappers import StochasticActionWrapper

NAMESPACE = "Adaptformer"
TRAIN_SEED_BASE = 0
EVAL_SEED_BASE = 1_000_000
VAL_SEED_BASE = EVAL_SEED_BASE // 2  # held-out validation maps: neither training nor test seeds
# maps of online fine-tuning (`adaptformer finetune`): below the validation maps, far above any
# demonstration seed, so the online phase never sees a validation or test map
ONLINE_SEED_BASE = VAL_SEED_BASE // 2
G_MAX = 4

_L = "adaptformer.envs.levels:"


@dataclass(frozen=True)
class EnvInfo:
    name: str
    family: str  # "GoToLocal", "GoToObjMaze", "GoToSeq", "KeyCorridor", "MultiRoom"
    train_level: str  # short name of the level whose demonstrations it is evaluated against
    protocol: str  # "trajectory" (maps x starts), "instruction" (seeds x maps) or "runs" (maps, own start)
    expert: str  # default expert: "bot" (BabyAI levels) or "bfs"
    split: str  # "train" or "test"
    entry_point: str
    kwargs: dict
    description: str


ENV_INFO: dict[str, EnvInfo] = {}


def _add(name, family, train, protocol, expert, split, entry, kwargs, desc):
    ENV_INFO[name] = EnvInfo(name, family, train, protocol, expert, split, _L + entry, kwargs, desc)


_add("GoToLocalS8N7", "GoToLocal", "GoToLocalS8N7", "trajectory", "bot", "train",
     "GoToLocalLevel", {"room_size": 8, "num_dists": 7, "num_goals": 1},
     "BabyAI GoToLocal, 8x8 room, 7 objects, 1 goal")
_add("GoToObjMazeS4", "GoToObjMaze", "GoToObjMazeS4", "trajectory", "bot", "train",
     "GoToObjMazeLevel", {"room_size": 4, "num_goals": 1, "doors_open": True},
     "BabyAI GoToObjMazeS4, 3x3 rooms, doors open, 1 goal")
_add("GoToObjMazeS4Close", "GoToObjMaze", "GoToObjMazeS4Close", "trajectory", "bot", "train",
     "GoToObjMazeLevel", {"room_size": 4, "num_goals": 1, "doors_open": False},
     "GoToObjMazeS4 with its doors closed, 1 goal (upstream BabyAI-GoToObjMazeS4-v0): its demonstrations open doors")
_add("GoToSeqS5R2", "GoToSeq", "GoToSeqS5R2", "instruction", "bot", "train",
     "GoToSeqLevel", {"room_size": 5, "num_rows": 2, "num_cols": 2, "num_dists": 4},
     "BabyAI GoToSeqS5R2, sequences of GoTo instructions")
_add("KeyCorridorS3R3", "KeyCorridor", "KeyCorridorS3R3", "instruction", "bot", "train",
     "KeyCorridorLevel", {"room_size": 3, "num_rows": 3},
     "BabyAI KeyCorridorS3R3, fetch the key, unlock, pick up the ball")
_add("GoToLocalS8N7G2", "GoToLocal", "GoToLocalS8N7", "trajectory", "bot", "test",
     "GoToLocalLevel", {"room_size": 8, "num_dists": 7, "num_goals": 2},
     "GoToLocal 8x8, 7 objects, 2 goals (And)")
_add("GoToObjMazeS4G1", "GoToObjMaze", "GoToObjMazeS4", "trajectory", "bot", "test",
     "GoToObjMazeLevel", {"room_size": 4, "num_goals": 1, "doors_open": True, "blockers": 1},
     "GoToObjMazeS4, doors open, 1 goal, 1 object blocking a door or the goal")
_add("GoToObjMazeS4G2", "GoToObjMaze", "GoToObjMazeS4", "trajectory", "bot", "test",
     "GoToObjMazeLevel", {"room_size": 4, "num_goals": 2, "doors_open": True},
     "GoToObjMazeS4, doors open, 2 goals (And)")
_add("GoToObjMazeS4G2Close", "GoToObjMaze", "GoToObjMazeS4", "trajectory", "bot", "test",
     "GoToObjMazeLevel", {"room_size": 4, "num_goals": 2, "doors_open": False},
     "GoToObjMazeS4, doors closed, 2 goals (And)")
_add("MultiRoomN2S4", "MultiRoom", "MultiRoomN2S4", "runs", "bfs", "test",
     "MultiRoomLevel", {"minNumRooms": 2, "maxNumRooms": 2, "maxRoomSize": 4},
     "MiniGrid MultiRoom, 2 rooms of size <= 4, reach the green goal")


class UnknownEnvError(ValueError):
    """An environment id that is not part of the suite."""


def list_envs() -> list[str]:
    """Short names of all registered environments (training levels first)."""
    return [n for n, i in ENV_INFO.items() if i.split == "train"] + [
        n for n, i in ENV_INFO.items() if i.split == "test"
    ]


def full_id(name: str) -> str:
    return f"{NAMESPACE}/{name}-v0"


def short_name(env_id: str) -> str:
    """``Adaptformer/GoToLocalS8N7G2-v0`` or ``GoToLocalS8N7G2`` -> ``GoToLocalS8N7G2``.

    Raises :class:`UnknownEnvError` (one line, with the closest names) for unknown ids."""
    s = str(env_id).strip()
    core = s
    if core.startswith(NAMESPACE + "/"):
        core = core[len(NAMESPACE) + 1 :]
    if core.endswith("-v0"):
        core = core[:-3]
    if core in ENV_INFO:
        return core
    names = list(ENV_INFO)
    close = difflib.get_close_matches(core, names, n=3, cutoff=0.5)
    if not close:
        lowered = {n.lower(): n for n in names}
        close = [lowered[m] for m in difflib.get_close_matches(core.lower(), list(lowered), n=3, cutoff=0.3)]
    hint = f"did you mean {', '.join(close)}? " if close else ""
    raise UnknownEnvError(
        f"unknown environment {s!r}: {hint}run `adaptformer envs` to list all registered names"
    )


def is_suite(env_id: str) -> bool:
    """Whether ``env_id`` names a level of the suite (short name or full id)."""
    try:
        short_name(env_id)
    except UnknownEnvError:
        return False
    return True


def resolve_env(env_id: str) -> str:
    """The name commands use for a level: the suite's short name, or a registered gymnasium MiniGrid /
    BabyAI id as given (``BabyAI-GoToLocal-v0``). One-line :class:`UnknownEnvError` for anything else."""
    try:
        return short_name(env_id)
    except UnknownEnvError as err:
        suite_error = str(err)
    from adaptformer.envs.external import close_minigrid_ids, is_minigrid_id

    s = str(env_id).strip()
    if is_minigrid_id(s):
        return s
    if s in gym.registry:
        raise UnknownEnvError(f"{s!r} is a gymnasium id but not a MiniGrid / BabyAI level: only grid levels "
                              f"can be planned in; run `adaptformer envs` for the suite, or pass a BabyAI-* / MiniGrid-* id")
    gym_like = s.startswith(("BabyAI-", "MiniGrid-"))
    close = close_minigrid_ids(s) if gym_like or "did you mean" not in suite_error else []
    if close:
        raise UnknownEnvError(f"unknown environment {s!r}: did you mean {', '.join(close)}? (suite names: "
                              f"`adaptformer envs`; any registered BabyAI-* / MiniGrid-* id works too)")
    raise UnknownEnvError(suite_error.replace("run `adaptformer envs` to list all registered names",
                                              "run `adaptformer envs` for the suite, or pass a registered "
                                              "BabyAI-* / MiniGrid-* gymnasium id"))


def make_level(level: str, stochastic: float = 0.0, **kwargs) -> gym.Env:
    """The registered ids' entry point: the level class ``level`` ("module:Class") made with kwargs,
    wrapped in :class:`StochasticActionWrapper` when ``stochastic`` > 0, so that
    ``gymnasium.make("Adaptformer/GoToObjMazeS4G2-v0", stochastic=0.2)`` gives the noisy level."""
    from gymnasium.envs.registration import load_env_creator

    p = _probability(stochastic)
    env = load_env_creator(level)(**kwargs)
    return StochasticActionWrapper(env, p=p) if p > 0 else env


def _probability(stochastic) -> float:
    try:
        p = float(stochastic)
    except (TypeError, ValueError):
        raise ValueError(f"stochastic must be a number in [0, 1], got {stochastic!r}") from None
    if not 0.0 <= p <= 1.0:
        raise ValueError(f"stochastic must be in [0, 1], got {stochastic}")
    return p


def register_all() -> None:
    for name, info in ENV_INFO.items():
        gid = full_id(name)
        if gid not in gym.registry:
            gym.register(id=gid, entry_point=f"{__name__}:make_level",
                         kwargs={"level": info.entry_point, **dict(info.kwargs)})


def make_env(env_id: str, stochastic: float = 0.0, **kwargs) -> gym.Env:
    """Make a suite environment from its short name or full id, or a registered gymnasium MiniGrid /
    BabyAI level from its id (as an ``envs.external.ExternalLevel``).

    ``stochastic`` in [0, 1] wraps it in :class:`StochasticActionWrapper` (p = stochastic) when
    positive; ``kwargs`` go to the level constructor (e.g. ``num_goals=3``, ``blockers=2``,
    ``max_steps=100``, ``render_mode="rgb_array"``).
    """
    p = _probability(stochastic)
    name = resolve_env(env_id)
    if name not in ENV_INFO:
        from adaptformer.envs.external import make_external

        return make_external(name, stochastic=p, **kwargs)
    register_all()
    env = gym.make(full_id(name), disable_env_checker=True, **kwargs)
    if p > 0:
        env = StochasticActionWrapper(env, p=p)
    return env
