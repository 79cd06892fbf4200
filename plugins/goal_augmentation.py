"""Goal augmentation: a heat map over grid cells, per mission clause, proposing goals and a sub-goal."""

from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from plugins.base import prefixed
from plugins.registry import Plugin, register_plugin

# The proposals come in the mission's clause order (slot 0 is the goal the goal tokens, the relative-goal
# feature and the value map aim at): each clause's best cell, then round robin. The paper proposes an
# unordered set.


@register_plugin("goal_augmentation")
class GoalAugmentation(Plugin):
    """Goal augmentation: per-clause cell heat maps -> top-K goal proposals and a sub-goal waypoint."""

    step_order = 30  # its term last in the policy loss (plugins.base)

    def __init__(self, d_model: int = 128, max_goals: int = 4, hidden: int = 128,
                 rel_threshold: float = 0.5, subgoal_weight: float = 1.0):
        super().__init__()
        self.max_goals = max_goals  # K proposals at most (more than training shows)
        # a cell is proposed only if its probability is at least this fraction of its clause's best
        self.rel_threshold = rel_threshold
        self.subgoal_weight = subgoal_weight
        # scoring every (clause, cell) pair separately is what lets a 2-clause mission, never seen
        # in training, give two peaks: each clause looks like a training mission on its own
        self.cell = nn.Linear(d_model, hidden)
        self.query = nn.Linear(d_model, hidden)  # clause embedding (goals) / mission (sub-goal)
        self.pose = nn.Linear(d_model, hidden)
        self.map = nn.Linear(d_model, hidden)
        self.goal_mlp = nn.Sequential(nn.GELU(), nn.Linear(hidden, hidden), nn.GELU(), nn.Linear(hidden, 1))
        self.sub_query = nn.Linear(d_model, hidden)
        self.sub_mlp = nn.Sequential(nn.GELU(), nn.Linear(hidden, hidden), nn.GELU(), nn.Linear(hidden, 1))

    def heatmaps(self, context: dict):
        """Logits (B, C, N) per clause over the N = W*H cells, and sub-goal logits (B, N)."""
        c = self.cell(context["cells"])  # (B, N, h)
        scene = (self.pose(context["pose"]) + self.map(context["map"]))[:, None, None]  # (B, 1, 1, h)
        q = self.query(context["clauses"])[:, :, None]  # (B, C, 1, h)
        goal = self.goal_mlp(c[:, None] * q + c[:, None] + q + scene)[..., 0]  # (B, C, N)
        sub = self._mission_map(self.sub_query, self.sub_mlp, c, context["mission"], scene)  # (B, N)
        return goal, sub

    @staticmethod
    def _mission_map(query, mlp, c, mission, scene):
        """Logits (B, N) over the cells c (B, N, h) of one map read from the whole mission (B, d)."""
        q = query(mission)[:, None]  # (B, 1, h)
        return mlp(c * q + c + q + scene[:, 0])[..., 0]

    @staticmethod
    def _cell_index(xy: torch.Tensor, H: int) -> torch.Tensor:
        return xy[..., 0] * H + xy[..., 1]  # cell index = x * H + y (grid is (W, H))

    # ---------------------------------------------------------------- training step (plugins.base)
    def loss(self, module, batch, losses):
        """``training_loss`` on the batch's windows (``mission_goals``), its context encoded by the model."""
        context = module.model.encode_context(batch)
        ga_loss, ga_logs = self.training_loss(module.model, mission_goals(batch), context)
        return ga_loss, {"ga_loss": ga_loss.detach(), **prefixed(ga_logs, "ga_")}

    def validation_logs(self, module, batch):
        """val/goal_recall: the share of the windows' goals among the proposals (none without goal labels)."""
        proposals, _ = self.propose(module.model.encode_context(batch))
        recall = self.recall(proposals, batch["goals"])
        return {"goal_recall": recall} if recall == recall else {}  # nan when the batch has no goal labels

    def training_loss(self, model, batch: dict, context: dict | None = None):
        """Any-of NLL of the goal cells per clause + NLL of the sub-goal cell. Returns (loss, logs).

        Goals are not assigned to clauses in the data: each clause is asked to put its mass on
        some listed goal (-log sum over goal cells of p), which for one clause is the exact label.
        The rows list the remaining goals with the one the demonstration reaches next first
        (``data.windows.reached_first``).
        """
        if context is None:
            context = model.encode_context(batch)
        W, H = context["grid_shape"]
        goal_logits, sub_logits = self.heatmaps(context)  # (B, C, N), (B, N)
        goals = batch["goals"]  # (B, G, 2)
        gvalid = goals[..., 0] >= 0  # (B, G)
        N = W * H
        idx = torch.where(gvalid, self._cell_index(goals.clamp(min=0), H), N)  # padding -> spare cell N
        target = torch.zeros(goal_logits.shape[0], N + 1, dtype=torch.bool, device=goals.device)
        target = target.scatter(1, idx, True)[:, :N]  # (B, N) multi-hot goal cells
        logp = F.log_softmax(goal_logits, -1)  # (B, C, N)
        any_goal = torch.logsumexp(logp.masked_fill(~target[:, None], float("-inf")), -1)  # (B, C)
        use = context["clause_mask"] & target.any(1, keepdim=True)  # (B, C)
        goal_nll = -(any_goal.masked_fill(~use, 0.0)).sum() / use.sum().clamp(min=1)
        sub = batch.get("subgoal")
        if sub is not None and self.subgoal_weight:
            svalid = sub[:, 0] >= 0  # (B,)
            ce = F.cross_entropy(sub_logits, self._cell_index(sub.clamp(min=0), H), reduction="none")
            sub_nll = (ce * svalid).sum() / svalid.sum().clamp(min=1)
        else:
            sub_nll = goal_nll.new_zeros(())
        loss = goal_nll + self.subgoal_weight * sub_nll
        with torch.no_grad():
            proposals, _ = self._propose(goal_logits.detach(), sub_logits.detach(), context, self.max_goals)
            rec = self.recall(proposals, goals)
        logs = {"ga/goal_nll": float(goal_nll.detach()), "ga/subgoal_nll": float(sub_nll.detach()), "ga/recall": rec}
        return loss, logs

    @torch.no_grad()
    def propose(self, context: dict, k: int | None = None):
        """-> goals (B, K, 2) long, -1 padded; subgoal (B, 2) long (the sub-goal heat map's argmax)."""
        goal_logits, sub_logits = self.heatmaps(context)
        return self._propose(goal_logits, sub_logits, context, k or self.max_goals)

    def _propose(self, goal_logits, sub_logits, context, k: int):
        """The k cells chosen, in clause order."""
        W, H = context["grid_shape"]
        B, C, N = goal_logits.shape
        m = min(k, N)
        prob = F.softmax(goal_logits, -1)  # (B, C, N)
        top_p, top_i = prob.topk(m, -1)  # (B, C, m)
        clause_ok = context["clause_mask"]  # (B, C)
        keep = (top_p >= self.rel_threshold * top_p[..., :1]) & clause_ok[..., None]
        # 1) each clause names its own goal: clause c takes its best cell that no earlier clause took
        #    (the clause heat maps of a mission never seen in training can share their peak);
        # 2) then round robin over the kept cells: every clause's best, every clause's second best, ...
        ranked = top_i.tolist()  # (B, C, m)
        ok_clause = clause_ok.tolist()  # (B, C)
        order_i = top_i.transpose(1, 2).reshape(B, -1).tolist()  # (B, m*C)
        order_k = keep.transpose(1, 2).reshape(B, -1).tolist()
        goals = torch.full((B, k, 2), -1, dtype=torch.long, device=goal_logits.device)
        for b in range(B):
            chosen: list[int] = []
            for c in range(C):
                if ok_clause[b][c] and len(chosen) < k:
                    pick = next((i for i in ranked[b][c] if i not in chosen), None)
                    if pick is not None:
                        chosen.append(pick)
            for i, ok in zip(order_i[b], order_k[b]):
                if len(chosen) >= k:
                    break
                if ok and i not in chosen:
                    chosen.append(i)
            if chosen:
                idx = torch.tensor(chosen, device=goals.device)
                goals[b, : len(chosen), 0], goals[b, : len(chosen), 1] = idx // H, idx % H
        s = sub_logits.argmax(-1)  # (B,)
        return goals, torch.stack([s // H, s % H], -1)

    @staticmethod
    def recall(proposals: torch.Tensor, true_goals: torch.Tensor) -> float:
        """Fraction of the true goals (B, G, 2), -1 padded, found among proposals (B, K, 2); nan if none."""
        valid = true_goals[..., 0] >= 0  # (B, G)
        hit = (true_goals[:, :, None] == proposals[:, None]).all(-1).any(-1)  # (B, G)
        n = int(valid.sum())
        return float((hit & valid).sum()) / n if n else float("nan")


def mission_goals(batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """The batch as goal augmentation learns from it: windows relabelled in hindsight (online
    fine-tuning) keep their sub-goal but have no goal labels, since their goals are what the episode
    reached, not what the mission names."""
    if "hindsight" not in batch:
        return batch
    hide = batch["hindsight"][:, None, None]  # (B, 1, 1)
    return {**batch, "goals": torch.where(hide, torch.full_like(batch["goals"], -1), batch["goals"])}
