"""Environment suite (numpy + gymnasium + minigrid; no torch).

Importing this package registers every level under the gymnasium namespace ``Adaptformer/``
(e.g. ``Adaptformer/GoToLocalS8N7G2-v0``). See :func:`list_envs` and :data:`ENV_INFO`.
"""

from adaptformer.envs.registry import (
    ENV_INFO,
    EVAL_SEED_BASE,
    VAL_SEED_BASE,
    ONLINE_SEED_BASE,
    G_MAX,
    NAMESPACE,
    TRAIN_SEED_BASE,
    EnvInfo,
    UnknownEnvError,
    full_id,
    list_envs,
    make_env,
    register_all,
    short_name,
)
from adaptformer.envs.state import (extract_state, next_goals, padded_goals, remaining_goal_groups, remaining_goals,
                                    skip_view)
from adaptformer.envs.view import VIEWS, Belief, Observer, check_view
from adaptformer.envs.wrappers import StochasticActionWrapper, reset_with_start
from adaptformer.envs.experts import (
    EXPERTS,
    EpisodeRecord,
    ExpertError,
    bfs_optimal_length,
    bfs_plan,
    check_expert,
    default_expert,
    expert_episode,
)

register_all()

__all__ = [
    "ENV_INFO", "EVAL_SEED_BASE", "G_MAX", "NAMESPACE", "ONLINE_SEED_BASE", "TRAIN_SEED_BASE", "VAL_SEED_BASE", "EnvInfo",
    "UnknownEnvError", "full_id", "list_envs", "make_env", "register_all", "short_name",
    "extract_state", "next_goals", "padded_goals", "remaining_goal_groups", "remaining_goals", "skip_view", "StochasticActionWrapper",
    "reset_with_start", "VIEWS", "Belief", "Observer", "check_view", "EXPERTS", "EpisodeRecord", "ExpertError", "bfs_optimal_length",
    "bfs_plan", "check_expert", "default_expert", "expert_episode",
]
