"""Where the demonstration datasets live and what they are called: the dataset root, folder names
and Minari ids, the sidecar's name and schema version, the dataset errors, and the helpers the
writer and the reader share (checksum, Minari's root, temp folders of interrupted writes).
The format itself is described in ``storage``."""

from __future__ import annotations

import contextlib
import os
import shutil
import threading
from pathlib import Path

from adaptformer.envs.experts import EpisodeRecord

SCHEMA_VERSION = 1
SIDECAR = "adaptformer.json"
NAMESPACE = "adaptformer"
DEFAULT_ROOT = "./data/datasets"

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


def dataset_name(env_id: str, expert: str, episodes: int, seed: int, view: str = "full") -> str:
    """``GoToObjMazeS4-bot-500-s0-v0``: the dataset's folder name (Minari id without namespace; a Minari
    id has no dots, so a perturbed expert's ``bot_noise0.2`` is ``bot_noise0p2`` there); recorded in the
    agent's view (envs/view.py), ``GoToObjMazeS4-bot-agentview-500-s0-v0``."""
    safe_env = env_id.replace("/", "_")
    tag = "" if view == "full" else f"-{view}view"
    return f"{safe_env}-{str(expert).replace('.', 'p')}{tag}-{int(episodes)}-s{int(seed)}-v0"


def dataset_id(env_id: str, expert: str, episodes: int, seed: int, view: str = "full") -> str:
    """Minari dataset id, e.g. ``adaptformer/GoToObjMazeS4-bot-500-s0-v0``."""
    return f"{NAMESPACE}/{dataset_name(env_id, expert, episodes, seed, view)}"


def dataset_path(env_id: str, expert: str, episodes: int, seed: int, root: str | os.PathLike | None = None,
                 view: str = "full") -> Path:
    """Folder of the dataset for this request under ``root`` (see ``data_root``)."""
    return data_root(root) / NAMESPACE / dataset_name(env_id, expert, episodes, seed, view)


def is_complete(path: str | os.PathLike) -> bool:
    """True when ``path`` looks like a complete dataset (sidecar and Minari data present)."""
    p = Path(path)
    return (p / SIDECAR).is_file() and (p / "data" / "main_data.hdf5").is_file() and (p / "data" / "metadata.json").is_file()


def generate_hint(env_id: str | None, episodes: int | None = None, expert: str | None = None, seed: int | None = None,
                  view: str | None = None) -> str:
    cmd = f"adaptformer demos --env {env_id or '<ENV>'} --episodes {episodes or '<N>'}"
    if expert:
        cmd += f" --expert {expert}"
    if seed is not None:
        cmd += f" --seed {seed}"
    if view and view != "full":
        cmd += f" --view {view}"
    return cmd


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



def _sha256(path: Path) -> str:
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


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
