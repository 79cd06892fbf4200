"""LightningDataModule over the demonstration windows (batch format: docs/architecture.md)."""

from __future__ import annotations

import contextlib
import io
import os
from pathlib import Path

import lightning.pytorch as pl
import numpy as np
import torch
from lightning.pytorch.utilities import rank_zero_info
from torch.utils.data import DataLoader, Dataset, DistributedSampler

from adaptformer import VIEWS

from .storage import check_metadata, dataset_path, load_dataset
from .tokenizer import MissionTokenizer
from .windows import WindowDataset, split_episodes


class _Batched(Dataset):
    """Index a WindowDataset by whole batches (one gather per batch, no per-item collate)."""

    def __init__(self, windows: WindowDataset):
        self.windows = windows

    def __len__(self) -> int:
        return len(self.windows)

    def __getitem__(self, index):
        return self.windows.batch(index)


class ResumableBatchSampler(DistributedSampler):
    """Batches of window indices: shuffled by a generator seeded with (seed, epoch), sharded over ranks,
    and able to skip the batches an interrupted run already trained on.

    Global batch j of an epoch is ``perm[j*B*W : (j+1)*B*W]`` (B = per-process batch size, W = world size);
    rank r takes its elements ``r::W``. So W processes with batch B see the same global batches as one process
    with batch B*W. A last global batch with fewer than W windows is dropped (every rank needs one).
    It subclasses DistributedSampler only so that Lightning does not replace it under DDP.
    """

    def __init__(self, n: int, batch_size: int, shuffle: bool, seed: int = 0, num_replicas: int = 1, rank: int = 0):
        self.n, self.batch_size, self.shuffle, self.seed = int(n), int(batch_size), bool(shuffle), int(seed)
        self.num_replicas, self.rank = int(num_replicas), int(rank)
        self.epoch = 0
        self.skip: tuple[int, int] | None = None  # (epoch, batches already trained in that epoch)

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def _global_batches(self) -> list[list[int]]:
        if self.shuffle:
            g = torch.Generator()
            g.manual_seed(self.seed * 1_000_003 + self.epoch)
            order = torch.randperm(self.n, generator=g).tolist()
        else:
            order = list(range(self.n))
        step = self.batch_size * self.num_replicas
        batches = [order[i:i + step] for i in range(0, self.n, step)]
        return [b for b in batches if len(b) >= self.num_replicas]

    def __iter__(self):
        batches = self._global_batches()
        if self.skip is not None and self.skip[0] == self.epoch:
            batches = batches[self.skip[1]:]
            self.skip = None
        for b in batches:
            yield b[self.rank::self.num_replicas]

    def __len__(self) -> int:
        return len(self._global_batches())


class _ResumableLoader(DataLoader):
    """A DataLoader whose position in the epoch is saved in checkpoints (Lightning's stateful-loader interface).

    The position is the number of batches the trainer has trained on in the current epoch (read from its
    progress counters, so batches prefetched but not trained on are not counted); a resumed run skips them.
    """

    def __init__(self, *args, progress=None, **kwargs):
        super().__init__(*args, **kwargs)
        self._progress = progress

    def state_dict(self) -> dict:
        state = self._progress() if self._progress is not None else None
        return {} if state is None else {"epoch": state[0], "batches_done": state[1]}

    def load_state_dict(self, state_dict: dict) -> None:
        if "epoch" in state_dict:
            self.sampler.skip = (int(state_dict["epoch"]), int(state_dict["batches_done"]))


class AdaptformerDataModule(pl.LightningDataModule):
    """Demonstrations of one level, cut into windows of ``horizon`` steps.

    The data is either a dataset the project generates (``env``, ``episodes``, ``expert``, ``seed`` name it;
    ``fit`` on one that does not exist yet generates it first, in ``prepare_data``) or, with ``dataset``,
    any Minari dataset: adaptformer's own or one in the BabyAI / MiniGrid full-grid layout
    (``data/external.py``), checked when the module is made.
    """

    def __init__(
        self,
        env: str | None = None,
        episodes: int = 500,
        expert: str = "bot",
        seed: int = 0,
        horizon: int = 8,
        batch_size: int = 64,
        val_fraction: float = 0.1,
        num_workers: int = 0,
        data_root: str | None = None,
        max_mission_len: int = 32,
        max_clauses: int = 4,
        dataset: str | None = None,
        view: str = "full",
    ):
        """
        Args:
            env: suite level whose demonstrations are generated and used, e.g. GoToObjMazeS4 (see `adaptformer
                envs`); not used with ``dataset``.
            episodes: number of demonstration episodes (generated on first use if missing).
            expert: demonstrator: bot (BabyAI bot), bfs (shortest paths) or random (random walk).
            seed: first demonstration seed (episode i uses seed+i) and seed of the train/val split.
            horizon: window length H in steps (the planning horizon).
            batch_size: windows per training batch.
            val_fraction: fraction of episodes held out for validation (split by episode).
            num_workers: DataLoader worker processes (0 = load in the main process).
            data_root: dataset root folder (default: $ADAPTFORMER_DATA or ./data/datasets).
            max_mission_len: mission tokens kept per mission and per clause (0-padded; longer ones are cut).
            max_clauses: mission clauses kept (test missions may have more clauses than the demos).
            dataset: a Minari dataset id (under $MINARI_DATASETS_PATH or ~/.minari/datasets, e.g.
                minigrid/BabyAI-GoToLocal/optimal-fullobs-v0) or a dataset folder, to train on instead of a
                generated dataset (``env``, ``episodes`` and ``expert`` are then not used; ``seed`` still
                seeds the train/val split).
            view: what the model sees (envs/view.py): ``full``, the whole grid (the paper's setting), or
                ``agent``, the belief of the agent's 7x7 view (cells never seen are a token of their own).
                Generated demonstrations are recorded in it; a ``dataset`` must hold it (a full-grid one
                for ``full``; for ``agent`` the partial-view layout, optimal-v0, or an own agent-view set).
                The checkpoint keeps it, and planning reads the same view.
        """
        super().__init__()
        if episodes < 1:
            raise ValueError(f"episodes must be >= 1, got {episodes}")
        if horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {horizon}")
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        if not 0.0 <= val_fraction < 1.0:
            raise ValueError(f"val_fraction must be in [0, 1), got {val_fraction}")
        if view not in VIEWS:
            raise ValueError(f"data.view must be full (the whole grid) or agent (what the agent has seen), got {view!r}")
        self.save_hyperparameters()
        self.view = view
        self.dataset = dataset
        self.source = None  # the checked external dataset (data/external.py DatasetSource)
        if dataset is not None:
            from .external import open_dataset

            self.source = open_dataset(dataset, view)  # a dataset of another view or a foreign one: one line, here
            env = self.source.env_id
            self.hparams["env"] = env  # checkpoints name the level the data was recorded on
        elif env is None:
            raise ValueError("set data.env (a suite level whose demonstrations are generated, e.g. GoToLocalS8N7) "
                             "or data.dataset (a Minari dataset id or folder)")
        self.env = env
        self.episodes = int(episodes)
        self.expert = expert
        self.seed = int(seed)
        self.horizon = int(horizon)
        self.batch_size = int(batch_size)
        self.val_fraction = float(val_fraction)
        self.num_workers = int(num_workers)
        self.data_root = data_root
        self._max_mission_len = int(max_mission_len)
        self._max_clauses = int(max_clauses)
        self._tokenizer = MissionTokenizer()
        self._grid_shape: tuple[int, int] | None = None
        self.metadata: dict | None = None
        self.train_set: WindowDataset | None = None
        self.val_set: WindowDataset | None = None
        self.train_episodes: np.ndarray | None = None
        self.val_episodes: np.ndarray | None = None

    # ------------------------------------------------------------------ model-facing sizes

    @property
    def env_name(self) -> str | None:
        """The suite level of a generated dataset; with ``dataset``, the level it records (None if unrecorded)."""
        if self.source is not None:
            return self.env
        from adaptformer.envs import short_name

        return short_name(self.env)

    @property
    def dataset_path(self) -> Path:
        """Folder of the dataset this module reads (a generated one may not exist before ``prepare_data``)."""
        if self.source is not None:
            return self.source.path
        return dataset_path(self.env_name, self.expert, self.episodes, self.seed, self.data_root, self.view)

    @property
    def tokenizer(self) -> MissionTokenizer:
        """The mission tokenizer (the dataset's saved vocabulary once set up)."""
        return self._tokenizer

    @property
    def vocab_size(self) -> int:
        return self._tokenizer.vocab_size

    @property
    def max_mission_len(self) -> int:
        return self._max_mission_len

    @property
    def max_clauses(self) -> int:
        return self._max_clauses

    @property
    def grid_shape(self) -> tuple[int, int]:
        """``(W, H)`` of the level's grid: from the dataset if it exists, else from the env."""
        if self._grid_shape is None and self.source is not None:
            self._grid_shape = tuple(self.source.grid_shape)
        if self._grid_shape is None:
            path = self.dataset_path
            if path.exists():
                meta = check_metadata(path, self.env_name, {"view": self.view})
                self._grid_shape = (int(meta["grid_size"][0]), int(meta["grid_size"][1]))
            else:
                from adaptformer.envs import make_env

                with contextlib.redirect_stdout(io.StringIO()):
                    e = make_env(self.env_name)
                    e.reset(seed=self.seed)
                u = e.unwrapped
                self._grid_shape = (int(u.width), int(u.height))
                e.close()
        return self._grid_shape

    @property
    def grid_size(self) -> int:
        """``max(W, H)`` of the level's grid (what the model's x/y heads cover)."""
        return max(self.grid_shape)

    # ------------------------------------------------------------------ Lightning hooks

    def prepare_data(self, progress: bool | None = None) -> None:
        """Generate the demonstrations on first use; the bar of that shows unless ``progress`` is False or,
        left None, the trainer this runs under has its progress bar off."""
        if self.source is not None:
            return  # checked when the module was made
        from .demos import ensure_dataset

        if progress is None:
            progress = self.trainer is None or self.trainer.progress_bar_callback is not None

        ensure_dataset(self.env_name, self.episodes, self.expert, self.seed, self.data_root,
                       workers=min(2, os.cpu_count() or 1), view=self.view, progress=progress)

    def setup(self, stage: str | None = None) -> None:
        if self.train_set is not None:
            return
        if self.source is not None:
            episodes, meta = self.source.load()
            rank_zero_info(f"training data: {self.source.describe()}; data.env, data.episodes and data.expert "
                           f"name generated datasets and are not used with data.dataset")
        else:
            episodes, meta = load_dataset(
                self.dataset_path, self.env_name,
                expected={"expert": self.expert, "seed": self.seed, "episodes": self.episodes, "view": self.view},
            )
        self.metadata = meta
        self._tokenizer = MissionTokenizer.from_dict(meta["tokenizer"])
        self._grid_shape = (int(meta["grid_size"][0]), int(meta["grid_size"][1]))
        tr, va = split_episodes(len(episodes), self.val_fraction, self.seed)
        self.train_episodes, self.val_episodes = tr, va
        kw = dict(horizon=self.horizon, tokenizer=self._tokenizer, max_mission_len=self._max_mission_len,
                  max_clauses=self._max_clauses, grid_size=self._grid_shape)
        self.train_set = WindowDataset([episodes[i] for i in tr], **kw)
        self.val_set = WindowDataset([episodes[i] for i in va], **kw)

    def _loader(self, ds: WindowDataset, shuffle: bool) -> DataLoader:
        trainer = getattr(self, "trainer", None)
        world, rank = (trainer.world_size, trainer.global_rank) if trainer is not None else (1, 0)
        sampler = ResumableBatchSampler(len(ds), self.batch_size, shuffle, seed=self.seed, num_replicas=world, rank=rank)
        return _ResumableLoader(
            _Batched(ds),
            batch_size=None,
            sampler=sampler,
            progress=self._train_progress if shuffle else None,
            num_workers=self.num_workers,
            persistent_workers=self.num_workers > 0,
        )

    def train_dataloader(self) -> DataLoader:
        if self.train_set is None:
            self.setup("fit")
        return self._loader(self.train_set, shuffle=True)

    def val_dataloader(self):
        if self.val_set is None:
            self.setup("validate")
        if len(self.val_set) == 0:
            return []
        return self._loader(self.val_set, shuffle=False)

    def _train_progress(self) -> tuple[int, int] | None:
        """(epoch, batches trained in it) while fitting: where a resumed run continues."""
        trainer = getattr(self, "trainer", None)
        if trainer is None or getattr(trainer.state, "fn", None) != "fit":
            return None
        return (int(trainer.fit_loop.epoch_progress.current.processed),
                int(trainer.fit_loop.epoch_loop.batch_progress.current.processed))

    def state_dict(self) -> dict:
        return {"tokenizer": self._tokenizer.to_dict()}

    def load_state_dict(self, state_dict: dict) -> None:
        if "tokenizer" in state_dict:
            self._tokenizer = MissionTokenizer.from_dict(state_dict["tokenizer"])


__all__ = ["AdaptformerDataModule"]
