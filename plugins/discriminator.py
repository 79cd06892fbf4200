"""State discriminator D(S): an MLP telling demonstration state sequences from the model's predicted ones."""

from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F
from torch.func import functional_call

from plugins.base import prefixed
from plugins.registry import Plugin, register_plugin

N_DIRECTIONS = 4
FAKES = ("masked", "plan")  # what a generated state sequence is (see __init__)


@register_plugin("discriminator")
class StateDiscriminator(Plugin):
    """State discriminator (GAN): keeps predicted state sequences in the demonstrations' distribution."""

    step_order = 20  # after the entropy constraint, before goal augmentation (plugins.base)

    def __init__(self, grid_size: int = 10, horizon: int = 8, hidden: int = 256, lambda2: float = 0.1,
                 lr: float = 2e-4, non_saturating: bool = False, gumbel_tau: float = 1.0, fakes: str = "masked"):
        super().__init__()
        if fakes not in FAKES:
            raise ValueError(f"discriminator fakes must be one of {', '.join(FAKES)}, got {fakes!r}")
        # "masked": the demonstration window with the one step each masked copy predicts replaced by a
        # sample (a fake differs from its real window at the masked steps only); "plan": every state
        # after s_0 sampled from the pass the planner starts from (s_0 known, everything else masked),
        # the model's own multi-step state sequence
        self.fakes = fakes
        self.grid_size, self.horizon = grid_size, horizon
        self.lambda2 = float(lambda2)  # weight of the generator term in the policy loss
        self.lr = float(lr)  # for the discriminator's own optimizer (configure_optimizer)
        # the paper's log(1 - D) has no gradient once D confidently rejects the fakes; -log D
        # keeps the same fixed point with a strong gradient there (Goodfellow et al. 2014)
        self.non_saturating = non_saturating
        self.gumbel_tau = gumbel_tau
        self.step_features = 2 * grid_size + N_DIRECTIONS + 1  # one-hot x, y, dir + valid flag
        self.net = nn.Sequential(
            nn.Linear(horizon * self.step_features, hidden), nn.LeakyReLU(0.2),
            nn.Linear(hidden, hidden), nn.LeakyReLU(0.2),
            nn.Linear(hidden, 1),
        )

    def configure_optimizer(self) -> torch.optim.Optimizer:
        return torch.optim.Adam(self.parameters(), lr=self.lr, betas=(0.5, 0.999))

    @property
    def needs_plan_pass(self) -> bool:
        """The "plan" fakes are the planner's first pass: the core losses run it for them."""
        return self.fakes == "plan"

    # ---------------------------------------------------------------- training step (plugins.base)
    def loss(self, module, batch, losses):
        """The generator term lambda2 * log(1 - D(S_hat)) of this batch's fakes; the real and fake
        sequences are kept in ``losses["discriminator"]`` for ``own_step``."""
        real = self.encode_states(batch["pos"], batch["direction"], batch["valid"])  # (B, T, F)
        if self.fakes == "plan":  # every state after s_0 from the planner's first pass
            fake = self.encode_plan(losses["plan_out"], real)  # (B, T, F), differentiable
        else:
            fake = self.encode_predictions(losses["out"], losses["mask"], real)  # (B, T, F), differentiable
        g_loss = self.generator_loss(fake)
        losses["discriminator"] = (real, fake)
        return g_loss, {"g_loss": g_loss.detach()}

    def own_step(self, module, batch, losses):
        """The discriminator's update on the sequences of ``loss``: BCE(D(S), 1) + BCE(D(S_hat), 0)."""
        real, fake = losses["discriminator"]
        opt = module.optimizer_of(self)
        with module.toggled_optimizer(opt):
            d_loss, d_logs = self.discriminator_loss(real, fake.detach())
            module.optimizer_step(opt, d_loss, "train/d_loss")
        return {"d_loss": d_loss.detach(), **prefixed(d_logs, "d_")}

    # ---------------------------------------------------------------- sequences
    def encode_states(self, pos: torch.Tensor, direction: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        """Real states -> (B, T, F) one-hot x, y, dir and a valid flag; zero at padding steps."""
        g = self.grid_size
        x = F.one_hot(pos[..., 0].clamp(0, g - 1), g)  # (B, T, g)
        y = F.one_hot(pos[..., 1].clamp(0, g - 1), g)  # (B, T, g)
        d = F.one_hot(direction.clamp(0, N_DIRECTIONS - 1), N_DIRECTIONS)  # (B, T, 4)
        seq = torch.cat([x, y, d, torch.ones_like(d[..., :1])], -1).float()  # (B, T, F)
        return seq * valid[..., None]

    def encode_predictions(self, out, mask: torch.Tensor, real: torch.Tensor) -> torch.Tensor:
        """Fake sequences (B, T, F) from a masked-copies pass (B*k rows, copy j masks one step).

        Each masked step takes a straight-through Gumbel-softmax sample of the state heads (one-hot
        forward, softmax gradient back to the model); steps no copy masked keep the real state.
        """
        B, T, _ = real.shape
        k = mask.shape[0] // B
        sample = torch.cat([
            F.gumbel_softmax(out.x_logits, tau=self.gumbel_tau, hard=True),
            F.gumbel_softmax(out.y_logits, tau=self.gumbel_tau, hard=True),
            F.gumbel_softmax(out.dir_logits, tau=self.gumbel_tau, hard=True),
        ], -1).reshape(B, k, T, -1)  # (B, k, T, F-1)
        m = mask.reshape(B, k, T, 1).to(sample.dtype)  # (B, k, T, 1), copies mask distinct steps
        predicted = (m * sample).sum(1)  # (B, T, F-1)
        covered = m.sum(1).clamp(max=1)  # (B, T, 1)
        valid = real[..., -1:]  # (B, T, 1)
        states = covered * predicted + (1 - covered) * real[..., :-1]
        return torch.cat([states, valid], -1) * valid  # padding steps stay zero, as in real

    def encode_plan(self, out, real: torch.Tensor) -> torch.Tensor:
        """Fake sequences (B, T, F) from the planner's first pass (s_0 known, every later token masked):
        s_0 real, every later state a straight-through Gumbel-softmax sample of the state heads."""
        sample = torch.cat([
            F.gumbel_softmax(out.x_logits, tau=self.gumbel_tau, hard=True),
            F.gumbel_softmax(out.y_logits, tau=self.gumbel_tau, hard=True),
            F.gumbel_softmax(out.dir_logits, tau=self.gumbel_tau, hard=True),
        ], -1)  # (B, T, F-1)
        first = torch.zeros_like(sample[..., :1])
        first[:, 0] = 1.0
        valid = real[..., -1:]  # (B, T, 1)
        states = first * real[..., :-1] + (1 - first) * sample
        return torch.cat([states, valid], -1) * valid

    def logits(self, seq: torch.Tensor, params: dict | None = None) -> torch.Tensor:
        """(B, T, F) -> (B,) logit of "real"; windows shorter than the horizon are zero-padded."""
        B, T, Fdim = seq.shape
        if T < self.horizon:
            seq = F.pad(seq, (0, 0, 0, self.horizon - T))
        flat = seq.reshape(B, -1)  # (B, horizon * F)
        return (functional_call(self.net, params, (flat,)) if params is not None else self.net(flat))[..., 0]

    # ---------------------------------------------------------------- losses
    def discriminator_loss(self, real: torch.Tensor, fake: torch.Tensor):
        """BCE: -log D(S) - log(1 - D(S_hat)); fake is detached. Returns (loss, logs)."""
        lr, lf = self.logits(real), self.logits(fake.detach())  # (B,), (B,)
        loss_real = F.binary_cross_entropy_with_logits(lr, torch.ones_like(lr))
        loss_fake = F.binary_cross_entropy_with_logits(lf, torch.zeros_like(lf))
        with torch.no_grad():
            d_real, d_fake = torch.sigmoid(lr), torch.sigmoid(lf)
            logs = {
                "disc/loss_real": float(loss_real), "disc/loss_fake": float(loss_fake),
                "disc/d_real": float(d_real.mean()), "disc/d_fake": float(d_fake.mean()),
                "disc/accuracy": float(torch.cat([d_real > 0.5, d_fake < 0.5]).float().mean()),
            }
        return loss_real + loss_fake, logs

    def generator_loss(self, fake: torch.Tensor) -> torch.Tensor:
        """lambda2 * mean log(1 - D(S_hat)) (or lambda2 * mean -log D(S_hat) if non_saturating).

        D's parameters are used detached, so this only sends gradient to the generator.
        """
        params = {k: v.detach() for k, v in self.net.named_parameters()}
        lf = self.logits(fake, params)  # (B,)
        if self.non_saturating:
            return self.lambda2 * F.softplus(-lf).mean()  # -log sigmoid(l)
        return -self.lambda2 * F.softplus(lf).mean()  # log(1 - sigmoid(l))
