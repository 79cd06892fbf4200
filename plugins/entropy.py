"""Entropy lower bound H(pi) >= beta enforced through a Lagrange multiplier lambda1 (dual ascent)."""

from __future__ import annotations

import torch

from plugins.registry import Plugin, register_plugin


@register_plugin("entropy")
class EntropyConstraint(Plugin):
    """Entropy constraint: policy term -lambda1 * H, lambda1 <- max(0, lambda1 - lr * (H - beta))."""

    step_order = 10  # its term first in the policy loss (then the discriminator's, then goal augmentation's)

    def __init__(self, beta: float = 1.0, lr: float = 0.01, init_lambda: float = 1.0, measure: str = "gaussian"):
        super().__init__()
        from adaptformer.model.config import ENTROPY_MEASURES

        if init_lambda < 0:
            raise ValueError(f"entropy init_lambda must be >= 0, got {init_lambda}")
        if measure not in ENTROPY_MEASURES:
            raise ValueError(f"entropy measure must be one of {', '.join(ENTROPY_MEASURES)}, got {measure!r}")
        # "gaussian": the logit Gaussian's closed-form entropy (the paper's Gaussian policy);
        # "policy": the entropy of the action distribution, which keeps mass on undemonstrated actions
        self.measure = measure
        self.beta = float(beta)  # the entropy lower bound (per step, in the head's own units)
        self.lr = float(lr)  # dual step size alpha
        # a buffer, not a parameter: no optimizer touches it, and it is saved in checkpoints
        self.register_buffer("lambda1", torch.tensor(float(init_lambda)))

    @property
    def entropy_measure(self) -> str:
        """The measure the core losses' entropy is computed with (``Plugin.entropy_measure``)."""
        return self.measure

    # ---------------------------------------------------------------- training step (plugins.base)
    def loss(self, module, batch, losses):
        """-lambda1 * H of the masked copies (``losses["entropy"]``), lambda1 before this step's dual step."""
        return self.policy_term(losses["entropy"]), {}

    def own_step(self, module, batch, losses):
        """The dual step on lambda1, with the entropy averaged over processes (every rank keeps the same lambda1)."""
        h = losses["entropy"].detach()
        if module.trainer is not None and module.trainer.world_size > 1:
            h = module.trainer.strategy.reduce(h, reduce_op="mean")
        self.dual_step(h)
        return {"lambda1": self.lambda1.detach().clone()}

    def policy_term(self, entropy_mean: torch.Tensor) -> torch.Tensor:
        """-lambda1 * H, added to the policy loss (lambda1 is a constant here)."""
        return -self.lambda1 * entropy_mean

    @torch.no_grad()
    def dual_step(self, entropy_mean: torch.Tensor | float) -> dict:
        """lambda1 rises while H < beta and decays to 0 (clamped) once H > beta."""
        h = torch.as_tensor(entropy_mean, dtype=self.lambda1.dtype, device=self.lambda1.device).detach()
        self.lambda1.copy_((self.lambda1 - self.lr * (h - self.beta)).clamp(min=0.0))
        return {"entropy/lambda1": float(self.lambda1), "entropy/H": float(h), "entropy/gap": float(h - self.beta)}
