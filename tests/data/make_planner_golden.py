"""Record whole rollouts of the planner on a small trained maze checkpoint (tests/data/maze_tiny.pt).

    python tests/data/make_planner_golden.py            # rewrite tests/data/planner_golden.json

Each case is one planner setting used for a committed result, written in the planner's YAML form
(``planner``) and in the flat flags that setting had before the planner plug-ins existed (``flags``).
``tests/test_planner_golden.py`` plans the same episodes and compares every executed action, so a
change to the planner that alters what any committed setting does shows up as a failing test. The
file was first written from ``flags`` by the planner before the plug-ins (``--legacy``), so the
plug-in planner is checked against it.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
CKPT = HERE / "maze_tiny.pt"
OUT = HERE / "planner_golden.json"
MAX_STEPS = 48  # a cap on each episode (the levels' own limits are longer): enough for loops and doors
EPISODES = [(2_000_000 + i, i % 5) for i in range(3)]  # (map seed, start): test maps, 3 starts

_P = {"warm_start": True, "explore_noops": True, "noop_scope": "local", "turns_last": True,
      "turn_loops": True, "enter_cleared": True}
_EXPLORE = {"scope": "local", "turns_last": True, "turn_loops": "loop", "enter_cleared": True}
_EXTENDED = {"warm_start": {}, "noop_explore": _EXPLORE}
_LEAP = {"iterations": 10, "n_samples": 1, "argmax": True, "execute": "horizon"}

# name -> (envs, stochastic, flat flags, planner plug-in form)
CASES = {
    "default": (["GoToObjMazeS4G2"], 0.0, {}, {}),
    "warm_start": (["GoToObjMazeS4G2", "GoToObjMazeS4G2Close"], 0.0, {"warm_start": True},
                   {"plugins": {"warm_start": {}}}),
    "explore": (["GoToObjMazeS4G2Close"], 0.0, {"explore_noops": True},
                {"plugins": {"noop_explore": {}}}),
    "warm_explore_local": (["GoToObjMazeS4G2Close", "GoToObjMazeS4G1"], 0.0,
                           {"warm_start": True, "explore_noops": True, "noop_scope": "local"},
                           {"plugins": {"warm_start": {}, "noop_explore": {"scope": "local"}}}),
    "turns_last": (["GoToObjMazeS4G2Close"], 0.0,
                   {"warm_start": True, "explore_noops": True, "noop_scope": "local", "turns_last": True},
                   {"plugins": {"warm_start": {}, "noop_explore": {"scope": "local", "turns_last": True}}}),
    "turn_loops": (["GoToObjMazeS4G2Close"], 0.0,
                   {"warm_start": True, "explore_noops": True, "noop_scope": "local", "turns_last": True,
                    "turn_loops": True},
                   {"plugins": {"warm_start": {},
                                "noop_explore": {"scope": "local", "turns_last": True, "turn_loops": "loop"}}}),
    "extended": (["GoToObjMazeS4G2", "GoToObjMazeS4G2Close", "GoToObjMazeS4G1"], 0.0, _P,
                 {"plugins": _EXTENDED}),
    "extended_16_chains": (["GoToObjMazeS4G1"], 0.0, {**_P, "n_samples": 16},
                           {"n_samples": 16, "plugins": _EXTENDED}),
    "extended_no_warm": (["GoToObjMazeS4G2Close"], 0.0, {k: v for k, v in _P.items() if k != "warm_start"},
                         {"plugins": {"noop_explore": _EXPLORE}}),
    "horizon_plans": (["GoToObjMazeS4G2"], 0.0, {"plan_length": "horizon", "temperature": 0.5},
                      {"plan_length": "horizon", "temperature": 0.5}),
    "leap": (["GoToObjMazeS4G2", "GoToObjMazeS4G2Close"], 0.0, {**_LEAP, "goal_source": "oracle"},
             {**_LEAP, "goal_source": "oracle"}),
    "leap_no_gc": (["GoToObjMazeS4G2"], 0.0, {**_LEAP, "goal_source": "none"}, {**_LEAP, "goal_source": "none"}),
    "leap_extended": (["GoToObjMazeS4G2Close"], 0.0, {**_LEAP, "goal_source": "oracle", **_P},
                      {**_LEAP, "goal_source": "oracle", "plugins": _EXTENDED}),
    "oracle_sampled_extended": (["GoToObjMazeS4G1"], 0.0, {"goal_source": "oracle", **_P},
                                {"goal_source": "oracle", "plugins": _EXTENDED}),
    # noisy actions: the planner sees only the observed state (the executed action is not given to it)
    "noisy_extended": (["GoToObjMazeS4G2"], 0.2, _P, {"plugins": _EXTENDED}),
    "noisy_default": (["GoToObjMazeS4G2"], 0.2, {}, {}),
}


# PlannerConfig's defaults when the file was recorded (now Algorithm 2's window energy and update):
# every case runs over them, so the recorded actions stay those of the settings recorded
RECORDED_DEFAULTS = {"energy": "per_step", "accept": "lower"}


def rollouts(planner_settings: dict, env: str, stochastic: float, legacy: bool) -> list[list[int]]:
    from adaptformer.planner.rollout import run_episodes
    from adaptformer.training.checkpoint import load_module

    module = load_module(CKPT)
    goal_source = planner_settings.get("goal_source", module.goal_source)
    planner = module.make_planner(**{**RECORDED_DEFAULTS, **planner_settings, "goal_source": goal_source})
    if legacy and stochastic:
        from adaptformer.planner import EpisodeMemory

        EpisodeMemory.executed = lambda self, action: None  # the planner before did see the executed action
    res = run_episodes(planner, env, EPISODES, stochastic=stochastic, batch_envs=len(EPISODES), progress=False,
                       optimal=False, env_kwargs={"max_steps": MAX_STEPS})
    return [r.actions for r in res]


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--legacy", action="store_true", help="build each planner from the flat flags")
    p.add_argument("--out", default=str(OUT))
    args = p.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    out = {"checkpoint": CKPT.name, "max_steps": MAX_STEPS, "episodes": EPISODES, "cases": {}}
    for name, (envs, stochastic, flags, planner) in CASES.items():
        settings = flags if args.legacy else planner
        case = {"planner": planner, "flags": flags, "stochastic": stochastic, "actions": {}}
        for env in envs:
            case["actions"][env] = rollouts(settings, env, stochastic, args.legacy)
            print(name, env, [len(a) for a in case["actions"][env]], file=sys.stderr)
        out["cases"][name] = case
    Path(args.out).write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
