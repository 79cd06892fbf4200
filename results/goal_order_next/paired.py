"""Paired over training seeds: GoToSeqS5R2 with the value map and goal proposals ordered by the goal
reached next (``model.plugins.goal_augmentation.order=next``) against the same training with the
default clause order, on the same 150 test episodes per seed and planner.

    python results/goal_order_next/paired.py [TABLE1_JSON ...] > results/goal_order_next/paired.txt

Reads the GoToSeqS5R2 Adaptformer rows of the given table1.json files (default: this folder's,
clause_seed1.json, clause/table1.json (seed 2) and results/table1_value_map/'s, which holds the
clause-order row of seed 0) that were trained with the
value-map overrides; a row is "next" when its overrides set the order, "clause" otherwise. Per seed
and planner: success %, SPL, successful length against the BFS optimum, stall rate; then the mean over
seeds ± its standard error and the paired difference (next minus clause) ± its standard error over
the seeds both have. Seeds that only one side has are listed and left out of the differences.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from adaptformer.evaluation.metrics import mean_se

ENV = "GoToSeqS5R2"
HERE = Path(__file__).resolve().parent
# clause_seed1.json: this folder's table as written after the clause-order training of seed 1
# (git show 9bea392:results/goal_order_next/table1.json); the table keeps one row per (row, method,
# planner, seed), so the next-order run of seed 1 replaced it there
# clause/table1.json: the clause-order training of seed 2, run with its own --out so that neither
# variant's rows replace the other's
DEFAULT = [HERE / "table1.json", HERE / "clause_seed1.json", HERE / "clause" / "table1.json",
           HERE.parent / "table1_value_map" / "table1.json"]
VALUE_MAP = {"model.value_iteration=20", "model.value_iteration_kind=shortest_path",
             "model.value_supervision=1.0", "model.value_features=relative"}
ORDER = "model.plugins.goal_augmentation.order=next"
MEASURES = (("success", "success %", lambda e: 100 * e["success_mean"]), ("spl", "SPL", lambda e: e["spl"]),
            ("ratio", "length / optimum", lambda e: e["length_over_optimal"]),
            ("stall", "stall rate", lambda e: e["stall_rate"]))


def rows(paths) -> dict:
    """(variant, planner, seed) -> row; a later file does not replace a row an earlier one has."""
    out = {}
    for path in paths:
        if not Path(path).exists():
            print(f"({Path(path).parent.name}/{Path(path).name}: not written yet, left out)")
            continue
        for e in json.loads(Path(path).read_text())["rows"]:
            over = set((e.get("settings") or {}).get("overrides") or [])
            if e["env"] != ENV or e["method"] != "adaptformer" or e["stochastic"] or not VALUE_MAP <= over:
                continue
            key = ("next" if ORDER in over else "clause", e.get("planner"), e.get("train_seed", 0))
            out.setdefault(key, e)
    return out


def fmt_mean_se(xs: list[float]) -> str:
    m, se = mean_se(xs)
    return f"{m:.2f} (one seed)" if se is None else f"{m:.2f} ± {se:.2f}"


def main(argv: list[str]) -> None:
    table = rows(argv or DEFAULT)
    for planner in ("paper", "extended"):
        print(f"\n{ENV}, {planner} planner, value map; clause order | next order")
        seeds = sorted({s for (_, p, s) in table if p == planner})
        per = {name: ([], []) for name, _, _ in MEASURES}
        for seed in seeds:
            a, b = table.get(("clause", planner, seed)), table.get(("next", planner, seed))
            cells = []
            for name, label, get in MEASURES:
                va = "-" if a is None else f"{get(a):.2f}"
                vb = "-" if b is None else f"{get(b):.2f}"
                cells.append(f"{label} {va} | {vb}")
                if a is not None and b is not None:
                    per[name][0].append(get(a))
                    per[name][1].append(get(b))
            note = "" if a is not None and b is not None else "  (one side only: left out of the differences)"
            print(f"  seed {seed}: " + "; ".join(cells) + note)
        n = len(per["success"][0])
        if not n:
            print("  no seed with both sides")
            continue
        print(f"  over {n} paired seed(s):")
        for name, label, _ in MEASURES:
            a, b = per[name]
            print(f"    {label}: clause {fmt_mean_se(a)}, next {fmt_mean_se(b)}, "
                  f"next - clause {fmt_mean_se([y - x for x, y in zip(a, b)])}")


if __name__ == "__main__":
    main(sys.argv[1:])
