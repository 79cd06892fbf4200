"""The planner's two energies of a chain (Algorithm 2's line 3 and the method section's pseudo-likelihood)
and the two rules for taking a proposal, as strategy objects the planner picks once from its config.

E(tau) = sum_t [-log pi(a_t | tau \\ I) - lambda1 H_t], with log pi the log-softmax of the action head's
mean (deterministic, as in training's energy) and H the entropy the entropy plug-in bounds.

``ENERGY_KINDS`` (PlannerConfig ``energy``): ``per_step``, one masked copy per planned step (T passes per
chain, run by the planner's ``per_step_energy``); ``window``, the NLL at I of the very pass that proposed
(no pass more, the planner's ``window_energy``). ``ACCEPT_RULES`` (``accept``): ``lower``, keep a
proposal only where its energy is lower; ``always``, Algorithm 2's update, every proposal taken.
"""

from __future__ import annotations

import torch

from adaptformer.planner.window import chunked


def window_energy(model, out, batch: dict, mask: torch.Tensor, lam: float, measure: str = "gaussian") -> torch.Tensor:
    """Algorithm 2's line 3 from a pass given tau \\ I (``out``, I = ``mask``): the sum over the masked
    planned steps of -log pi(a_t) - lambda1 H_t -> (B,) float64. It needs no pass of its own: the pass
    that proposed the values at I is the one given tau \\ I."""
    terms = -model.action_log_prob(out, batch["actions"])  # (B, T)
    if lam:
        terms = terms - lam * model.action_entropy(out, measure)
    return (terms * (mask & batch["valid"])).sum(1).double()


def per_step_energy(model, batch: dict, lam: float, measure: str = "gaussian", max_rows: int | None = None,
                    static=None, rows=None) -> torch.Tensor:
    """The pseudo-likelihood: one masked copy per planned step of each chain (``model.energy``), in
    calls of at most max_rows sequences -> (B,) float64, or (len(rows),) for the chains ``rows`` only."""
    T = batch["valid"].shape[1]
    e = chunked(lambda b, _, st: model.energy(b, lam, measure, static=st), batch, None, max_rows, T,
                static=static, rows=rows)
    return e.double()


def changed_chains(batch: dict, prop: dict) -> torch.Tensor:
    """(B,) bool: the chains whose proposal changed an action or a state."""
    return ((prop["actions"] != batch["actions"]).any(1) | (prop["direction"] != batch["direction"]).any(1)
            | (prop["pos"] != batch["pos"]).flatten(1).any(1))


# ------------------------------------------------------------------ energies
# Each takes the planner (``score``: its per_step_energy, window_energy and score_changed, which time
# the passes and count their rows) and the replan's state ``rp``; energies are (B,) float64.
class PerStepEnergy:
    """The method section's pseudo-likelihood: the planner scores the chains in passes of their own."""

    def first(self, score, rp, out, batch, scored: bool):
        """The energy after the first proposal (line 2), or None where nothing needs it yet."""
        return score.per_step_energy(batch, rp) if scored else None

    def compare(self, score, rp, out, batch, prop, mask, energy):
        """(proposal's energy, current energy) for the rule ``lower``: only the changed chains are scored."""
        return score.score_changed(batch, prop, energy, rp), energy

    def taken(self, score, rp, out, prop, mask):
        """The energy after a proposal taken by ``always``: none yet (line 3 runs after the last update)."""
        return None


class WindowEnergy:
    """Algorithm 2's line 3: the NLL at I of the pass given tau \\ I, read from the pass that proposed."""

    def first(self, score, rp, out, batch, scored: bool):
        return score.window_energy(out, batch, batch["valid"], rp)

    def compare(self, score, rp, out, batch, prop, mask, energy):
        # both plans given the same tau \ I: the pass's own NLL at I
        return score.window_energy(out, prop, mask, rp), score.window_energy(out, batch, mask, rp)

    def taken(self, score, rp, out, prop, mask):
        return score.window_energy(out, prop, mask, rp)


# ------------------------------------------------------------------ accept rules
class KeepLower:
    """Keep a proposal only where it lowers the energy: every iteration is scored (and traced)."""

    scores_every_iteration = True

    def update(self, energy_kind, score, rp, out, batch, prop, mask, energy):
        """-> (the chains after this iteration, their energy, whether it joins the energy trace)."""
        e_new, energy = energy_kind.compare(score, rp, out, batch, prop, mask, energy)
        better = e_new < energy  # (B,) keep the lower-energy trajectory
        B = better.shape[0]
        for k in ("actions", "pos", "direction"):
            batch[k] = torch.where(better.view(B, *([1] * (batch[k].dim() - 1))), prop[k], batch[k])
        return batch, torch.where(better, e_new, energy), True


class TakeAlways:
    """Algorithm 2's update: every proposal taken; the energy only picks the chain executed."""

    scores_every_iteration = False

    def update(self, energy_kind, score, rp, out, batch, prop, mask, energy):
        return prop, energy_kind.taken(score, rp, out, prop, mask), False


ENERGY_KINDS = {"per_step": PerStepEnergy(), "window": WindowEnergy()}
ACCEPT_RULES = {"lower": KeepLower(), "always": TakeAlways()}
