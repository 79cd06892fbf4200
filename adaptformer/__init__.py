"""Adaptformer: sequence models as adaptive iterative planners (BabyAI / MiniGrid)."""

__version__ = "0.1.0"

# Model action ids 0..5 are MiniGrid's left, right, forward, pickup, drop, toggle.
# MiniGrid's 7th action ("done") is never used; padding and masking get their own ids.
N_ACTIONS = 6
PAD_ACTION = 6
ACTION_NAMES = ("left", "right", "forward", "pickup", "drop", "toggle")
TURN_ACTIONS = (0, 1)  # left, right
FORWARD = 2
# MiniGrid direction vectors (x, y): 0 = +x (right), 1 = +y (down), 2 = -x, 3 = -y.
DIR_VEC = ((1, 0), (0, 1), (-1, 0), (0, -1))
# What the model reads (adaptformer/envs/view.py): the whole grid, or the belief of the agent's 7x7 view.
VIEWS = ("full", "agent")


def shorten(text: str, limit: int = 160) -> str:
    """``text`` on one line, cut at the last word boundary before ``limit`` characters (with "...")."""
    text = " ".join(str(text).split())
    if len(text) <= limit:
        return text
    cut = text[:limit].rsplit(" ", 1)[0]
    return (cut if len(cut) > limit // 2 else text[:limit]) + "..."
