"""The losses of Algorithm 1 that every training computes, whatever its plug-ins: the masked copies'
action and state NLLs and entropy, the planner's first pass and the value maps' supervision.

Each function takes the LightningModule (``module``): its hyperparameters, model and plug-ins
(``Plugin.needs_plan_pass``, ``Plugin.entropy_measure``) and, under DDP, its trainer.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


def masked_losses(module, batch: dict[str, torch.Tensor], training: bool) -> dict[str, torch.Tensor]:
    """Losses of Algorithm 1 on the masked copies of a batch of windows: ``nll``, ``entropy``,
    ``state_nll`` and the pass's ``out``, ``copies``, ``mask``; with value supervision ``value_loss``;
    with the planner's first pass (``plan_loss_weight`` > 0, or a plug-in that reads it) ``plan_*``.
    The steps-to-go head's NLL is part of ``state_nll`` (and ``plan_state_nll``) unless the module's
    ``togo_loss_weight`` is set: then it is ``togo_nll`` (and ``plan_togo_nll``), weighted on its own."""
    hp, model = module.hparams, module.model
    if not hp.use_subgoal and "subgoal" in batch:
        batch = {**batch, "subgoal": torch.full_like(batch["subgoal"], -1)}
    elif (training and hp.get("subgoal_dropout", 0.0) > 0 and "subgoal" in batch
          and hp.use_goal_conditioning):  # without goal tokens there is nothing to hide
        sub = batch["subgoal"]
        hide = torch.rand(sub.shape[0], device=sub.device) < hp.subgoal_dropout  # (B,)
        batch = {**batch, "subgoal": torch.where(hide[:, None], torch.full_like(sub, -1), sub)}
    # with value maps on, computed once for the masked copies, the value losses and the plan pass
    # (share_value_maps): one graph node, each loss's gradient flows through it
    static = None
    if module.share_value_maps and model.value_iteration is not None:
        static = model.with_value_maps(model.encode_static(batch), batch)
    copies, mask, out = model.masked_forward(batch, copies=hp.masked_copies, static=static)
    sel = mask & copies["valid"]  # (B*k, T) the steps whose tokens were masked
    n = count(module, sel, training)
    # the action loss skips a perturbed expert's random actions (batch["expert"] False there)
    act_sel = sel & copies["expert"] if "expert" in copies else sel
    nll = (model.action_nll(out, copies["actions"], training=training) * act_sel).sum() / count(
        module, act_sel, training)
    plugins = list(module.plugins.values())
    measure = next((p.entropy_measure for p in plugins if p.entropy_measure), "gaussian")
    entropy = (model.action_entropy(out, measure, training=training) * sel).sum() / n
    split = _togo_apart(hp)
    state = state_nll(model, out, copies, sel, togo=not split) / n
    losses = {"nll": nll, "entropy": entropy, "state_nll": state, "out": out, "copies": copies, "mask": mask}
    if split:
        losses["togo_nll"] = togo_nll(model, out, copies, sel) / n
    if hp.get("value_supervision", 0.0) > 0:
        losses.update(value_losses(module, batch, training, model.static_value_maps(static)))
    if hp.plan_loss_weight > 0 or any(p.needs_plan_pass for p in plugins):
        losses.update(plan_losses(module, batch, training, static))
    return losses


def policy_loss(hparams, losses: dict[str, torch.Tensor]) -> torch.Tensor:
    """The policy step's loss before the plug-ins' terms: the masked NLLs, the plan pass's, the value
    supervision, each with its weight (the steps-to-go NLL with ``togo_loss_weight`` where it is set,
    else inside the state NLL, with ``state_loss_weight``)."""
    loss = losses["nll"] + hparams.state_loss_weight * losses["state_nll"]
    if "togo_nll" in losses:
        loss = loss + hparams.togo_loss_weight * losses["togo_nll"]
    if "plan_nll" in losses:
        w = hparams.plan_loss_weight
        plan = losses["plan_nll"] + hparams.state_loss_weight * losses["plan_state_nll"]
        if "plan_togo_nll" in losses:
            plan = plan + hparams.togo_loss_weight * losses["plan_togo_nll"]
        loss = loss + w * plan
    if "value_loss" in losses:
        loss = loss + hparams.value_supervision * losses["value_loss"]
    return loss


# the losses logged as train/<name> and val/<name> when a batch has them
LOGGED = {"train": ("plan_nll", "plan_state_nll", "plan_acc0", "value_loss", "togo_nll", "plan_togo_nll"),
          "val": ("plan_nll", "plan_acc0", "value_loss", "togo_nll")}


def _togo_apart(hparams) -> bool:
    """Whether the steps-to-go NLL has a weight of its own (``togo_loss_weight`` set, not None)."""
    return hparams.get("togo_loss_weight") is not None


def count(module, sel: torch.Tensor, training: bool) -> torch.Tensor:
    """Number of selected steps that normalises a summed loss."""
    n = sel.sum().clamp(min=1)
    world = module.trainer.world_size if module._trainer is not None else 1
    if training and world > 1:
        # Normalise by the masked steps of the whole global batch (DDP averages the ranks' gradients),
        # so W processes with batch B optimise the same loss as one process with batch W*B.
        n = module.trainer.strategy.reduce(sel.sum().float(), reduce_op="sum").clamp(min=1) / world
    return n


def state_nll(model, out, batch: dict[str, torch.Tensor], sel: torch.Tensor, togo: bool = True) -> torch.Tensor:
    """Summed NLL of the state heads (x, y, dir) and (``togo``) the steps-to-go head at the selected steps."""
    nll = (
        F.cross_entropy(out.x_logits[sel], batch["pos"][..., 0][sel], reduction="sum")
        + F.cross_entropy(out.y_logits[sel], batch["pos"][..., 1][sel], reduction="sum")
        + F.cross_entropy(out.dir_logits[sel], batch["direction"][sel], reduction="sum")
    )
    return nll + togo_nll(model, out, batch, sel) if togo else nll


def togo_nll(model, out, batch: dict[str, torch.Tensor], sel: torch.Tensor) -> torch.Tensor:
    """Summed NLL of the steps-to-go head (k = 1 - R_t, clipped) at the selected steps."""
    togo = model.steps_to_go(batch["rtg"])  # (B, T)
    return F.cross_entropy(out.togo_logits[sel], togo[sel], reduction="sum")


def value_losses(module, batch: dict[str, torch.Tensor], training: bool, values=None) -> dict[str, torch.Tensor]:
    """``value_loss``: the Huber loss of the value maps at the agent's cell against minus the steps
    to go, / rtg_scale: toward the first goal, the steps until the demonstration reaches it
    (``goal_togo``, where known); toward the sub-goal (the window's last valid position), the steps
    until that last step. ``values``: the batch's ``value_maps``, when already computed."""
    model = module.model
    v = model.value_maps(batch) if values is None else values  # (B, 2, W, H)
    B, _, W, H = v.shape
    pos, valid = batch["pos"], batch["valid"]  # (B, T, 2), (B, T)
    T = valid.shape[1]
    cell = pos[..., 0].clamp(0, W - 1) * H + pos[..., 1].clamp(0, H - 1)  # (B, T)
    at = v.reshape(B, 2, W * H).gather(2, cell[:, None].expand(-1, 2, -1))  # (B, 2, T)
    first, subgoal = model._first_goal(batch)
    togo_first = batch.get("goal_togo")
    if togo_first is None:
        togo_first = torch.full(valid.shape, -1.0, device=valid.device)
    sel_first = valid & (togo_first >= 0) & (first[:, 0] >= 0)[:, None]  # (B, T)
    last = valid.long().sum(1, keepdim=True) - 1  # (B, 1) the window's last valid step
    togo_sub = (last - torch.arange(T, device=valid.device)).float()  # (B, T)
    sel_sub = valid & (subgoal[:, 0] >= 0)[:, None]  # (B, T)
    scale = model.config.rtg_scale
    err = (F.smooth_l1_loss(at[:, 0], -togo_first.float() / scale, reduction="none") * sel_first).sum() + (
        F.smooth_l1_loss(at[:, 1], -togo_sub / scale, reduction="none") * sel_sub).sum()
    return {"value_loss": err / count(module, torch.cat([sel_first, sel_sub], 1), training)}


def plan_losses(module, batch: dict[str, torch.Tensor], training: bool, static=None) -> dict[str, torch.Tensor]:
    """NLL of the window as the planner first sees it: s_0 known, everything after it masked
    (``static``: the batch's ``encode_static`` and value maps, when already computed).

    Planning starts from tau^0 = (s_0, [M], ..., [M]); the one-step-masked copies of Algorithm 1
    never show the model that input, so without this term its first proposals are poor.
    """
    model = module.model
    valid = batch["valid"]  # (B, T)
    first = torch.zeros_like(valid)
    first[:, 0] = True
    # every step is a masked token, padding included: the planner does not know where the mission
    # ends, so the number of unpadded steps must not tell the model the return-to-go
    everything = torch.ones_like(valid)
    out = model({**batch, "valid": everything}, everything, state_visible=first, static=static)
    targets = valid & batch["expert"] if "expert" in batch else valid  # (B, T) the actions taught
    n_a = count(module, targets, training)
    plan_nll = (model.action_nll(out, batch["actions"], training=training) * targets).sum() / n_a
    future = valid & ~first  # (B, T) states the model has to predict
    split = _togo_apart(module.hparams)
    n_future = count(module, future, training)
    plan_state_nll = state_nll(model, out, batch, future, togo=not split) / n_future
    togo0 = model.steps_to_go(batch["rtg"][:, 0])  # (B,) R_0 is hidden at step 0 too
    togo0_nll = F.cross_entropy(out.togo_logits[:, 0], togo0)
    extra = {}
    if split:
        extra["plan_togo_nll"] = togo_nll(model, out, batch, future) / n_future + togo0_nll
    else:
        plan_state_nll = plan_state_nll + togo0_nll
    with torch.no_grad():
        hit0 = (out.action_mean[:, 0].argmax(-1) == batch["actions"][:, 0]).float()  # (B,)
        t0 = targets[:, 0].float()
        acc0 = (hit0 * t0).sum() / t0.sum().clamp(min=1)
    return {"plan_nll": plan_nll, "plan_state_nll": plan_state_nll, "plan_acc0": acc0, "plan_out": out, **extra}
