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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("ckpt")
    ap.add_argument("env")
    ap.add_argument("--maps", type=int, default=10)
    ap.add_argument("--planner", action="append", default=["warm_start=true", "explore_noops=true",
                                                            "noop_scope=local"], metavar="KEY=VALUE",
                    help="planner settings (default: warm_start, explore_noops, noop_scope=local; Table 1's Adaptformer rows add turns_last, turn_loops and enter_cleared)")
    args = ap.parse_args(argv)

    import torch

    from adaptformer import envs
    from adaptformer.evaluation.protocol import protocol_specs
    from adaptformer.evaluation.rollout import episode_key
    from adaptformer.evaluation.test_command import parse_planner_overrides
    from adaptformer.training.checkpoint import load_module, resolve_checkpoint

    torch.set_num_threads(1)
    module = load_module(resolve_checkpoint(args.ckpt))
    planner = module.make_planner(**parse_planner_overrides(args.planner))
    specs = protocol_specs(args.env, n_maps=args.maps, n_starts=1)[: args.maps]
    slot0 = anywhere = replans = successes = 0
    for spec in specs:
        env = envs.make_env(args.env)
        with contextlib.redirect_stdout(io.StringIO()):
            envs.reset_with_start(env, spec.seed, spec.start_index)
        state, mem = envs.extract_state(env), planner.new_episode(episode_key(spec.seed, spec.start_index))
        while True:
            true = {tuple(int(v) for v in g) for g in envs.remaining_goals(env)}
            before = mem.replans
            action = int(planner.act([state], [mem])[0])
            if mem.replans > before and mem.goals is not None:
                goals = [tuple(int(v) for v in g) for g in mem.goals if g[0] >= 0]
                replans += 1
                slot0 += int(bool(goals) and goals[0] in true)
                anywhere += int(any(g in true for g in goals))
            _, reward, term, trunc, _ = env.step(action)
            state = envs.extract_state(env)
            if term or trunc:
                successes += int(reward > 0)
                break
        env.close()
    if not replans:
        print(f"{args.env}: no replans with goals (goal_source {planner.goal_source!r})")
        return 1
    print(f"{args.env}: {len(specs)} episodes, {successes} successes, {replans} replans; slot-0 goal is a "
          f"remaining goal in {slot0 / replans:.1%}, some goal is in {anywhere / replans:.1%}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
