"""Adaptformer trained without the sub-goal token, beside Table 1 and LEAP under either planner.

    python results/no_subgoal/summarize.py      # writes results/no_subgoal/table.md

Reads the `table1.json` of each row folder here (written by the benchmark commands in README.md,
each row holding its own command), `results/table1.json` (Table 1) and the LEAP-with-Adaptformer's-
planner rows of `results/planner_swap/`.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(ROOT / "results" / "planner_swap"))
from summarize import ROWS, summary, table_rows  # noqa: E402  (results/planner_swap/summarize.py)

NOISY = ("GoToObjMazeS4G2", "GoToLocalS8N7G2")


def rows_of(path: Path) -> dict:
    """(env, method, stochastic) -> row of a table1.json ({} where there is none)."""
    if not path.exists():
        return {}
    return {(r["env"], r["method"], bool(r["stochastic"])): r for r in json.loads(path.read_text())["rows"]}


def leap_swapped(env: str, stochastic: bool) -> float | None:
    """LEAP's checkpoint with Adaptformer's planner (results/planner_swap), success %."""
    swap = ROOT / "results" / "planner_swap" / env
    if not stochastic:
        for path in (swap / "results.json", swap / "af_planner_test" / "results.json"):
            s = summary(path, env)
            if s is not None:
                return 100 * s["success_mean"]
    r = rows_of(swap / "table1.json").get((env, "leap", stochastic))
    return None if r is None else 100 * r["success_mean"]


def pct(r) -> str:
    return "-" if r is None else f"{100 * r['success_mean']:.1f}"


def main() -> int:
    table = rows_of(ROOT / "results" / "table1.json")
    ours = {}
    for f in sorted(HERE.glob("*/table1.json")):
        ours.update(rows_of(f))
    lines = ["# Adaptformer without the sub-goal token (`--override model.use_subgoal=false`)", "",
             "Written by `python results/no_subgoal/summarize.py`. Success %; each method with the planner "
             "named. Adaptformer: Table 1's protocol, planner flags and episodes.", "",
             "| row | setting | Adaptformer, Table 1 | Adaptformer without sub-goal | LEAP, own planner (Table 1) | "
             "LEAP, Adaptformer's planner | paper Adaptformer | stall rate (Table 1 / without) | "
             "episodes | train / eval |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for stochastic in (False, True):
        for env in ROWS:
            if stochastic and env not in NOISY:
                continue
            key = (env, "adaptformer", stochastic)
            t1, new = table.get(key), ours.get(key)
            if new is None:
                continue
            leap = table.get((env, "leap", stochastic))
            swap = leap_swapped(env, stochastic)
            paper = "-" if t1 is None or t1.get("paper") is None else f"{100 * t1['paper']:.0f}"
            stall = f"{t1['stall_rate']:.2f} / {new['stall_rate']:.2f}" if t1 else f"- / {new['stall_rate']:.2f}"
            times = f"{new['train_seconds'] / 60:.0f} / {new['eval_seconds'] / 60:.1f} min"
            lines.append(f"| {env} | {'stochastic 0.2' if stochastic else 'deterministic'} | {pct(t1)} | "
                         f"{pct(new)} | {pct(leap)} | {'-' if swap is None else f'{swap:.1f}'} | {paper} | "
                         f"{stall} | {new['episodes']} | {times} |")
    lines += ["", "train / eval: wall minutes of the row's training (shared by the rows of its config) and of its "
              "evaluation, run as one of two 1-thread lanes on 2 cores. Commands:", ""]
    seen = set()
    for r in ours.values():
        if r["command"] not in seen:
            seen.add(r["command"])
            lines.append(f"- `{r['command']}`")
    text = "\n".join(lines) + "\n"
    print(text, end="")
    (HERE / "table.md").write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
