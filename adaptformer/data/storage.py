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
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import threading
import uuid
import warnings
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from adaptformer import shorten
from adaptformer.envs.experts import EpisodeRecord

from .tokenizer import MissionTokenizer

SCHEMA_VERSION = 1
SIDECAR = "adaptformer.json"
NAMESPACE = "adaptformer"
DEFAULT_ROOT = "./data/datasets"
CODE_URL = "https://github.com/adaptformer/adaptformer"
AUTHOR = "adaptformer"

_env_lock = threading.Lock()


class DatasetError(ValueError):
    """A dataset is missing, corrupt, of another schema version or of another environment."""


class DatasetExistsError(DatasetError):
    """The target folder already holds a dataset (and ``overwrite`` was not asked)."""


# An episode read back from disk is the recorder's own type: one definition of the fields.
StoredEpisode = EpisodeRecord


# ----------------------------------------------------------------------------- locations


def data_root(root: str | os.PathLike | None = None) -> Path:
    """Dataset root: the argument, else ``$ADAPTFORMER_DATA``, else ``./data/datasets``."""
    if root is None:
        root = os.environ.get("ADAPTFORMER_DATA") or DEFAULT_ROOT
    return Path(root).expanduser().absolute()  # Minari joins relative roots twice


def dataset_name(env_id: str, expert: str, episodes: int, seed: int) -> str:
    """``GoToObjMazeS4-bot-500-s0-v0``: the dataset's folder name (Minari id without namespace; a Minari
    id has no dots, so a perturbed expert's ``bot_noise0.2`` is ``bot_noise0p2`` there)."""
    safe_env = env_id.replace("/", "_")
    return f"{safe_env}-{str(expert).replace('.', 'p')}-{int(episodes)}-s{int(seed)}-v0"


def dataset_id(env_id: str, expert: str, episodes: int, seed: int) -> str:
    """Minari dataset id, e.g. ``adaptformer/GoToObjMazeS4-bot-500-s0-v0``."""
    return f"{NAMESPACE}/{dataset_name(env_id, expert, episodes, seed)}"


def dataset_path(env_id: str, expert: str, episodes: int, seed: int, root: str | os.PathLike | None = None) -> Path:
    """Folder of the dataset for this request under ``root`` (see ``data_root``)."""
    return data_root(root) / NAMESPACE / dataset_name(env_id, expert, episodes, seed)


def is_complete(path: str | os.PathLike) -> bool:
    """True when ``path`` looks like a complete dataset (sidecar and Minari data present)."""
    p = Path(path)
    return (p / SIDECAR).is_file() and (p / "data" / "main_data.hdf5").is_file() and (p / "data" / "metadata.json").is_file()


def generate_hint(env_id: str | None, episodes: int | None = None, expert: str | None = None, seed: int | None = None) -> str:
    cmd = f"adaptformer demos --env {env_id or '<ENV>'} --episodes {episodes or '<N>'}"
    if expert:
        cmd += f" --expert {expert}"
    if seed is not None:
        cmd += f" --seed {seed}"
    return cmd


# ----------------------------------------------------------------------------- spaces


def observation_space(grid_shape: Sequence[int], g_max: int):
    from adaptformer.envs.wrappers import symbolic_observation_space

    return symbolic_observation_space(grid_shape, g_max)


def action_space():
    import gymnasium as gym

    # MiniGrid's 7 actions; the stored demonstrations use 0..5 only.
    return gym.spaces.Discrete(7)


@contextlib.contextmanager
def _minari_root(path: Path):
    """Point Minari at ``path`` for the duration of the block (process-wide env var, locked)."""
    with _env_lock:
        old = os.environ.get("MINARI_DATASETS_PATH")
        os.environ["MINARI_DATASETS_PATH"] = str(path)
        try:
            yield
        finally:
            if old is None:
                os.environ.pop("MINARI_DATASETS_PATH", None)
            else:
                os.environ["MINARI_DATASETS_PATH"] = old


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


def _sha256(path: Path) -> str:
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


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


def _clean_stale_tmp(parent: Path, name: str = "*") -> None:
    """Remove the temp folders of earlier interrupted writes (of any dataset in ``parent`` by default)
    whose process is gone."""
    for p in parent.glob(f".{name}.tmp-*"):
        try:
            pid = int(p.name.rsplit(".tmp-", 1)[1].split("-")[0])
        except (IndexError, ValueError):
            continue
        if pid == os.getpid() or not _pid_alive(pid):
            shutil.rmtree(p, ignore_errors=True)


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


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


def check_metadata(path: str | os.PathLike, env_id: str | None = None, expected: dict | None = None) -> dict:
    """Validate a dataset folder's sidecar without reading the episodes; returns it.

    ``env_id``: the dataset must be of this env. ``expected``: other sidecar keys that must
    match (e.g. ``{"expert": "bot", "seed": 0, "episodes": 500}``). One-line ``DatasetError``.
    """
    p = Path(path)
    exp = expected or {}
    if not p.exists():
        hint = generate_hint(env_id, exp.get("episodes"), exp.get("expert"), exp.get("seed"))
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
        if meta.get(k) != v:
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
