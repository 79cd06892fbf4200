"""The energy transformer's options (``ModelConfig``): one definition, read by the model and by the
LightningModule, whose arguments of the same names take their defaults from here."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields

N_DIRECTIONS = 4
ENTROPY_MEASURES = ("gaussian", "policy")  # what the entropy constraint bounds (see action_entropy)


@dataclass
class ModelConfig:
    grid_size: int = 10  # max(W, H) of the levels; x/y heads predict over this many cells
    horizon: int = 8  # T, steps per window; sizes the time embedding
    d_model: int = 128  # width of LEAP's public model (3 layers, 4 heads, 128)
    n_layers: int = 3
    n_heads: int = 4
    dropout: float = 0.0  # off by default: 0.1 makes a CPU training step of the 3-layer encoder ~15% slower
    vocab_size: int = 64  # set from the mission tokenizer's vocabulary
    max_mission_len: int = 32  # longer missions are truncated
    max_clauses: int = 4  # clauses beyond this are ignored by the clause encoder
    max_goals: int = 4  # K goal tokens; more than training shows, so multi-goal missions fit
    policy_head: str = "gaussian"  # "gaussian" (logits z ~ N(mu, sigma^2)) or "categorical"
    n_logit_samples: int = 8  # reparameterised z draws averaged in the Gaussian training NLL (and policy entropy)
    use_action_rtg_tokens: bool = True  # False: state tokens only (paper's "w/o action + RTG")
    use_goal_conditioning: bool = True  # False: no goal / sub-goal tokens (LEAP without GC)
    # the state token's features beyond the paper's (pose, carrying): the agent-frame offsets to the first goal
    # and the sub-goal, and the map's cell features at the agent's cell and at the one ahead; False: the
    # paper's state token
    state_features: bool = True
    n_object_types: int = 11  # MiniGrid OBJECT_TO_IDX, agent = 10
    n_colors: int = 6  # MiniGrid COLOR_TO_IDX
    n_states: int = 4  # door states (open/closed/locked) and the agent's direction share channel 3
    n_carry_types: int = 11  # carried object type index, 0 = nothing
    rel_goal_clip: int = 7  # relative goal offsets clipped to [-clip, clip]; beyond, "far" suffices
    rtg_scale: float = 10.0  # returns-to-go are ~-20..1; divide so the RTG token starts near unit scale
    cnn_channels: int = 32  # map CNN width; small because a 10x10 symbolic grid needs little
    # K > 0: a learned value map toward the first goal and the sub-goal (K Bellman-Ford steps over the
    # four moves with a learned cost per cell, model/value_map.py) whose values join each state token
    # (v at the agent's cell, and each neighbour's v minus it in steps of the return-to-go); 0: off
    # (the paper's model). K should be at least the longest path the plans must see through (about
    # 2 x the grid side).
    value_iteration: int = 0

    def __post_init__(self):
        if self.policy_head not in ("gaussian", "categorical"):
            raise ValueError(f"policy_head must be 'gaussian' or 'categorical', got {self.policy_head!r}")
        if self.d_model % self.n_heads:
            raise ValueError(f"d_model={self.d_model} must be divisible by n_heads={self.n_heads}")
        if self.n_logit_samples < 1:
            raise ValueError(f"n_logit_samples is a number of logit draws >= 1, got {self.n_logit_samples}")
        if self.value_iteration < 0:
            raise ValueError(f"value_iteration is a number of iterations >= 0 (0: off), got {self.value_iteration}")

    @classmethod
    def from_dict(cls, d: dict) -> "ModelConfig":
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"unknown model config key(s) {unknown}; known keys: {sorted(known)}")
        return cls(**d)

    @classmethod
    def from_hparams(cls, hparams: Mapping) -> "ModelConfig":
        """The config of the fields ``hparams`` names (a LightningModule's hyperparameters, which hold
        other keys too); a field they leave out keeps its default."""
        return cls(**{f.name: hparams[f.name] for f in fields(cls) if f.name in hparams})


def check_compatible(config: ModelConfig, grid_shape) -> None:
    """Raise a one-line ValueError when a grid is larger than the model's position vocabulary."""
    W, H = int(grid_shape[0]), int(grid_shape[1])
    g = config.grid_size
    if max(W, H) > g:
        raise ValueError(
            f"model trained for {g}x{g} grids cannot plan on {W}x{H} grids; "
            f"retrain with model.grid_size={max(W, H)} (or larger)"
        )
