"""Paired over training seeds: the maze model with the supervised shortest-path map and relative value
features (``--work runs/vsr``) against the same training without a map (Table 2's full model,
``--work runs/t2``), on the same 250 GoToObjMazeS4G2 test episodes per seed and planner.

    python results/value_features_relative/paired.py [--base runs/t2] [--variant runs/vsr] [--seeds 0 1 2]

Per seed and planner: success %, SPL, mean successful length against the BFS optimum, the stall
rate, and the mean length on the episodes both succeed; then the mean over seeds ± its standard
error of each, and the paired difference (variant minus base) ± its standard error. Seeds whose
evaluations are missing in either folder are left out (said in the output).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from adaptformer.evaluation.metrics import mean_se

ENV = "GoToObjMazeS4G2"


def episodes(work: Path, seed: int, planner: str) -> list[dict] | None:
    tag = "" if seed == 0 else f"__seed{seed}"
    path = work / "eval" / "2" / f"{ENV}__adaptformer__det{tag}__planner-{planner}" / "results.json"
    if not path.exists():
        return None
    return json.loads(path.read_text())["episodes"][ENV]


def measures(eps: list[dict]) -> dict:
    ok = [e for e in eps if e["success"]]
    spl = sum(e["optimal_length"] / max(e["length"], e["optimal_length"]) for e in ok) / len(eps)
    steps = sum(e["length"] for e in eps)
    return {"success": 100 * len(ok) / len(eps), "spl": spl,
            "length": sum(e["length"] for e in ok) / max(len(ok), 1),
            "optimum": sum(e["optimal_length"] for e in ok) / max(len(ok), 1),
            "stall": sum(e["stalls"] for e in eps) / max(steps, 1)}


def both_length(a: list[dict], b: list[dict]) -> tuple[float, float, float]:
    ka = {(e["seed"], e["start_index"]): e for e in a}
    kb = {(e["seed"], e["start_index"]): e for e in b}
    keys = [k for k in ka if k in kb and ka[k]["success"] and kb[k]["success"]]
    n = max(len(keys), 1)
    return (sum(ka[k]["length"] for k in keys) / n, sum(kb[k]["length"] for k in keys) / n,
            sum(ka[k]["optimal_length"] for k in keys) / n)


def fmt_mean_se(xs: list[float]) -> str:
    m, se = mean_se(xs)
    return f"{m:.2f}" if se is None else f"{m:.2f} ± {se:.2f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="runs/t2")
    ap.add_argument("--variant", default="runs/vsr")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    args = ap.parse_args()
    keys = ("success", "spl", "length", "optimum", "stall")
    for planner in ("paper", "extended"):
        print(f"\n{ENV}, {planner} planner: base ({args.base}) | variant ({args.variant})")
        print(f"{'seed':>4s}  " + "  ".join(f"{k:>17s}" for k in keys) + "  length where both succeed (optimum)")
        per = {k: ([], []) for k in keys + ("both",)}
        for seed in args.seeds:
            a, b = episodes(Path(args.base), seed, planner), episodes(Path(args.variant), seed, planner)
            if a is None or b is None:
                print(f"{seed:>4d}  (no evaluation in {'the base' if a is None else 'the variant'}: left out)")
                continue
            ma, mb = measures(a), measures(b)
            la, lb, lo = both_length(a, b)
            for k in keys:
                per[k][0].append(ma[k])
                per[k][1].append(mb[k])
            per["both"][0].append(la)
            per["both"][1].append(lb)
            print(f"{seed:>4d}  " + "  ".join(f"{ma[k]:8.2f} | {mb[k]:6.2f}" for k in keys)
                  + f"  {la:6.1f} | {lb:6.1f} ({lo:.1f})")
        if not per["success"][0]:
            continue
        n = len(per["success"][0])
        print(f"over {n} seed(s), mean ± standard error: base | variant | paired difference (variant - base)")
        for k in keys + ("both",):
            a, b = per[k]
            print(f"  {k:>8s}: {fmt_mean_se(a):>14s} | {fmt_mean_se(b):>14s} | {fmt_mean_se([y - x for x, y in zip(a, b)]):>14s}")


if __name__ == "__main__":
    main()
