"""The settings of a fine-tuning run (``adaptformer finetune``) and its files: the run record
(``finetune.json``: the starting checkpoint and settings, a folder holds one run), its state
(``state.json``: the rounds done), the round checkpoints and buffer datasets (docs/online.md)."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

RUN_FILE = "finetune.json"  # the run's settings and starting checkpoint (a folder holds one run)
STATE_FILE = "state.json"  # the rounds finished so far, with their rollout statistics
ENTROPY_READINGS = ("gaussian", "policy")
# settings a resumed run may change: how many rounds, which maps evaluate, and how the work is done
RESUMABLE = ("rounds", "eval_every", "eval_envs", "eval_episodes", "eval_starts", "eval_split")
EVAL_SPLITS = ("test", "val")
# retired settings a recorded run may hold, with the last commit that runs them (docs/retired.md)
RETIRED_SETTINGS = {"relabel": ("farthest", "2cfc718")}
# settings added after runs were recorded, with the value those runs had (so they still resume)
ADDED_SETTINGS = {"cut_loops": False}


class FinetuneError(ValueError):
    """A user error (bad setting, checkpoint or run folder) reported in one line."""


@dataclass
class FinetuneSettings:
    env: str  # the level the rollouts run in (a suite row, e.g. GoToObjMazeS4G2Close)
    rounds: int = 5
    episodes: int = 100  # online episodes per round
    steps: int = 150  # fine-tuning batches per round
    batch_size: int = 64
    online_fraction: float = 0.5  # share of each batch from the replay buffer (the rest: demonstrations)
    buffer: int | None = None  # the newest episodes kept in the buffer (None: every round's)
    lr: float = 1e-4
    seed: int = 0  # seeds the rollouts' sampling and the fine-tuning's random streams
    temperature: float = 1.0  # of the rollouts' sampled actions and states
    entropy: str | None = None  # the entropy constraint's reading in the online phase (None: the checkpoint's)
    beta: float | None = None  # its bound (None: the checkpoint's)
    max_steps: int | None = None  # cap of an online episode (None: the level's own)
    preset: str = "paper"  # the rollouts' planner preset (configs/planners/); "paper": no planner plug-in
    planner: dict = field(default_factory=dict)  # planner overrides of the rollouts, on top of the preset
    eval_every: int = 0  # evaluate every N rounds (and round 0 and the last); 0: never
    eval_envs: list = field(default_factory=list)  # rows evaluated (default: the fine-tuned level)
    eval_episodes: int | None = None  # maps (trajectory rows) or initialisations per seed (instruction)
    eval_starts: int | None = None
    eval_split: str = "test"  # "test": the paper's test maps; "val": the validation maps (to choose settings on)
    cut_loops: bool = True  # the buffer keeps each episode without its loops (online/hindsight.py)

    def check(self) -> None:
        from adaptformer.envs import ONLINE_SEED_BASE, VAL_SEED_BASE

        for name in ("rounds", "episodes", "steps", "batch_size"):
            if int(getattr(self, name)) < 1:
                raise FinetuneError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(self, name)}")
        if not 0.0 <= self.online_fraction <= 1.0:
            raise FinetuneError(f"--online-fraction is a share of each batch in [0, 1], got {self.online_fraction}")
        if self.lr <= 0 or self.temperature <= 0:
            raise FinetuneError("--lr and --temperature must be > 0")
        if self.entropy is not None and self.entropy not in ENTROPY_READINGS:
            raise FinetuneError(f"--entropy must be one of {', '.join(ENTROPY_READINGS)}, got {self.entropy!r}")
        for name in ("buffer", "max_steps", "eval_episodes", "eval_starts"):
            value = getattr(self, name)
            if value is not None and int(value) < 1:
                raise FinetuneError(f"--{name.replace('_', '-')} must be >= 1, got {value}")
        if self.eval_split not in EVAL_SPLITS:
            raise FinetuneError(f"--eval-split must be one of {', '.join(EVAL_SPLITS)}, got {self.eval_split!r}")
        if self.eval_every < 0:
            raise FinetuneError(f"--eval-every must be >= 0, got {self.eval_every}")
        if ONLINE_SEED_BASE + self.rounds * self.episodes > VAL_SEED_BASE:
            raise FinetuneError(f"{self.rounds} rounds x {self.episodes} episodes would reach the validation maps "
                                f"(seeds from {VAL_SEED_BASE}): use fewer")

    def online_seeds(self, round_: int) -> list[int]:
        """The maps of round ``round_`` (1-based): the same for every training seed, so runs pair."""
        from adaptformer.envs import ONLINE_SEED_BASE

        first = ONLINE_SEED_BASE + (round_ - 1) * self.episodes
        return list(range(first, first + self.episodes))


def _write_json(path: Path, data: dict) -> None:
    from adaptformer.evaluation.report import atomic_write_text

    atomic_write_text(path, json.dumps(data, indent=1, default=_jsonable) + "\n")


def _jsonable(value):
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.floating,)):
        return float(value)
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON: {type(value).__name__}")


def round_checkpoint(run: Path, round_: int) -> Path:
    return Path(run) / "checkpoints" / f"round-{round_:03d}.ckpt"


def buffer_dataset(run: Path, env: str, round_: int) -> Path:
    return Path(run) / "buffer" / f"{env}-online-r{round_:03d}-v0"


def read_state(run: Path) -> dict:
    p = Path(run) / STATE_FILE
    if not p.exists():
        return {"rounds_done": 0, "rounds": []}
    try:
        return json.loads(p.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise FinetuneError(f"{p} is unreadable ({type(err).__name__}): restore it or start another --out") from None


def describe_model(raw: dict) -> dict:
    """What the curve's rows say of the starting checkpoint (its dict): its level, goal source and entropy
    reading."""
    hp = raw.get("hyper_parameters", {})
    entropy = (hp.get("plugins") or {}).get("entropy")
    return {"train_env": raw.get("adaptformer_train_env"), "goal_source": hp.get("goal_source"),
            "entropy": None if entropy in (None, False) else dict(entropy).get("measure", "gaussian")}


def open_run(run: Path, ckpt: Path, settings: FinetuneSettings, train_seed: int | None, start_model: dict) -> dict:
    """The run record of folder ``run``: made for a new run; for an existing one, checked to be this
    run (the same starting checkpoint and settings, but for RESUMABLE ones), else one line."""
    from adaptformer.data.storage import _sha256
    from adaptformer.evaluation.report import code_version

    run = Path(run)
    if run.exists() and not run.is_dir():
        raise FinetuneError(f"--out {run} is a file, not a folder: pass a folder path")
    record = {"checkpoint": str(ckpt), "checkpoint_sha256": _sha256(ckpt), "train_seed": train_seed,
              "start_model": start_model, "settings": asdict(settings), "code": code_version()}
    p = run / RUN_FILE
    if not p.exists():
        if run.exists() and any(run.iterdir()):
            raise FinetuneError(f"--out {run} holds files but no {RUN_FILE}: it is not a fine-tuning run; "
                                "pass an empty or new folder")
        run.mkdir(parents=True, exist_ok=True)
        _write_json(p, record)
        return record
    try:
        old = json.loads(p.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise FinetuneError(f"{p} is unreadable ({type(err).__name__}): restore it or pass another --out") from None
    if old.get("checkpoint_sha256") != record["checkpoint_sha256"]:
        raise FinetuneError(f"--out {run} holds the fine-tuning of another checkpoint ({old.get('checkpoint')}): "
                            "pass another --out, or that --ckpt to resume it")
    mine, theirs = record["settings"], old.get("settings", {})
    for key, (kept, commit) in RETIRED_SETTINGS.items():
        if theirs.get(key, kept) != kept:
            raise FinetuneError(f"--out {run} holds a run with {key}={theirs[key]!r}, a retired setting (docs/retired.md): "
                                f"resume it with adaptformer at commit {commit}, or pass another --out")
    for key in mine:
        their = theirs.get(key, ADDED_SETTINGS.get(key))
        if key not in RESUMABLE and mine[key] != their:
            raise FinetuneError(f"--out {run} holds a run with {key}={their!r}, not {mine[key]!r}: "
                                "pass another --out, or the same settings to resume it")
    if train_seed is not None and old.get("train_seed") not in (None, train_seed):
        raise FinetuneError(f"--out {run} holds a run of training seed {old.get('train_seed')}, not {train_seed}")
    merged = {**old, "settings": {**theirs, **{k: mine[k] for k in RESUMABLE}}}
    merged.setdefault("start_model", record["start_model"])  # runs recorded before it was
    if merged != old:
        _write_json(p, merged)
    return merged
