"""Demonstration generation throughput: episodes/s with 1 and 2 workers (a spawn process pool), in one run.

    python perf/demos_throughput.py [--episodes-local 1000] [--episodes-maze 500]

Times ``collect_episodes`` (expert rollouts + records, what the workers parallelise) and, for
the default settings, the full ``generate_demos`` (rollouts + atomic Minari write). Prints one
line per configuration and the 2-worker / 1-worker ratio per level.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

from adaptformer.data.demos import collect_episodes, generate_demos


def _time(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes-local", type=int, default=1000)
    ap.add_argument("--episodes-maze", type=int, default=500)
    ap.add_argument("--expert", default="bot")
    args = ap.parse_args(argv)
    print(f"cpu cores: {os.cpu_count()}, python {sys.version.split()[0]}, "
          f"load average at start {os.getloadavg()[0]:.2f} (other processes compete for the cores)")
    levels = (("GoToLocalS8N7", args.episodes_local), ("GoToObjMazeS4", args.episodes_maze))
    collect_episodes(levels[0][0], 20, args.expert, 10_000, workers=1, progress=False)  # warm imports
    for env, n in levels:
        rates = {}
        for workers in (1, 2):
            secs = _time(lambda: collect_episodes(env, n, args.expert, 0, workers=workers, progress=False))
            key = f"{workers}w"
            rates[key] = n / secs
            print(f"{env:14s} collect  {key:13s} {n:5d} episodes in {secs:6.2f} s = {n / secs:7.1f} episodes/s")
        with tempfile.TemporaryDirectory() as d:
            for workers in (1, 2):
                secs = _time(lambda: generate_demos(env, n, args.expert, 0, os.path.join(d, str(workers)),
                                                    workers=workers, progress=False))
                rates[f"gen{workers}"] = n / secs
                print(f"{env:14s} generate {workers}w{'':11s} {n:5d} episodes in {secs:6.2f} s "
                      f"= {n / secs:7.1f} episodes/s (incl. Minari write)")
        print(f"{env:14s} ratio collect 2w/1w = {rates['2w'] / rates['1w']:.2f}x, "
              f"generate 2w/1w = {rates['gen2'] / rates['gen1']:.2f}x")
    print(f"load average at end {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
