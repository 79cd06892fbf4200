"""Speed of the planner's counter-based random numbers: ``hash_uniform`` (uint32 numpy on the CPU)
against its int64 torch reference ``hash_uniform_torch``, on the shapes one planning iteration draws,
in one run. Both give the same numbers bit for bit (checked here too).

    python perf/hash_uniform.py [--rows 100] [--reps 300]
"""

from __future__ import annotations

import argparse
import time

import torch

from adaptformer.streams import hash_uniform, hash_uniform_torch


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=100, help="chains planned together (episodes x samples)")
    ap.add_argument("--reps", type=int, default=300)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    B, T = args.rows, 8
    keys = torch.randint(0, 2 ** 32, (B, 3))
    chain = torch.arange(B)
    k = (keys[:, 0, None, None], keys[:, 1, None, None], keys[:, 2, None, None], chain[:, None, None], 3, 11)
    shapes = {"mask (B, T)": (keys[:, :1], keys[:, 1:2], keys[:, 2:3], chain[:, None], 3, 11, torch.arange(T)[None]),
              "actions (B, T, 6)": (*k, torch.arange(T * 6).view(1, T, 6)),
              "cells (B, T, 22)": (*k, torch.arange(T * 22).view(1, T, 22))}
    total = {}
    for name, parts in shapes.items():
        assert torch.equal(hash_uniform(*parts), hash_uniform_torch(*parts))
        ms = {}
        for f in (hash_uniform_torch, hash_uniform):
            f(*parts)
            t = time.perf_counter()
            for _ in range(args.reps):
                f(*parts)
            ms[f.__name__] = (time.perf_counter() - t) / args.reps * 1e3
            total[f.__name__] = total.get(f.__name__, 0.0) + ms[f.__name__]
        print(f"{name:18s} torch {ms['hash_uniform_torch']:.3f} ms, numpy {ms['hash_uniform']:.3f} ms: "
              f"{ms['hash_uniform_torch'] / ms['hash_uniform']:.2f}x")
    print(f"all three shapes, B={B}: {total['hash_uniform_torch'] / total['hash_uniform']:.2f}x faster (same numbers)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
