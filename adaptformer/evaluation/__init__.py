"""Evaluation: batched rollouts, the paper's protocol, metrics and reports."""

from adaptformer.evaluation.metrics import group_mean_std, spl, stalling_actions, summarize, wasted_turns
from adaptformer.evaluation.report import save_gif, write_report
from adaptformer.planner.rollout import EpisodeResult, episode_key, run_episodes

__all__ = ["EpisodeResult", "episode_key", "group_mean_std", "run_episodes", "save_gif", "spl",
           "stalling_actions", "summarize", "wasted_turns", "write_report"]
