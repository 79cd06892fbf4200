"""Reading demonstration datasets back: the sidecar checked against a request, the episodes read
from the Minari file, every array checked (lengths, value ranges, the perturbed experts' flags),
and damage reported as one ``DatasetError`` line naming the fix."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from adaptformer import shorten

from .layout import SCHEMA_VERSION, SIDECAR, DatasetError, StoredEpisode, _sha256, generate_hint

# valid values of the stored arrays (MiniGrid's encoding: 11 object types, agent 10; 6 colours; door
# states 0-2, the agent cell's state its direction 0-3); a value outside is damage, caught at load
# instead of as an IndexError in an embedding mid-epoch
_GRID_MAX = (10, 5, 3)


def _check_values(p: Path, i: int, e) -> None:
    from adaptformer import N_ACTIONS

    W, H = e.grid.shape[1:3]
    problems = []
    for c, top in enumerate(_GRID_MAX):
        if e.grid[..., c].size and int(e.grid[..., c].max()) > top:
            problems.append(f"grid channel {c} value {int(e.grid[..., c].max())} > {top}")
    if e.pos.size and (e.pos.min() < 0 or e.pos[:, 0].max() >= W or e.pos[:, 1].max() >= H):
        problems.append("an agent position off the grid")
    if e.direction.size and (e.direction.min() < 0 or e.direction.max() > 3):
        problems.append("a direction outside 0-3")
    if e.actions.size and (e.actions.min() < 0 or e.actions.max() >= N_ACTIONS):
        problems.append(f"an action outside 0-{N_ACTIONS - 1}")
    if e.carrying.size and (e.carrying.min() < 0 or e.carrying.max() > _GRID_MAX[0]):
        problems.append("a carried object type outside 0-10")
    if e.goals.size and (e.goals.min() < -1 or e.goals[..., 0].max() >= W or e.goals[..., 1].max() >= H):
        problems.append("a goal cell off the grid")
    if problems:
        raise DatasetError(f"{p}: episode {i} holds {problems[0]}: the file is damaged; delete it and regenerate it")


def _check_flags(p: Path, meta: dict, episodes: list) -> None:
    """A perturbed expert's dataset must say which actions were the random ones (datasets written before
    the flags were recorded do not): training leaves those out of the action loss."""
    from adaptformer.envs.experts import ExpertError, parse_expert

    try:
        _, noise = parse_expert(str(meta.get("expert")))
    except ExpertError:
        return  # not one of the suite's experts (e.g. "unknown"): nothing to check
    if noise and any(e.expert_action is None for e in episodes):
        raise DatasetError(
            f"{p} is a {meta.get('expert')} dataset written without its per-step expert flags (which actions "
            f"were random); regenerate it: adaptformer demos --env {meta.get('env_id')} --expert "
            f"{meta.get('expert')} --episodes {meta.get('episodes')} --seed {meta.get('seed', 0)} --overwrite"
        )


# ----------------------------------------------------------------------------- read


def read_metadata(path: str | os.PathLike) -> dict:
    """The sidecar metadata of a dataset folder (``DatasetError`` if missing or unreadable)."""
    p = Path(path)
    side = p / SIDECAR
    if not p.exists():
        raise DatasetError(f"dataset not found: {p}")
    if not side.is_file() or not (p / "data" / "main_data.hdf5").is_file():
        raise DatasetError(f"{p} is not a complete adaptformer dataset (no {SIDECAR} or data/main_data.hdf5); delete it and regenerate it")
    try:
        with open(side) as f:
            meta = json.load(f)
    except (OSError, json.JSONDecodeError) as e:
        raise DatasetError(f"{side} is unreadable ({type(e).__name__}); delete the dataset and regenerate it") from None
    if not isinstance(meta, dict):
        raise DatasetError(f"{side} is not a JSON object; delete the dataset and regenerate it")
    return meta


# sidecar keys a dataset written before them does not hold, with the value it has
SIDECAR_DEFAULTS = {"view": "full"}


def check_metadata(path: str | os.PathLike, env_id: str | None = None, expected: dict | None = None) -> dict:
    """Validate a dataset folder's sidecar without reading the episodes; returns it.

    ``env_id``: the dataset must be of this env. ``expected``: other sidecar keys that must
    match (e.g. ``{"expert": "bot", "seed": 0, "episodes": 500}``). One-line ``DatasetError``.
    """
    p = Path(path)
    exp = expected or {}
    if not p.exists():
        hint = generate_hint(env_id, exp.get("episodes"), exp.get("expert"), exp.get("seed"), exp.get("view"))
        raise DatasetError(f"dataset not found: {p}; generate it with: {hint}")
    meta = read_metadata(p)
    version = meta.get("schema_version")
    if version != SCHEMA_VERSION:
        raise DatasetError(
            f"{p} has dataset schema version {version!r}, this adaptformer reads version {SCHEMA_VERSION}; regenerate it with: "
            + generate_hint(meta.get("env_id") or env_id, meta.get("episodes"), meta.get("expert"), meta.get("seed"))
        )
    if env_id is not None and meta.get("env_id") != env_id:
        raise DatasetError(f"{p} holds demonstrations of {meta.get('env_id')!r}, not of the requested {env_id!r}")
    for k, v in exp.items():
        if meta.get(k, SIDECAR_DEFAULTS.get(k)) != v:
            raise DatasetError(f"{p} has {k}={meta.get(k)!r}, the request asks for {k}={v!r}")
    return meta


def load_dataset(
    path: str | os.PathLike,
    env_id: str | None = None,
    *,
    expected: dict | None = None,
) -> tuple[list[StoredEpisode], dict]:
    """Read a dataset folder: ``(episodes, metadata)``; metadata is the sidecar dict.

    Checks as ``check_metadata``; a corrupt or truncated HDF5 file is a one-line
    ``DatasetError`` too.
    """
    p = Path(path)
    meta = check_metadata(p, env_id, expected)
    return _read_episodes(p, meta), meta


def _read_episodes(p: Path, meta: dict) -> list[StoredEpisode]:
    h5 = p / "data" / "main_data.hdf5"
    env_id = str(meta.get("env_id"))
    want = meta.get("data_sha256")  # datasets written before the checksum existed have none
    if want is not None and _sha256(h5) != want:
        raise DatasetError(f"{h5} is corrupt: it does not match the checksum recorded when it was written; "
                           f"delete {p} and regenerate it")
    try:
        from minari.dataset.minari_storage import MinariStorage

        storage = MinariStorage.read(p / "data")
        n = int(storage.total_episodes)
        if n != int(meta.get("episodes", n)):
            raise DatasetError(f"{p} holds {n} episodes, its metadata says {meta.get('episodes')}: truncated; delete it and regenerate it")
        ep_meta = list(storage.get_episode_metadata(range(n)))
        out: list[StoredEpisode] = []
        for m, ep in zip(ep_meta, storage.get_episodes(range(n))):
            o = ep["observations"]
            missions = o["mission"]
            out.append(
                StoredEpisode(
                    grid=np.asarray(o["grid"], dtype=np.uint8),
                    pos=np.asarray(o["pos"], dtype=np.int64),
                    direction=np.asarray(o["direction"], dtype=np.int64),
                    carrying=np.asarray(o["carrying"], dtype=np.int64),
                    goals=np.asarray(o["goals"], dtype=np.int64),
                    actions=np.asarray(ep["actions"], dtype=np.int64),
                    rewards=np.asarray(ep["rewards"], dtype=np.float32),
                    mission=str(missions[0]) if len(missions) else "",
                    env_id=env_id,
                    seed=int(m.get("seed", -1)),
                    success=bool(m.get("success", bool(np.asarray(ep["terminations"])[-1]))),
                    expert_action=(None if m.get("expert_action") is None
                                   else np.asarray(m["expert_action"]).astype(bool).reshape(-1)),
                    hindsight=bool(m.get("hindsight", False)),
                )
            )
        for i, e in enumerate(out):
            t = e.actions.shape[0]
            if (e.grid.shape[0] != t + 1 or e.pos.shape[0] != t + 1 or e.goals.shape[0] != t + 1
                    or (e.expert_action is not None and e.expert_action.shape[0] != t)):
                raise DatasetError(f"{p}: episode {i} has inconsistent lengths; the file is corrupt, delete it and regenerate it")
            _check_values(p, i, e)
        _check_flags(p, meta, out)
        return out
    except DatasetError:
        raise
    except (OSError, KeyError, ValueError, AssertionError, TypeError, json.JSONDecodeError) as e:
        what = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise DatasetError(f"{h5} is corrupt or truncated ({type(e).__name__}: {shorten(what, 160)}); delete {p} and regenerate it") from None
