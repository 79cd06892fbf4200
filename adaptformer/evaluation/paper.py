"""The paper's reported numbers, as data (success rates as fractions, not percent).

Source: "Adaptformer: Sequence models as adaptive iterative planners", Table 1 (Ours / LEAP /
LEAP without goal conditioning, mean ± std of success) and Table 2 (ablations of Adaptformer on
GoToObjMazeS4G2 and GoToSeqS5R2, with the drop against the full model). Figure 3 (success vs the
number of demonstrations) is only described in the text: steep growth up to 500 demonstrations,
then saturation, with Adaptformer above LEAP in mean and below it in spread. Its points are not
given, so no numbers are listed for it.
"""

from __future__ import annotations

METHOD_LABELS = {"adaptformer": "Ours", "leap": "LEAP", "leap_no_gc": "LEAP⊖GC"}

ABLATION_LABELS = {
    "no_gc": "w/o GC",
    "no_action_rtg": "w/o action token + RTG",
    "no_entropy": "w/o entropy",
    "no_discriminator": "w/o discriminator",
}


def _r(mean, std):
    return {"mean": mean, "std": std}


# TABLE1[env]["deterministic" | "stochastic"][method] = {"mean": m, "std": s}; std None where the
# paper gives none (MultiRoomN2S4). "stochastic": 20% of the chosen left/right actions replaced.
TABLE1: dict[str, dict[str, dict[str, dict]]] = {
    "GoToLocalS8N7G2": {
        "deterministic": {"adaptformer": _r(0.98, 0.01), "leap": _r(0.88, 0.01), "leap_no_gc": _r(0.92, 0.02)},
        "stochastic": {"adaptformer": _r(0.98, 0.01), "leap": _r(0.95, 0.01), "leap_no_gc": _r(0.97, 0.01)},
    },
    "GoToObjMazeS4G2": {
        "deterministic": {"adaptformer": _r(0.53, 0.16), "leap": _r(0.37, 0.29), "leap_no_gc": _r(0.32, 0.30)},
        "stochastic": {"adaptformer": _r(0.40, 0.19), "leap": _r(0.26, 0.20), "leap_no_gc": _r(0.23, 0.20)},
    },
    "GoToObjMazeS4G2Close": {
        "deterministic": {"adaptformer": _r(0.48, 0.18), "leap": _r(0.23, 0.20), "leap_no_gc": _r(0.18, 0.20)},
    },
    "GoToObjMazeS4G1": {
        "deterministic": {"adaptformer": _r(0.64, 0.18), "leap": _r(0.58, 0.26), "leap_no_gc": _r(0.54, 0.28)},
    },
    "GoToSeqS5R2": {
        "deterministic": {"adaptformer": _r(0.45, 0.05), "leap": _r(0.43, 0.04), "leap_no_gc": _r(0.39, 0.04)},
    },
    "KeyCorridorS3R3": {
        "deterministic": {"adaptformer": _r(0.18, 0.01), "leap": _r(0.21, 0.03), "leap_no_gc": _r(0.16, 0.02)},
    },
    "MultiRoomN2S4": {  # trained on one 100-step random walk; the paper's 150 runs
        "deterministic": {"adaptformer": _r(0.71, None), "leap": _r(0.0, None), "leap_no_gc": _r(0.0, None)},
    },
}

# TABLE2[env][ablation] = {"mean", "std", "drop", "drop_std"}: success without the component and
# the decrease against the full model of Table 1.
TABLE2: dict[str, dict[str, dict]] = {
    "GoToObjMazeS4G2": {
        "no_gc": {"mean": 0.32, "std": 0.19, "drop": 0.21, "drop_std": 0.03},
        "no_action_rtg": {"mean": 0.25, "std": 0.18, "drop": 0.28, "drop_std": 0.02},
        "no_entropy": {"mean": 0.33, "std": 0.20, "drop": 0.20, "drop_std": 0.04},
        "no_discriminator": {"mean": 0.35, "std": 0.24, "drop": 0.18, "drop_std": 0.08},
    },
    "GoToSeqS5R2": {
        "no_gc": {"mean": 0.29, "std": 0.02, "drop": 0.16, "drop_std": 0.03},
        "no_action_rtg": {"mean": 0.35, "std": 0.03, "drop": 0.10, "drop_std": 0.02},
        "no_entropy": {"mean": 0.38, "std": 0.02, "drop": 0.07, "drop_std": 0.03},
        "no_discriminator": {"mean": 0.38, "std": 0.02, "drop": 0.07, "drop_std": 0.03},
    },
}


def paper_value(env: str, method: str, stochastic: bool = False) -> dict | None:
    """{"mean", "std"} of Table 1 (method in METHOD_LABELS) or Table 2 (an ablation name; "adaptformer"
    on a Table 2 row is the full model of Table 1); None where the paper reports nothing."""
    if method in ABLATION_LABELS:
        r = TABLE2.get(env, {}).get(method)
        return None if r is None or stochastic else {"mean": r["mean"], "std": r["std"]}
    setting = "stochastic" if stochastic else "deterministic"
    return TABLE1.get(env, {}).get(setting, {}).get(method)
