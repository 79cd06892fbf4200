"""Expert success rates and episode lengths on the environment suite.

    python perf/experts.py [--train-seeds 200] [--test-seeds 100]

Training levels: the BabyAI bot (MultiRoom: the planner) on seeds TRAIN_SEED_BASE + i.
Test levels: the optimal planner ("bfs") on seeds EVAL_SEED_BASE + i, and the bot where it applies.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from adaptformer.envs import ENV_INFO, EVAL_SEED_BASE, TRAIN_SEED_BASE, expert_episode, list_envs


def run(name, expert, seeds):
    t = time.perf_counter()
    lens, ok = [], 0
    for s in seeds:
        r = expert_episode(name, s, expert)
        if r is not None and r.success:
            ok += 1
            lens.append(len(r))
    dt = time.perf_counter() - t
    return ok / len(seeds), (float(np.mean(lens)) if lens else float("nan")), len(seeds) / dt


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--train-seeds", type=int, default=200)
    ap.add_argument("--test-seeds", type=int, default=100)
    args = ap.parse_args(argv)
    rows = []
    for name in list_envs():
        info = ENV_INFO[name]
        if info.split == "train":
            seeds = range(TRAIN_SEED_BASE, TRAIN_SEED_BASE + args.train_seeds)
            experts = [info.expert, "bfs"]
        else:
            seeds = range(EVAL_SEED_BASE, EVAL_SEED_BASE + args.test_seeds)
            experts = ["bfs"] + (["bot"] if info.expert == "bot" else [])
        if name == "MultiRoomN2S4":
            experts = ["bfs", "random"]
        for ex in experts:
            rows.append((name, info.split, ex, len(seeds), *run(name, ex, seeds)))
    print(f"{'level':22s} {'split':5s} {'expert':6s} {'n':>4s} {'success':>8s} {'mean len':>9s} {'eps/s':>7s}")
    for name, split, ex, n, sr, ml, eps in rows:
        print(f"{name:22s} {split:5s} {ex:6s} {n:4d} {100 * sr:7.1f}% {ml:9.1f} {eps:7.1f}")


if __name__ == "__main__":
    main()
