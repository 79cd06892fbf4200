"""PlannerCallback: Gibbs rollouts on held-out maps during validation, logged as val/success.

The planner comes from ``adaptformer.planner.build.build_planner``, the one builder of `adaptformer test`
and ``AdaptformerModule.make_planner``, so validation plans as a test does. What it reads of the
LightningModule (duck-typed): ``model`` (EnergyTransformer), ``plugins`` (nn.ModuleDict by name:
``goal_augmentation`` proposes goals, ``entropy`` holds the ``lambda1`` buffer), ``planner_config``
(dict of PlannerConfig fields), ``goal_source`` and ``use_subgoal`` (its hparams, or attributes of those
names) and, optionally, ``tokenizer`` (a MissionTokenizer; the fixed default vocabulary otherwise).

Maps are sharded across ranks (rank r takes maps r, r + world, ...); the means are torchmetrics
``MeanMetric`` (synced across processes) logged with ``sync_dist=True`` so ModelCheckpoint can
monitor ``val/success``. It never runs in Lightning's sanity check.

``start_epoch`` skips the rounds of early epochs (rollouts are the slow part of a fit): a
ModelCheckpoint monitoring ``val/success`` with the same ``every_n_epochs`` then finds no value at
those epochs and saves nothing there (Lightning's "could not find the monitored key" warning for
``val/success`` is silenced for them). That holds in a fit without validation batches; with a
validation loop Lightning's ModelCheckpoint fails where its monitor is missing, so there a
``start_epoch`` above ``every_n_epochs`` stops the fit at the first skipped save with a one-line error.

Where a fit has no validation batches (``data.val_fraction: 0``, as MultiRoom's one random walk),
Lightning runs no validation loop; the rollouts then run at the end of the training epoch instead,
before ModelCheckpoint (which saves there in that case) reads ``val/success``.
"""

from __future__ import annotations

import warnings

import lightning as L
import torch
from torchmetrics import MeanMetric

from adaptformer.planner import build as planner_build
from adaptformer.planner.rollout import run_episodes


# The energy and acceptance rule checkpoints are selected with where the module's own planner settings
# leave them unset: the per-step energy with keep-if-lower, as every committed training was selected,
# so a change of PlannerConfig's defaults never changes which checkpoint a training keeps (a row config
# or profile that sets them, e.g. configs/profiles/paper.yaml, selects with its own).
SELECTION_PLANNER = {"energy": "per_step", "accept": "lower"}


def build_planner(pl_module, **overrides):
    """The module's validation planner: ``planner.build.build_planner`` over its own settings, with
    SELECTION_PLANNER where they leave a key unset, and these overrides."""
    own = getattr(pl_module, "planner_config", None) or {}
    return planner_build.build_planner(pl_module, settings={**SELECTION_PLANNER, **own}, overrides=overrides)


class PlannerCallback(L.Callback):
    """Run planner rollouts at the end of validation and log val/success, val/episode_len.

    Args:
        env_ids: suite env ids to roll out in (short names, e.g. "GoToLocalS8N7G2").
        n_maps: held-out maps per env (seeds ``seed_base + m``); sharded across ranks.
        n_starts: start positions per map (0 = the level's own start).
        every_n_epochs: run on validation epochs whose (epoch + 1) is a multiple of this.
        start_epoch: and whose (epoch + 1) is at least this (1: from the first epoch).
        batch_envs: episodes in flight per rank.
        stochastic: probability of the noisy-action wrapper (0 = deterministic envs).
        seed_base: first validation map seed; default VAL_SEED_BASE, disjoint from train and test.
        max_steps: cap on episode length (None: the level's own max_steps, the success definition).
        planner: PlannerConfig overrides for validation (e.g. {"iterations": 4} to save time).
    """

    def __init__(self, env_ids: list[str] | str = ("GoToLocalS8N7G2",), n_maps: int = 10, n_starts: int = 1,
                 every_n_epochs: int = 1, batch_envs: int = 50, stochastic: float = 0.0,
                 seed_base: int | None = None, max_steps: int | None = None, planner: dict | None = None,
                 start_epoch: int = 1):
        super().__init__()
        from adaptformer.envs import VAL_SEED_BASE

        self.env_ids = [env_ids] if isinstance(env_ids, str) else list(env_ids)
        self.n_maps, self.n_starts = int(n_maps), int(n_starts)
        self.every_n_epochs = max(1, int(every_n_epochs))
        self.start_epoch = max(1, int(start_epoch))
        self.batch_envs, self.stochastic = int(batch_envs), float(stochastic)
        self.seed_base = VAL_SEED_BASE if seed_base is None else int(seed_base)
        self.max_steps = max_steps
        self.planner_overrides = dict(planner or {})
        self.success = MeanMetric()
        self.episode_len = MeanMetric()
        self.per_env = {e: MeanMetric() for e in self.env_ids}
        self.runs = 0  # rollout rounds done (never counts the sanity check)

    def shard(self, rank: int, world: int) -> list[tuple[int, int, int]]:
        """(seed, start, map) of this rank: maps r, r + world, ..."""
        return [(self.seed_base + m, k, m) for m in range(rank, self.n_maps, world) for k in range(self.n_starts)]

    def _metrics(self):
        return [self.success, self.episode_len, *self.per_env.values()]

    @staticmethod
    def _no_validation(trainer) -> bool:
        """True when this fit runs no validation loop (no validation batches). An epoch that ran validation
        always had batches, so the rollouts never run at both hooks of one epoch."""
        n = trainer.num_val_batches
        return (sum(n) if isinstance(n, list) else n) == 0

    def setup(self, trainer, pl_module, stage: str) -> None:
        if self.start_epoch > self.every_n_epochs:  # the skipped epochs are expected to lack val/success
            warnings.filterwarnings("ignore", message=r"`ModelCheckpoint\(monitor='val/success'\)` could not find")

    def due(self, epoch: int) -> bool:
        """Whether 0-based epoch gets a rollout round."""
        n = epoch + 1
        return n >= self.start_epoch and n % self.every_n_epochs == 0

    def on_train_epoch_end(self, trainer, pl_module) -> None:
        # before ModelCheckpoint's own hook, which saves here when there is no validation loop
        if self._no_validation(trainer):
            self._rollouts(trainer, pl_module)

    def on_validation_epoch_end(self, trainer, pl_module) -> None:
        self._check_skipped_save(trainer)
        self._rollouts(trainer, pl_module)

    def _check_skipped_save(self, trainer) -> None:
        """With a validation loop, Lightning's ModelCheckpoint fails where its monitor is missing: stop in
        one line at an epoch before start_epoch where a checkpoint monitoring val/success saves."""
        n = trainer.current_epoch + 1
        if trainer.sanity_checking or n >= self.start_epoch:
            return
        for cb in trainer.checkpoint_callbacks:
            if getattr(cb, "monitor", None) == "val/success" and n % (getattr(cb, "_every_n_epochs", 1) or 1) == 0:
                raise ValueError(
                    f"PlannerCallback(start_epoch={self.start_epoch}) logs no val/success at epoch {n}, where "
                    "ModelCheckpoint(monitor='val/success') saves and, with a validation loop, fails; use "
                    "start_epoch only in a fit without validation batches (data.val_fraction: 0), or drop it")

    def _rollouts(self, trainer, pl_module) -> None:
        if trainer.sanity_checking or not self.due(trainer.current_epoch):
            return
        for m in self._metrics():
            m.to(pl_module.device)
        planner = build_planner(pl_module, **self.planner_overrides)
        specs = self.shard(trainer.global_rank, trainer.world_size)
        env_kwargs = {"max_steps": int(self.max_steps)} if self.max_steps else None
        was_training = pl_module.training
        pl_module.eval()
        try:
            with torch.no_grad():
                for env_id in self.env_ids:
                    res = run_episodes(planner, env_id, specs, stochastic=self.stochastic,
                                       batch_envs=self.batch_envs, progress=False, optimal=False,
                                       env_kwargs=env_kwargs)
                    for r in res:
                        self.success.update(float(r.success))
                        self.episode_len.update(float(r.length))
                        self.per_env[env_id].update(float(r.success))
        finally:
            pl_module.train(was_training)
        pl_module.log("val/success", self.success.compute(), sync_dist=True, prog_bar=True)
        pl_module.log("val/episode_len", self.episode_len.compute(), sync_dist=True)
        if len(self.env_ids) > 1:
            for env_id, m in self.per_env.items():
                pl_module.log(f"val/success/{env_id}", m.compute(), sync_dist=True)
        for m in self._metrics():
            m.reset()
        self.runs += 1
