"""The Adaptformer LightningModule: manual optimization alternating policy, discriminator and λ1 updates.

One training step (Algorithm 1 of the paper), per batch of demonstration windows:
  1. policy (+ goal augmentation) step:  NLL(masked a_t) + state NLL - λ1·H(π) + λ2·log(1 - D(Ŝ)) + GA loss
  2. discriminator step:                 BCE(D(S), 1) + BCE(D(Ŝ), 0)
  3. dual step:                          λ1 <- max(0, λ1 - α(H(π) - β))

Budget: Lightning counts every optimizer ``step()`` in ``trainer.global_step``. With the discriminator on,
one batch makes two optimizer steps, so ``max_steps`` would mean half as many batches. Define the budget
with ``max_epochs`` (or ``limit_train_batches``); ``train/batches`` logs the number of batches seen.
"""

from __future__ import annotations

from typing import Any

import lightning.pytorch as pl
import torch
import torch.nn.functional as F

from adaptformer.data.tokenizer import MissionTokenizer
from adaptformer.model import EnergyTransformer, ModelConfig
from plugins import build_plugins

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

    def __init__(
        self,
        grid_size: int = 10,
        vocab_size: int = 64,
        max_mission_len: int = 32,
        max_clauses: int = 4,
        horizon: int = 8,
        d_model: int = 128,
        n_layers: int = 3,
        n_heads: int = 4,
        dropout: float = 0.0,
        policy_head: str = "gaussian",
        use_action_rtg_tokens: bool = True,
        use_goal_conditioning: bool = True,
        use_subgoal: bool = True,
        subgoal_dropout: float = 0.5,
        max_goals: int = 4,
        value_iteration: int = 0,
        value_iteration_kind: str = "vin",
        value_features: str = "values",
        value_supervision: float = 0.0,
        value_move_supervision: float = 0.0,
        plugins: dict[str, Any] | None = None,
        goal_source: str = "augmentation",
        masked_copies: int | None = None,
        state_loss_weight: float = 1.0,
        plan_loss_weight: float = 1.0,
        lr: float = 6e-4,
        weight_decay: float = 0.1,
        grad_clip: float = 1.0,
        planner: dict[str, Any] | None = None,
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
            use_action_rtg_tokens: False is the paper's "without action token + RTG" ablation.
            use_goal_conditioning: False removes goal and sub-goal tokens (LEAP without GC, "w/o GC").
            use_subgoal: False hides the demonstrations' sub-goal token (LEAP conditions on the goal only).
            subgoal_dropout: probability that a training window's sub-goal token is hidden, so the model
                also learns to plan with none (the planner conditions on none once a proposal is reached);
                0 is the paper's method (the token always on); 0.5 measured 8 to 14 points higher on the
                maze rows and KeyCorridor of Table 1 and level on the others.
            max_goals: K, the most goals conditioned on / proposed (more than seen in training).
            value_iteration: K > 0 adds a learned value iteration of K steps toward the first goal and
                the sub-goal to every state token (a deviation: the paper's model has none); 0 is off.
            value_iteration_kind: "vin" (a value iteration network) or "shortest_path" (Bellman-Ford
                steps over the four moves with a learned cost per cell).
            value_features: "values" (v here and at the four neighbours) or "relative" (v here, and the
                neighbours' v minus it, times rtg_scale) in the state token.
            value_supervision: weight w > 0 of a regression of those value maps onto the demonstrations'
                own steps to go (-k / rtg_scale at the agent's cell, k steps before the demonstration
                reaches its next goal or its window's last step, the sub-goal); 0 (the default): the
                maps learn from the action NLL alone. Needs value_iteration > 0 (a deviation).
            value_move_supervision: weight w > 0 of a cross-entropy that reads the value maps as a policy
                over the four neighbouring cells (logits v x rtg_scale) and predicts the cell each
                demonstration step moves to (toward the first goal before it is reached, and toward the
                sub-goal); 0 (the default): off. Needs value_iteration > 0 (a deviation).
            plugins: plug-in name -> init args, or false to switch it off. See `adaptformer plugins`.
            goal_source: where plans get goals: "augmentation" (Adaptformer), "oracle" (LEAP), "none".
            masked_copies: masked copies per window (None = all H, as Algorithm 1; fewer is faster).
            state_loss_weight: weight of the state-head NLL at masked steps (the planner samples states).
            plan_loss_weight: weight of the NLL of windows with s_0 known and the rest masked, the planner's
                first input (0 trains on Algorithm 1's one-step masks alone).
            lr: AdamW learning rate of the policy (and goal augmentation).
            weight_decay: AdamW weight decay of the policy.
            grad_clip: gradient-norm clip for both optimizers (0 disables).
            planner: planner settings used by validation rollouts and `adaptformer test`.
        """
        super().__init__()
        if goal_source not in ("augmentation", "oracle", "none"):
            raise ValueError(f"goal_source must be 'augmentation', 'oracle' or 'none', not {goal_source!r}")
        if not 0.0 <= subgoal_dropout <= 1.0:
            raise ValueError(f"subgoal_dropout is a probability in [0, 1], not {subgoal_dropout!r}")
        for name, w in (("value_supervision", value_supervision), ("value_move_supervision", value_move_supervision)):
            if w < 0:
                raise ValueError(f"{name} is a loss weight >= 0 (0: off), got {w!r}")
            if w > 0 and not (value_iteration > 0 and use_goal_conditioning):
                raise ValueError(f"model.{name} needs value maps: set model.value_iteration=K (K > 0) "
                                 f"with goal conditioning on, or {name}=0")
        plugin_spec = dict(DEFAULT_PLUGINS if plugins is None else plugins)
        self.save_hyperparameters()
        self.automatic_optimization = False
        self.config = ModelConfig(
            grid_size=grid_size,
            vocab_size=vocab_size,
            max_mission_len=max_mission_len,
            max_clauses=max_clauses,
            horizon=horizon,
            d_model=d_model,
            n_layers=n_layers,
            n_heads=n_heads,
            dropout=dropout,
            policy_head=policy_head,
            use_action_rtg_tokens=use_action_rtg_tokens,
            use_goal_conditioning=use_goal_conditioning,
            max_goals=max_goals,
            value_iteration=value_iteration,
            value_iteration_kind=value_iteration_kind,
            value_features=value_features,
        )
        self.model = EnergyTransformer(self.config)
        defaults = {"d_model": d_model, "grid_size": grid_size, "horizon": horizon, "max_goals": max_goals}
        self.plugins = torch.nn.ModuleDict(build_plugins(plugin_spec, defaults))
        if goal_source == "augmentation" and "goal_augmentation" not in self.plugins and use_goal_conditioning:
            raise ValueError(
                "goal_source 'augmentation' needs the goal_augmentation plug-in: enable it, "
                "or set model.goal_source to 'oracle' (LEAP) or 'none'"
            )
        self.goal_source = goal_source
        self.planner_config = dict(planner or {})
        self.register_buffer("batches_seen", torch.zeros((), dtype=torch.long))
        self.tokenizer = MissionTokenizer()  # replaced by the dataset's vocabulary at fit / load time
        self.train_env: str | None = None  # the level of the demonstrations, set at fit time

    # ------------------------------------------------------------------ plug-in access
    def plugin(self, name: str):
        return self.plugins[name] if name in self.plugins else None

    @property
    def lambda1(self) -> float:
        entropy = self.plugin("entropy")
        return float(entropy.lambda1) if entropy is not None else 0.0

    # ------------------------------------------------------------------ optimizers
    def configure_optimizers(self):
        policy_params = [p for n, p in self.named_parameters() if not n.startswith("plugins.discriminator.")]
        decay = [p for p in policy_params if p.dim() >= 2]
        no_decay = [p for p in policy_params if p.dim() < 2]
        policy_opt = torch.optim.AdamW(
            [{"params": decay, "weight_decay": self.hparams.weight_decay}, {"params": no_decay, "weight_decay": 0.0}],
            lr=self.hparams.lr,
            betas=(0.9, 0.95),
        )
        disc = self.plugin("discriminator")
        if disc is None:
            return policy_opt
        return [policy_opt, disc.configure_optimizer()]

    def _optimizers(self):
        opts = self.optimizers()
        if not isinstance(opts, (list, tuple)):
            opts = [opts]
        return list(opts)

    # ------------------------------------------------------------------ losses
    def _masked_losses(self, batch: dict[str, torch.Tensor], training: bool) -> dict[str, torch.Tensor]:
        """Losses of Algorithm 1 on the masked copies of a batch of windows."""
        if not self.hparams.use_subgoal and "subgoal" in batch:
            batch = {**batch, "subgoal": torch.full_like(batch["subgoal"], -1)}
        elif (training and self.hparams.get("subgoal_dropout", 0.0) > 0 and "subgoal" in batch
              and self.hparams.use_goal_conditioning):  # without goal tokens there is nothing to hide
            sub = batch["subgoal"]
            hide = torch.rand(sub.shape[0], device=sub.device) < self.hparams.subgoal_dropout  # (B,)
            batch = {**batch, "subgoal": torch.where(hide[:, None], torch.full_like(sub, -1), sub)}
        # with value maps on, computed once for the masked copies, the value losses and the plan pass
        # (share_value_maps): one graph node, each loss's gradient flows through it
        static = None
        if self.share_value_maps and self.model.value_iteration is not None:
            static = self.model.with_value_maps(self.model.encode_static(batch), batch)
        copies, mask, out = self.model.masked_forward(batch, copies=self.hparams.masked_copies, static=static)
        sel = mask & copies["valid"]  # (B*k, T) the steps whose tokens were masked
        n = self._count(sel, training)
        # the action loss skips a perturbed expert's random actions (batch["expert"] False there)
        act_sel = sel & copies["expert"] if "expert" in copies else sel
        nll = (self.model.action_nll(out, copies["actions"], training=training) * act_sel).sum() / self._count(
            act_sel, training)
        entropy_plugin = self.plugin("entropy")
        measure = entropy_plugin.measure if entropy_plugin is not None else "gaussian"
        entropy = (self.model.action_entropy(out, measure, training=training) * sel).sum() / n
        state_nll = self._state_nll(out, copies, sel) / n
        losses = {"nll": nll, "entropy": entropy, "state_nll": state_nll, "out": out, "copies": copies, "mask": mask}
        if self.hparams.get("value_supervision", 0.0) > 0 or self.hparams.get("value_move_supervision", 0.0) > 0:
            losses.update(self._value_losses(batch, training, self.model.static_value_maps(static)))
        disc = self.plugin("discriminator")
        if self.hparams.plan_loss_weight > 0 or (disc is not None and disc.fakes == "plan"):
            losses.update(self._plan_losses(batch, training, static))  # (its pass also makes the "plan" fakes)
        return losses

    def _count(self, sel: torch.Tensor, training: bool) -> torch.Tensor:
        """Number of selected steps that normalises a summed loss."""
        n = sel.sum().clamp(min=1)
        world = self.trainer.world_size if self._trainer is not None else 1
        if training and world > 1:
            # Normalise by the masked steps of the whole global batch (DDP averages the ranks' gradients),
            # so W processes with batch B optimise the same loss as one process with batch W*B.
            n = self.trainer.strategy.reduce(sel.sum().float(), reduce_op="sum").clamp(min=1) / world
        return n

    def _state_nll(self, out, batch: dict[str, torch.Tensor], sel: torch.Tensor) -> torch.Tensor:
        """Summed NLL of the state heads (x, y, dir) and the steps-to-go head at the selected steps."""
        togo = self.model.steps_to_go(batch["rtg"])  # (B, T)
        return (
            F.cross_entropy(out.x_logits[sel], batch["pos"][..., 0][sel], reduction="sum")
            + F.cross_entropy(out.y_logits[sel], batch["pos"][..., 1][sel], reduction="sum")
            + F.cross_entropy(out.dir_logits[sel], batch["direction"][sel], reduction="sum")
            + F.cross_entropy(out.togo_logits[sel], togo[sel], reduction="sum")
        )

    def _value_losses(self, batch: dict[str, torch.Tensor], training: bool, values=None) -> dict[str, torch.Tensor]:
        """``value_loss``: the Huber loss of the value maps at the agent's cell against minus the steps
        to go, / rtg_scale: toward the first goal, the steps until the demonstration reaches it
        (``goal_togo``, where known); toward the sub-goal (the window's last valid position), the steps
        until that last step. ``value_move_loss``: at the same steps, where the next step moves to
        another cell, the cross-entropy of that cell among the four neighbours with logits v x rtg_scale.
        ``values``: the batch's ``value_maps``, when already computed."""
        v = self.model.value_maps(batch) if values is None else values  # (B, 2, W, H)
        B, _, W, H = v.shape
        pos, valid = batch["pos"], batch["valid"]  # (B, T, 2), (B, T)
        T = valid.shape[1]
        cell = pos[..., 0].clamp(0, W - 1) * H + pos[..., 1].clamp(0, H - 1)  # (B, T)
        at = v.reshape(B, 2, W * H).gather(2, cell[:, None].expand(-1, 2, -1))  # (B, 2, T)
        first, subgoal = self.model._first_goal(batch)
        togo_first = batch.get("goal_togo")
        if togo_first is None:
            togo_first = torch.full(valid.shape, -1.0, device=valid.device)
        sel_first = valid & (togo_first >= 0) & (first[:, 0] >= 0)[:, None]  # (B, T)
        last = valid.long().sum(1, keepdim=True) - 1  # (B, 1) the window's last valid step
        togo_sub = (last - torch.arange(T, device=valid.device)).float()  # (B, T)
        sel_sub = valid & (subgoal[:, 0] >= 0)[:, None]  # (B, T)
        scale = self.model.config.rtg_scale
        err = (F.smooth_l1_loss(at[:, 0], -togo_first.float() / scale, reduction="none") * sel_first).sum() + (
            F.smooth_l1_loss(at[:, 1], -togo_sub / scale, reduction="none") * sel_sub).sum()
        out = {"value_loss": err / self._count(torch.cat([sel_first, sel_sub], 1), training)}
        if self.hparams.get("value_move_supervision", 0.0) > 0:
            steps = torch.tensor([[1, 0], [-1, 0], [0, 1], [0, -1]], device=pos.device)  # +x, -x, +y, -y
            nb = pos[:, :-1, None, :] + steps  # (B, T-1, 4, 2) the neighbours of each step's cell
            inside = (nb[..., 0] >= 0) & (nb[..., 0] < W) & (nb[..., 1] >= 0) & (nb[..., 1] < H)  # (B, T-1, 4)
            idx = nb[..., 0].clamp(0, W - 1) * H + nb[..., 1].clamp(0, H - 1)  # (B, T-1, 4)
            logits = v.reshape(B, 2, 1, W * H).expand(-1, -1, T - 1, -1).gather(
                3, idx[:, None].expand(-1, 2, -1, -1)) * scale  # (B, 2, T-1, 4)
            logits = logits.masked_fill(~inside[:, None], float("-inf"))
            hit = (nb == pos[:, 1:, None, :]).all(-1)  # (B, T-1, 4) the cell the next step is in
            moved = valid[:, :-1] & valid[:, 1:] & hit.any(-1)  # (B, T-1) a move to a neighbour
            target = hit.float().argmax(-1)  # (B, T-1)
            sel_m = torch.stack([moved & sel_first[:, :-1], moved & sel_sub[:, :-1]], 1)  # (B, 2, T-1)
            ce = F.cross_entropy(logits[sel_m], target[:, None].expand(-1, 2, -1)[sel_m], reduction="sum")
            out["value_move_loss"] = ce / self._count(sel_m, training)
        return out

    def _plan_losses(self, batch: dict[str, torch.Tensor], training: bool, static=None) -> dict[str, torch.Tensor]:
        """NLL of the window as the planner first sees it: s_0 known, everything after it masked
        (``static``: the batch's ``encode_static`` and value maps, when already computed).

        Planning starts from tau^0 = (s_0, [M], ..., [M]); the one-step-masked copies of Algorithm 1
        never show the model that input, so without this term its first proposals are poor.
        """
        valid = batch["valid"]  # (B, T)
        first = torch.zeros_like(valid)
        first[:, 0] = True
        # every step is a masked token, padding included: the planner does not know where the mission
        # ends, so the number of unpadded steps must not tell the model the return-to-go
        everything = torch.ones_like(valid)
        out = self.model({**batch, "valid": everything}, everything, state_visible=first, static=static)
        targets = valid & batch["expert"] if "expert" in batch else valid  # (B, T) the actions taught
        n_a = self._count(targets, training)
        plan_nll = (self.model.action_nll(out, batch["actions"], training=training) * targets).sum() / n_a
        future = valid & ~first  # (B, T) states the model has to predict
        plan_state_nll = self._state_nll(out, batch, future) / self._count(future, training)
        togo0 = self.model.steps_to_go(batch["rtg"][:, 0])  # (B,) R_0 is hidden at step 0 too
        plan_state_nll = plan_state_nll + F.cross_entropy(out.togo_logits[:, 0], togo0)
        with torch.no_grad():
            hit0 = (out.action_mean[:, 0].argmax(-1) == batch["actions"][:, 0]).float()  # (B,)
            t0 = targets[:, 0].float()
            acc0 = (hit0 * t0).sum() / t0.sum().clamp(min=1)
        return {"plan_nll": plan_nll, "plan_state_nll": plan_state_nll, "plan_acc0": acc0, "plan_out": out}

    @staticmethod
    def _prefixed(logs: dict[str, Any]) -> dict[str, Any]:
        """Plug-in logs under "train/": "disc/d_real" -> "train/d_real", "ga/recall" -> "train/ga_recall"."""
        short = {"disc": "d_", "ga": "ga_"}
        renamed = {}
        for key, value in logs.items():
            group, _, name = key.rpartition("/")
            prefix = short.get(group, f"{group}_" if group else "")
            renamed[f"train/{name if name.startswith(prefix) else prefix + name}"] = value
        return renamed

    def _check_finite(self, name: str, value: torch.Tensor) -> None:
        if not torch.isfinite(value).all():
            raise NonFiniteLossError(
                f"{name} became {value.item()} at batch {int(self.batches_seen)}: stopping before the weights are "
                "corrupted; check the dataset for NaN values or lower model.lr"
            )

    def training_step(self, batch: dict[str, torch.Tensor], batch_idx: int):
        opts = self._optimizers()
        policy_opt = opts[0]
        disc = self.plugin("discriminator")
        ga = self.plugin("goal_augmentation")
        entropy_plugin = self.plugin("entropy")
        logs: dict[str, torch.Tensor] = {}

        # 1. policy (+ goal augmentation) step
        with self.toggled_optimizer(policy_opt):
            losses = self._masked_losses(batch, training=True)
            loss = losses["nll"] + self.hparams.state_loss_weight * losses["state_nll"]
            if "plan_nll" in losses:
                w = self.hparams.plan_loss_weight
                loss = loss + w * (losses["plan_nll"] + self.hparams.state_loss_weight * losses["plan_state_nll"])
            if "value_loss" in losses:
                loss = loss + self.hparams.value_supervision * losses["value_loss"]
            if "value_move_loss" in losses:
                loss = loss + self.hparams.value_move_supervision * losses["value_move_loss"]
            if entropy_plugin is not None:
                loss = loss + entropy_plugin.policy_term(losses["entropy"])
            fake = real = None
            if disc is not None:
                real = disc.encode_states(batch["pos"], batch["direction"], batch["valid"])  # (B, T, F)
                if disc.fakes == "plan":  # every state after s_0 from the planner's first pass
                    fake = disc.encode_plan(losses["plan_out"], real)  # (B, T, F), differentiable
                else:
                    fake = disc.encode_predictions(losses["out"], losses["mask"], real)  # (B, T, F), differentiable
                g_loss = disc.generator_loss(fake)
                loss = loss + g_loss
                logs["train/g_loss"] = g_loss.detach()
            if ga is not None:
                context = self.model.encode_context(batch)
                ga_loss, ga_logs = ga.training_loss(self.model, _mission_goals(batch), context)
                loss = loss + ga_loss
                logs["train/ga_loss"] = ga_loss.detach()
                logs.update(self._prefixed(ga_logs))
            self._check_finite("train/loss", loss.detach())
            policy_opt.zero_grad()
            self.manual_backward(loss)
            if self.hparams.grad_clip > 0:
                self.clip_gradients(policy_opt, gradient_clip_val=self.hparams.grad_clip, gradient_clip_algorithm="norm")
            policy_opt.step()

        # 2. discriminator step
        if disc is not None:
            disc_opt = opts[1]
            with self.toggled_optimizer(disc_opt):
                d_loss, d_logs = disc.discriminator_loss(real, fake.detach())
                self._check_finite("train/d_loss", d_loss.detach())
                disc_opt.zero_grad()
                self.manual_backward(d_loss)
                if self.hparams.grad_clip > 0:
                    self.clip_gradients(disc_opt, gradient_clip_val=self.hparams.grad_clip, gradient_clip_algorithm="norm")
                disc_opt.step()
            logs["train/d_loss"] = d_loss.detach()
            logs.update(self._prefixed(d_logs))

        # 3. dual step on λ1 (with the entropy averaged over processes, so every rank keeps the same λ1)
        if entropy_plugin is not None:
            h = losses["entropy"].detach()
            if self.trainer is not None and self.trainer.world_size > 1:
                h = self.trainer.strategy.reduce(h, reduce_op="mean")
            entropy_plugin.dual_step(h)
            logs["train/lambda1"] = entropy_plugin.lambda1.detach().clone()

        self.batches_seen += 1
        logs.update(
            {
                "train/loss": loss.detach(),
                "train/nll": losses["nll"].detach(),
                "train/state_nll": losses["state_nll"].detach(),
                "train/entropy": losses["entropy"].detach(),
                "train/batches": self.batches_seen.float(),
            }
        )
        for key in ("plan_nll", "plan_state_nll", "plan_acc0", "value_loss", "value_move_loss"):
            if key in losses:
                logs[f"train/{key}"] = losses[key].detach()
        self.log_dict(logs, prog_bar=False, on_step=True, on_epoch=True, batch_size=batch["actions"].shape[0])
        self.log("nll", losses["nll"].detach(), prog_bar=True, on_step=True, on_epoch=False, logger=False)
        return loss.detach()

    def validation_step(self, batch: dict[str, torch.Tensor], batch_idx: int):
        losses = self._masked_losses(batch, training=False)
        b = batch["actions"].shape[0]
        self.log("val/nll", losses["nll"], on_epoch=True, prog_bar=True, batch_size=b, sync_dist=True)
        self.log("val/state_nll", losses["state_nll"], on_epoch=True, batch_size=b, sync_dist=True)
        self.log("val/entropy", losses["entropy"], on_epoch=True, batch_size=b, sync_dist=True)
        for key in ("plan_nll", "plan_acc0", "value_loss", "value_move_loss"):
            if key in losses:
                self.log(f"val/{key}", losses[key], on_epoch=True, batch_size=b, sync_dist=True)
        ga = self.plugin("goal_augmentation")
        if ga is not None:
            context = self.model.encode_context(batch)
            proposals, _ = ga.propose(context)
            recall = ga.recall(proposals, batch["goals"])
            if recall == recall:  # nan when the batch has no goal labels
                self.log("val/goal_recall", recall, on_epoch=True, batch_size=b, sync_dist=True)

    # ------------------------------------------------------------------ checkpoints
    def on_fit_start(self) -> None:
        datamodule = getattr(self.trainer, "datamodule", None)
        if datamodule is not None and hasattr(datamodule, "tokenizer"):
            self.tokenizer = datamodule.tokenizer
            self.train_env = getattr(datamodule, "env", None)

    def on_save_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        checkpoint["adaptformer_schema_version"] = CHECKPOINT_SCHEMA_VERSION
        checkpoint["adaptformer_tokenizer"] = self.tokenizer.to_dict()
        checkpoint["adaptformer_train_env"] = self.train_env
        # RNG streams, so a run resumed from a mid-epoch checkpoint draws the same masks and samples
        checkpoint["adaptformer_rng"] = _rng_state()

    def on_load_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        check_schema_version(checkpoint)
        if "adaptformer_tokenizer" in checkpoint:
            self.tokenizer = MissionTokenizer.from_dict(checkpoint["adaptformer_tokenizer"])
        self.train_env = checkpoint.get("adaptformer_train_env") or checkpoint.get(
            "datamodule_hyper_parameters", {}
        ).get("env")
        self._rng_to_restore = checkpoint.get("adaptformer_rng")

    def on_train_start(self) -> None:
        # restored here, after Lightning's sanity check, right before the first resumed batch
        state = getattr(self, "_rng_to_restore", None)
        if state is not None:
            _set_rng_state(state)
            self._rng_to_restore = None

    # ------------------------------------------------------------------ planning
    def make_planner(self, **overrides):
        """The Gibbs planner over this module's model and plug-ins (used by validation and `test`)."""
        from adaptformer.planner import GibbsPlanner, PlannerConfig, apply_overrides

        cfg = apply_overrides({"horizon": self.config.horizon, **self.planner_config}, overrides)
        return GibbsPlanner(
            model=self.model,
            config=PlannerConfig.from_dict(cfg),
            goal_augmentation=self.plugin("goal_augmentation"),
            goal_source=overrides.get("goal_source", self.goal_source) if self.config.use_goal_conditioning else "none",
            lambda1=self.plugin("entropy") or 0.0,
            tokenizer=self.tokenizer,
            use_subgoal=self.hparams.get("use_subgoal", True),
        )


def _mission_goals(batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """The batch as goal augmentation learns from it: windows relabelled in hindsight (online
    fine-tuning) keep their sub-goal but have no goal labels, since their goals are what the episode
    reached, not what the mission names."""
    if "hindsight" not in batch:
        return batch
    hide = batch["hindsight"][:, None, None]  # (B, 1, 1)
    return {**batch, "goals": torch.where(hide, torch.full_like(batch["goals"], -1), batch["goals"])}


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

