"""Minari datasets as training data: adaptformer's own, and the BabyAI / MiniGrid layout of the community's
``minigrid/BabyAI-<Level>/optimal-fullobs-v0`` sets.

That layout holds, per step, ``image (W, H, 3)`` (the full grid encoding of ``FullyObsWrapper``, the
agent's cell ``(10, 0, direction)``), ``direction`` and ``mission`` (a ``Text`` space), and
``Discrete(7)`` actions. What the model trains on beyond that is derived from it by the code that
labels the suite's demonstrations: each episode is replayed from its first grid through MiniGrid's
dynamics and BabyAI's verifier (``envs.replay``), recorded by the demonstrations' recorder
(``extract_state``: the agent's cell, direction, carried object; ``padded_goals``: the goal cells),
and every replayed grid and direction is checked against the recorded one.

The partial-view layout of the ``optimal-v0`` sets (``image (7, 7, 3)``, the agent's egocentric view)
is read for ``view: agent`` (envs/view.py): the view holds no map and no pose, so each episode is replayed
on its level from its recorded seed (the dataset's env spec and episode seeds), every replayed view
checked against the recorded one, and recorded with the belief of what the agent has seen. A full-grid
set read for ``view: agent`` is replayed from its first grid as above and recorded the same way, so both
layouts of the same episodes give the same windows.

``open_dataset(ID_OR_PATH, VIEW)`` checks a dataset's layout from its metadata and first observation, so a
dataset of another view or a foreign one ends in one line before any training.
``write_babyai_dataset`` writes the BabyAI bot's episodes in that layout (or the partial view's) through
Minari's own writer.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from adaptformer import shorten

from .storage import SIDECAR, DatasetError, DatasetExistsError, _minari_root, check_metadata, load_dataset
from .tokenizer import MissionTokenizer

LAYOUT = "image (W, H, 3): FullyObsWrapper's full grid encoding, direction, mission"
DONE_ACTION = 6  # MiniGrid's "done": no effect on the grid; dropped from the episodes
_ACTION_NAMES = ("left", "right", "forward", "pickup", "drop", "toggle", "done")


def minari_root() -> Path:
    """Minari's dataset root: ``$MINARI_DATASETS_PATH``, else ``~/.minari/datasets`` (where ``minari download`` writes)."""
    root = os.environ.get("MINARI_DATASETS_PATH")
    return Path(root).expanduser() if root else Path.home() / ".minari" / "datasets"


def resolve_dataset(id_or_path: str | os.PathLike) -> Path:
    """The folder of a Minari dataset (the one holding ``data/``): a folder path, or a Minari id under
    :func:`minari_root`. One-line ``DatasetError`` when there is none."""
    text = str(id_or_path).strip()
    if not text:
        raise DatasetError("data.dataset is empty: pass a Minari dataset id (e.g. minigrid/BabyAI-GoToLocal/optimal-fullobs-v0) or a dataset folder")
    p = Path(text).expanduser()
    if p.is_dir():
        if (p / "data" / "metadata.json").is_file():
            return p.absolute()
        if p.name == "data" and (p / "metadata.json").is_file():
            return p.parent.absolute()
        raise DatasetError(f"{p} is a folder but not a Minari dataset (no data/metadata.json): pass the dataset folder that holds data/")
    if p.exists():
        raise DatasetError(f"{p} is a file: pass a Minari dataset folder (the one holding data/) or a Minari dataset id")
    if p.is_absolute() or text.startswith((".", "~")):
        raise DatasetError(f"{p} does not exist: pass a Minari dataset folder (the one holding data/) or a Minari dataset id")
    q = minari_root() / text
    if (q / "data" / "metadata.json").is_file():
        return q.absolute()
    raise DatasetError(f"dataset {text!r} not found: neither a folder nor a Minari dataset under {minari_root()}; "
                       f"download it with `minari download {text}`, or pass its folder")


def _space_summary(space) -> str:
    import gymnasium as gym

    if isinstance(space, gym.spaces.Dict):
        return "a Dict of " + ", ".join(f"{k} {_space_summary(v)}" for k, v in space.spaces.items())
    if isinstance(space, gym.spaces.Box):
        return f"Box{tuple(space.shape)}"
    return type(space).__name__ + (f"({space.n})" if isinstance(space, gym.spaces.Discrete) else "")


@dataclass
class DatasetSource:
    """A checked dataset: what it is and how to read it (``load``)."""

    path: Path  # dataset folder (holds data/)
    # "adaptformer" (own layout, with its sidecar), "fullobs" (the BabyAI / MiniGrid full-grid layout) or
    # "partial" (its partial-view layout)
    kind: str
    env_id: str | None  # the level it was recorded on (a suite name or a gymnasium id), None if not recorded
    grid_shape: tuple[int, int]
    episodes: int
    dataset_id: str | None
    view: str = "full"  # the states it gives (envs/view.py)

    def load(self) -> tuple[list, dict]:
        """``(episodes, metadata)``: EpisodeRecords and a sidecar-like dict (``tokenizer``, ``grid_size``, ...)."""
        if self.kind == "adaptformer":
            return load_dataset(self.path)
        if self.kind == "partial":
            records, dropped = load_partial(self.path, self.env_id)
        else:
            records, dropped = load_fullobs(self.path, self.env_id, self.view)
        self.episodes = len(records)  # episodes of no action are skipped
        self.grid_shape = tuple(int(v) for v in records[0].grid.shape[1:3])
        meta = {"layout": self.kind, "dataset": str(self.path), "dataset_id": self.dataset_id, "env_id": self.env_id,
                "episodes": len(records), "grid_size": list(self.grid_shape), "tokenizer": MissionTokenizer().to_dict(),
                "successes": int(sum(r.success for r in records)), "done_steps_dropped": dropped, "view": self.view}
        return records, meta

    def describe(self) -> str:
        what = {"adaptformer": "adaptformer layout", "fullobs": "BabyAI/MiniGrid full-grid layout",
                "partial": "BabyAI/MiniGrid partial-view layout"}[self.kind]
        return (f"{self.dataset_id or self.path}: {self.episodes} episodes of {self.env_id or 'an unrecorded level'} "
                f"({what}, {self.grid_shape[0]}x{self.grid_shape[1]} grid, the {self.view} view)")


def _read_minari_metadata(path: Path) -> dict:
    try:
        with open(path / "data" / "metadata.json") as f:
            raw = json.load(f)
    except (OSError, json.JSONDecodeError) as e:
        raise DatasetError(f"{path}/data/metadata.json is unreadable ({type(e).__name__}): the dataset is damaged; download it again") from None
    if not isinstance(raw, dict):
        raise DatasetError(f"{path}/data/metadata.json is not a JSON object: the dataset is damaged; download it again")
    return raw


def _env_id(raw: dict) -> str | None:
    spec = raw.get("env_spec")
    try:
        return str(json.loads(spec)["id"]) if isinstance(spec, str) else None
    except (ValueError, KeyError, TypeError):
        return None


def open_dataset(id_or_path: str | os.PathLike, view: str = "full") -> DatasetSource:
    """Resolve and check a dataset (metadata and first observation only) for training on ``view``
    (envs/view.py); one-line ``DatasetError`` for one of another view, a foreign or a damaged one, naming
    what it holds and what is needed."""
    import gymnasium as gym
    from minari.serialization import deserialize_space

    path = resolve_dataset(id_or_path)
    if (path / SIDECAR).is_file():
        meta = check_metadata(path)
        held = meta.get("view", "full")
        if held != view:
            raise DatasetError(f"{path} holds states of the {held} view; this run trains on the {view} view: pass "
                               f"--data.view {held}, or generate a dataset with `adaptformer demos --view {view}`")
        return DatasetSource(path, "adaptformer", meta.get("env_id"), tuple(int(v) for v in meta["grid_size"][:2]),
                             int(meta.get("episodes", 0)), meta.get("dataset_id"), held)
    raw = _read_minari_metadata(path)
    try:
        obs_space = deserialize_space(raw["observation_space"])
        act_space = deserialize_space(raw["action_space"])
    except Exception as e:  # noqa: BLE001 - any unreadable space is one line
        raise DatasetError(f"{path} records no readable observation / action space ({type(e).__name__}: "
                           f"{shorten(str(e), 80)}); adaptformer reads the layout {LAYOUT}") from None
    keys = set(obs_space.spaces) if isinstance(obs_space, gym.spaces.Dict) else set()
    if {"grid", "pos", "goals"} <= keys:
        raise DatasetError(f"{path} has adaptformer's observation keys but no {SIDECAR}: it is incomplete; regenerate it with `adaptformer demos`")
    if not {"image", "direction", "mission"} <= keys:
        raise DatasetError(f"{path} holds observations {_space_summary(obs_space)}; adaptformer trains on the BabyAI/MiniGrid "
                           f"layout ({LAYOUT}, as minigrid/BabyAI-<Level>/optimal-fullobs-v0) or on its own datasets")
    image = obs_space["image"]
    if not isinstance(image, gym.spaces.Box) or len(image.shape) != 3 or image.shape[2] != 3:
        raise DatasetError(f"{path}: its image is {_space_summary(image)}, not a grid encoding (W, H, 3); adaptformer needs {LAYOUT}")
    if not (isinstance(act_space, gym.spaces.Discrete) and int(act_space.n) == 7):
        raise DatasetError(f"{path}: its actions are {_space_summary(act_space)}, not MiniGrid's Discrete(7)")
    first = _first_image(path)
    if first.size and int(first[..., 0].max()) > 10:
        raise DatasetError(f"{path}: its image holds pixel values up to {int(first[..., 0].max())}: an RGB rendering, "
                           f"not MiniGrid's grid encoding; adaptformer needs {LAYOUT}")
    agents = int((first[..., 0] == 10).sum())
    if agents == 0:
        if view == "full":
            raise DatasetError(
                f"{path} holds the agent's partial view (image {tuple(image.shape)} with no agent cell, as the "
                f"minigrid/BabyAI-<Level>/optimal-v0 sets); the full view needs the whole grid: train on it with "
                f"--data.view agent, or use the level's optimal-fullobs-v0 set (FullyObsWrapper observations)")
        env_id = _env_id(raw)
        if env_id is None:
            raise DatasetError(f"{path} records no env spec: its partial views cannot be replayed on a level to "
                               f"derive the map and the pose; use a dataset that records its env (as Minari's writer does)")
        grid = _level_shape(env_id, path)
        return DatasetSource(path, "partial", env_id, grid, int(raw.get("total_episodes", 0)), raw.get("dataset_id"),
                             "agent")
    if agents > 1:
        raise DatasetError(f"{path}: its first image holds {agents} agent cells; a full grid encoding holds one")
    return DatasetSource(path, "fullobs", _env_id(raw), (int(image.shape[0]), int(image.shape[1])),
                         int(raw.get("total_episodes", 0)), raw.get("dataset_id"), view)


def _level(env_id: str, path: Path):
    """The level a partial-view dataset was recorded on, made to replay it (one line where it cannot be)."""
    import gymnasium as gym

    from adaptformer.envs import UnknownEnvError, make_env

    try:
        return make_env(env_id)
    except (UnknownEnvError, gym.error.Error) as e:
        raise DatasetError(f"{path} was recorded on {env_id!r}, which cannot be made here ({shorten(str(e), 80)}): "
                           f"its partial views cannot be replayed") from None


def _level_shape(env_id: str, path: Path) -> tuple[int, int]:
    env = _level(env_id, path)
    try:
        u = env.unwrapped
        return int(u.width), int(u.height)
    finally:
        env.close()


def _storage(path: Path):
    from minari.dataset.minari_storage import MinariStorage

    try:
        return MinariStorage.read(path / "data")
    except Exception as e:  # noqa: BLE001
        raise DatasetError(f"{path} cannot be read by Minari ({type(e).__name__}: {shorten(str(e), 100)}); download it again") from None


def _first_image(path: Path) -> np.ndarray:
    storage = _storage(path)
    if int(storage.total_episodes) < 1:
        raise DatasetError(f"{path} holds no episodes")
    try:
        ep = next(iter(storage.get_episodes([0])))
        return np.asarray(ep["observations"]["image"][0])
    except Exception as e:  # noqa: BLE001
        raise DatasetError(f"{path}/data is corrupt or truncated ({type(e).__name__}); download it again") from None


def _action(actions, image, t: int, where: str) -> int | None:
    """Step t's action, None for a done that changed nothing (dropped); one line for one outside MiniGrid's."""
    a = int(actions[t])
    if a == DONE_ACTION and np.array_equal(image[t + 1], image[t]):
        return None
    if not 0 <= a < DONE_ACTION:
        raise DatasetError(f"{where}: step {t} holds action {a}, outside MiniGrid's 0-5 (and a no-op done, 6)")
    return a


def label_episode(image, direction, mission: str, actions, rewards, success: bool, *, env_id, seed: int, where: str,
                  view: str = "full"):
    """Replay one recorded episode from its first grid and record it as the demonstrations are recorded
    (``view`` agent: its states the belief of what the agent saw, envs/view.py).

    Returns ``(EpisodeRecord, done steps dropped)``; one-line ``DatasetError`` where the replay does not
    reproduce a recorded grid or direction, the mission cannot be read, or the success flags differ."""
    from adaptformer.envs.experts import _Recorder
    from adaptformer.envs.replay import MissionParseError, ReplayLevel, parse_mission
    from adaptformer.envs.state import extract_state

    try:
        instrs = parse_mission(mission)
    except MissionParseError:
        instrs = None
    if instrs is None and not (np.asarray(image[0])[..., 0] == 8).any():
        raise DatasetError(f"{where}: cannot label its goals: its mission {shorten(mission, 80)!r} is neither a BabyAI "
                           f"instruction (go to / open / pick up / put next to) nor a goal-square mission")
    try:
        env = ReplayLevel(image[0], mission, instrs)
        env.reset(seed=0)
    except (ValueError, KeyError, AssertionError) as e:
        raise DatasetError(f"{where}: its first image is not a MiniGrid grid encoding ({shorten(str(e), 80)})") from None
    missing = env.unmatched()
    if missing:
        raise DatasetError(f"{where}: its mission {mission!r} names a {missing[0]}, which its first grid does not hold")
    rec = _Recorder(env, view)
    # the recorded full grids are checked against the replay's (the record holds the belief under view agent)
    replayed = (lambda: rec.states[-1]) if view == "full" else (lambda: extract_state(env))
    first = replayed()
    if not np.array_equal(first["grid"], image[0]) or first["direction"] != int(direction[0]):
        raise DatasetError(f"{where}: its first grid and direction disagree (direction {int(direction[0])})")
    kept, dropped = [], 0
    T = len(actions)
    for t in range(T):
        a = _action(actions, image, t, where)
        if a is None:
            dropped += 1
            continue
        if env.mission_done:
            raise DatasetError(f"{where}: replayed with its mission, it is complete before step {t}, yet it goes on")
        rec.step(a)
        state = replayed()
        if not np.array_equal(state["grid"], image[t + 1]) or state["direction"] != int(direction[t + 1]):
            raise DatasetError(f"{where}: step {t} ({_ACTION_NAMES[a]}) replayed from its first grid does not give its "
                               f"recorded grid: not a MiniGrid recording of full grids, or damaged")
        kept.append(float(rewards[t]))
    if bool(env.mission_done) != bool(success):
        raise DatasetError(f"{where}: it is recorded as {'a success' if success else 'no success'}, its replay with "
                           f"mission {mission!r} as {'a success' if env.mission_done else 'no success'}")
    out = rec.record(env_id, seed, bool(success))
    out.rewards = np.asarray(kept, dtype=np.float32)
    return out, dropped


def _episodes(path: Path) -> tuple[list, list]:
    storage = _storage(path)
    n = int(storage.total_episodes)
    try:
        seeds = [m.get("seed") for m in storage.get_episode_metadata(range(n))]
        episodes = list(storage.get_episodes(range(n)))
    except Exception as e:  # noqa: BLE001
        raise DatasetError(f"{path}/data is corrupt or truncated ({type(e).__name__}); download it again") from None
    return seeds, episodes


def _steps(ep, where: str):
    """(image, direction, actions, missions, rewards, success) of one stored episode, shapes checked."""
    o = ep["observations"]
    image = np.asarray(o["image"])
    direction = np.asarray(o["direction"]).reshape(-1)
    actions = np.asarray(ep["actions"]).reshape(-1)
    missions = list(o["mission"])
    T = len(actions)
    if image.ndim != 4 or image.shape[0] != T + 1 or direction.shape[0] != T + 1 or len(missions) != T + 1:
        raise DatasetError(f"{where} holds {image.shape[0]} images, {direction.shape[0]} directions and "
                           f"{len(missions)} missions for {T} actions (T + 1 of each needed): damaged")
    rewards = np.asarray(ep["rewards"], dtype=np.float32).reshape(-1)
    success = T > 0 and bool(np.asarray(ep["terminations"]).reshape(-1)[-1]) and float(rewards[-1]) > 0
    return image, direction, actions, missions, rewards, success


def replay_partial(image, direction, mission: str, actions, rewards, success: bool, *, env, env_id: str, seed,
                   where: str):
    """Replay one partial-view episode on its level from its seed and record it with the belief of the
    agent's view (``_Recorder(env, "agent")``); ``(EpisodeRecord, done steps dropped)``. One-line
    ``DatasetError`` where the seed is missing or a replayed view, direction or mission differs from the
    recorded one (the pose cannot be derived then)."""
    import contextlib
    import io

    from adaptformer.envs.experts import _Recorder

    if seed is None:
        raise DatasetError(f"{where} records no seed: its level cannot be replayed to derive the map and the pose "
                           f"from partial views; use the level's optimal-fullobs-v0 set with --data.view agent")
    with contextlib.redirect_stdout(io.StringIO()):
        obs, _ = env.reset(seed=int(seed))
    u = env.unwrapped
    if (not np.array_equal(np.asarray(obs["image"]), image[0]) or int(obs["direction"]) != int(direction[0])
            or str(obs["mission"]) != mission):
        raise DatasetError(f"{where}: {env_id} reset with its seed {seed} does not give its first view and mission: "
                           f"recorded on another level or version, so the pose cannot be derived by replay")
    rec = _Recorder(env, "agent")
    kept, dropped, won = [], 0, False
    for t in range(len(actions)):
        a = _action(actions, image, t, where)
        if a is None:
            dropped += 1
            continue
        if won:
            raise DatasetError(f"{where}: replayed from its seed, it is complete before step {t}, yet it goes on")
        r, _, _ = rec.step(a)
        won = won or r > 0
        view = u.gen_obs()
        if not np.array_equal(np.asarray(view["image"]), image[t + 1]) or int(view["direction"]) != int(direction[t + 1]):
            raise DatasetError(f"{where}: step {t} ({_ACTION_NAMES[a]}) replayed from seed {seed} does not give its "
                               f"recorded view: the pose cannot be derived by replay (another level version, or damaged)")
        kept.append(float(rewards[t]))
    if won != bool(success):
        raise DatasetError(f"{where}: it is recorded as {'a success' if success else 'no success'}, its replay from "
                           f"seed {seed} as {'a success' if won else 'no success'}")
    out = rec.record(env_id, -1 if seed is None else int(seed), bool(success))
    out.rewards = np.asarray(kept, dtype=np.float32)
    return out, dropped


def _load(path: Path, replay) -> tuple[list, int]:
    """Every episode of a stored dataset through ``replay(image, direction, mission, actions, rewards,
    success, seed, where) -> (EpisodeRecord, done steps dropped)``; and the done steps dropped in all.
    Episodes of no action are skipped."""
    seeds, episodes = _episodes(path)
    records, dropped = [], 0
    for i, (seed, ep) in enumerate(zip(seeds, episodes)):
        where = f"{path} episode {i}"
        image, direction, actions, missions, rewards, success = _steps(ep, where)
        if len(actions) == 0:
            continue
        rec, k = replay(image, direction, str(missions[0]), actions, rewards, success, seed, where)
        dropped += k
        if len(rec.actions):
            records.append(rec)
    if not records:
        raise DatasetError(f"{path} holds no episode with an action")
    return records, dropped


def load_partial(path: Path, env_id: str) -> tuple[list, int]:
    """Every episode of a dataset in the partial-view layout, replayed on its level (see
    :func:`replay_partial`); and the number of done steps dropped."""
    env = _level(env_id, path)
    try:
        return _load(path, lambda *ep: replay_partial(*ep[:6], env=env, env_id=env_id, seed=ep[6], where=ep[7]))
    finally:
        env.close()


def load_fullobs(path: Path, env_id: str | None = None, view: str = "full") -> tuple[list, int]:
    """Every episode of a dataset in the BabyAI / MiniGrid full-grid layout, labelled (see
    :func:`label_episode`; ``view`` agent: recorded with the belief); and the number of done steps dropped."""
    return _load(path, lambda *ep: label_episode(*ep[:6], env_id=env_id, seed=-1 if ep[6] is None else int(ep[6]),
                                                 where=ep[7], view=view))


def write_babyai_dataset(env_id: str, seeds: Sequence[int], root: str | os.PathLike, dataset_id: str | None = None,
                         *, full: bool = True, max_steps: int | None = None) -> Path:
    """The BabyAI bot's episodes of a BabyAI level on ``seeds``, written by Minari's writer
    (``create_dataset_from_buffers``) in the layout of the community's sets: ``FullyObsWrapper``
    observations (``full``, the optimal-fullobs-v0 sets) or the agent's own 7x7 view (the optimal-v0
    sets), each with direction and the mission as a ``Text`` space; ``Discrete(7)`` actions, the env's
    rewards, terminations and truncations. Seeds where the bot gives up are left out.

    ``env_id``: a gymnasium BabyAI id or a suite name; the dataset goes to ``<root>/<dataset_id>``
    (default ``minigrid/<Level>/optimal-fullobs-v0`` or ``.../optimal-v0``), which is returned."""
    import contextlib
    import io
    import warnings

    import gymnasium as gym
    import minari
    from gymnasium.spaces.text import alphanumeric
    from minari.data_collector.episode_buffer import EpisodeBuffer
    from minigrid.wrappers import FullyObsWrapper

    from adaptformer.envs import ENV_INFO, full_id, make_env
    from adaptformer.envs.experts import _bot_actions
    from adaptformer.envs.registry import resolve_env

    name = resolve_env(env_id)
    gym_id = full_id(name) if name in ENV_INFO else name
    kind = "optimal-fullobs-v0" if full else "optimal-v0"
    dataset_id = dataset_id or f"minigrid/{gym_id.split('/')[-1].removesuffix('-v0')}/{kind}"
    env = FullyObsWrapper(make_env(name)) if full else make_env(name)
    buffers = []
    try:
        for s in seeds:
            with contextlib.redirect_stdout(io.StringIO()):
                obs, _ = env.reset(seed=int(s))
            u = env.unwrapped
            steps = [obs]
            actions, rewards, term, trunc = [], [], False, False
            limit = u.max_steps if max_steps is None else min(int(max_steps), u.max_steps)
            for a in _bot_actions(env, limit):
                if a is None:
                    break
                obs, r, term, trunc, _ = env.step(a)
                steps.append(obs)
                actions.append(a)
                rewards.append(float(r))
                if term or trunc:
                    break
            if not (term or trunc) or not actions:
                continue  # the bot gave up
            n = len(actions)
            buffers.append(EpisodeBuffer(
                id=len(buffers), seed=int(s),
                observations={"image": np.stack([o["image"] for o in steps]).astype(np.uint8),
                              "direction": np.array([int(o["direction"]) for o in steps], dtype=np.int64),
                              "mission": [str(o["mission"]) for o in steps]},
                actions=np.asarray(actions, dtype=np.int64), rewards=np.asarray(rewards, dtype=np.float32),
                terminations=np.array([False] * (n - 1) + [bool(term)]),
                truncations=np.array([False] * (n - 1) + [bool(trunc and not term)]), infos={}))
        image_shape = tuple(int(v) for v in steps[0]["image"].shape)
    finally:
        env.close()
    if not buffers:
        raise DatasetError(f"the BabyAI bot solved none of the {len(seeds)} seeds of {name}")
    obs_space = gym.spaces.Dict({
        "direction": gym.spaces.Discrete(4),
        "image": gym.spaces.Box(0, 255, image_shape, dtype=np.uint8),
        # Minari cannot serialise MiniGrid's MissionSpace: the community's sets record a Text space
        "mission": gym.spaces.Text(max_length=256, charset=str(alphanumeric) + " ,"),
    })
    out = Path(root).expanduser().absolute()
    if (out / dataset_id).exists():
        raise DatasetExistsError(f"{out / dataset_id} already exists; delete it or pass another dataset_id")
    with _minari_root(out), warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
        warnings.simplefilter("ignore", UserWarning)  # no author email / eval env: not applicable
        minari.create_dataset_from_buffers(
            dataset_id=dataset_id, buffer=buffers, env=gym.spec(gym_id), algorithm_name="BabyAI bot",
            author="adaptformer", code_permalink="https://github.com/adaptformer/adaptformer",
            action_space=gym.spaces.Discrete(7), observation_space=obs_space,
            description=f"The BabyAI bot's episodes of {gym_id} on {len(buffers)} seeds, with "
                        f"{'FullyObsWrapper' if full else 'partial-view'} observations, in the layout of "
                        f"minigrid/BabyAI-<Level>/{kind}.",
            jpeg_encoding=False)
    return out / dataset_id


__all__ = ["DatasetSource", "LAYOUT", "label_episode", "load_fullobs", "load_partial", "replay_partial", "minari_root", "open_dataset",
           "resolve_dataset", "write_babyai_dataset"]
