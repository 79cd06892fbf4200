"""A Markdown table of perf/evaluation.py outputs: per row, method and preset, each option's success
over the training seeds, and its difference to the first option, paired over maps within a seed and
then over seeds.

    python perf/evaluation_table.py results/STUDY/*.json > results/STUDY/table.md

Each file is one checkpoint's run, named ENV__METHOD__sSEED[__PRESET].json (the name gives the method
and the training seed; the file gives the env, preset and options). With several seeds the change is
the mean of the seeds' paired differences ± their standard error over seeds; with one seed it is that
seed's difference ± its standard error over maps, marked (1 seed).
"""

from __future__ import annotations

import argparse
import json
import math
from collections import defaultdict
from pathlib import Path

import numpy as np


def _se(x: list[float]) -> float:
    return float(np.std(x, ddof=1) / math.sqrt(len(x))) if len(x) > 1 else float("nan")


def load(paths: list[str]) -> dict:
    """(env, method, preset) -> {seed: run} from the files' names and contents."""
    runs: dict = defaultdict(dict)
    for p in paths:
        parts = Path(p).stem.split("__")
        if len(parts) < 3 or not parts[2].startswith("s") or not parts[2][1:].isdigit():
            raise SystemExit(f"{p}: name it ENV__METHOD__sSEED[__PRESET].json")
        data = json.loads(Path(p).read_text())
        runs[(data["env"], parts[1], data["preset"])][int(parts[2][1:])] = data
    return runs


def table(runs: dict) -> str:
    lines = ["| row | method | preset | seeds | episodes per seed | option | success % | change (paired) | SPL | "
             "length ÷ optimum | CPU s per episode |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for (env, method, preset), seeds in sorted(runs.items()):
        order = sorted(seeds)
        names = [r["option"] for r in seeds[order[0]]["rows"]]
        for i, name in enumerate(names):
            rows = {s: {r["option"]: r for r in seeds[s]["rows"]} for s in order if name in
                    {r["option"] for r in seeds[s]["rows"]}}
            if not rows:
                continue
            succ = [100 * rows[s][name]["success"] for s in rows]
            diffs = [100 * float(np.mean(np.subtract(rows[s][name]["groups"], rows[s][names[0]]["groups"])))
                     for s in rows]
            if i == 0:
                change = "reference"
            elif len(rows) > 1:
                change = f"{np.mean(diffs):+.1f} ± {_se(diffs):.1f}"
            else:
                (s,) = rows
                d = 100 * np.subtract(rows[s][name]["groups"], rows[s][names[0]]["groups"])
                change = f"{d.mean():+.1f} ± {_se(list(d)):.1f} (1 seed)"
            spread = f" ± {_se(succ):.1f}" if len(succ) > 1 else ""
            spl = np.mean([rows[s][name]["spl"] for s in rows])
            lo = np.mean([rows[s][name]["length_over_optimal"] for s in rows])
            cpu = np.mean([rows[s][name]["cpu_s"] / seeds[s]["episodes"] for s in rows])
            lines.append(f"| {env} | {method} | {preset} | {','.join(map(str, rows))} | {seeds[order[0]]['episodes']} "
                         f"| {name} | {np.mean(succ):.1f}{spread} | {change} | {spl:.2f} | {lo:.2f} | {cpu:.2f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+", help="perf/evaluation.py --out files")
    print(table(load(ap.parse_args(argv).files)), end="")


if __name__ == "__main__":
    main()
