"""Replaying the recorded episodes of an `adaptformer test` results.json without the model: the envs
are deterministic, so the same map, start and actions give the same run (used by the trace scripts)."""

import json
from pathlib import Path

from adaptformer.envs.registry import make_env
from adaptformer.envs.wrappers import reset_with_start


def episodes(folder, row: str) -> list[dict]:
    """The per-episode records of one row of FOLDER/results.json."""
    return json.loads((Path(folder) / "results.json").read_text())["episodes"][row]


def start(episode: dict):
    """The episode's env reset to its map and start: (env to step, its unwrapped MiniGrid env to read)."""
    env = make_env(episode["env_id"])
    reset_with_start(env, episode["seed"], episode["start_index"])
    return env, env.unwrapped


def cells(u, keep) -> list[tuple]:
    """(x, y) of every grid object for which keep(obj) holds."""
    return [(x, y) for x in range(u.width) for y in range(u.height)
            if (c := u.grid.get(x, y)) is not None and keep(c)]
