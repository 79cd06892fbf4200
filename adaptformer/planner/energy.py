"""The planner's two energies of a chain: Algorithm 2's (line 3) and the method section's pseudo-likelihood.

E(tau) = sum_t [-log pi(a_t | tau \\ I) - lambda1 H_t], with log pi the log-softmax of the action head's
mean (deterministic, as in training's energy) and H the entropy the entropy plug-in bounds.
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
