"""The Adaptformer LightningModule: manual optimization alternating policy, discriminator and λ1 updates.

One training step (Algorithm 1 of the paper), per batch of demonstration windows:
  1. policy (+ goal augmentation) step:  NLL(masked a_t) + state NLL - λ1·H(π) + λ2·log(1 - D(Ŝ)) + GA loss
  2. the plug-ins' own steps:            λ1 <- max(0, λ1 - α(H(π) - β));  BCE(D(S), 1) + BCE(D(Ŝ), 0)
The core losses are training/losses.py; each plug-in adds its term and its own step through the hooks
of plugins/base.py.

Budget: Lightning counts every optimizer ``step()`` in ``trainer.global_step``. With the discriminator on,
one batch makes two optimizer steps, so ``max_steps`` would mean half as many batches. Define the budget
with ``max_epochs`` (or ``limit_train_batches``); ``train/batches`` logs the number of batches seen.
"""

from __future__ import annotations

from typing import Any

import lightning.pytorch as pl
import torch

from adaptformer.data.tokenizer import MissionTokenizer
from adaptformer.model import EnergyTransformer, ModelConfig
from adaptformer.training.losses import LOGGED, masked_losses, plan_losses, policy_loss, value_losses
from adaptformer.training.retired import drop_retired
from plugins import build_plugins
from plugins.goal_augmentation import mission_goals as _mission_goals  # noqa: F401  (its former home)

DEFAULT_PLUGINS: dict[str, Any] = {
    "goal_augmentation": {},
    "discriminator": {},
    "entropy": {},
}

# Bumped when the checkpoint layout changes; loading another version fails with a clear message.
CHECKPOINT_SCHEMA_VERSION = 1


class NonFiniteLossError(RuntimeError):
    """Training produced a NaN/Inf loss; stopping is safer than continuing with corrupted weights."""


class AdaptformerModule(pl.LightningModule):
    """Energy transformer + plug-ins, trained by manual optimization."""

    # With value maps on, a batch's map, mission and value maps are computed once and shared by the
    # masked copies, the value losses and the plan pass (the same losses; False computes them in each,
    # as the tests compare).
    share_value_maps = True

    # The arguments named as ModelConfig fields are the model's options: their defaults are ModelConfig's
    # and they reach the model by name (ModelConfig.from_hparams), so each is defined once.
    def __init__(
        self,
        grid_size: int = ModelConfig.grid_size,
        vocab_size: int = ModelConfig.vocab_size,
        max_mission_len: int = ModelConfig.max_mission_len,
        max_clauses: int = ModelConfig.max_clauses,
        horizon: int = ModelConfig.horizon,
        d_model: int = ModelConfig.d_model,
        n_layers: int = ModelConfig.n_layers,
        n_heads: int = ModelConfig.n_heads,
        dropout: float = ModelConfig.dropout,
        policy_head: str = ModelConfig.policy_head,
        n_logit_samples: int = ModelConfig.n_logit_samples,
        use_action_rtg_tokens: bool = ModelConfig.use_action_rtg_tokens,
        use_goal_conditioning: bool = ModelConfig.use_goal_conditioning,
        state_features: bool = ModelConfig.state_features,
        use_subgoal: bool = True,
        subgoal_dropout: float = 0.5,
        max_goals: int = ModelConfig.max_goals,
        value_iteration: int = ModelConfig.value_iteration,
        value_supervision: float = 0.0,
        plugins: dict[str, Any] | None = None,
        goal_source: str = "augmentation",
        masked_copies: int | None = None,
        state_loss_weight: float = 1.0,
        plan_loss_weight: float = 1.0,
        togo_loss_weight: float | None = None,
        lr: float = 6e-4,
        weight_decay: float = 0.1,
        grad_clip: float = 1.0,
        planner: dict[str, Any] | None = None,
        planner_overrides: dict[str, Any] | None = None,
    ):
        """
        Args:
            grid_size: largest side of the level's grid (linked from the data; a checkpoint only plans on it).
            vocab_size: mission vocabulary size (linked from the data's tokenizer).
            max_mission_len: mission tokens kept per mission (linked from the data).
            max_clauses: mission clauses scored by goal augmentation (linked from the data).
            horizon: planning horizon H, the window length in steps (linked from the data).
            d_model: transformer width.
            n_layers: transformer layers.
            n_heads: attention heads.
            dropout: dropout rate (0 is about twice as fast on CPU).
            policy_head: "gaussian" (the paper: Gaussian over action logits) or "categorical".
            n_logit_samples: the Gaussian head's training NLL is the mean over this many reparameterised
                logit draws z = mu + sigma * eps of -log softmax(z)[a] (the paper does not say how many; 8
                by default, a deviation only in the sense that the paper is silent).
            use_action_rtg_tokens: False is the paper's "without action token + RTG" ablation.
            use_goal_conditioning: False removes goal and sub-goal tokens (LEAP without GC, "w/o GC").
            state_features: False gives the state token the paper's pieces alone (pose, carrying); True (the
                default, a deviation) adds the agent-frame offsets to the first goal and the sub-goal and the
                map's cell features at the agent's cell and at the one ahead.
            use_subgoal: False hides the demonstrations' sub-goal token (LEAP conditions on the goal only).
            subgoal_dropout: probability that a training window's sub-goal token is hidden, so the model
                also learns to plan with none (the planner conditions on none once a proposal is reached);
                0 is the paper's method (the token always on); 0.5 measured 8 to 14 points higher on the
                maze rows and KeyCorridor of Table 1 and level on the others.
            max_goals: K, the most goals conditioned on / proposed (more than seen in training).
            value_iteration: K > 0 adds a learned value map toward the first goal and the sub-goal, K
                Bellman-Ford steps over the four moves with a learned cost per cell, to every state token
                (v here and the neighbours' v minus it, times rtg_scale; a deviation: the paper's model has
                none); 0 is off. configs/variants/value_map.yaml sets the measured K=20 with supervision.
            value_supervision: weight w > 0 of a regression of those value maps onto the demonstrations'
                own steps to go (-k / rtg_scale at the agent's cell, k steps before the demonstration
                reaches its next goal or its window's last step, the sub-goal); 0 (the default): the
                maps learn from the action NLL alone. Needs value_iteration > 0 (a deviation).
            plugins: plug-in name -> init args, or false to switch it off. See `adaptformer plugins`.
            goal_source: where plans get goals: "augmentation" (Adaptformer), "oracle" (LEAP), "none".
            masked_copies: masked copies per window (None = all H, as Algorithm 1; fewer is faster).
            state_loss_weight: weight of the state-head NLL at masked steps (the planner samples states).
            plan_loss_weight: weight of the NLL of windows with s_0 known and the rest masked, the planner's
                first input (0 trains on Algorithm 1's one-step masks alone).
            togo_loss_weight: weight of the steps-to-go head's NLL (the head ``planner.plan_length: model``
                reads); None (the default): it is part of the state NLL and takes state_loss_weight (and
                plan_loss_weight in the plan pass); 0 trains the head on nothing.
            lr: AdamW learning rate of the policy (and goal augmentation).
            weight_decay: AdamW weight decay of the policy.
            grad_clip: gradient-norm clip for both optimizers (0 disables).
            planner: planner settings used by validation rollouts and `adaptformer test`.
            planner_overrides: planner settings applied over ``planner`` key by key (a dotted key sets one
                entry inside a setting), so that a config overlay changes some planner settings and keeps
                the row's and the method's others: a later config replaces ``planner`` whole
                (configs/profiles/paper.yaml).
        """
        super().__init__()
        if goal_source not in ("augmentation", "oracle", "none"):
            raise ValueError(f"goal_source must be 'augmentation', 'oracle' or 'none', not {goal_source!r}")
        if not 0.0 <= subgoal_dropout <= 1.0:
            raise ValueError(f"subgoal_dropout is a probability in [0, 1], not {subgoal_dropout!r}")
        if togo_loss_weight is not None and not togo_loss_weight >= 0:
            raise ValueError(f"togo_loss_weight is a loss weight >= 0, or null to take state_loss_weight; "
                             f"got {togo_loss_weight!r}")
        if value_supervision < 0:
            raise ValueError(f"value_supervision is a loss weight >= 0 (0: off), got {value_supervision!r}")
        if value_supervision > 0 and not (value_iteration > 0 and use_goal_conditioning):
            raise ValueError("model.value_supervision needs value maps: set model.value_iteration=K (K > 0) "
                             "with goal conditioning on, or value_supervision=0")
        plugin_spec = dict(DEFAULT_PLUGINS if plugins is None else plugins)
        self.save_hyperparameters()
        self.automatic_optimization = False
        self.config = ModelConfig.from_hparams(self.hparams)
        self.model = EnergyTransformer(self.config)
        defaults = {k: getattr(self.config, k) for k in ("d_model", "grid_size", "horizon", "max_goals")}
        self.plugins = torch.nn.ModuleDict(build_plugins(plugin_spec, defaults))
        if goal_source == "augmentation" and "goal_augmentation" not in self.plugins and use_goal_conditioning:
            raise ValueError(
                "goal_source 'augmentation' needs the goal_augmentation plug-in: enable it, "
                "or set model.goal_source to 'oracle' (LEAP) or 'none'"
            )
        self.goal_source = goal_source
        self.planner_config = dict(planner or {})
        if planner_overrides:
            self.planner_config = _with_planner_overrides(self.planner_config, planner_overrides)
        self.register_buffer("batches_seen", torch.zeros((), dtype=torch.long))
        self.tokenizer = MissionTokenizer()  # replaced by the dataset's vocabulary at fit / load time
        self.train_env: str | None = None  # the level of the demonstrations, set at fit time
        self.train_view: str = "full"  # what the demonstrations' states hold (envs/view.py), set at fit time

    # ------------------------------------------------------------------ plug-in access
    def plugin(self, name: str):
        return self.plugins[name] if name in self.plugins else None

    @property
    def lambda1(self) -> float:
        entropy = self.plugin("entropy")
        return float(entropy.lambda1) if entropy is not None else 0.0

    # ------------------------------------------------------------------ optimizers
    def training_plugins(self) -> list:
        """The plug-ins in the order a training step runs them (``Plugin.step_order``, then name)."""
        return sorted(self.plugins.values(), key=lambda p: (p.step_order, p.name))

    def configure_optimizers(self):
        """The policy's AdamW (model and plug-ins), then each plug-in's own optimizer, whose parameters
        leave the policy's (the discriminator's)."""
        own = {name: p.configure_optimizer() for name, p in self.plugins.items()}
        own = {name: opt for name, opt in own.items() if opt is not None}
        mine = tuple(f"plugins.{name}." for name in own)
        policy_params = [p for n, p in self.named_parameters() if not n.startswith(mine)]
        decay = [p for p in policy_params if p.dim() >= 2]
        no_decay = [p for p in policy_params if p.dim() < 2]
        policy_opt = torch.optim.AdamW(
            [{"params": decay, "weight_decay": self.hparams.weight_decay}, {"params": no_decay, "weight_decay": 0.0}],
            lr=self.hparams.lr,
            betas=(0.9, 0.95),
        )
        self._plugin_optimizers = {name: i + 1 for i, name in enumerate(own)}  # index in self.optimizers()
        return [policy_opt, *own.values()] if own else policy_opt

    def _optimizers(self):
        opts = self.optimizers()
        if not isinstance(opts, (list, tuple)):
            opts = [opts]
        return list(opts)

    def optimizer_of(self, plugin):
        """The optimizer a plug-in's ``configure_optimizer`` made, as the trainer wraps it."""
        return self._optimizers()[self._plugin_optimizers[plugin.name]]

    def optimizer_step(self, opt, loss: torch.Tensor, name: str) -> None:
        """One update of ``opt`` on ``loss`` (named ``name`` if it is not finite), its gradient clipped."""
        self._check_finite(name, loss.detach())
        opt.zero_grad()
        self.manual_backward(loss)
        if self.hparams.grad_clip > 0:
            self.clip_gradients(opt, gradient_clip_val=self.hparams.grad_clip, gradient_clip_algorithm="norm")
        opt.step()

    # ------------------------------------------------------------------ losses (training/losses.py)
    def _masked_losses(self, batch: dict[str, torch.Tensor], training: bool) -> dict[str, torch.Tensor]:
        """Losses of Algorithm 1 on the masked copies of a batch of windows (``losses.masked_losses``)."""
        return masked_losses(self, batch, training)

    def _value_losses(self, batch: dict[str, torch.Tensor], training: bool, values=None) -> dict[str, torch.Tensor]:
        """The value maps' supervision loss (``losses.value_losses``)."""
        return value_losses(self, batch, training, values)

    def _plan_losses(self, batch: dict[str, torch.Tensor], training: bool, static=None) -> dict[str, torch.Tensor]:
        """NLL of the window as the planner first sees it (``losses.plan_losses``)."""
        return plan_losses(self, batch, training, static)

    def _check_finite(self, name: str, value: torch.Tensor) -> None:
        if not torch.isfinite(value).all():
            raise NonFiniteLossError(
                f"{name} became {value.item()} at batch {int(self.batches_seen)}: stopping before the weights are "
                "corrupted; check the dataset for NaN values or lower model.lr"
            )

    def training_step(self, batch: dict[str, torch.Tensor], batch_idx: int):
        plugins = self.training_plugins()
        policy_opt = self._optimizers()[0]
        with self.toggled_optimizer(policy_opt):  # 1. the policy step, with the plug-ins' terms
            losses = self._masked_losses(batch, training=True)
            loss, logs = policy_loss(self.hparams, losses), {}
            for plugin in plugins:
                term, plugin_logs = plugin.loss(self, batch, losses)
                loss = loss if term is None else loss + term
                logs.update(plugin_logs)
            self.optimizer_step(policy_opt, loss, "train/loss")
        for plugin in plugins:  # 2. the plug-ins' own steps (the discriminator's, the dual step on λ1)
            logs.update(plugin.own_step(self, batch, losses))
        self.batches_seen += 1
        logs.update({"loss": loss.detach(), "batches": self.batches_seen.float()})
        logs.update({k: losses[k].detach() for k in ("nll", "state_nll", "entropy", *LOGGED["train"]) if k in losses})
        self.log_dict({f"train/{k}": v for k, v in logs.items()}, prog_bar=False, on_step=True, on_epoch=True,
                      batch_size=batch["actions"].shape[0])
        self.log("nll", losses["nll"].detach(), prog_bar=True, on_step=True, on_epoch=False, logger=False)
        return loss.detach()

    def validation_step(self, batch: dict[str, torch.Tensor], batch_idx: int):
        losses = self._masked_losses(batch, training=False)
        b = batch["actions"].shape[0]
        self.log("val/nll", losses["nll"], on_epoch=True, prog_bar=True, batch_size=b, sync_dist=True)
        self.log("val/state_nll", losses["state_nll"], on_epoch=True, batch_size=b, sync_dist=True)
        self.log("val/entropy", losses["entropy"], on_epoch=True, batch_size=b, sync_dist=True)
        for key in LOGGED["val"]:
            if key in losses:
                self.log(f"val/{key}", losses[key], on_epoch=True, batch_size=b, sync_dist=True)
        for plugin in self.training_plugins():
            for key, value in plugin.validation_logs(self, batch).items():
                self.log(f"val/{key}", value, on_epoch=True, batch_size=b, sync_dist=True)

    # ------------------------------------------------------------------ checkpoints
    def on_fit_start(self) -> None:
        datamodule = getattr(self.trainer, "datamodule", None)
        if datamodule is not None and hasattr(datamodule, "tokenizer"):
            self.tokenizer = datamodule.tokenizer
            self.train_env = getattr(datamodule, "env", None)
            self.train_view = getattr(datamodule, "view", "full")

    def on_save_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        checkpoint["adaptformer_schema_version"] = CHECKPOINT_SCHEMA_VERSION
        checkpoint["adaptformer_tokenizer"] = self.tokenizer.to_dict()
        checkpoint["adaptformer_train_env"] = self.train_env
        checkpoint["adaptformer_view"] = self.train_view
        # RNG streams, so a run resumed from a mid-epoch checkpoint draws the same masks and samples
        checkpoint["adaptformer_rng"] = _rng_state()

    def on_load_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        check_schema_version(checkpoint)
        drop_retired(checkpoint.get("hyper_parameters") or {})  # one line for a retired option it used
        if "adaptformer_tokenizer" in checkpoint:
            self.tokenizer = MissionTokenizer.from_dict(checkpoint["adaptformer_tokenizer"])
        self.train_env = checkpoint.get("adaptformer_train_env") or checkpoint.get(
            "datamodule_hyper_parameters", {}
        ).get("env")
        self.train_view = checkpoint.get("adaptformer_view") or (
            checkpoint.get("datamodule_hyper_parameters") or {}).get("view") or "full"
        self._rng_to_restore = checkpoint.get("adaptformer_rng")

    def on_train_start(self) -> None:
        # restored here, after Lightning's sanity check, right before the first resumed batch
        state = getattr(self, "_rng_to_restore", None)
        if state is not None:
            _set_rng_state(state)
            self._rng_to_restore = None

    # ------------------------------------------------------------------ planning
    def make_planner(self, **overrides):
        """The Gibbs planner over this module's model, plug-ins and planner settings, with these overrides
        (``adaptformer.planner.build.build_planner``, the builder of validation and `test`)."""
        from adaptformer.planner.build import build_planner

        return build_planner(self, overrides=overrides)


def _with_planner_overrides(planner: dict, overrides: dict) -> dict:
    """``planner`` with ``overrides`` applied (``planner.config.apply_overrides``); a key that is no
    planner setting or a bad value fails here, in one line."""
    from adaptformer.planner.config import PlannerConfig, apply_overrides

    if not isinstance(overrides, dict):
        raise ValueError(f"model.planner_overrides is a mapping of planner settings, got {overrides!r}")
    try:
        PlannerConfig.from_dict(apply_overrides({}, overrides))
    except ValueError as e:
        raise ValueError(f"model.planner_overrides: {e}") from None
    return apply_overrides(planner, overrides)


def _rng_state() -> dict[str, Any]:
    import random

    import numpy as np

    np_state = np.random.get_state()
    return {
        "torch": torch.get_rng_state(),
        "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else [],
        "numpy": [np_state[0], torch.from_numpy(np_state[1].astype("int64")), *[int(v) if i < 2 else float(v) for i, v in enumerate(np_state[2:])]],
        "python": repr(random.getstate()),
    }


def _set_rng_state(state: dict[str, Any]) -> None:
    import ast
    import random

    import numpy as np

    torch.set_rng_state(state["torch"])
    if state.get("cuda") and torch.cuda.is_available() and len(state["cuda"]) == torch.cuda.device_count():
        torch.cuda.set_rng_state_all(state["cuda"])
    if state.get("numpy"):
        kind, keys, pos, has_gauss, cached = state["numpy"]
        np.random.set_state((kind, keys.numpy().astype(np.uint32), int(pos), int(has_gauss), float(cached)))
    if state.get("python"):
        random.setstate(ast.literal_eval(state["python"]))


def check_schema_version(checkpoint: dict[str, Any]) -> None:
    version = checkpoint.get("adaptformer_schema_version")
    if version != CHECKPOINT_SCHEMA_VERSION:
        found = "no schema version" if version is None else f"schema version {version}"
        raise ValueError(
            f"checkpoint has {found}, this adaptformer reads schema version {CHECKPOINT_SCHEMA_VERSION}: "
            "retrain with `adaptformer fit` or install the adaptformer release that wrote it"
        )

