"""What a training plug-in is to the trainer: the hooks ``AdaptformerModule`` calls.

One training step (``AdaptformerModule.training_step``) per batch of windows:

1. the policy step: the core losses (``adaptformer.training.losses``), plus each plug-in's
   ``loss(module, batch, losses)`` term; one backward and one step of the policy optimizer;
2. each plug-in's ``own_step(module, batch, losses)``: an update of its own (the discriminator's
   optimizer step, the entropy constraint's dual step on lambda1).

Plug-ins run in increasing ``step_order`` (then by name) in both phases, so a run does not depend on the
order of the YAML keys under ``model.plugins``. ``losses`` is the step's dict of core losses and model
outputs (``masked_losses``); a plug-in may keep in it, under its own name, what its ``own_step`` reads.
"""

from __future__ import annotations

from typing import Any

import torch
import torch.nn as nn


class Plugin(nn.Module):
    """Base class of every training plug-in; `name` is set on registration, `description` is one line."""

    name: str = ""
    description: str = ""
    step_order: int = 100  # the place among the plug-ins in a training step (lower first)
    # True: the core losses run the planner's first pass (s_0 known, the rest masked; losses["plan_out"])
    # even with model.plan_loss_weight 0, because this plug-in reads it
    needs_plan_pass: bool = False
    # the entropy measure of the core losses' losses["entropy"] ("gaussian" where no plug-in names one)
    entropy_measure: str | None = None

    def loss(self, module, batch: dict[str, torch.Tensor], losses: dict[str, Any]) -> tuple[torch.Tensor | None, dict]:
        """This plug-in's term of the policy loss (None: none) and what to log, as train/<key>."""
        return None, {}

    def own_step(self, module, batch: dict[str, torch.Tensor], losses: dict[str, Any]) -> dict:
        """An update after the policy step (``module.optimizer_of(self)`` is this plug-in's optimizer,
        ``module.optimizer_step`` steps it); returns what to log, as train/<key>."""
        return {}

    def configure_optimizer(self) -> torch.optim.Optimizer | None:
        """An optimizer of this plug-in's own (its parameters then leave the policy optimizer's), or None."""
        return None

    def validation_logs(self, module, batch: dict[str, torch.Tensor]) -> dict:
        """What to log for a validation batch, as val/<key>."""
        return {}


def prefixed(logs: dict[str, Any], prefix: str) -> dict[str, Any]:
    """A plug-in's own log names as logged: "disc/d_real" -> "d_real", "disc/accuracy" -> "d_accuracy"
    with prefix "d_"; "ga/recall" -> "ga_recall" with prefix "ga_"."""
    out = {}
    for key, value in logs.items():
        name = key.rpartition("/")[2]
        out[name if name.startswith(prefix) else prefix + name] = value
    return out
