"""Episode metrics: success (mean / spread over groups), length vs the BFS optimum, SPL, stalling.

Success alone misleads (the ``random`` expert's 100-step walk succeeds on 59% of GoToLocalS8N7's
maps, seeds 0-399), so every summary carries the mean successful length against the BFS optimum
on the same map and start, and SPL (success weighted by optimal / max(optimal, actual) path length).
"""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np

from adaptformer.envs.cells import stalling_actions, wasted_turns  # noqa: F401  (re-exported)

def spl(success, optimal, length) -> float:
    """Success weighted by path length: mean of S_i * l_i / max(l_i, p_i) (l optimum, p actual).

    Episodes without a known optimum (None) are left out; nan when none is left.
    """
    vals = []
    for s, l, p in zip(success, optimal, length):
        if l is None:
            continue
        vals.append(float(bool(s)) * (l / max(l, p, 1)) if s else 0.0)
    return float(np.mean(vals)) if vals else float("nan")


def mean_se(xs) -> tuple[float | None, float | None]:
    """Mean and standard error (sample std / sqrt(n)) of xs, e.g. one value per training seed; the
    standard error is None for one value, both are None for none."""
    n = len(xs)
    if n == 0:
        return None, None
    m = sum(xs) / n
    se = math.sqrt(sum((x - m) ** 2 for x in xs) / (n - 1) / n) if n > 1 else None
    return m, se


def group_mean_std(values, groups) -> tuple[float, float, list[float]]:
    """Mean and population std (ddof=0) over groups of the per-group means; and those means."""
    by = defaultdict(list)
    for v, g in zip(values, groups):
        by[g].append(float(v))
    means = [float(np.mean(by[g])) for g in sorted(by)]
    if not means:
        return float("nan"), float("nan"), []
    return float(np.mean(means)), float(np.std(means)), means


def summarize(results) -> dict:
    """Summary of a list of EpisodeResult (one table row)."""
    n = len(results)
    if n == 0:
        return {"episodes": 0}
    succ = [r.success for r in results]
    groups = [r.group for r in results]
    mean, std, _ = group_mean_std(succ, groups)
    ok = [r for r in results if r.success]
    ok_known = [r for r in ok if r.optimal_length is not None and r.optimal_length > 0]
    steps = sum(r.length for r in results)
    return {
        "episodes": n,
        "groups": len(set(groups)),
        "success_mean": mean,  # mean over groups (maps or seeds) of the per-group success rate
        "success_std": std,  # population std over groups
        "success_episodes": float(np.mean(succ)),  # pooled over episodes
        "mean_length_success": float(np.mean([r.length for r in ok])) if ok else float("nan"),
        "mean_optimal_success": float(np.mean([r.optimal_length for r in ok_known])) if ok_known else float("nan"),
        "length_over_optimal": (float(np.mean([r.length / r.optimal_length for r in ok_known]))
                                if ok_known else float("nan")),
        "spl": spl(succ, [r.optimal_length for r in results], [r.length for r in results]),
        "stall_rate": (sum(r.stalls for r in results) / steps) if steps else float("nan"),
        "mean_length": float(np.mean([r.length for r in results])),
        # episodes SPL and length/optimum leave out: no optimum known, of which the search failed on
        "optimal_unknown": sum(r.optimal_length is None for r in results),
        "optimal_failed": sum(getattr(r, "optimal_error", None) is not None for r in results),
    }


def fmt(x, pct=False) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return f"{100 * x:.1f}" if pct else f"{x:.2f}"
