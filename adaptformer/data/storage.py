"""Demonstration datasets on disk, in the Minari format (``minari[hdf5]``).

Layout of one dataset (``<root>/adaptformer/<Env>-<expert>-<episodes>-s<seed>-v0``)::

    <dataset>/
        data/main_data.hdf5     Minari episodes (observations Dict, actions, rewards, ...)
        data/metadata.json      Minari metadata (+ adaptformer_* keys)
        adaptformer.json        sidecar: schema version, env_id, expert, seed, episodes,
                                tokenizer vocabulary, grid size, G_MAX, success flags, and the
                                SHA-256 of main_data.hdf5 (checked at every load)

Any Minari tool reads it with ``MINARI_DATASETS_PATH=<root>`` and
``minari.load_dataset("adaptformer/<name>")``. Observations per step (T+1 of them):
``grid (W, H, 3) uint8`` (agent cell included), ``pos (2,)``, ``direction``, ``carrying``,
``goals (G_MAX, 2)`` (-1 padded) and ``mission`` (Text). Grids are stored without JPEG
encoding, so they round-trip bit for bit.

Writes are atomic: everything goes into a hidden temp folder next to the target, which is
renamed into place as the last step. A folder at the target path is therefore always a
complete dataset; an interrupted write leaves only a ``.<name>.tmp-*`` folder, which is
ignored and cleaned up by the next write.

This module writes datasets; where they live and what they are called is ``layout``, reading them
back ``reading``. The names of both are importable from here too (``storage.load_dataset``, ...).
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import uuid
import warnings
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .layout import (
    DEFAULT_ROOT,
    NAMESPACE,
    SCHEMA_VERSION,
    SIDECAR,
    DatasetError,
    DatasetExistsError,
    StoredEpisode,
    _clean_stale_tmp,
    _minari_root,
    _pid_alive,
    _sha256,
    data_root,
    dataset_id,
    dataset_name,
    dataset_path,
    generate_hint,
    is_complete,
)
from .reading import (
    _GRID_MAX,
    _check_flags,
    _check_values,
    _read_episodes,
    check_metadata,
    load_dataset,
    read_metadata,
)
from .tokenizer import MissionTokenizer

CODE_URL = "https://github.com/adaptformer/adaptformer"
AUTHOR = "adaptformer"

__all__ = [
    "DEFAULT_ROOT", "NAMESPACE", "SCHEMA_VERSION", "SIDECAR", "DatasetError", "DatasetExistsError", "StoredEpisode",
    "_GRID_MAX", "_check_flags", "_check_values", "_clean_stale_tmp", "_minari_root", "_pid_alive", "_read_episodes",
    "_sha256", "action_space", "check_metadata", "data_root", "dataset_id", "dataset_name", "dataset_path",
    "generate_hint", "is_complete", "load_dataset", "observation_space", "read_metadata", "write_dataset",
]


# ----------------------------------------------------------------------------- spaces


def observation_space(grid_shape: Sequence[int], g_max: int):
    from adaptformer.envs.wrappers import symbolic_observation_space

    return symbolic_observation_space(grid_shape, g_max)


def action_space():
    import gymnasium as gym

    # MiniGrid's 7 actions; the stored demonstrations use 0..5 only.
    return gym.spaces.Discrete(7)


def _env_spec_for(env_id: str):
    """The gymnasium EnvSpec of ``env_id`` when it is registered and JSON-serialisable, else None."""
    try:
        import gymnasium as gym

        with contextlib.suppress(Exception):
            import minigrid  # noqa: F401  (registers the MiniGrid / BabyAI ids)
        spec = gym.spec(env_id)
        spec.to_json()
        return spec
    except Exception:
        return None


# ----------------------------------------------------------------------------- write


def _check_record(r: Any, i: int, grid_shape: tuple, g_max: int) -> None:
    t = int(np.asarray(r.actions).shape[0])
    if t < 1:
        raise DatasetError(f"episode {i} has no actions")
    for name, n in (("grid", t + 1), ("pos", t + 1), ("direction", t + 1), ("carrying", t + 1), ("goals", t + 1), ("rewards", t)):
        got = np.asarray(getattr(r, name)).shape[0]
        if got != n:
            raise DatasetError(f"episode {i}: {name} has {got} rows, expected {n} for {t} actions")
    if tuple(np.asarray(r.grid).shape[1:]) != grid_shape:
        raise DatasetError(f"episode {i}: grid shape {np.asarray(r.grid).shape[1:]} differs from {grid_shape} (one grid size per dataset)")
    if np.asarray(r.goals).shape[1:] != (g_max, 2):
        raise DatasetError(f"episode {i}: goals shape {np.asarray(r.goals).shape[1:]} differs from ({g_max}, 2)")


def _buffer(r: Any, i: int):
    from minari.data_collector.episode_buffer import EpisodeBuffer

    t = int(np.asarray(r.actions).shape[0])
    obs = {
        "grid": np.ascontiguousarray(r.grid, dtype=np.uint8),
        "pos": np.asarray(r.pos, dtype=np.int64),
        "direction": np.asarray(r.direction, dtype=np.int64),
        "carrying": np.asarray(r.carrying, dtype=np.int64),
        "goals": np.asarray(r.goals, dtype=np.int64),
        "mission": [str(r.mission)] * (t + 1),
    }
    terminations = np.zeros(t, dtype=bool)
    truncations = np.zeros(t, dtype=bool)
    if bool(r.success):
        terminations[-1] = True
    else:
        truncations[-1] = True
    return EpisodeBuffer(
        id=i,
        seed=int(r.seed),
        observations=obs,
        actions=np.asarray(r.actions, dtype=np.int64),
        rewards=np.asarray(r.rewards, dtype=np.float32),
        terminations=terminations,
        truncations=truncations,
        infos={},
    )


def _episode_metadata(r: Any) -> dict:
    """Per-episode attributes: success, ``hindsight`` where the goals were relabelled, and, where the
    record has them, the expert-action flags (one per action, 1 = the demonstrator's own, 0 = a perturbed
    expert's random action)."""
    m = {"success": bool(r.success)}
    if getattr(r, "hindsight", False):
        m["hindsight"] = True
    flags = getattr(r, "expert_action", None)
    if flags is not None:
        m["expert_action"] = np.asarray(flags, dtype=np.uint8)
    return m


def write_dataset(
    records: Sequence[Any],
    out_dir: str | os.PathLike,
    *,
    env_id: str | None = None,
    expert: str = "unknown",
    seed: int = 0,
    tokenizer: MissionTokenizer | None = None,
    extra: dict | None = None,
    overwrite: bool = False,
    env_spec: Any = None,
    _fail_after_minari: bool = False,
) -> Path:
    """Write ``records`` (EpisodeRecord-like) as a Minari dataset at ``out_dir``, atomically.

    The data is written into ``.<name>.tmp-<id>`` next to ``out_dir`` and renamed into place
    at the end. If ``out_dir`` already holds a dataset, ``DatasetError`` unless ``overwrite``;
    with ``overwrite`` the old dataset is replaced only after the new one is complete.
    ``extra`` is merged into the sidecar. Returns the dataset folder.
    """
    import minari

    out = Path(out_dir)
    if not re.fullmatch(r"[\w.\-]+-v\d+", out.name):
        raise DatasetError(f"dataset folder name {out.name!r} must end in -v<version> (a Minari id), e.g. GoToObjMazeS4-bot-500-s0-v0")
    records = list(records)
    if not records:
        raise DatasetError("write_dataset: no episodes to write")
    env_id = env_id or str(records[0].env_id)
    for i, r in enumerate(records):
        if str(r.env_id) != env_id:
            raise DatasetError(f"write_dataset: episode {i} is from {r.env_id!r}, the dataset is for {env_id!r}")
    grid_shape = tuple(np.asarray(records[0].grid).shape[1:])
    g_max = int(np.asarray(records[0].goals).shape[1])
    for i, r in enumerate(records):
        _check_record(r, i, grid_shape, g_max)
    if out.exists() and not overwrite:
        raise DatasetExistsError(f"{out} already exists; delete it or pass overwrite=True")
    tokenizer = tokenizer or MissionTokenizer()

    parent = out.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise DatasetError(f"cannot create the output folder {parent}: {e.strerror or e}") from None
    if not os.access(parent, os.W_OK):
        raise DatasetError(f"the output folder {parent} is not writable")
    _clean_stale_tmp(parent)  # also those of other datasets: a killed run of another never writes again

    tmp_root = parent / f".{out.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}"
    mid = f"{NAMESPACE}/{out.name}"
    try:
        tmp_root.mkdir()
        buffers = [_buffer(r, i) for i, r in enumerate(records)]
        n_steps = int(sum(len(b.rewards) for b in buffers))
        successes = [bool(r.success) for r in records]
        spec = env_spec if env_spec is not None else _env_spec_for(env_id)
        with _minari_root(tmp_root), warnings.catch_warnings():
            # Filled below: author, description, code link, algorithm. Not applicable: author
            # email, eval env, and the env spec when the suite id is not a gymnasium id.
            warnings.simplefilter("ignore", UserWarning)
            ds = minari.create_dataset_from_buffers(
                dataset_id=mid,
                buffer=buffers,
                env=spec,
                algorithm_name=f"{expert} expert" if expert != "random" else "random walk",
                author=AUTHOR,
                code_permalink=CODE_URL,
                action_space=action_space(),
                observation_space=observation_space(grid_shape, g_max),
                description=(
                    f"Adaptformer demonstrations: {len(records)} episodes of {env_id} by the {expert} "
                    f"expert, seeds from {seed}. Observations are MiniGrid's full symbolic grid "
                    f"(agent cell = (10, 0, dir)), agent pose, carried object type, remaining goal "
                    f"cells (-1 padded) and the mission text."
                ),
                jpeg_encoding=False,
            )
            ds.storage.update_episode_metadata([_episode_metadata(r) for r in records], range(len(records)))
            ds.storage.update_metadata(
                {"adaptformer_schema_version": SCHEMA_VERSION, "adaptformer_env_id": env_id}
            )
        if _fail_after_minari:  # test hook: simulate a crash mid-write
            raise RuntimeError("simulated failure during write_dataset")
        meta = {
            "schema_version": SCHEMA_VERSION,
            "dataset_id": mid,
            "env_id": env_id,
            "expert": expert,
            "seed": int(seed),
            "episodes": len(records),
            "total_steps": n_steps,
            "grid_size": list(grid_shape[:2]),
            "g_max": g_max,
            "successes": int(sum(successes)),
            "tokenizer": tokenizer.to_dict(),
            "minari_version": minari.__version__,
        }
        if extra:
            meta.update(extra)
        staged = tmp_root / NAMESPACE / out.name
        meta["data_sha256"] = _sha256(staged / "data" / "main_data.hdf5")
        with open(staged / SIDECAR, "w") as f:
            json.dump(meta, f, indent=1)
            f.flush()
            os.fsync(f.fileno())
        old = None
        if out.exists():
            old = parent / f".{out.name}.old-{uuid.uuid4().hex[:8]}"
            os.rename(out, old)
        try:
            os.rename(staged, out)
        except OSError:
            if out.exists():  # another process finished the same dataset first
                raise DatasetExistsError(f"{out} was written by another process meanwhile") from None
            raise
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    finally:
        shutil.rmtree(tmp_root, ignore_errors=True)
    return out
