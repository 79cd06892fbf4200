"""Planner settings: Algorithm 2's own (horizon, K, |I|, S, ...), the options beyond its text
(``energy``, ``accept``, ``plan_length``, ``reach_memory``, ``oracle_pick``; docs/deviations.md lists each
with the paper's value), how the model runs its passes (``attention``, ``trim_padding``, ``compile``,
``precision``: speed only) and the planner plug-ins by name (``plugins``)."""

from __future__ import annotations

import copy
from dataclasses import dataclass, field, fields

import numpy as np

from adaptformer import VIEWS
from adaptformer.model.passes import ATTENTIONS, PRECISIONS
from adaptformer.planner.energy import ACCEPT_RULES, ENERGY_KINDS
from adaptformer.planner.goals import GOAL_SOURCES, ORACLE_PICKS
from adaptformer.planner.plugin import build_plugins

ENERGIES = tuple(ENERGY_KINDS)  # ("per_step", "window")
ACCEPTS = tuple(ACCEPT_RULES)  # ("lower", "always")


@dataclass
class PlannerConfig:
    horizon: int = 8  # T: steps per window; at most the model's trained horizon (time embedding)
    iterations: int = 10  # K: Gibbs iterations per replan (K=0/10/20 measured 65/69/74 % success)
    n_mask: int = 2  # |I|: steps resampled per iteration; small, so each proposal is a local move
    n_samples: int = 4  # S: chains per env, all in one pass; the energy picks the one executed
    execute: str = "first"  # "first": execute a_0 and replan every step; "horizon": the plan open loop (LEAP)
    argmax: bool = False  # False: sample (the paper's stochastic policy); True: greedy (LEAP)
    temperature: float = 1.0  # of the sampled actions and states; 1 = the model's own distribution
    # "augmentation" (no oracle), "oracle" (LEAP), "none" (LEAP w/o GC); a trained module's planner takes
    # its checkpoint's model.goal_source (planner.build), so set it here only to override that
    goal_source: str = "augmentation"
    # goal_source "oracle": "remaining", the nearest of every remaining goal (LEAP's); "next", the nearest
    # of those the mission can take now (a "then" / "after you" clause's second side waits for its first)
    oracle_goals: str = "remaining"
    # goal_source "oracle": "replan", the nearest goal (Manhattan) picked again at every replan; "episode",
    # LEAP's code: the nearest (Euclidean) picked at the episode's first replan and kept until the oracle no
    # longer lists it, then the nearest remaining one from where the agent is (planner.goals.kept_oracle_goal)
    oracle_pick: str = "replan"
    # goal_source "augmentation": True, proposals the agent reached are remembered per episode and never
    # conditioned on again (the reach rules of planner.goals.EpisodeMemory.observe); False, no such memory:
    # every replan conditions on the proposals as the goal augmentation gives them (Algorithm 2 has none)
    reach_memory: bool = True
    # what the model reads at every step (envs/view.py): "full", the whole grid (the paper's setting);
    # "agent", the belief of the agent's 7x7 view. A trained module's planner takes its checkpoint's view
    # (planner.build); one it was not trained for is refused there
    view: str = "full"
    n_goals: int = 4  # K of goal_augmentation.propose: more than training shows, so multi-goal missions fit
    # "window": Algorithm 2's line 3, the NLL at I of the very pass that proposed (no pass more);
    # "per_step": E as the method section's pseudo-likelihood, one masked copy per planned step (T passes
    # per chain). The default is Algorithm 2's: within the seed spread of per_step + lower on every row's
    # validation maps measured, 4-6x less planning time (results/planner_default_val/)
    energy: str = "window"
    # "always": Algorithm 2's update, every proposal taken and the energy evaluated once, to pick the
    # chain; "lower": keep a proposal only if its energy is lower (scores every iteration; LEAP on
    # KeyCorridorS3R3 gains from it, results/planner_default_val/)
    accept: str = "always"
    # "model": the steps-to-go predicted at s_0 sizes each plan (return-to-go R_t = 1 - (L - 1 - t); where
    # the head says "the horizon or more", its clipped last class, R_0 = 1 - horizon), as demonstration
    # windows end where the mission ends; "horizon": every plan spans the horizon (R_0 = 2 - horizon,
    # the return of reaching the goal at the window's last step)
    plan_length: str = "model"
    seed: int = 0  # of the counter-based random streams; with the episode key it fixes every draw
    # most sequences per model call (the per-step energy counts its T copies); on a 2-core CPU the
    # per-sequence cost is lowest near 200 rows (perf/planner.py); None = one call
    max_rows: int | None = 256
    timing: bool = False  # accumulate model-call wall time in GibbsPlanner.stats (syncs CUDA)
    # how the model runs the passes (adaptformer/model/passes.py, docs/planner.md "Speed"); the defaults
    # are the computation of every recorded rollout, the others change floats in their last bits
    attention: str = "fastpath"  # "sdpa": the layers with F.scaled_dot_product_attention (training's form)
    trim_padding: bool = False  # leave out of a replan's passes the goal / sub-goal tokens no env of it has
    compile: bool = False  # torch.compile the model's layers and heads (the first replans pay the compile)
    precision: str = "float32"  # "bfloat16": autocast (for GPUs; a CPU without bf16 units runs slower)
    plugins: dict = field(default_factory=dict)  # planner plug-in name -> its arguments (planner.plugin)

    def __post_init__(self):
        for name, value, valid in (("goal_source", self.goal_source, GOAL_SOURCES), ("energy", self.energy, ENERGIES),
                                   ("accept", self.accept, ACCEPTS), ("execute", self.execute, ("first", "horizon")),
                                   ("plan_length", self.plan_length, ("model", "horizon")),
                                   ("oracle_goals", self.oracle_goals, ("remaining", "next")),
                                   ("oracle_pick", self.oracle_pick, ORACLE_PICKS), ("view", self.view, VIEWS),
                                   ("attention", self.attention, ATTENTIONS),
                                   ("precision", self.precision, PRECISIONS)):
            if value not in valid:
                raise ValueError(f"planner {name} must be one of {valid}, got {value!r}")
        for name in ("argmax", "timing", "trim_padding", "compile", "reach_memory"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ValueError(f"planner {name} must be true or false, got {getattr(self, name)!r}")
        if self.horizon < 1 or self.n_samples < 1 or self.iterations < 0 or self.n_mask < 1:
            raise ValueError("planner horizon, n_samples, n_mask must be >= 1 and iterations >= 0")
        if isinstance(self.plugins, (list, tuple)):
            self.plugins = {name: {} for name in self.plugins}
        self.plugins = dict(self.plugins or {})
        build_plugins(self.plugins)  # unknown names and arguments fail here, before any work

    @classmethod
    def from_dict(cls, d: dict | None) -> "PlannerConfig":
        d = dict(d or {})
        for key in d:
            _check_key(key)
        return cls(**d)


def _check_key(key: str) -> None:
    """One line for a key that is no PlannerConfig field."""
    known = sorted(f.name for f in fields(PlannerConfig))
    if key not in known:
        raise ValueError(f"unknown planner key {key!r}; known keys: {', '.join(known)}")


def parse_overrides(items: list[str]) -> dict:
    """["iterations=2", "plugins.noop_explore.scope=local"] -> {"iterations": 2, "plugins.noop_explore.scope":
    "local"} (YAML values; dotted keys reach inside a field, see apply_overrides), checked."""
    import yaml

    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--planner takes KEY=VALUE (e.g. iterations=2 or plugins.warm_start={{}}), got {item!r}")
        _check_key(key.split(".")[0])
        try:
            out[key] = yaml.safe_load(value)
        except yaml.YAMLError:
            raise ValueError(f"--planner {key}: {value!r} is not a YAML value (quote text, use {{}} for none)") from None
    PlannerConfig.from_dict(apply_overrides({}, out))  # bad values fail here, before any work
    return out


def apply_overrides(config: dict | None, overrides: dict | None) -> dict:
    """A planner config dict with overrides applied: a key replaces its value; a dotted key
    (``plugins.noop_explore.scope``) sets one entry inside it, adding the levels it names."""
    out = copy.deepcopy(dict(config or {}))
    for key, value in (overrides or {}).items():
        *path, last = str(key).split(".")
        node = out
        for part in path:
            if not isinstance(node.get(part), dict):
                node[part] = {}
            node = node[part]
        node[last] = copy.deepcopy(value)
    return out
