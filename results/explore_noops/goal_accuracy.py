"""Goal-proposal accuracy of a checkpoint's planner on a test row.

    python results/explore_noops/goal_accuracy.py CKPT ENV [--maps 10] [--planner KEY=VALUE ...]

Runs the first --maps test maps (start 0, the episodes of ``adaptformer test --episodes N``) one
at a time and, at every replan, checks the goals the planner conditioned on against the env's
remaining goals (``remaining_goals``): the share of replans whose slot-0 goal is a true remaining
goal, and whose goals hold one at all. Prints one line.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import sys


def replan_episodes(ckpt: str, env_id: str, maps: int, planner_flags, on_replan):
    """Run the first ``maps`` test maps (start 0) one at a time with the checkpoint's planner and call
    ``on_replan(env, state, mem)`` after every replan that set goal tokens: ``state`` is the one the
    replan saw, ``env`` has not stepped yet, ``mem.goals`` / ``mem.subgoal`` are the tokens conditioned
    on. Returns (planner, episodes, successes)."""
    import torch

    from adaptformer import envs
    from adaptformer.evaluation.protocol import protocol_specs
    from adaptformer.evaluation.rollout import episode_key
    from adaptformer.planner.config import parse_overrides as parse_planner_overrides
    from adaptformer.training.checkpoint import load_module, resolve_checkpoint

    torch.set_num_threads(1)
    module = load_module(resolve_checkpoint(ckpt))
    planner = module.make_planner(**parse_planner_overrides(planner_flags))
    specs = protocol_specs(env_id, n_maps=maps, n_starts=1)[:maps]
    successes = 0
    for spec in specs:
        env = envs.make_env(env_id)
        with contextlib.redirect_stdout(io.StringIO()):
            envs.reset_with_start(env, spec.seed, spec.start_index)
        state, mem = envs.extract_state(env), planner.new_episode(episode_key(spec.seed, spec.start_index))
        while True:
            before = mem.replans
            action = int(planner.act([state], [mem])[0])
            if mem.replans > before and mem.goals is not None:
                on_replan(env, state, mem)
            _, reward, term, trunc, _ = env.step(action)
            state = envs.extract_state(env)
            if term or trunc:
                successes += int(reward > 0)
                break
        env.close()
    return planner, len(specs), successes


def replan_args(argv, doc: str, planner: list[str], planner_help: str) -> argparse.Namespace:
    """The command line of a replan diagnostic: CKPT ENV [--maps N] [--planner KEY=VALUE ...]."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("ckpt")
    ap.add_argument("env")
    ap.add_argument("--maps", type=int, default=10)
    ap.add_argument("--planner", action="append", default=planner, metavar="KEY=VALUE", help=planner_help)
    return ap.parse_args(argv)


def main(argv=None) -> int:
    args = replan_args(argv, __doc__, ["plugins.warm_start={}", "plugins.noop_explore.scope=local"],
                       "planner settings (default: the plug-ins warm_start and noop_explore with scope local; "
                       "Table 1's extended planner adds turns_last, turn_loops and enter_cleared)")

    from adaptformer import envs

    counts = {"replans": 0, "slot0": 0, "anywhere": 0}

    def on_replan(env, state, mem):
        true = {tuple(int(v) for v in g) for g in envs.remaining_goals(env)}
        goals = [tuple(int(v) for v in g) for g in mem.goals if g[0] >= 0]
        counts["replans"] += 1
        counts["slot0"] += int(bool(goals) and goals[0] in true)
        counts["anywhere"] += int(any(g in true for g in goals))

    planner, episodes, successes = replan_episodes(args.ckpt, args.env, args.maps, args.planner, on_replan)
    replans = counts["replans"]
    if not replans:
        print(f"{args.env}: no replans with goals (goal_source {planner.goal_source!r})")
        return 1
    print(f"{args.env}: {episodes} episodes, {successes} successes, {replans} replans; slot-0 goal is a "
          f"remaining goal in {counts['slot0'] / replans:.1%}, some goal is in {counts['anywhere'] / replans:.1%}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
