"""The masked energy transformer: a bidirectional encoder over (s_t, a_t, R_t) tokens whose summed
masked action NLL is the energy of a trajectory. Knows no environment and no trainer."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import torch
import torch.nn as nn
import torch.nn.functional as F

from adaptformer import DIR_VEC, N_ACTIONS, PAD_ACTION
from adaptformer.model.config import ENTROPY_MEASURES, N_DIRECTIONS, ModelConfig, check_compatible
from adaptformer.model.encoders import GridEncoder, TextEncoder
from adaptformer.model.passes import PassOptions, compiled_trunk, sdpa_layers
from adaptformer.model.value_map import N_VALUE_FEATURES, ShortestPathValues, value_features, value_maps

__all__ = ["ENTROPY_MEASURES", "EnergyTransformer", "GridEncoder", "ModelConfig", "ModelOutput",
           "ShortestPathValues", "TextEncoder", "check_compatible", "take_rows"]

# Keeps sigma^2 of the Gaussian logits in [e^-5, e^2]: a wider range lets the entropy bonus
# (or the NLL) push log-variance to where the softmax saturates and gradients vanish.
LOGVAR_MIN, LOGVAR_MAX = -5.0, 2.0


@dataclass
class ModelOutput:
    action_mean: torch.Tensor  # (B, T, 6) Gaussian mean of the logits, or the logits (categorical)
    action_logvar: torch.Tensor | None  # (B, T, 6) log sigma^2 of the logits; None for categorical
    x_logits: torch.Tensor  # (B, T, grid_size)
    y_logits: torch.Tensor  # (B, T, grid_size)
    dir_logits: torch.Tensor  # (B, T, 4)

    hidden: torch.Tensor  # (B, T, d) the final hidden state the action is read from
    togo_logits: torch.Tensor | None = None  # (B, T, horizon + 1) steps to go k = 1 - R_t, clipped to [0, horizon]


def _mlp(d_in: int, d_hidden: int, d_out: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(d_in, d_hidden), nn.GELU(), nn.Linear(d_hidden, d_out))


class EnergyTransformer(nn.Module):
    """Masked bidirectional transformer over [map, mission, goals, sub-goal] + (s_t, a_t, R_t) tokens."""

    passes = PassOptions()  # how forward runs; a planner sets its own for its passes (passes.using)

    def __init__(self, config: ModelConfig):
        super().__init__()
        self.config = cfg = config
        d, g = cfg.d_model, cfg.grid_size
        self.grid_encoder = GridEncoder(cfg)
        self.text_encoder = TextEncoder(cfg)
        # state token pieces; x/y tables are shared with goal tokens so "same cell" is the same vector
        self.x_embed = nn.Embedding(g, d)
        self.y_embed = nn.Embedding(g, d)
        self.dir_embed = nn.Embedding(N_DIRECTIONS, d)
        self.carry_embed = nn.Embedding(cfg.n_carry_types, d)
        if cfg.state_features:
            self.here_proj = nn.Linear(d, d)  # map features of the agent's own cell ...
            self.ahead_proj = nn.Linear(d, d)  # ... and of the cell in front of it
        # values toward the first goal and the sub-goal at 5 cells each; no goal tokens, nothing to aim at
        on = cfg.value_iteration > 0 and cfg.use_goal_conditioning
        self.value_iteration = ShortestPathValues(cfg) if on else None
        if self.value_iteration is not None:
            self.value_proj = nn.Linear(N_VALUE_FEATURES, d)
        if cfg.state_features:  # the goal's and the sub-goal's offsets in the agent's frame
            n_rel = 2 * cfg.rel_goal_clip + 2  # offsets -clip..clip, plus one "no goal" index
            self.rel_forward = nn.Embedding(n_rel, d)
            self.rel_right = nn.Embedding(n_rel, d)
            self.rel_sub_forward = nn.Embedding(n_rel, d)
            self.rel_sub_right = nn.Embedding(n_rel, d)
        self.action_embed = nn.Embedding(N_ACTIONS + 1, d)  # + PAD_ACTION
        self.rtg_embed = nn.Linear(1, d)
        # the learned [M] embedding replaces a masked step's (s_t, a_t, R_t) token; mask_action
        # stands in for a_t and R_t alone at a step whose state is known (the current state when planning)
        self.mask_step = nn.Parameter(torch.randn(d) * 0.02)
        self.mask_action = nn.Parameter(torch.randn(d) * 0.02)
        self.time_embed = nn.Embedding(cfg.horizon, d)
        # token types: 0 map, 1 mission, 2 goal, 3 sub-goal, 4 step (fused s_t + a_t + R_t)
        self.type_embed = nn.Embedding(5, d)
        layer = nn.TransformerEncoderLayer(
            d, cfg.n_heads, 4 * d, cfg.dropout, activation="gelu", batch_first=True, norm_first=True
        )
        self.encoder = nn.TransformerEncoder(layer, cfg.n_layers, enable_nested_tensor=False)
        self.ln_f = nn.LayerNorm(d)
        self.action_mean_head = _mlp(d, d, N_ACTIONS)
        self.action_logvar_head = _mlp(d, d, N_ACTIONS) if cfg.policy_head == "gaussian" else None
        self.x_head = nn.Linear(d, g)
        self.y_head = nn.Linear(d, g)
        self.dir_head = nn.Linear(d, N_DIRECTIONS)
        # return-to-go at masked steps, as steps to go: R_t = 1 - k when the mission ends k steps
        # after t; k = horizon stands for "beyond this window". The planner reads it to size a plan.
        self.togo_head = nn.Linear(d, cfg.horizon + 1)
        # the facing direction's (dx, dy); on the model's device, so a pass makes no host-to-device copy
        self.register_buffer("dir_vec", torch.tensor(DIR_VEC), persistent=False)  # (4, 2)

    # ---------------------------------------------------------------- tokens
    def _cell_embed(self, xy: torch.Tensor) -> torch.Tensor:
        """(..., 2) long cells, -1 allowed (clamped; callers mask them) -> (..., d)."""
        g = self.config.grid_size
        return self.x_embed(xy[..., 0].clamp(0, g - 1)) + self.y_embed(xy[..., 1].clamp(0, g - 1))

    def _pose_embed(self, pos, direction, carrying) -> torch.Tensor:
        return self._cell_embed(pos) + self.dir_embed(direction) + self.carry_embed(carrying)

    def _relative(self, target: torch.Tensor, pos: torch.Tensor, direction: torch.Tensor):
        """Offset of target (B, 2) from the agent (B, T, 2) in the agent's frame -> (forward, right) indices (B, T)."""
        c = self.config.rel_goal_clip
        dv = self.dir_vec[direction]  # (B, T, 2)
        off = target[:, None, :] - pos  # (B, T, 2)
        fwd = off[..., 0] * dv[..., 0] + off[..., 1] * dv[..., 1]  # (B, T)
        right = -off[..., 0] * dv[..., 1] + off[..., 1] * dv[..., 0]  # MiniGrid right_vec = (-dy, dx)
        none = (target[:, 0] < 0)[:, None].expand_as(fwd)  # (B, T)
        fwd = torch.where(none, 2 * c + 1, fwd.clamp(-c, c) + c)
        right = torch.where(none, 2 * c + 1, right.clamp(-c, c) + c)
        return fwd, right

    def _goals(self, batch):
        B, dev = batch["pos"].shape[0], batch["pos"].device
        goals = batch.get("goals")
        if goals is None:
            goals = torch.full((B, 0, 2), -1, dtype=torch.long, device=dev)
        goals = goals[:, : self.config.max_goals]  # (B, G, 2)
        subgoal = batch.get("subgoal")
        if subgoal is None:
            subgoal = torch.full((B, 2), -1, dtype=torch.long, device=dev)
        return goals, subgoal

    def _first_goal(self, batch) -> tuple:
        """The first goal token's cell (B, 2) (-1 where there is none) and the sub-goal's (B, 2)."""
        goals, subgoal = self._goals(batch)
        first = goals[:, 0] if goals.shape[1] else torch.full_like(subgoal, -1)
        return first, subgoal

    def _local_features(self, cells: torch.Tensor, batch, values=None) -> torch.Tensor | None:
        """Map features of the agent's cell and of the cell it faces, per step -> (B, T, d), with the
        value features when value maps are on; None with neither (``state_features`` off, no value
        map). ``values``: the batch's ``value_maps``, when already computed.

        The pooled map token cannot say what lies directly ahead (a wall, a door, a blocking object);
        reading the CNN's cell features at the pose makes "forward" depend on it.
        """
        local = None
        if self.config.state_features:
            W, H = batch["grid"].shape[1:3]
            pos, direction = batch["pos"], batch["direction"]  # (B, T, 2), (B, T)
            front = pos + self.dir_vec[direction]  # (B, T, 2)
            here = pos[..., 0].clamp(0, W - 1) * H + pos[..., 1].clamp(0, H - 1)  # (B, T) cell index x*H + y
            ahead = front[..., 0].clamp(0, W - 1) * H + front[..., 1].clamp(0, H - 1)  # (B, T)
            pick = lambda idx: cells.gather(1, idx[..., None].expand(-1, -1, cells.shape[-1]))  # noqa: E731
            local = self.here_proj(pick(here)) + self.ahead_proj(pick(ahead))  # (B, T, d)
        if self.value_iteration is not None:
            values = self._value_features(batch, values)
            local = values if local is None else local + values
        return local

    def _value_features(self, batch, values=None) -> torch.Tensor:
        """The value maps at the agent's cell and its four neighbours, per step -> (B, T, d)
        (``model.value_map.value_features``); ``values``: the batch's ``value_maps``, when already computed."""
        return value_features(self, batch, values)

    def value_maps(self, batch) -> torch.Tensor:
        """The learned value maps toward the first goal and the sub-goal -> (B, 2, W, H); zeros for a
        missing target. Needs ``value_iteration`` on (``model.value_map.value_maps``)."""
        return value_maps(self, batch)

    def encode_static(self, batch) -> tuple:
        """What depends on the map and the mission alone: (cells (B, W*H, d), map token (B, d), mission
        (B, d), has mission (B,)). A planner computes it once per replan and passes it as ``static``:
        its passes change poses and actions, never the map or the mission. With value maps on,
        ``with_value_maps`` adds the batch's maps once its goal tokens are set (they depend on the map
        and the goals, which a replan's passes keep too)."""
        cells, map_tok = self.grid_encoder(batch["grid"])  # (B, W*H, d), (B, d)
        mission, has_mission = self.text_encoder(batch["mission"])  # (B, d), (B,)
        return cells, map_tok, mission, has_mission

    def with_value_maps(self, static: tuple, batch) -> tuple:
        """``static`` (this batch's ``encode_static``) with the batch's ``value_maps`` as a fifth
        element, to compute them once for every pass over the same map and goals; ``static`` as it is
        for a model without value maps."""
        return static if self.value_iteration is None else tuple(static[:4]) + (self.value_maps(batch),)

    @staticmethod
    def static_value_maps(static):
        """The value maps ``with_value_maps`` added to ``static`` (B, 2, W, H), or None."""
        return static[4] if static is not None and len(static) > 4 else None

    def _condition_tokens(self, batch, static=None):
        """Map, mission, goal and sub-goal tokens (B, Nc, d), their key-padding mask (B, Nc), local features
        (B, T, d), None without them (``_local_features``)."""
        cfg = self.config
        static = static if static is not None else self.encode_static(batch)
        cells, map_tok, mission, has_mission = static[:4]
        local = self._local_features(cells, batch, self.static_value_maps(static))  # (B, T, d)
        toks = [map_tok + self.type_embed.weight[0], mission + self.type_embed.weight[1]]
        if cfg.use_goal_conditioning:
            goals, subgoal = self._goals(batch)
            toks += list((self._cell_embed(goals) + self.type_embed.weight[2]).unbind(1))  # G x (B, d)
            toks.append(self._cell_embed(subgoal) + self.type_embed.weight[3])
        pad = self._condition_pad(batch, has_mission)
        keep = self.passes.keep
        if keep is not None:  # tokens padded in every row are left out: masked keys, read by nothing
            toks, pad = [toks[i] for i in keep], [pad[i] for i in keep]
        return torch.stack(toks, 1), torch.stack(pad, 1), local  # (B, Nc, d), (B, Nc), (B, T, d) or None

    def _condition_pad(self, batch, has_mission) -> list:
        """Per condition token (map, mission, goals..., sub-goal) (B,) bool, True where it is padding."""
        pad = [torch.zeros_like(has_mission), ~has_mission]
        if self.config.use_goal_conditioning:
            goals, subgoal = self._goals(batch)
            pad += list((goals[..., 0] < 0).unbind(1))
            pad.append(subgoal[:, 0] < 0)
        return pad

    def _step_tokens(self, batch, mask, local, state_visible=None):
        """One token per step (B, T, d): the sum of the s_t, a_t and R_t embeddings.

        A masked step hides s_t, a_t and R_t together, so one fused token carries exactly the
        information of three separate ones at a third of the sequence length (attention and MLP
        cost scale with it). Without action/RTG tokens (the ablation) the token is s_t alone.
        """
        cfg = self.config
        pos, direction = batch["pos"], batch["direction"]  # (B, T, 2), (B, T)
        B, T = direction.shape
        s = self._pose_embed(pos, direction, batch["carrying"])  # (B, T, d)
        if local is not None:
            s = s + local
        if cfg.use_goal_conditioning and cfg.state_features:
            first, subgoal = self._first_goal(batch)
            f, r = self._relative(first, pos, direction)
            s = s + self.rel_forward(f) + self.rel_right(r)
            f, r = self._relative(subgoal, pos, direction)
            s = s + self.rel_sub_forward(f) + self.rel_sub_right(r)
        tok = s
        if cfg.use_action_rtg_tokens:
            a = self.action_embed(batch["actions"])  # (B, T, d)
            rtg = self.rtg_embed(batch["rtg"].float()[..., None] / cfg.rtg_scale)  # (B, T, d)
            tok = s + a + rtg
        if state_visible is not None:  # masked steps that keep s_t: only a_t and R_t are hidden
            keep = (mask & state_visible)[..., None]  # (B, T, 1)
            tok = torch.where(keep, s + self.mask_action, tok)
            mask = mask & ~state_visible
        tok = torch.where(mask[..., None], self.mask_step, tok)  # (B, T, d)
        time = self.time_embed(torch.arange(T, device=pos.device))  # (T, d)
        return tok + time + self.type_embed.weight[4]  # (B, T, d)

    # ---------------------------------------------------------------- forward
    def condition(self, batch: dict, repeats: int = 1, static=None):
        """Conditioning tokens of a batch, each row repeated `repeats` times -> (B*r, Nc, d), (B*r, Nc).

        Masked copies of a window share its map, mission and goals: encoding them once and repeating
        the tokens avoids running the CNN and the GRU k times over identical inputs. ``static``: this
        batch's ``encode_static``, when already computed.
        """
        tokens = self._condition_tokens(batch, static)
        if repeats > 1:
            tokens = tuple(None if t is None else t.repeat_interleave(repeats, 0) for t in tokens)
        return tokens

    def forward(self, batch: dict, mask: torch.Tensor, condition=None, state_visible=None, static=None) -> ModelOutput:
        """mask (B, T) bool: steps whose s_t, a_t, R_t are replaced by [M].

        condition: precomputed `self.condition(...)` tokens for these rows (see `masked_forward`).
        state_visible (B, T) bool: masked steps whose state s_t stays visible (only a_t, R_t hidden),
        as for the current state at planning time. static: ``encode_static(batch)``, when already computed.
        How the pass runs (attention kernel, compiled, bf16) is ``self.passes``.
        """
        if self.passes.precision == "float32":
            return self._forward(batch, mask, condition, state_visible, static)
        with torch.autocast(batch["direction"].device.type, dtype=torch.bfloat16):
            out = self._forward(batch, mask, condition, state_visible, static)
        return ModelOutput(**{f.name: None if getattr(out, f.name) is None else getattr(out, f.name).float()
                              for f in fields(out)})

    def _forward(self, batch, mask, condition, state_visible, static) -> ModelOutput:
        check_compatible(self.config, batch["grid"].shape[1:3])
        B, T = batch["direction"].shape
        if T > self.config.horizon:
            raise ValueError(f"window of {T} steps is longer than the model's horizon={self.config.horizon}; "
                             f"retrain with model.horizon={T} or use shorter windows")
        cond, cond_pad, local = condition if condition is not None else self._condition_tokens(batch, static)
        steps = self._step_tokens(batch, mask, local, state_visible)  # (B, T, d)
        x = torch.cat([cond, steps], 1)  # (B, Nc + T, d)
        pad = torch.cat([cond_pad, ~batch["valid"]], 1)  # (B, Nc + T)
        trunk = compiled_trunk(self) if self.passes.compile else self._trunk
        mean, logvar, x_logits, y_logits, dir_logits, togo, hidden = trunk(x, pad, T)
        return ModelOutput(action_mean=mean, action_logvar=logvar, x_logits=x_logits, y_logits=y_logits,
                           dir_logits=dir_logits, togo_logits=togo, hidden=hidden)

    def _trunk(self, x: torch.Tensor, pad: torch.Tensor, T: int) -> tuple:
        """The encoder layers, final norm and heads over tokens x (B, L, d), pad (B, L), whose last T
        are the steps -> (action mean, logvar or None, x, y, dir, steps-to-go logits, hidden (B, T, d))."""
        if self.passes.attention == "sdpa" and not self.training:
            h = sdpa_layers(self.encoder, x, pad)
        else:
            h = self.encoder(x, src_key_padding_mask=pad)  # (B, L, d)
        h = self.ln_f(h)[:, x.shape[1] - T:]  # (B, T, d): both heads read the step's token
        logvar = (self.action_logvar_head(h).clamp(LOGVAR_MIN, LOGVAR_MAX)
                  if self.action_logvar_head is not None else None)
        return (self.action_mean_head(h), logvar, self.x_head(h), self.y_head(h), self.dir_head(h),
                self.togo_head(h), h)

    # ---------------------------------------------------------------- policy
    @staticmethod
    def _gather(logp: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """log p (..., B, T, 6) at actions (B, T); 0 where the action is PAD_ACTION."""
        is_pad = actions == PAD_ACTION
        idx = actions.masked_fill(is_pad, 0)[..., None].expand(*logp.shape[:-1], 1)
        return logp.gather(-1, idx)[..., 0].masked_fill(is_pad, 0.0)

    def action_log_prob(self, out: ModelOutput, actions: torch.Tensor) -> torch.Tensor:
        """Deterministic log pi(a_t) = log softmax(mu)[a_t] -> (B, T); used for the energy."""
        return self._gather(F.log_softmax(out.action_mean, -1), actions)

    def action_nll(self, out: ModelOutput, actions: torch.Tensor, training: bool) -> torch.Tensor:
        """-log pi(a_t) -> (B, T); Gaussian head in training: mean over reparameterised z ~ N(mu, sigma^2)."""
        if out.action_logvar is None or not training:
            return -self.action_log_prob(out, actions)
        return -self._gather(F.log_softmax(self._logit_samples(out), -1), actions).mean(0)  # (B, T)

    def _logit_samples(self, out: ModelOutput) -> torch.Tensor:
        """n_logit_samples reparameterised z = mu + sigma * eps of the Gaussian head -> (S, B, T, 6)."""
        std = (0.5 * out.action_logvar).exp()  # (B, T, 6)
        eps = torch.randn((self.config.n_logit_samples, *std.shape), device=std.device, dtype=std.dtype)
        return out.action_mean + std * eps

    def action_entropy(self, out: ModelOutput, measure: str = "gaussian", training: bool = False) -> torch.Tensor:
        """(B, T) entropy of the policy at each step, in nats.

        measure "gaussian": the logit Gaussian's 0.5 * sum log(2 pi e sigma^2) (closed form; it does
        not depend on the means, so it cannot keep mass on actions the demonstrations never show);
        "policy": the entropy of the action distribution itself, H(softmax(z)), averaged over
        reparameterised z ~ N(mu, sigma^2) for the Gaussian head in training, and of softmax(mu)
        otherwise (as action_log_prob: the energy stays deterministic). The categorical head has
        only the latter, whatever the measure."""
        if measure not in ENTROPY_MEASURES:
            raise ValueError(f"unknown entropy measure {measure!r}; valid: {', '.join(ENTROPY_MEASURES)}")
        if out.action_logvar is None or (measure == "policy" and not training):
            return _categorical_entropy(out.action_mean)
        if measure == "gaussian":
            return 0.5 * (math.log(2 * math.pi * math.e) + out.action_logvar).sum(-1)
        return _categorical_entropy(self._logit_samples(out)).mean(0)

    def sample_actions(self, out: ModelOutput, generator: torch.Generator | None = None,
                       temperature: float = 1.0) -> torch.Tensor:
        """Draw a_t (B, T): z ~ N(mu, sigma^2) then a ~ softmax(z / temperature) (or the logits)."""
        z = out.action_mean
        if out.action_logvar is not None:
            eps = torch.randn(z.shape, generator=generator, device=z.device, dtype=z.dtype)
            z = z + (0.5 * out.action_logvar).exp() * eps
        return _sample(z / temperature, generator)

    def sample_states(self, out: ModelOutput, generator: torch.Generator | None = None,
                      temperature: float = 1.0) -> dict:
        """Draw states from the state heads: {"pos": (B, T, 2), "direction": (B, T)}."""
        x = _sample(out.x_logits / temperature, generator)
        y = _sample(out.y_logits / temperature, generator)
        return {"pos": torch.stack([x, y], -1), "direction": _sample(out.dir_logits / temperature, generator)}

    def steps_to_go(self, rtg: torch.Tensor) -> torch.Tensor:
        """Return-to-go (...) -> steps-to-go class (...) long: k = 1 - R, clipped to [0, horizon]."""
        return (1.0 - rtg).round().long().clamp(0, self.config.horizon)

    # ---------------------------------------------------------------- energy
    def masked_copies(self, batch: dict, copies: int | None = None,
                      generator: torch.Generator | None = None):
        """Repeat each sequence k times, copy j masking one step -> (batch of B*k, mask (B*k, T)).

        copies=None: k = T and copy t masks step t. copies=k < T: k distinct steps per window,
        drawn at random among valid steps first. Rows b*k .. b*k+k-1 are the copies of sequence b.
        """
        valid = batch["valid"]  # (B, T)
        B, T = valid.shape
        if copies is None or copies >= T:
            steps = torch.arange(T, device=valid.device).expand(B, T)  # (B, T)
        else:
            score = torch.rand((B, T), generator=generator, device=valid.device) + valid.float()
            steps = score.topk(copies, dim=1).indices  # (B, k)
        k = steps.shape[1]
        mask = F.one_hot(steps, T).bool().reshape(B * k, T)  # (B*k, T)
        expanded = {key: v.repeat_interleave(k, dim=0) if torch.is_tensor(v) and v.dim() > 0 and v.shape[0] == B
                    else v for key, v in batch.items()}
        return expanded, mask

    def masked_forward(self, batch: dict, copies: int | None = None, generator: torch.Generator | None = None,
                       static=None):
        """Forward pass over the masked copies of a batch -> (expanded batch, mask (B*k, T), ModelOutput)."""
        expanded, mask = self.masked_copies(batch, copies=copies, generator=generator)
        k = mask.shape[0] // batch["valid"].shape[0]
        out = self.forward(expanded, mask, condition=self.condition(batch, repeats=k, static=static))
        return expanded, mask, out

    def energy(self, batch: dict, entropy_weight: float = 0.0, entropy_measure: str = "gaussian",
               static=None, all_copies: bool = False) -> torch.Tensor:
        """E(tau) = sum over valid t of [-log pi(a_t | tau without step t) - w * H_t] -> (B,), one forward pass.

        Only the copies that mask a valid step are run: a padding step adds nothing to the energy, so
        a plan of L < T steps costs L rows, not T. Each row's numbers do not depend on which other
        rows share the pass, so the result equals running all B*T copies (``all_copies=True``, the
        reference the tests compare with) bit for bit.
        """
        valid = batch["valid"]  # (B, T)
        B, T = valid.shape

        def masked_terms(expanded, mask, out):  # -log pi - w H at the masked step of each copy -> (R,)
            per_step = -self.action_log_prob(out, expanded["actions"])  # (R, T)
            if entropy_weight:
                per_step = per_step - entropy_weight * self.action_entropy(out, entropy_measure)
            return (per_step * mask).sum(1)

        if all_copies:  # every step's copy, padding included (rows b*T + t mask step t)
            per_copy = masked_terms(*self.masked_forward(batch, static=static))  # (B*T,)
        else:
            rows = valid.reshape(B * T).nonzero()[:, 0]  # (R,) copies that mask a planned step
            src = rows // T  # (R,) the sequence each copy is of
            expanded = take_rows(batch, B, src)
            mask = F.one_hot(rows % T, T).bool()  # (R, T)
            per_copy = torch.zeros(B * T, dtype=self.mask_step.dtype, device=valid.device)
            if rows.numel():
                condition = tuple(None if c is None else c[src] for c in self.condition(batch, static=static))
                out = self.forward(expanded, mask, condition=condition)
                per_copy.index_copy_(0, rows, masked_terms(expanded, mask, out))
        return (per_copy.reshape(B, T) * valid).sum(1)  # (B,)

    # ---------------------------------------------------------------- context
    def encode_context(self, batch: dict, static=None) -> dict:
        """Embeddings the goal-augmentation plug-in reads; pose is step 0 and sees no goal. ``static``:
        this batch's ``encode_static``, when already computed (the planner's, once per replan)."""
        cells, map_tok, mission, _ = (static if static is not None else self.encode_static(batch))[:4]
        B = mission.shape[0]
        clauses = batch.get("mission_clauses")
        if clauses is None:
            clauses = batch["mission"][:, None]  # one clause: the whole mission
        clauses = clauses[:, : self.config.max_clauses]  # (B, C, L)
        C = clauses.shape[1]
        clause_emb, clause_mask = self.text_encoder(clauses.reshape(B * C, -1))
        pose = self._pose_embed(batch["pos"][:, 0], batch["direction"][:, 0], batch["carrying"][:, 0])
        W, H = batch["grid"].shape[1:3]
        return {
            "map": map_tok,  # (B, d)
            "cells": cells,  # (B, W*H, d), cell index = x * H + y
            "mission": mission,  # (B, d)
            "clauses": clause_emb.reshape(B, C, -1),  # (B, C, d)
            "clause_mask": clause_mask.reshape(B, C),  # (B, C) True where the clause exists
            "pose": pose,  # (B, d)
            "pos": batch["pos"][:, 0],  # (B, 2) agent cell at step 0
            "grid_shape": (int(W), int(H)),
        }


def take_rows(batch: dict, n: int, index) -> dict:
    """The rows ``index`` (an index tensor or a slice) of every per-row tensor of a batch of n rows;
    other entries (scalars, tensors of another first size) are passed through."""
    return {k: v[index] if torch.is_tensor(v) and v.dim() > 0 and v.shape[0] == n else v for k, v in batch.items()}


def _categorical_entropy(logits: torch.Tensor) -> torch.Tensor:
    logp = F.log_softmax(logits, -1)
    return -(logp.exp() * logp).sum(-1)


def _sample(logits: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
    """Categorical sample over the last dim of (..., n) logits -> (...) long."""
    probs = F.softmax(logits.float(), -1)
    flat = probs.reshape(-1, probs.shape[-1])
    return torch.multinomial(flat, 1, generator=generator).reshape(probs.shape[:-1])
