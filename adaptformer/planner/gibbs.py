"""The paper's Algorithm 2: Gibbs sampling of a plan that lowers the model's energy, batched over envs.

One replan for N environments with S chains each works on B = N * S windows of T = horizon steps:

    line 2   tau^0 = (s_1, [M], ..., [M]): step 0 holds the current state, every action is masked;
             the first pass samples every step (``_propose`` with all steps masked)
    line 4   for i = 1..K:
    line 5       I ~ [1..H]: ``n_mask`` random steps of every chain (``_random_mask``)
    line 6       a, s ~ pi(. | tau^i \\ I): one forward pass with I masked, sampled at I
    line 7       tau^{i+1} = tau^i \\ I  u  {a, s}
    line 3   E(tau) = sum_t [-log pi(a_t | tau \\ I) - lambda1 H_t] picks, per env, the chain to execute

Two options go beyond that text (PlannerConfig ``energy`` and ``accept``): the energy as the
pseudo-likelihood of the method section (one masked copy per planned step, T passes per chain)
instead of the masked NLL of the pass given tau \\ I, and keeping a proposal only if it lowers the
energy (an energy evaluation every iteration) instead of always taking it: strategy objects of
``planner.energy``, picked once per planner. Everything else beyond the paper is a planner plug-in
(``planner.plugin``: the hooks, ``plugins.planner``: the shipped ones) or a switch of its own
(``plan_length``, ``reach_memory``, ``oracle_pick``: docs/deviations.md); goal tokens come from
``planner.goals``. What one replan's passes share (its random-stream keys, the encoded map and
mission, the model's pass options, the banned actions, lambda1) is a ``Replan``, made per replan.

Randomness is counter-based (``adaptformer.streams``): a plan depends only on its own episode. No
Lightning, no environment: callers pass ``extract_state`` dicts (and, for the oracle, remaining goals).
Planning runs under torch.inference_mode on the model's device; the config's attention, trim_padding,
compile and precision say how the model runs each pass (``adaptformer.model.passes``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from adaptformer import N_ACTIONS
from adaptformer.model.passes import PassOptions, using
from adaptformer.planner.config import PlannerConfig
from adaptformer.planner.energy import ACCEPT_RULES, ENERGY_KINDS, changed_chains, per_step_energy, window_energy
from adaptformer.planner.goals import EpisodeMemory, goal_tokens, propose_goals
from adaptformer.planner.plugin import build_plugins
from adaptformer.planner.window import (MissionTokens, Plan, banned_actions, base_batch, chunked, current_state,
                                        pass_options, size_plans)
from adaptformer.streams import P_ACT, P_DIR, P_EPS1, P_EPS2, P_MASK, P_X, P_Y, hash_uniform


@dataclass
class Replan:
    """The state one replan's passes share, made by ``GibbsPlanner._plan`` and passed to its steps."""

    keys: torch.Tensor  # (B, 3) long: seed, episode key, replan counter of each chain's env
    chain: torch.Tensor  # (B,) long: each row's chain index s (rows b = n * S + s)
    static: tuple | None  # the map and mission encoded once (model.encode_static), repeated per chain
    passes: PassOptions | None  # the model's PassOptions of this replan (None for a model without them)
    ban: torch.Tensor | None  # (B, A) bool: actions step 0 may not take (the plug-ins'), or None
    lam: float  # lambda1 of the energy
    measure: str  # the entropy the energy bounds (the entropy plug-in's measure)
    energy_rows: int | torch.Tensor = 0  # per-step energy rows run (a tensor once counted: no read back per call)


class GibbsPlanner:
    """Algorithm 2 batched over environments and chains; see the module docstring.

    model: an ``EnergyTransformer``. goal_augmentation: plug-in with ``propose(context, k) -> (goals
    (B, K, 2), subgoal (B, 2))`` for goal_source "augmentation". lambda1: entropy weight of the energy
    (a float, or the entropy plug-in, whose buffer is read at every replan). use_subgoal: False for a
    model trained without the sub-goal token: the augmentation's sub-goal proposal is then dropped.
    """

    # Score only the chains whose proposal changed something (the others keep their energy). The
    # plans are the same either way; False scores every chain, as tests and benchmarks compare.
    skip_unchanged = True
    # With value maps on, compute them once per replan, when the goal tokens are set, and hand them to
    # every pass with the encoded map and mission (the same plans; False recomputes them in every pass,
    # as benchmarks compare).
    cache_value_maps = True

    def __init__(self, model, config: PlannerConfig | dict | None = None, goal_augmentation=None,
                 lambda1=0.0, tokenizer=None, use_subgoal: bool = True):
        if isinstance(config, dict) or config is None:
            config = PlannerConfig.from_dict(config)
        self.config, self.model, self.goal_augmentation = config, model, goal_augmentation
        self._lambda1, self.use_subgoal = lambda1, bool(use_subgoal)
        from adaptformer.data.tokenizer import MissionTokenizer

        self.tokenizer = tokenizer if tokenizer is not None else MissionTokenizer()
        self.missions = MissionTokens(self.tokenizer, model.config)
        if config.horizon > model.config.horizon:
            raise ValueError(f"planner horizon {config.horizon} exceeds the model's trained horizon {model.config.horizon}")
        if config.goal_source == "augmentation" and goal_augmentation is None and getattr(
                model.config, "use_goal_conditioning", True):
            raise ValueError("goal_source 'augmentation' needs the goal_augmentation plug-in")
        self.max_goals = int(getattr(model.config, "max_goals", 4))
        self.plugins = build_plugins(config.plugins)
        for p in self.plugins:
            p.setup(config)
        # the config's energy and accept rule (planner.energy), chosen once
        self.energy_kind, self.accept_rule = ENERGY_KINDS[config.energy], ACCEPT_RULES[config.accept]
        self.stats = {"plan_s": 0.0, "forward_s": 0.0, "energy_s": 0.0, "context_s": 0.0,
                      "n_plans": 0, "n_forward_rows": 0, "n_energy_rows": 0, "n_energy_skipped": 0}

    goal_source = property(lambda self: self.config.goal_source)  # read from the config alone
    lambda1 = property(lambda self: float(getattr(self._lambda1, "lambda1", self._lambda1)))

    def new_episode(self, key: int) -> EpisodeMemory:
        """Fresh bookkeeping for one episode; key picks its random streams (e.g. seed * 1000 + start)."""
        memory = EpisodeMemory(key=int(key))
        for p in self.plugins:
            p.new_episode(memory)
        return memory

    @torch.inference_mode()
    def act(self, states: list[dict], memories: list[EpisodeMemory], oracle_goals=None) -> np.ndarray:
        """One action per env (N,) int64: replans, in one batched call, the envs whose queue is empty.
        oracle_goals: list of (G, 2) arrays, read only for goal_source "oracle"."""
        chosen = {}  # env index -> a plug-in's action instead of the plan's
        for i, (st, m) in enumerate(zip(states, memories)):
            if self.config.reach_memory:  # the reach rules of planner.goals; off: no memory of reached proposals
                m.observe(st)
            for p in self.plugins:
                a = p.observe(st, m)
                if a is not None and i not in chosen:
                    chosen[i], m.queue, m.plan = int(a), [], None
        need = [i for i, m in enumerate(memories) if not m.queue and i not in chosen]
        if need:
            self.plan([states[i] for i in need], [memories[i] for i in need],
                      None if oracle_goals is None else [oracle_goals[i] for i in need])
            for i in need:
                acts, length = memories[i].plan[0], memories[i].plan[3]  # on the host: (T,), planned steps
                n_exec = 1 if self.config.execute == "first" else max(1, length)
                memories[i].queue = [int(a) for a in acts[:n_exec]]
                for p in self.plugins:
                    a = p.planned(states[i], memories[i])
                    if a is not None:
                        chosen[i], memories[i].queue, memories[i].plan = int(a), [], None
                        break
        out = np.array([chosen[i] if i in chosen else m.queue.pop(0) for i, m in enumerate(memories)], dtype=np.int64)
        for st, m, a in zip(states, memories, out):
            m.steps += 1
            for p in self.plugins:
                p.chosen(st, m, int(a))
        return out

    @torch.inference_mode()
    def plan(self, states: list[dict], memories: list[EpisodeMemory], oracle_goals=None) -> Plan:
        """Plan a window for each of N envs (one replan each); advances each memory's replan counter."""
        return self._plan(states, memories, oracle_goals, cache_static=True)

    def _plan(self, states, memories, oracle_goals, cache_static: bool = False) -> Plan:
        """One replan; cache_static: encode the map and mission once for all its passes (``plan``'s)."""
        t_start = self._now()
        cfg, T, S, N, dev = self.config, self.config.horizon, self.config.n_samples, len(states), self._device()
        base = base_batch(states, T, self.missions, dev)  # N rows
        # the map and mission of each env, encoded once: for the goal proposals and, repeated, every chain's pass
        static = self.model.encode_static(base) if cache_static and hasattr(self.model, "encode_static") else None
        goals, subgoal = self._goal_tokens(base, states, memories, oracle_goals, static)
        base["goals"], base["subgoal"] = torch.as_tensor(goals, device=dev), torch.as_tensor(subgoal, device=dev)
        if static is not None and self.cache_value_maps:
            static = self.model.with_value_maps(static, base)  # the goals are set: their value maps, once too
        batch = {k: v.repeat_interleave(S, 0) for k, v in base.items()}  # chain rows b = n * S + s
        B = N * S
        keys = torch.tensor([[cfg.seed, m.key, m.replans] for m in memories], dtype=torch.long, device=dev)
        for m in memories:
            m.replans += 1
        ban = banned_actions(self.plugins, states, memories, dev)  # (N, A) or None
        rp = Replan(keys=keys.repeat_interleave(S, 0), chain=torch.arange(S, device=dev).repeat(N),  # (B, 3), (B,)
                    static=None if static is None else tuple(t.repeat_interleave(S, 0) for t in static),
                    passes=pass_options(self.model, cfg, batch),
                    ban=None if ban is None else ban.repeat_interleave(S, 0),  # (B, A)
                    lam=self.lambda1, measure=getattr(self._lambda1, "measure", "gaussian"))
        energy_kind, accept = self.energy_kind, self.accept_rule
        # line 2: tau^0 = (s_0, [M], ..., [M]), every step sampled in one pass
        out = self._propose(batch, torch.ones(B, T, dtype=torch.bool, device=dev), rp, 0)
        if cfg.plan_length == "model":
            size_plans(batch, out.togo_logits)
        for n, (st, m) in enumerate(zip(states, memories)):
            for p in self.plugins:
                p.seed_chains(batch, n, S, st, m, None if ban is None else ban[n])
        scored = accept.scores_every_iteration or cfg.iterations == 0
        energy = energy_kind.first(self, rp, out, batch, scored)
        trace = [energy] if scored else []
        for it in range(1, cfg.iterations + 1):  # lines 4-7
            mask = self._random_mask(rp.keys, rp.chain, it, B, T, dev, batch["valid"]) & batch["valid"]  # (B, T)
            prop = dict(batch, actions=batch["actions"].clone(), pos=batch["pos"].clone(),
                        direction=batch["direction"].clone())
            out = self._propose(prop, mask, rp, it)
            batch, energy, traced = accept.update(energy_kind, self, rp, out, batch, prop, mask, energy)
            if traced:
                trace.append(energy)
        if energy is None:  # line 3 after the last update (Algorithm 2): needed only to pick among chains
            energy = self.per_step_energy(batch, rp) if S > 1 else torch.full((B,), float("nan"), dtype=torch.float64,
                                                                              device=dev)
        trace = trace or [energy]
        best = energy.view(N, S).nan_to_num(0.0).argmin(1)  # (N,) lowest index wins ties: deterministic
        rows = torch.arange(N, device=dev) * S + best  # (N,)
        plan = Plan(actions=batch["actions"][rows], pos=batch["pos"][rows], direction=batch["direction"][rows],
                    energy=energy[rows], energy_trace=torch.stack(trace, 1).view(N, S, -1),
                    goals=base["goals"], subgoal=base["subgoal"], length=batch["valid"][rows].sum(1))
        acts, pos, dirs, lens, e = (t.cpu().numpy() for t in (plan.actions, plan.pos, plan.direction, plan.length,
                                                               plan.energy))  # one read back per replan
        for i, m in enumerate(memories):
            m.last_energy, m.plan = float(e[i]), (acts[i], pos[i], dirs[i], int(lens[i]))
        self.stats["plan_s"] += self._now() - t_start
        self.stats["n_plans"] += N
        self.stats["n_energy_rows"] += int(rp.energy_rows)
        return plan

    # ------------------------------------------------------------------ internals
    def _device(self):
        try:
            return next(self.model.parameters()).device
        except (StopIteration, AttributeError):
            return torch.device("cpu")

    def _now(self) -> float:
        if self.config.timing and torch.cuda.is_available():
            torch.cuda.synchronize()
        return time.perf_counter()

    def _goal_tokens(self, base, states, memories, oracle_goals, static=None):
        proposals = None
        if self.config.goal_source == "augmentation" and self.goal_augmentation is not None:
            t0 = self._now()
            proposals = propose_goals(self.model, self.goal_augmentation, base, self.max_goals, self.config.n_goals,
                                      self.use_subgoal, static)
            self.stats["context_s"] += self._now() - t0
        return goal_tokens(self.config.goal_source, states, memories, self.max_goals, proposals, oracle_goals,
                           reach_memory=self.config.reach_memory, oracle_pick=self.config.oracle_pick)

    def _random_mask(self, keys, chain, it, B, T, dev, valid=None) -> torch.Tensor:
        """n_mask distinct random steps per chain -> (B, T) bool."""
        lane = torch.arange(T, device=dev)
        u = hash_uniform(keys[:, :1], keys[:, 1:2], keys[:, 2:3], chain[:, None], it, P_MASK, lane[None])  # (B, T)
        if valid is not None:
            u = u + valid.to(u.dtype)  # planned steps first: a short plan is not refined at its padding
        return F.one_hot(u.topk(min(self.config.n_mask, T), dim=1).indices, T).sum(1).bool()  # (B, T)

    def _draws(self, keys, chain, it, shapes: dict) -> dict:
        """Uniforms of every purpose of one pass in one ``hash_uniform`` call: purpose -> (B, T, D) for
        ``shapes`` {purpose: (T, D)}. Each element is the hash of (keys, chain, it, purpose, t * D + d),
        the very numbers of one call per purpose over a (T, D) lane grid."""
        dev = keys.device
        purpose = torch.cat([torch.full((T * D,), p, dtype=torch.long, device=dev) for p, (T, D) in shapes.items()])
        lane = torch.cat([torch.arange(T * D, device=dev) for T, D in shapes.values()])
        u = hash_uniform(keys[:, :1], keys[:, 1:2], keys[:, 2:3], chain[:, None], it, purpose[None], lane[None])
        parts = u.split([T * D for T, D in shapes.values()], dim=1)
        return {p: part.view(-1, T, D) for part, (p, (T, D)) in zip(parts, shapes.items())}

    def _gumbel_pick(self, logits, u):
        """Sample (or argmax) over the last dim of logits (B, T, D) with uniforms u (B, T, D) -> (B, T) long."""
        if self.config.argmax:
            return logits.argmax(-1)
        return (logits.double() / self.config.temperature - torch.log(-torch.log(u))).argmax(-1)  # + Gumbel(0, 1)

    def _propose(self, batch, mask, rp: Replan, it: int):
        """One forward pass with `mask` steps masked; writes sampled actions/states at masked steps in place."""
        t0 = self._now()
        with using(self.model, rp.passes):
            out = chunked(lambda b, m, st: self.model(b, m, state_visible=current_state(m), static=st),
                          batch, mask, self.config.max_rows, static=rp.static)
        self.stats["forward_s"] += self._now() - t0
        self.stats["n_forward_rows"] += mask.shape[0]
        z = out.action_mean  # (B, T, 6)
        B, T, D = z.shape
        gaussian = getattr(out, "action_logvar", None) is not None and not self.config.argmax
        shapes = {} if self.config.argmax else {P_ACT: (T, N_ACTIONS), P_X: (T, out.x_logits.shape[-1]),
                                                  P_Y: (T, out.y_logits.shape[-1]), P_DIR: (T, out.dir_logits.shape[-1])}
        if gaussian:
            shapes = {P_EPS1: (T, D), P_EPS2: (T, D), **shapes}
        u = self._draws(rp.keys, rp.chain, it, shapes) if shapes else {}
        if gaussian:
            # Gaussian policy over logits: z ~ N(mu, sigma^2), then a ~ softmax(z) (model.sample_actions)
            eps = torch.sqrt(-2.0 * torch.log(u[P_EPS1])) * torch.cos(2 * np.pi * u[P_EPS2])  # (B, T, D) N(0, 1)
            z = z.double() + (0.5 * out.action_logvar.double()).exp() * eps
        z = z[..., :N_ACTIONS]
        if rp.ban is not None:  # step 0 never proposes an action a plug-in excluded here
            z = z.clone()
            z[:, 0] = z[:, 0].masked_fill(rp.ban, float("-inf"))
        a = self._gumbel_pick(z, u.get(P_ACT))  # (B, T)
        x, y = self._gumbel_pick(out.x_logits, u.get(P_X)), self._gumbel_pick(out.y_logits, u.get(P_Y))
        d = self._gumbel_pick(out.dir_logits, u.get(P_DIR))  # (B, T)
        state_mask = mask.clone()
        state_mask[:, 0] = False  # step 0 is the observed current state: never overwritten
        batch["actions"] = torch.where(mask, a, batch["actions"])
        batch["pos"] = torch.where(state_mask[..., None], torch.stack([x, y], -1), batch["pos"])
        batch["direction"] = torch.where(state_mask, d, batch["direction"])
        return out

    # the energies the strategies of planner.energy ask for, timed and counted
    def window_energy(self, out, batch, mask, rp: Replan) -> torch.Tensor:
        return window_energy(self.model, out, batch, mask, rp.lam, rp.measure)

    def score_changed(self, batch, prop, energy, rp: Replan) -> torch.Tensor:
        """Per-step energy of the proposals (B,); a chain whose proposal resampled exactly what it had
        keeps its energy (scoring the same trajectory again gives the same number)."""
        changed = changed_chains(batch, prop)  # (B,)
        rows = changed.nonzero()[:, 0] if self.skip_unchanged else None  # (R,): one read back (their count)
        if rows is None or rows.numel() == changed.numel():
            return self.per_step_energy(prop, rp)
        e_new = energy.clone()
        if rows.numel():
            e_new[rows] = self.per_step_energy(prop, rp, rows)
        self.stats["n_energy_skipped"] += int(changed.numel() - rows.numel())
        return e_new

    def per_step_energy(self, batch, rp: Replan, rows=None) -> torch.Tensor:
        t0 = self._now()
        with using(self.model, rp.passes):
            e = per_step_energy(self.model, batch, rp.lam, rp.measure, self.config.max_rows, rp.static, rows)
        self.stats["energy_s"] += self._now() - t0
        rp.energy_rows = rp.energy_rows + (batch["valid"] if rows is None else batch["valid"][rows]).sum()
        return e
